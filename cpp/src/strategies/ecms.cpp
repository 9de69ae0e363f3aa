#include "hev/strategies/ecms.hpp"

#include "hev/errors.hpp"
#include "hev/strategies/candidates.hpp"

namespace hev {

namespace detail {
double ecms_per_joule(const Objective& o, double q_hv) { return 1e3 * (o.fuel_weight / q_hv + o.nox_weight / 220e6); }

/// A plug-in's SOC is meant to leave its target while it depletes: its ECMS holds s constant.
EcmsParams for_car(EcmsParams p, bool plug_in) {
    if (plug_in) p.soc_feedback = 0;
    return p;
}
}  // namespace detail

EcmsParams adaptive_ecms_defaults() {
    EcmsParams p;
    // Chosen once on the parallel hybrids over NEDC and the three Artemis cycles together
    // (docs/models.md); never per cycle.
    p.s = 2.5;    // a typical ratio of fuel to battery energy for a charge-sustaining hybrid
    p.kp = 25.0;  // +0.25 on s for 1 % SOC below SOC*
    p.ki = 0.01;
    p.regen_credit = 0.5;
    p.soc_feedback = 0.0;  // the PI law on SOC* steers instead
    return p;
}

EquivalenceFactor::EquivalenceFactor(const EcmsParams& p, double soc_target, double mass_eq, double battery_energy)
    : s_(p.s), kp_(p.kp), ki_(p.ki), feedback_(p.soc_feedback), soc_target_(soc_target),
      kinetic_soc_(p.regen_credit * 0.5 * mass_eq / battery_energy) {
    if (p.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
}

double EquivalenceFactor::at(int k, double soc, double v, double dt) {
    const double error = soc_target_ - kinetic_soc_ * v * v - soc;  // SOC* − SOC (Eq. 3.28)
    if (last_k_ >= 0) integral_ += error * dt * (k - last_k_);    // the error held over the steps between calls
    last_k_ = k;
    return s_ * (1 + feedback_ * (soc_target_ - soc)) + kp_ * error + ki_ * integral_;
}

EcmsParallel::EcmsParallel(const EcmsParams& p, const ParallelProblem& problem, double soc_target)
    : params_(p), factor_(detail::for_car(p, problem.car().plug_in), soc_target, problem.car().drivetrain.body.equivalent_mass(),
                          problem.car().battery.nominal_energy_j()),
      per_joule_(detail::ecms_per_joule(problem.options().objective, problem.car().drivetrain.engine.lhv_j_per_kg)) {}

double EcmsParallel::control(const ParallelProblem& problem, const ParallelNow& now) {
    const auto& obj = problem.options().objective;
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    const double s_eq = factor_.at(now.k, now.soc, v, problem.cycle().dt) * per_joule_;
    return least(problem, now, params_.candidates,
                 [&](double u) { return detail::equivalent_rate(obj, params_, s_eq, problem.candidate(now, u)); });
}

EcmsSeries::EcmsSeries(const EcmsParams& p, const SeriesProblem& problem, double soc_target)
    : params_(p), factor_(detail::for_car(p, problem.car().plug_in), soc_target, problem.car().body.equivalent_mass(),
                          problem.car().battery.nominal_energy_j()),
      per_joule_(detail::ecms_per_joule(problem.options().objective, problem.car().engine.lhv_j_per_kg)) {}

double EcmsSeries::control(const SeriesProblem& problem, const SeriesNow& now) {
    const auto& obj = problem.options().objective;
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    const double s_eq = factor_.at(now.k, now.soc, v, problem.cycle().dt) * per_joule_;
    return least(problem, now, params_.candidates,
                 [&](double w) { return detail::equivalent_rate(obj, params_, s_eq, problem.candidate(now, w)); });
}

}  // namespace hev

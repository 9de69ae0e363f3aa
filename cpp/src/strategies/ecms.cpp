#include "hev/strategies/ecms.hpp"

#include "hev/errors.hpp"
#include "hev/strategies/tlm.hpp"

namespace hev {

namespace {
/// Objective units per joule of battery chemical energy at s = 1: the objective's weights over
/// the heating values (Q_HV for fuel; for NOx Q_NOx = 220 MJ/kg, TLM's constant), so that one
/// factor serves the fuel and the NOx target.
double per_joule(const Objective& o, double q_hv) { return 1e3 * (o.fuel_weight / q_hv + o.nox_weight / 220e6); }
}  // namespace

EcmsParams adaptive_ecms_defaults() {
    EcmsParams p;
    // Chosen once on the parallel hybrids over NEDC and the three Artemis cycles together
    // (docs/models.md); never per cycle.
    p.s = 2.5;    // a typical ratio of fuel to battery energy for a charge-sustaining hybrid
    p.kp = 25.0;  // +0.25 on s for 1 % SOC below SOC*
    p.ki = 0.01;
    p.regen_credit = 0.5;
    return p;
}

EcmsParallel::EcmsParallel(const EcmsParams& p, const ParallelProblem& problem, double soc_target)
    : params(p), soc_target_(soc_target),
      kinetic_soc_(p.regen_credit * 0.5 * problem.car().drivetrain.body.equivalent_mass() /
                   problem.car().battery.nominal_energy_j()) {
    if (params.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
}

double EcmsParallel::control(const ParallelProblem& problem, const ParallelNow& now) {
    const double dt = problem.cycle().dt;
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    if (last_k_ >= 0)  // the error held over the steps between calls
        integral_ += (soc_target_ - kinetic_soc_ * s.v * s.v - now.soc) * dt * (now.k - last_k_);
    last_k_ = now.k;
    const auto& obj = problem.options().objective;
    const double w_fuel = obj.fuel_weight * 1e3, w_nox = obj.nox_weight * 1e3;  // per kg
    const double q_hv = problem.car().drivetrain.engine.lhv_j_per_kg;
    const double s_eq = factor(now.soc, s.v) * per_joule(obj, q_hv);
    auto cost = [&](double u) {
        const auto c = problem.candidate(now, u);
        return w_fuel * c.fuel + w_nox * c.nox + s_eq * c.p_chem + params.not_supplied_cost * c.not_supplied;
    };
    double best = now.p_need, best_cost = cost(best);
    const double step = (s.hi - s.lo) / (params.candidates - 1);
    for (int i = 0; i < params.candidates; ++i) {
        const double u = s.lo + i * step;
        const double c = cost(u);
        if (c < best_cost) {
            best_cost = c;
            best = u;
        }
    }
    return best;
}

EcmsSeries::EcmsSeries(const EcmsParams& p, const SeriesProblem& problem, double soc_target)
    : params(p), soc_target_(soc_target),
      kinetic_soc_(p.regen_credit * 0.5 * problem.car().body.equivalent_mass() / problem.car().battery.nominal_energy_j()) {
    if (params.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
}

double EcmsSeries::control(const SeriesProblem& problem, const SeriesNow& now) {
    const double dt = problem.cycle().dt;
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    if (last_k_ >= 0) integral_ += (soc_target_ - kinetic_soc_ * v * v - now.soc) * dt * (now.k - last_k_);
    last_k_ = now.k;
    const auto& obj = problem.options().objective;
    const double w_fuel = obj.fuel_weight * 1e3, w_nox = obj.nox_weight * 1e3;  // per kg
    const double s_eq = factor(now.soc, v) * per_joule(obj, problem.car().engine.lhv_j_per_kg);
    auto cost = [&](double w) {
        const auto c = problem.candidate(now, w);
        return w_fuel * c.fuel + w_nox * c.nox + s_eq * c.p_chem + params.not_supplied_cost * c.not_supplied;
    };
    double best = 0.0, best_cost = cost(best);  // engine off: always a candidate
    for (int i = 0; i < params.candidates; ++i) {
        const double w = series_candidate_speed(problem, i, params.candidates);
        const double c = cost(w);
        if (c < best_cost) {
            best_cost = c;
            best = w;
        }
    }
    return best;
}

}  // namespace hev

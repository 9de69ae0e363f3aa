#include "hev/strategies/bas_laws.hpp"

#include <algorithm>
#include <cmath>

#include "hev/errors.hpp"

namespace hev {

namespace {
/// The engine's part of the crank's demand at a step: what the machine does not give.
double engine_share(const BasProblem& problem, const BasNow& now) {
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    return now.p_need * s.slip_ratio + s.p_crank_inertia + s.p_start;
}
}  // namespace

TlmBas::TlmBas(const TlmParams& params) : p_(params) {
    p_.soc.check();
    if (p_.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
    if (!(p_.cn_b_w > 0)) throw InputError("parameters", "cn_b_w", "must be > 0");
    if (!(p_.cn_v_limit_kmh > 0)) throw InputError("parameters", "cn_v_limit_kmh", "must be > 0");
    if (!(p_.cn_a >= 0)) throw InputError("parameters", "cn_a", "must be >= 0");
}

double TlmBas::noise_loss(const BasProblem& problem, const BasNow& now, const BasCandidate& c) const {
    if (c.fuel <= 0 || !problem.car().drivetrain.engine.has_combustion_noise()) return 0.0;
    const double v_limit = p_.cn_v_limit_kmh / 3.6;
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    if (v >= v_limit) return 0.0;
    // Eq. 4.10-4.11 as the thesis writes them, a pure number: 1 at the target and v = 0.
    const double p_cn = std::pow(1.0 - v / v_limit, p_.cn_a) * std::pow(10.0, 0.1 * (c.dcn_db - p_.cn_target_db));
    // Eq. 4.9 thresholds that number, before b scales it to watts: c6/b = 1 switches the term
    // off below the target at v = 0 (see docs/models.md, BAS).
    if (p_cn < p_.c6 / p_.cn_b_w) return 0.0;
    return p_.cn_b_w * p_cn;
}

double TlmBas::loss(const BasProblem& problem, const BasNow& now, const BasCandidate& c) const {
    const auto& e = problem.car().drivetrain.engine;
    const auto& w = e.warmup;
    const bool total = p_.basis == LossBasis::total;
    const auto& best = problem.best_points(now.k);
    const double l_ice = (total ? e.lhv_j_per_kg : best.best_efficiency * e.lhv_j_per_kg) * c.fuel - c.p_ice;  // Eq. 3.18a/b
    const double l_nox = (total ? p_.q_nox : recoverable_nox_price(best.best_power_per_nox, p_.q_nox)) * c.nox - c.p_ice;  // Eq. 3.22a/b
    const double th = std::clamp(now.engine_temperature, w.cold_temperature_k, w.warm_temperature_k);
    const double cold = (w.warm_temperature_k - th) / (w.warm_temperature_k - w.cold_temperature_k);
    const double l_thermal = cold * cold * c.p_batt;                                                           // Eq. 3.20
    // Eq. 3.19 with the belt's loss: what the crank gets or gives differs from P_EM by it.
    const double l_electric = std::abs(c.p_el - c.p_em) + std::abs(c.p_em - problem.belt_power(c.p_em)) + (c.p_chem - c.p_batt);
    const double l_soc = p_.soc.loss(now.soc, c.p_batt);
    const double weighted = p_.c1 * l_ice + p_.c2 * l_thermal + p_.c3 * l_electric + p_.c4 * l_soc + p_.c5 * l_nox;
    // Without the noise weight, no noise term at all: the TLM of the other hybrids, to the bit.
    const double noise = p_.c6 != 0 ? p_.c6 * noise_loss(problem, now, c) : 0.0;
    return weighted + noise + p_.not_supplied_cost * c.not_supplied;
}

double TlmBas::control(const BasProblem& problem, const BasNow& now) {
    return least(problem, now, p_.candidates, [&](double u) { return loss(problem, now, problem.candidate(now, u)); });
}

TlstBas::TlstBas(const TlstParams& params, const BasProblem& problem, double soc_target)
    : p_(params), soc_target_(soc_target),
      kinetic_soc_(params.regen_credit * 0.5 * problem.car().drivetrain.body.equivalent_mass() /
                   problem.car().battery.nominal_energy_j()) {}

double TlstBas::control(const BasProblem& problem, const BasNow& now) {
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    const double demand = engine_share(problem, now);
    const double target = soc_target_ - kinetic_soc_ * s.v * s.v;                 // Eq. 3.28
    double p_ice = demand - p_.c2 * (now.soc - target);                           // Eq. 3.27
    const auto& best = problem.best_points(now.k);
    p_ice += p_.c3 * (best.best_nox_power - demand);                              // Eq. 4.5
    if (p_ice > demand) p_ice = std::min(p_ice, std::max(demand, best.best_power));  // up to the optimal line
    return problem.machine_power_for_belt(demand - p_ice);
}

EcmsBas::EcmsBas(const EcmsParams& p, const BasProblem& problem, double soc_target)
    : params_(p), factor_(p, soc_target, problem.car().drivetrain.body.equivalent_mass(), problem.car().battery.nominal_energy_j()),
      per_joule_(detail::ecms_per_joule(problem.options().objective, problem.car().drivetrain.engine.lhv_j_per_kg)) {}

double EcmsBas::control(const BasProblem& problem, const BasNow& now) {
    const auto& obj = problem.options().objective;
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    const double s_eq = factor_.at(now.k, now.soc, v, problem.cycle().dt) * per_joule_;
    return least(problem, now, params_.candidates,
                 [&](double u) { return detail::equivalent_rate(obj, params_, s_eq, problem.candidate(now, u)); });
}

}  // namespace hev

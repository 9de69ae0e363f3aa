#include "hev/strategies/tlst.hpp"

#include <algorithm>

namespace hev {

TlstParallel::TlstParallel(const TlstParams& params, const ParallelProblem& problem, double soc_target)
    : p_(params), soc_target_(soc_target),
      kinetic_soc_(params.regen_credit * 0.5 * problem.car().drivetrain.body.equivalent_mass() /
                   problem.car().battery.nominal_energy_j()) {}

double TlstParallel::control(const ParallelProblem& problem, const ParallelNow& now) {
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    if (now.p_need < p_.c1) return now.p_need;                                   // Eq. 3.26: electric
    const double target = soc_target_ - kinetic_soc_ * s.v * s.v;                // Eq. 3.28
    double p_ice = now.p_need - p_.c2 * (now.soc - target);                      // Eq. 3.27
    const auto& best = problem.best_points(now.k);
    p_ice += p_.c3 * (best.best_nox_power - now.p_need);                         // Eq. 4.5
    if (p_ice > now.p_need) p_ice = std::min(p_ice, std::max(now.p_need, best.best_power));  // up to the optimal line
    return now.p_need - std::max(p_ice, 0.0);
}

TlstSeries::TlstSeries(const TlstParams& params, const SeriesProblem& problem, double soc_target)
    : p_(params), soc_target_(soc_target),
      kinetic_soc_(params.regen_credit * 0.5 * problem.car().body.equivalent_mass() /
                   problem.car().battery.nominal_energy_j()) {
    const auto& obj = problem.options().objective;
    const auto& line = problem.line_best();
    p_best_ = obj.nox_weight > 0 && obj.fuel_weight == 0 ? line.best_nox_power : line.best_power;  // Eq. 3.30a/b
}

double TlstSeries::control(const SeriesProblem& problem, const SeriesNow& now) {
    if (now.p_bus < p_.c1) return 0.0;                                            // Eq. 3.30: generator off
    const double v = problem.demand()[static_cast<std::size_t>(now.k)].v;
    const double target = soc_target_ - kinetic_soc_ * v * v;                     // Eq. 3.28
    const double p_gen = now.p_bus + p_.c3 * (p_best_ - now.p_bus) + p_.c2 * (target - now.soc);  // Eq. 3.30a + SOC term
    return p_gen > 0 ? problem.line_speed(p_gen) : 0.0;
}

}  // namespace hev

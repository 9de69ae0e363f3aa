#include "hev/strategies/tlm.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "hev/errors.hpp"
#include "hev/strategies/candidates.hpp"

namespace hev {

SocCost SocCost::around(double target) {
    const SocCost d;
    const double mid = 0.5 * (d.low + d.high);
    SocCost c = d;
    c.bottom = target + (d.bottom - mid);
    c.low = target + (d.low - mid);
    c.high = target + (d.high - mid);
    c.top = target + (d.top - mid);
    return c;
}

double SocCost::weight(double soc) const {
    if (soc < low) return (low - soc) / (low - bottom);  // rises on beyond the bottom knot
    if (soc > high) return (soc - high) / (top - high);
    return 0.0;
}

double SocCost::shift(double soc) const {
    if (soc < low) return shift_bottom_w * std::min(1.0, (low - soc) / (low - bottom));
    if (soc > high) return shift_top_w * std::min(1.0, (soc - high) / (top - high));
    return 0.0;
}

void SocCost::check() const {
    if (!(bottom < low)) throw InputError("parameters", "soc_low", "SOC knots must increase: soc_bottom < soc_low");
    if (!(low < high)) throw InputError("parameters", "soc_high", "SOC knots must increase: soc_low < soc_high");
    if (!(high < top)) throw InputError("parameters", "soc_top", "SOC knots must increase: soc_high < soc_top");
}

TlmParallel::TlmParallel(const TlmParams& params) : p_(params) {
    p_.soc.check();
    if (p_.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
}

double TlmParallel::loss(const ParallelProblem& problem, const ParallelNow& now, const ParallelCandidate& c) const {
    const auto& w = problem.car().drivetrain.engine.warmup;
    const double q_hv = problem.car().drivetrain.engine.lhv_j_per_kg;
    const bool total = p_.basis == LossBasis::total;
    double l_ice = 0, l_nox = 0;
    if (c.engine_on) {
        const auto& best = problem.best_points(now.k);
        l_ice = (total ? q_hv : best.best_efficiency * q_hv) * c.fuel - c.p_ice;           // Eq. 3.18a/b
        l_nox = (total ? p_.q_nox : recoverable_nox_price(best.best_power_per_nox, p_.q_nox)) * c.nox - c.p_ice;  // Eq. 3.22a/b
    }
    const double th = std::clamp(now.engine_temperature, w.cold_temperature_k, w.warm_temperature_k);
    const double cold = (w.warm_temperature_k - th) / (w.warm_temperature_k - w.cold_temperature_k);
    const double l_thermal = cold * cold * c.p_batt;                                      // Eq. 3.20
    const double l_electric = std::abs(c.p_el - c.p_em) + (c.p_chem - c.p_batt);          // Eq. 3.19
    const double l_soc = p_.soc.loss(now.soc, c.p_batt);                                  // SPEC §6.2 (3.21)
    return p_.c1 * l_ice + p_.c2 * l_thermal + p_.c3 * l_electric + p_.c4 * l_soc + p_.c5 * l_nox +
           p_.not_supplied_cost * c.not_supplied;
}

double TlmParallel::control(const ParallelProblem& problem, const ParallelNow& now) {
    return least(problem, now, p_.candidates, [&](double u) { return loss(problem, now, problem.candidate(now, u)); });
}

TlmSeries::TlmSeries(const TlmParams& params) : p_(params) {
    p_.soc.check();
    if (p_.candidates < 2) throw InputError("parameters", "candidates", "must be >= 2");
}

double TlmSeries::loss(const SeriesProblem& problem, const SeriesNow& now, const SeriesCandidate& c) const {
    const auto& e = problem.car().engine;
    const auto& w = e.warmup;
    const auto& line = problem.line_best();
    const bool total = p_.basis == LossBasis::total;
    double l_ice = 0, l_nox = 0;
    if (c.engine_on) {
        const double out = c.p_gen + c.p_inertia;  // to the bus, and stored in the shaft (not lost)
        l_ice = (total ? e.lhv_j_per_kg : line.best_efficiency * e.lhv_j_per_kg) * c.fuel - out;  // Eq. 3.23a/b
        l_nox = (total ? p_.q_nox : recoverable_nox_price(line.best_power_per_nox, p_.q_nox)) * c.nox - out;  // Eq. 3.25a/b
    }
    const double th = std::clamp(now.engine_temperature, w.cold_temperature_k, w.warm_temperature_k);
    const double cold = (w.warm_temperature_k - th) / (w.warm_temperature_k - w.cold_temperature_k);
    const double l_thermal = cold * cold * c.p_batt;                                      // Eq. 3.20
    const double l_battery = std::abs(c.p_chem - c.p_batt);                               // Eq. 3.24
    const double l_soc = p_.soc.loss(now.soc, c.p_batt);                                  // SPEC §6.2 (3.21)
    return p_.c1 * l_ice + p_.c2 * l_thermal + p_.c3 * l_battery + p_.c4 * l_soc + p_.c5 * l_nox +
           p_.not_supplied_cost * c.not_supplied;
}

double TlmSeries::control(const SeriesProblem& problem, const SeriesNow& now) {
    return least(problem, now, p_.candidates, [&](double w) { return loss(problem, now, problem.candidate(now, w)); });
}

}  // namespace hev

#pragma once
// Golden-section search (SPEC §6.5): the on-road recalibration of the one strategy coefficient
// that steers the final SOC, written as an embedded-style routine.
//
// Why golden section: it needs no derivative (the cost is a whole simulation of the rest of
// the cycle, with no gradient to hand), each iteration costs exactly one evaluation and shrinks
// the bracket by the same factor 0.618, so the worst-case cost is known before the car starts
// — what a vehicle controller needs. It assumes the cost is unimodal on [lower, upper]; when it
// is not, the result is still the best point evaluated, just not necessarily the global one.
//
// Evaluations: the two interior points, then both bounds once (so a monotone cost returns the
// bound itself, not a point within `tolerance` of it), then one new interior point per
// iteration: 4 + iterations in all (1 when lower == upper). Header-only, no heap allocation.
#include <cmath>
#include <limits>

#include "hev/errors.hpp"

namespace hev::optim {

struct GoldenSettings {
    double tolerance = 1e-4;   ///< absolute, on x: stop once the bracket is this narrow, > 0
    int max_iterations = 40;   ///< bracket reductions at most, ≥ 1
};

struct GoldenResult {
    double x = 0;              ///< the best point ever evaluated (earliest of equals)
    double value = 0;          ///< f(x); a NaN counts, and is reported, as +inf
    int iterations = 0;        ///< bracket reductions done
    int evaluations = 0;       ///< calls of f
    bool converged = false;    ///< the bracket is within `tolerance` (false: max_iterations hit)
};

/// Minimizes f(double) -> double on [lower, upper]. Bad bounds or settings throw InputError;
/// whatever f throws propagates.
template <class F>
GoldenResult golden_section(F&& f, double lower, double upper, const GoldenSettings& settings = {}) {
    const char* where = "golden_section";
    if (!std::isfinite(lower)) throw InputError(where, "lower", "must be finite");
    if (!std::isfinite(upper)) throw InputError(where, "upper", "must be finite");
    if (lower > upper) throw InputError(where, "lower", "must be <= upper");
    if (!std::isfinite(upper - lower)) throw InputError(where, "upper", "upper - lower must be finite");
    if (!(settings.tolerance > 0)) throw InputError(where, "tolerance", "must be > 0");
    if (settings.max_iterations < 1) throw InputError(where, "max_iterations", "must be >= 1");

    GoldenResult r;
    // NaN is worse than any number, so it can neither be chosen nor steer the bracket.
    auto eval = [&](double x) {
        const double v = static_cast<double>(f(x));
        const double score = std::isnan(v) ? std::numeric_limits<double>::infinity() : v;
        if (r.evaluations++ == 0 || score < r.value) {
            r.x = x;
            r.value = score;
        }
        return score;
    };
    if (lower == upper) {
        eval(lower);
        r.converged = true;
        return r;
    }
    constexpr double inv_phi = 0.6180339887498948482;  // (√5 − 1)/2
    double a = lower, b = upper;
    double c = b - inv_phi * (b - a), d = a + inv_phi * (b - a);
    double fc = eval(c), fd = eval(d);
    eval(lower);
    eval(upper);
    // The minimum of a unimodal f lies in [a, b], and so does the best interior point.
    while (b - a > settings.tolerance && r.iterations < settings.max_iterations) {
        ++r.iterations;
        if (fc < fd) {  // keep [a, d]; the old c becomes the new d
            b = d;
            d = c;
            fd = fc;
            c = b - inv_phi * (b - a);
            fc = eval(c);
        } else {        // keep [c, b]; the old d becomes the new c
            a = c;
            c = d;
            fc = fd;
            d = a + inv_phi * (b - a);
            fd = eval(d);
        }
    }
    r.converged = b - a <= settings.tolerance;
    return r;
}

}  // namespace hev::optim

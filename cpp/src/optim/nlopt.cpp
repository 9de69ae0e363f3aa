#include "hev/optim/nlopt.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlopt.hpp>

#include "hev/errors.hpp"

namespace hev::optim {

namespace {

struct Context {
    const Fitness* fitness;
    const std::atomic<bool>* stop;
    long evaluations = 0;
    double best = std::numeric_limits<double>::infinity();
    std::vector<double> best_x;
};

// NLopt 2.7.1's raw objective signature; the C++ wrapper turns a thrown forced_stop into a stop.
double objective(unsigned n, const double* x, double* /*grad*/, void* data) {
    auto& c = *static_cast<Context*>(data);
    if (c.stop && c.stop->load()) throw nlopt::forced_stop();
    const double f = (*c.fitness)(std::span<const double>(x, n));
    ++c.evaluations;
    if (f < c.best) {
        c.best = f;
        c.best_x.assign(x, x + n);
    }
    return std::isfinite(f) ? f : std::numeric_limits<double>::max();
}

std::string result_name(nlopt::result r) {
    switch (r) {
        case nlopt::SUCCESS: return "success";
        case nlopt::STOPVAL_REACHED: return "stopval_reached";
        case nlopt::FTOL_REACHED: return "ftol_reached";
        case nlopt::XTOL_REACHED: return "xtol_reached";
        case nlopt::MAXEVAL_REACHED: return "maxeval_reached";
        case nlopt::MAXTIME_REACHED: return "maxtime_reached";
        default: return "nlopt_" + std::to_string(static_cast<int>(r));
    }
}

}  // namespace

NloptResult nlopt_minimize(const Fitness& fitness, const std::vector<double>& lower, const std::vector<double>& upper,
                           std::vector<double> start, const NloptSettings& s, const std::atomic<bool>* stop) {
    const auto n = lower.size();
    if (n == 0 || upper.size() != n || start.size() != n)
        throw InputError("NloptSettings", "bounds", "lower, upper and start need the same non-zero length");
    if (s.max_evaluations <= 0) throw InputError("NloptSettings", "max_evaluations", "must be > 0");
    if (!(s.max_seconds > 0)) throw InputError("NloptSettings", "max_seconds", "must be > 0");
    const int code = nlopt_algorithm_from_string(s.algorithm.c_str());
    if (code < 0)
        throw InputError("NloptSettings", "algorithm", "unknown NLopt algorithm '" + s.algorithm +
                                                           "' (e.g. LN_BOBYQA, LN_COBYLA, GN_CRS2_LM, GN_ESCH)");
    for (std::size_t i = 0; i < n; ++i) {
        if (!(lower[i] <= upper[i])) throw InputError("NloptSettings", "bounds[" + std::to_string(i) + "]", "lower > upper");
        start[i] = std::clamp(start[i], lower[i], upper[i]);
    }
    // Genes whose bounds coincide are fixed: NLopt's derivative-free local methods need room.
    std::vector<double> lo = lower, hi = upper;
    for (std::size_t i = 0; i < n; ++i)
        if (hi[i] - lo[i] < 1e-12) hi[i] = lo[i] + 1e-12;
    const auto t0 = std::chrono::steady_clock::now();
    nlopt::opt o(static_cast<nlopt::algorithm>(code), static_cast<unsigned>(n));
    o.set_lower_bounds(lo);
    o.set_upper_bounds(hi);
    Context c{&fitness, stop, 0, std::numeric_limits<double>::infinity(), {}};
    o.set_min_objective(objective, &c);
    o.set_maxeval(static_cast<int>(std::min<long>(s.max_evaluations, std::numeric_limits<int>::max())));
    o.set_maxtime(s.max_seconds);
    o.set_xtol_rel(s.relative_tolerance);
    if (s.population > 0) o.set_population(static_cast<unsigned>(s.population));
    nlopt::srand(s.seed);
    NloptResult r;
    r.algorithm = o.get_algorithm_name();
    double f = 0;
    try {
        r.status = result_name(o.optimize(start, f));
    } catch (const nlopt::forced_stop&) {
        r.status = "interrupted";
    } catch (const nlopt::roundoff_limited&) {
        r.status = "roundoff_limited";
    }
    r.best = c.best_x.empty() ? start : c.best_x;
    r.best_fitness = c.best;
    r.evaluations = c.evaluations;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

}  // namespace hev::optim

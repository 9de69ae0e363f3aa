#include "hev/optim/dp.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <omp.h>

#include "hev/errors.hpp"

namespace hev::optim {

namespace {

// Limits of DpSettings (docs/file-formats.md, "Options"): beyond them a solve would take hours
// or more memory than a workstation has.
constexpr int max_soc_points = 100001;
constexpr int max_control_points = 10001;
constexpr double max_table_values = 1 << 28;  // 2 GiB of doubles

struct Grid {
    double lo, hi, step;
    int n;
    /// Linear interpolation of `values` at s, with the penalty beyond the grid.
    double cost_to_go(const double* values, double s, double penalty) const {
        double extra = 0;
        if (s < lo) extra = (lo - s) * penalty, s = lo;
        if (s > hi) extra = (s - hi) * penalty, s = hi;
        // The cell is clamped in floating point: a NaN SOC lands in cell 0 with a NaN cost,
        // which no comparison picks, instead of an index computed from NaN.
        const double x = (s - lo) / step;
        const double last = n - 2;
        const int i = static_cast<int>(x > 0.0 ? (x < last ? x : last) : 0.0);
        const double w = x - i;
        return values[i] + w * (values[i + 1] - values[i]) + extra;
    }
};

/// The parallel hybrid's candidates at step k: P_EM over the traction step's bounds; a step
/// without a gene follows its fixed rule.
void candidates(const ParallelProblem& p, int k, const DpSettings& s, std::vector<double>& u) {
    u.clear();
    const auto& st = p.demand()[static_cast<std::size_t>(k)];
    if (p.genome().gene(k) < 0) {
        u.push_back(0.0);  // the step's fixed rule ignores it
        return;
    }
    const double hi = std::max(st.hi, st.lo);
    const int c = hi > st.lo ? s.control_points : 1;
    for (int j = 0; j < c; ++j) u.push_back(c == 1 ? st.lo : st.lo + (hi - st.lo) * j / (c - 1));
}
int least_control_points(const ParallelProblem&) { return 2; }

/// The series hybrid's candidates (every step): engine off, then control_points − 1 speeds
/// evenly over [idle, ω_max].
void candidates(const SeriesProblem& p, int /*k*/, const DpSettings& s, std::vector<double>& u) {
    u.clear();
    u.push_back(0.0);
    const double lo = p.idle_speed(), hi = p.max_engine_speed();
    const int c = s.control_points - 1;
    for (int j = 0; j < c; ++j) u.push_back(j == c - 1 ? hi : lo + (hi - lo) * j / (c - 1));
}
int least_control_points(const SeriesProblem&) { return 3; }

}  // namespace

template <class Topology>
DpResult solve_dp(const HybridProblem<Topology>& p, const DpSettings& s) {
    if (!p.options().quasi_static) throw InputError("DP", "options.quasi_static", "must be true (SOC is DP's only state)");
    if (p.options().hold_steps != 1) throw InputError("DP", "options.hold_steps", "must be 1");
    if (s.soc_points < 2) throw InputError("DpSettings", "soc_points", "must be >= 2 (got " + std::to_string(s.soc_points) + ")");
    const int least = least_control_points(p);
    if (s.control_points < least)
        throw InputError("DpSettings", "control_points",
                         "must be >= " + std::to_string(least) +
                             (least > 2 ? " for the series hybrid (engine off, idle and top speed)" : "") + " (got " +
                             std::to_string(s.control_points) + ")");
    if (s.soc_points > max_soc_points)
        throw InputError("DpSettings", "soc_points", "must be <= " + std::to_string(max_soc_points) + " (got " + std::to_string(s.soc_points) + ")");
    if (s.control_points > max_control_points)
        throw InputError("DpSettings", "control_points",
                         "must be <= " + std::to_string(max_control_points) + " (got " + std::to_string(s.control_points) + ")");
    if (!(std::isfinite(s.infeasible_penalty) && s.infeasible_penalty >= 0))
        throw InputError("DpSettings", "infeasible_penalty", "must be finite and >= 0");
    // The cost-to-go table holds (steps + 1) × soc_points values.
    if (static_cast<double>(p.steps() + 1) * s.soc_points > max_table_values)
        throw InputError("DpSettings", "soc_points",
                         "(steps + 1) × soc_points must be <= " + std::to_string(static_cast<long long>(max_table_values)) +
                             " (the cost-to-go table, 8 bytes each)");
    const int threads = thread_count(s.threads);
    const auto t0 = std::chrono::steady_clock::now();
    const auto& layout = p.car().battery.layout();
    const Grid grid{layout.soc_min, layout.soc_max, (layout.soc_max - layout.soc_min) / (s.soc_points - 1), s.soc_points};
    const int n = p.steps();
    const auto m = static_cast<std::size_t>(grid.n);
    std::vector<double> cost(static_cast<std::size_t>(n + 1) * m);  // J_k at every node, k = 0..n
    for (std::size_t i = 0; i < m; ++i) cost[static_cast<std::size_t>(n) * m + i] = p.terminal_cost(grid.lo + grid.step * i);

    // min over the candidates at SOC s against J_{k+1}; returns the best value and control.
    auto best_at = [&](int k, double soc, const std::vector<double>& u, double& best_u) {
        const double* next = cost.data() + static_cast<std::size_t>(k + 1) * m;
        double best = std::numeric_limits<double>::infinity();
        for (double uj : u) {
            double soc_next;
            const double v = p.stage(k, soc, uj, soc_next) + grid.cost_to_go(next, soc_next, s.infeasible_penalty);
            if (v < best) best = v, best_u = uj;
        }
        return best;
    };

    long long evaluations = 0;
    std::vector<double> u;
    for (int k = n - 1; k >= 0; --k) {
        candidates(p, k, s, u);
        double* here = cost.data() + static_cast<std::size_t>(k) * m;
#pragma omp parallel for schedule(static) num_threads(threads)
        for (long long i = 0; i < static_cast<long long>(m); ++i) {
            double ignored;
            here[i] = best_at(k, grid.lo + grid.step * static_cast<double>(i), u, ignored);
        }
        evaluations += static_cast<long long>(u.size() * m);
    }

    DpResult r;
    r.genes.assign(static_cast<std::size_t>(p.dimension()), 0.0);
    r.soc.push_back(p.soc_start());
    double soc = p.soc_start();
    for (int k = 0; k < n; ++k) {
        candidates(p, k, s, u);
        double best_u = u.front();
        best_at(k, soc, u, best_u);
        if (p.genome().gene(k) >= 0) r.genes[static_cast<std::size_t>(p.genome().gene(k))] = best_u;
        double soc_next;
        p.stage(k, soc, best_u, soc_next);
        soc = soc_next;
        r.soc.push_back(soc);
    }
    r.value = grid.cost_to_go(cost.data(), p.soc_start(), s.infeasible_penalty);
    r.stage_evaluations = evaluations;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

template DpResult solve_dp(const HybridProblem<P2Topology>&, const DpSettings&);
template DpResult solve_dp(const HybridProblem<SeriesTopology>&, const DpSettings&);

}  // namespace hev::optim

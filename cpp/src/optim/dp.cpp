#include "hev/optim/dp.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <string>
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
void candidates(const ParallelProblem& p, int k, int control_points, std::vector<double>& u) {
    u.clear();
    const auto& st = p.demand()[static_cast<std::size_t>(k)];
    if (p.genome().gene(k) < 0) {
        u.push_back(0.0);  // the step's fixed rule ignores it
        return;
    }
    const double hi = std::max(st.hi, st.lo);
    const int c = hi > st.lo ? control_points : 1;
    // The top candidate is the bound itself, not lo + (hi − lo) rounded: where the bound is the
    // demand the kernel reads "at hi" as electric-only, also when a cold gearbox asks a little more.
    for (int j = 0; j < c; ++j) u.push_back(c == 1 ? st.lo : j == c - 1 ? hi : st.lo + (hi - st.lo) * j / (c - 1));
}
int least_control_points(const ParallelProblem&) { return 2; }

/// The BAS's candidates: P_EM over the traction step's bounds, as the parallel hybrid's.
void candidates(const BasProblem& p, int k, int control_points, std::vector<double>& u) {
    u.clear();
    const auto& st = p.demand()[static_cast<std::size_t>(k)];
    if (p.genome().gene(k) < 0) {
        u.push_back(st.lo);  // the step's fixed rule ignores it
        return;
    }
    const double hi = std::max(st.hi, st.lo);
    const int c = hi > st.lo ? control_points : 1;
    for (int j = 0; j < c; ++j) u.push_back(c == 1 ? st.lo : j == c - 1 ? hi : st.lo + (hi - st.lo) * j / (c - 1));
}
int least_control_points(const BasProblem&) { return 2; }

/// The series hybrid's candidates (every step): engine off, then control_points − 1 speeds
/// evenly over [idle, ω_max].
void candidates(const SeriesProblem& p, int /*k*/, int control_points, std::vector<double>& u) {
    u.clear();
    u.push_back(0.0);
    const double lo = p.idle_speed(), hi = p.max_engine_speed();
    const int c = control_points - 1;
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
        candidates(p, k, s.control_points, u);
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
        candidates(p, k, s.control_points, u);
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
template DpResult solve_dp(const HybridProblem<BasTopology>&, const DpSettings&);

// ---- The cold DP: SOC × θ_ICE × the engine's discrete state, in the full model ----

namespace {

/// The parallel hybrid's discrete engine state at a node: off or on. A running engine's
/// rotational energy is the previous step's e_end, as the kernel keeps it, so the pair is exact.
struct ParallelModes {
    const ParallelProblem* p;
    int count() const { return 2; }
    void place(int k, int mode, ParallelProblem::State& st) const {
        st.engine_on = mode == 1 && k > 0;
        st.engine_energy = st.engine_on ? p->demand()[static_cast<std::size_t>(k - 1)].e_end : 0.0;
    }
    int after(const ParallelProblem::State& st, std::size_t /*candidate*/) const { return st.engine_on ? 1 : 0; }
};
ParallelModes modes_for(const ParallelProblem& p, const std::vector<double>& /*u*/) { return {&p}; }

/// The series hybrid's: the last step's candidate (engine off or one of the fixed speeds), whose
/// shaft state (on, ω, ½·I·ω²) the kernel carries into the next step's dω/dt and spin-up; the
/// candidates are the same at every step, so the state is exact.
struct SeriesModes {
    std::vector<SeriesProblem::State> shaft;  ///< the state after each candidate
    int count() const { return static_cast<int>(shaft.size()); }
    void place(int /*k*/, int mode, SeriesProblem::State& st) const {
        const auto& t = shaft[static_cast<std::size_t>(mode)];
        st.engine_on = t.engine_on;
        st.shaft_speed = t.shaft_speed;
        st.shaft_energy = t.shaft_energy;
    }
    int after(const SeriesProblem::State& /*st*/, std::size_t candidate) const { return static_cast<int>(candidate); }
};
SeriesModes modes_for(const SeriesProblem& p, const std::vector<double>& u) {
    SeriesModes m;
    for (double w : u) {  // the shaft's state after a step at w does not depend on the step
        auto st = p.initial_state();
        p.stage(0, st, w);
        m.shaft.push_back(st);
    }
    return m;
}

/// The BAS's: none beyond the demand's (the engine turns whenever the car moves), one mode.
struct BasModes {
    const BasProblem* p;
    int count() const { return 1; }
    void place(int k, int /*mode*/, BasProblem::State& st) const {
        const auto* before = k > 0 ? &p->demand()[static_cast<std::size_t>(k - 1)] : nullptr;
        st.engine_on = before && before->mode != EngineMode::off;
        st.engine_energy = before ? before->e_end : 0.0;
    }
    int after(const BasProblem::State& /*st*/, std::size_t /*candidate*/) const { return 0; }
};
BasModes modes_for(const BasProblem& p, const std::vector<double>& /*u*/) { return {&p}; }

/// The slow states the grid leaves out, at each step's start: taken from a reference path.
struct SlowStates {
    std::vector<double> battery_temperature, gearbox_temperature;
};

template <class T>
SlowStates rule_reference(const HybridProblem<T>& p) {
    History h;
    p.simulate_rule(typename HybridProblem<T>::Rule{}, h);
    const auto n = static_cast<std::size_t>(p.steps());
    SlowStates r;
    r.battery_temperature.resize(n);
    r.gearbox_temperature.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
        // The history records the battery after each step and the gearbox at its start.
        r.battery_temperature[k] = k == 0 ? p.initial_state().battery.temperature : h.battery_temperature_k[k - 1];
        r.gearbox_temperature[k] = h.gearbox_temperature_k[k];
    }
    return r;
}

template <class State>
SlowStates path_reference(const std::vector<State>& path) {
    SlowStates r;
    for (std::size_t k = 0; k + 1 < path.size(); ++k) {
        r.battery_temperature.push_back(path[k].battery.temperature);
        if constexpr (requires { path[k].gearbox_temperature; }) r.gearbox_temperature.push_back(path[k].gearbox_temperature);
        else r.gearbox_temperature.push_back(0.0);
    }
    return r;
}

/// Nodes per step: mode-major, then θ_ICE, then SOC.
struct ColdGrid {
    Grid soc;
    double t_lo, t_step;
    int nt, modes;
    std::size_t per_step() const { return static_cast<std::size_t>(modes) * static_cast<std::size_t>(nt) * static_cast<std::size_t>(soc.n); }
    /// Bilinear in (SOC, θ) within a mode; θ held within the grid (it never leaves [θ_amb, θ_warm]
    /// but by rounding), SOC beyond it penalized as in solve_dp.
    double cost_to_go(const double* values, double s, double th, int mode, double penalty) const {
        double x = (th - t_lo) / t_step;
        const double last = nt - 1;
        x = x < 0.0 ? 0.0 : (x > last ? last : x);  // NaN stays NaN: a cost no comparison picks
        const int i = static_cast<int>(x > 0.0 ? (x < last - 1 ? x : last - 1) : 0.0);
        const double w = x - i;
        const double* row = values + (static_cast<std::size_t>(mode) * static_cast<std::size_t>(nt) + static_cast<std::size_t>(i)) *
                                         static_cast<std::size_t>(soc.n);
        const double a = soc.cost_to_go(row, s, penalty);
        const double b = soc.cost_to_go(row + soc.n, s, penalty);
        return a + w * (b - a);
    }
};

void check_cold_settings(const HybridOptions& o, const DpColdSettings& s, int least, double steps) {
    if (o.quasi_static)
        throw InputError("DP (cold)", "options.quasi_static", "must be false (the cold DP solves the full model; solve_dp the quasi-static one)");
    if (o.hold_steps != 1) throw InputError("DP (cold)", "options.hold_steps", "must be 1");
    auto in = [](const char* field, int v, int lo, int hi, const std::string& why = "") {
        if (v < lo || v > hi)
            throw InputError("DpColdSettings", field,
                             "must lie within " + std::to_string(lo) + ".." + std::to_string(hi) + why + " (got " + std::to_string(v) + ")");
    };
    in("soc_points", s.soc_points, 2, max_soc_points);
    in("temperature_points", s.temperature_points, 2, 1001);
    in("control_points", s.control_points, least, max_control_points,
       least > 2 ? " for the series hybrid (engine off, idle and top speed)" : "");
    in("passes", s.passes, 1, 5);
    if (!(std::isfinite(s.infeasible_penalty) && s.infeasible_penalty >= 0))
        throw InputError("DpColdSettings", "infeasible_penalty", "must be finite and >= 0");
    const int modes = least > 2 ? s.control_points : 2;
    if ((steps + 1) * s.soc_points * s.temperature_points * modes > max_table_values)
        throw InputError("DpColdSettings", "soc_points",
                         "(steps + 1) × soc_points × temperature_points × engine states must be <= " +
                             std::to_string(static_cast<long long>(max_table_values)) + " (the cost-to-go table, 8 bytes each)");
}

}  // namespace

template <class Topology>
DpColdResult solve_dp_cold(const HybridProblem<Topology>& p, const DpColdSettings& s) {
    using State = typename HybridProblem<Topology>::State;
    check_cold_settings(p.options(), s, least_control_points(p), p.steps());
    const double ambient = p.options().sim.ambient_k, warm = engine_of(p.car()).warmup.warm_temperature_k;
    if (!(warm > ambient)) throw InputError("DP (cold)", "options.sim.ambient_k", "must lie below the engine's warm temperature");
    const int threads = thread_count(s.threads);
    const auto t0 = std::chrono::steady_clock::now();
    const auto& layout = p.car().battery.layout();
    std::vector<double> u;
    candidates(p, 0, s.control_points, u);
    const auto modes = modes_for(p, u);
    const ColdGrid g{{layout.soc_min, layout.soc_max, (layout.soc_max - layout.soc_min) / (s.soc_points - 1), s.soc_points},
                     ambient, (warm - ambient) / (s.temperature_points - 1), s.temperature_points, modes.count()};
    const int n = p.steps();
    const std::size_t m = g.per_step();
    const auto ns = static_cast<std::size_t>(g.soc.n), nt = static_cast<std::size_t>(g.nt);
    std::vector<double> cost(static_cast<std::size_t>(n + 1) * m);
    for (std::size_t i = 0; i < m; ++i) cost[static_cast<std::size_t>(n) * m + i] = p.terminal_cost(g.soc.lo + g.soc.step * static_cast<double>(i % ns));
    const State start = p.initial_state();

    // min over the candidates from `st` at step k against J_{k+1}; returns the value and the candidate.
    auto best_at = [&](int k, const State& st, const std::vector<double>& cand, std::size_t& best_j) {
        const double* next = cost.data() + static_cast<std::size_t>(k + 1) * m;
        double best = std::numeric_limits<double>::infinity();
        for (std::size_t j = 0; j < cand.size(); ++j) {
            State c = st;
            const double v = p.stage(k, c, cand[j]) +
                             g.cost_to_go(next, c.battery.soc, c.engine_temperature, modes.after(c, j), s.infeasible_penalty);
            if (v < best) best = v, best_j = j;
        }
        return best;
    };

    DpColdResult r;
    long long evaluations = 0;
    SlowStates ref = rule_reference(p);
    for (int pass = 0; pass < s.passes; ++pass) {
        for (int k = n - 1; k >= 0; --k) {
            candidates(p, k, s.control_points, u);
            double* here = cost.data() + static_cast<std::size_t>(k) * m;
            const auto kk = static_cast<std::size_t>(k);
#pragma omp parallel for schedule(static) num_threads(threads)
            for (long long idx = 0; idx < static_cast<long long>(m); ++idx) {
                const auto id = static_cast<std::size_t>(idx);
                // The node's full state: SOC, θ_ICE and the mode from the grid, the RC pair at
                // rest, the battery's and the gearbox's temperatures from the reference path.
                State st = start;
                st.battery.soc = g.soc.lo + g.soc.step * static_cast<double>(id % ns);
                st.battery.v_ct = 0;
                st.battery.temperature = ref.battery_temperature[kk];
                st.engine_temperature = g.t_lo + g.t_step * static_cast<double>((id / ns) % nt);
                if constexpr (requires { st.gearbox_temperature; }) st.gearbox_temperature = ref.gearbox_temperature[kk];
                modes.place(k, static_cast<int>(id / (ns * nt)), st);
                std::size_t ignored = 0;
                here[id] = best_at(k, st, u, ignored);
            }
            evaluations += static_cast<long long>(u.size() * m);
        }

        // Forward: each step re-optimized at the actual full state, which the kernel then carries.
        State st = start;
        std::vector<State> path{st};
        r.genes.assign(static_cast<std::size_t>(p.dimension()), 0.0);
        r.soc.assign(1, st.battery.soc);
        r.engine_temperature.assign(1, st.engine_temperature);
        double total = 0;
        for (int k = 0; k < n; ++k) {
            candidates(p, k, s.control_points, u);
            std::size_t j = 0;
            best_at(k, st, u, j);
            if (p.genome().gene(k) >= 0) r.genes[static_cast<std::size_t>(p.genome().gene(k))] = u[j];
            total += p.stage(k, st, u[j]);
            path.push_back(st);
            r.soc.push_back(st.battery.soc);
            r.engine_temperature.push_back(st.engine_temperature);
        }
        r.path_objective = total + p.terminal_cost(st.battery.soc);
        r.value = g.cost_to_go(cost.data(), start.battery.soc, start.engine_temperature, 0, s.infeasible_penalty);
        ref = path_reference(path);
    }
    r.kernel_objective = p.evaluate(r.genes).objective;
    r.modes = g.modes;
    r.stage_evaluations = evaluations;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

template DpColdResult solve_dp_cold(const HybridProblem<P2Topology>&, const DpColdSettings&);
template DpColdResult solve_dp_cold(const HybridProblem<SeriesTopology>&, const DpColdSettings&);
template DpColdResult solve_dp_cold(const HybridProblem<BasTopology>&, const DpColdSettings&);

}  // namespace hev::optim

#pragma once
// Balanced coordinate search: the benchmark optimizer's local refinement of a held genome
// (SPEC §6.1). Like the GA it knows nothing of vehicles: it minimizes an objective over a box,
// but it is told how the objective splits,
//
//   objective(x) = cost(x) + penalty(budget(x)),
//
// where `budget` is one signed quantity whose target is 0 and whose penalty is steep (for the
// benchmark optimizer: the final SOC less its target, with Eq. 3.16's w_3 term). A steep penalty
// on a budget walls every single-gene move in: near the target any move that shifts the budget
// pays the penalty, so a GA or a coordinate search stalls at the first point that meets it. The
// search below trades instead, as a market does:
//
//   every sweep  try each gene at x_j ± s and x_j ± r·s (one batch of 4·dimension rows) and
//                note each move's change of cost dC and of budget dB
//   for prices λ (0 and quantiles of the moves' own dC/dB): each gene takes the move with the
//                least dC − λ·dB if that is < 0; the set's summed dB is what it does to the budget
//   the few λ whose set brings the budget nearest its target (−budget(x)), each with its best
//                half, quarter, ... of moves, and each of these trimmed (one more gene moved by
//                the share of its cheapest move that linearly cancels the budget error the set
//                leaves), are evaluated whole (one batch); the best objective replaces x if it
//                improves on it, otherwise s is halved
//   stop         once s < step_end, after max_sweeps, max_seconds or when `stop` is set
//
// So each accepted step is a bundle of moves that buy budget where it is cheap and sell it
// where it is dear, at the price that clears the remaining budget error: it repairs the budget
// and improves the cost in one. Every step is checked on the true objective, so x never gets
// worse. Deterministic: the same start, settings and fitness give the same path whatever the
// fitness's thread count.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <numeric>
#include <span>
#include <string>
#include <vector>

#include "hev/errors.hpp"

namespace hev::optim {

/// One row's value, split as the search needs it.
struct BudgetedValue {
    double objective = std::numeric_limits<double>::infinity();  ///< what is minimized
    double cost = std::numeric_limits<double>::infinity();       ///< the objective less the budget's penalty
    double budget = 0;  ///< the signed quantity the penalty is on; its target is 0
};

/// Values of `population` (n × dimension genes, row-major) into `out` (n slots). Parallelize
/// inside; it must not keep the spans. A NaN objective counts as +∞.
using BudgetedFitness = std::function<void(std::span<const double> population, std::span<BudgetedValue> out)>;

struct RefineSettings {
    double step_start = 0.1;   ///< the first move s, in units of (upper − lower), (0, 1]
    double step_ratio = 0.2;   ///< the second, finer move r·s of each sweep, (0, 1]
    double step_end = 1e-4;    ///< stop once s falls below this, > 0
    int max_sweeps = 400;      ///< sweeps at most, ≥ 0
    double max_seconds = std::numeric_limits<double>::infinity();  ///< wall-time limit, > 0
    int prices = 48;           ///< λ quantiles tried per sweep (besides λ = 0), ≥ 1
    int trials = 6;            ///< λ whose move sets are evaluated per sweep, ≥ 1
    int rows_per_call = 512;   ///< rows per fitness call (bounds the memory of a sweep), ≥ 1

    /// Throws InputError `RefineSettings: FIELD: RULE` for a value outside its range.
    void validate() const {
        const auto need = [](bool ok, const char* field, const std::string& rule) {
            if (!ok) throw InputError("RefineSettings", field, rule);
        };
        need(step_start > 0 && step_start <= 1, "step_start", "must lie in (0, 1]");
        need(step_ratio > 0 && step_ratio <= 1, "step_ratio", "must lie in (0, 1]");
        need(step_end > 0 && std::isfinite(step_end), "step_end", "must be finite and > 0");
        need(max_sweeps >= 0, "max_sweeps", "must be >= 0");
        need(max_seconds > 0, "max_seconds", "must be > 0 (infinity: no limit)");
        need(prices >= 1, "prices", "must be >= 1");
        need(trials >= 1, "trials", "must be >= 1");
        need(rows_per_call >= 1, "rows_per_call", "must be >= 1");
    }
};

struct RefineResult {
    std::vector<double> best;  ///< the refined point (the start if nothing improved on it)
    BudgetedValue value;       ///< its value
    double start_objective = std::numeric_limits<double>::infinity();
    int sweeps = 0;            ///< sweeps done
    int accepted = 0;          ///< sweeps that improved x
    long long evaluations = 0; ///< fitness rows
    double wall_seconds = 0;
    bool stopped = false;      ///< ended by `stop` or the time limit rather than by convergence
    /// The move s the next sweep would try: with `best`, `value` and `sweeps` all the search's
    /// state, so that resume_refinement continues a stopped search exactly.
    double step = 0;
};

/// Called after every sweep with the search so far (e.g. to save it).
using RefineProgress = std::function<void(const RefineResult&)>;

namespace detail {

inline double objective_or_inf(double v) { return std::isnan(v) ? std::numeric_limits<double>::infinity() : v; }

/// The moves of one sweep: row m·d + j moves gene j by the m-th of (+s, −s, +r·s, −r·s).
struct SweepMoves {
    std::vector<double> d_cost, d_budget, value;  ///< per move; `value` the moved gene's new value
    int kinds = 4;
};

/// For price λ: each gene's best move (index into the moves, or −1) and the set's summed dB.
inline double move_set(const SweepMoves& m, std::size_t d, double lambda, std::vector<int>& pick,
                       std::vector<double>& gain) {
    pick.assign(d, -1);
    gain.assign(d, 0.0);
    double net = 0;
    for (std::size_t j = 0; j < d; ++j) {
        double best = -1e-12;  // a move must gain more than rounding
        for (int k = 0; k < m.kinds; ++k) {
            const std::size_t i = static_cast<std::size_t>(k) * d + j;
            const double g = m.d_cost[i] - lambda * m.d_budget[i];
            if (g < best) best = g, pick[j] = static_cast<int>(i);
        }
        if (pick[j] >= 0) {
            gain[j] = best;
            net += m.d_budget[static_cast<std::size_t>(pick[j])];
        }
    }
    return net;
}

/// The move of a gene outside the set that shifts the budget in the direction of `rest` at the
/// least cost per unit of budget (n_moves when there is none).
inline std::size_t cheapest_move(const SweepMoves& m, std::size_t d, double rest, const std::vector<char>& in_set) {
    const std::size_t n = m.d_cost.size();
    std::size_t best = n;
    double best_rate = std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < n; ++i) {
        const double db = m.d_budget[i];
        if (in_set[i % d] || db == 0 || (db > 0) != (rest > 0) || !std::isfinite(m.d_cost[i])) continue;
        const double rate = m.d_cost[i] / std::abs(db);
        if (rate < best_rate) best_rate = rate, best = i;
    }
    return best;
}

}  // namespace detail

namespace detail {

inline void check_box(const std::vector<double>& lower, const std::vector<double>& upper, std::size_t genes,
                      const char* what) {
    const std::size_t d = lower.size();
    if (upper.size() != d) throw InputError("refine_balanced", "upper", "must have as many values as lower");
    if (genes != d)
        throw InputError("refine_balanced", what, "must hold " + std::to_string(d) + " genes (got " +
                                                      std::to_string(genes) + ")");
    for (std::size_t j = 0; j < d; ++j)
        if (!(lower[j] <= upper[j])) throw InputError("refine_balanced", "lower", "must not exceed upper");
}

}  // namespace detail

/// Continues a search from `state`, what refine_balanced (or this) returned, as if it had never
/// stopped: the same settings and fitness give, sweep for sweep, the path of the search that
/// was not stopped. `after_sweep` sees the state after each sweep. Throws InputError for bad
/// settings or bounds, or a state of the wrong length or with no step.
inline RefineResult resume_refinement(const BudgetedFitness& fitness, const std::vector<double>& lower,
                                      const std::vector<double>& upper, RefineResult state,
                                      const RefineSettings& settings, const std::atomic<bool>* stop = nullptr,
                                      const std::function<void()>& poll = {}, const RefineProgress& after_sweep = {});

/// Refines `start` (clamped into the bounds) by the balanced coordinate search above. Throws
/// InputError for bad settings, bounds of different lengths, lower > upper or a start of the
/// wrong length; whatever `fitness` throws propagates.
inline RefineResult refine_balanced(const BudgetedFitness& fitness, const std::vector<double>& lower,
                                    const std::vector<double>& upper, std::vector<double> start,
                                    const RefineSettings& settings, const std::atomic<bool>* stop = nullptr,
                                    const std::function<void()>& poll = {}, const RefineProgress& after_sweep = {}) {
    const auto t0 = std::chrono::steady_clock::now();
    settings.validate();
    detail::check_box(lower, upper, start.size(), "start");
    for (std::size_t j = 0; j < start.size(); ++j) start[j] = std::clamp(start[j], lower[j], upper[j]);
    RefineResult r;
    std::vector<BudgetedValue> one(1);
    fitness(start, one);
    r.evaluations = 1;
    r.best = std::move(start);
    r.value = one[0];
    r.value.objective = detail::objective_or_inf(r.value.objective);
    r.start_objective = r.value.objective;
    r.step = settings.step_start;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (lower.empty()) return r;
    return resume_refinement(fitness, lower, upper, std::move(r), settings, stop, poll, after_sweep);
}

inline RefineResult resume_refinement(const BudgetedFitness& fitness, const std::vector<double>& lower,
                                      const std::vector<double>& upper, RefineResult state,
                                      const RefineSettings& settings, const std::atomic<bool>* stop,
                                      const std::function<void()>& poll, const RefineProgress& after_sweep) {
    using Clock = std::chrono::steady_clock;
    const auto t0 = Clock::now();
    settings.validate();
    const std::size_t d = lower.size();
    detail::check_box(lower, upper, state.best.size(), "state.best");
    if (!(state.step > 0)) throw InputError("refine_balanced", "state.step", "must be > 0 (a state the search returned)");
    RefineResult r = std::move(state);
    r.stopped = false;
    const double wall0 = r.wall_seconds;
    const auto seconds = [&] { return wall0 + std::chrono::duration<double>(Clock::now() - t0).count(); };
    if (d == 0) return r;

    std::vector<double> range(d);
    for (std::size_t j = 0; j < d; ++j) range[j] = upper[j] - lower[j];
    detail::SweepMoves moves;
    const std::size_t n_moves = static_cast<std::size_t>(moves.kinds) * d;
    moves.d_cost.resize(n_moves);
    moves.d_budget.resize(n_moves);
    moves.value.resize(n_moves);
    const auto chunk = std::min<std::size_t>(static_cast<std::size_t>(settings.rows_per_call), n_moves);
    std::vector<double> rows(chunk * d);
    std::vector<BudgetedValue> values(chunk);
    std::vector<int> pick;
    std::vector<double> gain, prices, nets;
    std::vector<std::size_t> order;
    std::vector<double> trial_rows;
    std::vector<char> in_set;
    std::vector<BudgetedValue> trial_values;

    double& step = r.step;
    const auto out_of_time = [&] {
        if (poll) poll();
        return (stop != nullptr && stop->load()) || seconds() >= settings.max_seconds;
    };
    while (step >= settings.step_end && r.sweeps < settings.max_sweeps) {
        if (out_of_time()) {
            r.stopped = true;
            break;
        }
        ++r.sweeps;
        const double sizes[4] = {step, -step, settings.step_ratio * step, -settings.step_ratio * step};
        const std::vector<double>& x = r.best;
        for (std::size_t i = 0; i < n_moves; ++i) {
            const std::size_t j = i % d;
            moves.value[i] = std::clamp(x[j] + sizes[i / d] * range[j], lower[j], upper[j]);
        }
        // Every move, chunk by chunk: a row is x with one gene moved.
        for (std::size_t i0 = 0; i0 < n_moves; i0 += chunk) {
            const std::size_t n = std::min(chunk, n_moves - i0);
            for (std::size_t q = 0; q < n; ++q) {
                std::copy(x.begin(), x.end(), rows.begin() + static_cast<std::ptrdiff_t>(q * d));
                rows[q * d + (i0 + q) % d] = moves.value[i0 + q];
            }
            fitness(std::span<const double>(rows.data(), n * d), std::span<BudgetedValue>(values.data(), n));
            r.evaluations += static_cast<long long>(n);
            for (std::size_t q = 0; q < n; ++q) {
                const auto& v = values[q];
                const bool ok = std::isfinite(v.cost) && std::isfinite(v.budget);
                moves.d_cost[i0 + q] = ok ? v.cost - r.value.cost : std::numeric_limits<double>::infinity();
                moves.d_budget[i0 + q] = ok ? v.budget - r.value.budget : 0.0;
            }
        }
        // Prices: 0 and quantiles of the moves' own exchange rates |dC/dB|.
        prices.clear();
        for (std::size_t i = 0; i < n_moves; ++i)
            if (moves.d_budget[i] != 0 && std::isfinite(moves.d_cost[i]))
                prices.push_back(std::abs(moves.d_cost[i] / moves.d_budget[i]));
        std::sort(prices.begin(), prices.end());
        std::vector<double> lambdas{0.0};
        for (int q = 1; q <= settings.prices && !prices.empty(); ++q) {
            const auto at = static_cast<std::size_t>(static_cast<double>(prices.size() - 1) * q / settings.prices);
            if (prices[at] > lambdas.back()) lambdas.push_back(prices[at]);
        }
        const double need = -r.value.budget;
        nets.resize(lambdas.size());
        for (std::size_t q = 0; q < lambdas.size(); ++q) nets[q] = detail::move_set(moves, d, lambdas[q], pick, gain);
        order.resize(lambdas.size());
        std::iota(order.begin(), order.end(), std::size_t{0});
        std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
            return std::abs(nets[a] - need) < std::abs(nets[b] - need);
        });
        // The nearest λ's sets, each whole and its best 1/2, 1/4, 1/10, 1/30 and single move.
        trial_rows.clear();
        const std::size_t tries = std::min<std::size_t>(order.size(), static_cast<std::size_t>(settings.trials));
        std::vector<std::size_t> genes;
        for (std::size_t t = 0; t < tries; ++t) {
            detail::move_set(moves, d, lambdas[order[t]], pick, gain);
            genes.clear();
            for (std::size_t j = 0; j < d; ++j)
                if (pick[j] >= 0) genes.push_back(j);
            if (genes.empty()) continue;
            std::stable_sort(genes.begin(), genes.end(), [&](std::size_t a, std::size_t b) { return gain[a] < gain[b]; });
            std::size_t last = 0;
            for (const double share : {1.0, 0.5, 0.25, 0.1, 1.0 / 30.0, 0.0}) {
                const std::size_t n = std::max<std::size_t>(1, static_cast<std::size_t>(static_cast<double>(genes.size()) * share));
                if (n == last) continue;
                last = n;
                const std::size_t at = trial_rows.size();
                trial_rows.insert(trial_rows.end(), x.begin(), x.end());
                in_set.assign(d, 0);
                double net = 0;
                for (std::size_t q = 0; q < n; ++q) {
                    const auto i = static_cast<std::size_t>(pick[genes[q]]);
                    trial_rows[at + genes[q]] = moves.value[i];
                    in_set[genes[q]] = 1;
                    net += moves.d_budget[i];
                }
                // The same set trimmed: one more gene moved by as much as (linearly) cancels what
                // the set leaves of the budget error, so that a set need not balance to the unit.
                const double rest = need - net;
                const std::size_t trim = detail::cheapest_move(moves, d, rest, in_set);
                if (trim < n_moves && rest != 0) {
                    const std::size_t j = trim % d;
                    const double share_of_move = std::min(4.0, rest / moves.d_budget[trim]);
                    trial_rows.insert(trial_rows.end(), trial_rows.begin() + static_cast<std::ptrdiff_t>(at),
                                      trial_rows.begin() + static_cast<std::ptrdiff_t>(at + d));
                    trial_rows[trial_rows.size() - d + j] =
                        std::clamp(x[j] + share_of_move * (moves.value[trim] - x[j]), lower[j], upper[j]);
                }
            }
        }
        bool improved = false;
        if (!trial_rows.empty()) {
            const std::size_t n = trial_rows.size() / d;
            trial_values.resize(n);
            fitness(trial_rows, trial_values);
            r.evaluations += static_cast<long long>(n);
            std::size_t best = n;
            double best_objective = r.value.objective;
            for (std::size_t q = 0; q < n; ++q) {
                const double o = detail::objective_or_inf(trial_values[q].objective);
                if (o < best_objective) best_objective = o, best = q;
            }
            if (best < n) {
                std::copy_n(trial_rows.begin() + static_cast<std::ptrdiff_t>(best * d), d, r.best.begin());
                r.value = trial_values[best];
                ++r.accepted;
                improved = true;
            }
        }
        if (!improved) step *= 0.5;
        if (after_sweep) {
            r.wall_seconds = seconds();
            after_sweep(r);
        }
    }
    r.wall_seconds = seconds();
    return r;
}

}  // namespace hev::optim

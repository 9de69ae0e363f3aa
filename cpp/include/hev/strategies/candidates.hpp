#pragma once
// The candidate controls a real-time strategy weighs at a step (SPEC §6.2): first the one that
// is always allowed (parallel: electric-only, series: engine off), then `count` values evenly
// over the step's range (parallel: the machine power's bounds, series: engine speeds over
// [idle, ω_max]). least() returns the candidate of least score, the first on a tie.
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

namespace detail {
template <class Score>
double least_candidate(double always, double lo, double step, int count, const Score& score) {
    double best = always, best_score = score(always);
    for (int i = 0; i < count; ++i) {
        const double u = lo + i * step;
        const double v = score(u);
        if (v < best_score) {
            best_score = v;
            best = u;
        }
    }
    return best;
}
}  // namespace detail

/// The i-th of `count` grid candidates (without the always-allowed one).
inline double parallel_candidate_power(const ParallelProblem& problem, int k, int i, int count) {
    const auto& s = problem.demand()[static_cast<std::size_t>(k)];
    return s.lo + i * ((s.hi - s.lo) / (count - 1));
}
inline double series_candidate_speed(const SeriesProblem& problem, int i, int count) {
    const double idle = problem.idle_speed();
    return idle + i * ((problem.max_engine_speed() - idle) / (count - 1));
}

template <class Score>
double least(const ParallelProblem& problem, const ParallelNow& now, int count, const Score& score) {
    const auto& s = problem.demand()[static_cast<std::size_t>(now.k)];
    return detail::least_candidate(now.p_need, s.lo, (s.hi - s.lo) / (count - 1), count, score);
}
template <class Score>
double least(const SeriesProblem& problem, const SeriesNow&, int count, const Score& score) {
    const double idle = problem.idle_speed();
    return detail::least_candidate(0.0, idle, (problem.max_engine_speed() - idle) / (count - 1), count, score);
}

}  // namespace hev

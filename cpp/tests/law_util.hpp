#pragma once
// Helpers the strategy suites share: the NEDC, hybrid options, and two test laws.
#include <map>

#include "hev/cycle.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "test_util.hpp"

namespace hev::test {

inline Cycle nedc() { return Cycle::load(source("cycles/nedc.csv")); }

inline HybridOptions options(bool hot, bool quasi_static = false) {
    HybridOptions o;
    o.sim.hot_start = hot;
    o.quasi_static = quasi_static;
    return o;
}

/// Wraps a law (ParallelLaw or SeriesLaw): records what the kernel gave it and what it chose.
template <class Law, class Problem, class Now>
struct Recorder final : Law {
    Law* inner;
    std::map<int, Now> seen;
    std::map<int, double> chosen;
    explicit Recorder(Law* l) : inner(l) {}
    double control(const Problem& p, const Now& now) override {
        seen[now.k] = now;
        return chosen[now.k] = inner->control(p, now);
    }
};

/// Asks for the same control at every step.
template <class Law, class Problem, class Now>
struct Constant final : Law {
    double u;
    explicit Constant(double v) : u(v) {}
    double control(const Problem&, const Now&) override { return u; }
};

}  // namespace hev::test

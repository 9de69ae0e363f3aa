#pragma once
// Helpers the hybrid suites share: the shipped cars, one OOP cube per engine–generator pair,
// the NEDC, hybrid options, and two test laws.
#include <map>
#include <memory>
#include <string>

#include "hev/io/vehicle.hpp"
#include "hev/cycle.hpp"
#include "hev/data.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "test_util.hpp"

namespace hev::test {

inline Cycle nedc() { return Cycle::load(source("cycles/nedc.csv")); }

inline ParallelCar parallel_car(const std::string& name = "parallel-ci") {
    data::set_root(source(""));
    return io::load_parallel_car(data::vehicle_path(name));
}

/// A shipped series car, loaded once per suite.
inline const SeriesCar& series_car(const std::string& name = "series-ci") {
    static std::map<std::string, SeriesCar> cache;
    data::set_root(source(""));
    auto it = cache.find(name);
    if (it == cache.end()) it = cache.emplace(name, io::load_series_car(data::vehicle_path(name))).first;
    return it->second;
}

/// One fuel-target cube per engine–generator pair (the OOP generation is the costly part).
inline std::shared_ptr<const OopCube> fuel_cube(const SeriesCar& c) {
    static std::map<std::string, std::shared_ptr<const OopCube>> cache;
    auto& p = cache[c.engine.name + "|" + c.generator.name];
    if (!p) p = std::make_shared<const OopCube>(OopCube::generate(c.engine, c.generator, oop_options(c, OopTarget::fuel)));
    return p;
}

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

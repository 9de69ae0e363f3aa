// Dynamic programming: it finds what the kernel confirms, beats every other strategy on the
// same problem, converges with the grid, and refuses problems it cannot solve.
#include <doctest/doctest.h>

#include <cmath>
#include <random>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/optim/dp.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
ParallelProblem quasi_static(const std::string& cycle, int hold = 1) {
    data::set_root(test::source(""));
    HybridOptions o;
    o.quasi_static = true;
    o.hold_steps = hold;
    return ParallelProblem(ParallelCar::load(data::vehicle_path("parallel-ci")), Cycle::load(data::cycle_path(cycle)), o);
}
}  // namespace

TEST_CASE("the kernel confirms DP's optimum within the grid's interpolation error") {
    const auto p = quasi_static("nedc");
    optim::DpSettings s;
    s.soc_points = 401;
    s.control_points = 41;
    const auto r = optim::solve_dp(p, s);
    History h;
    Evaluation ev;
    const auto res = p.simulate(r.genes, h, &ev);
    CHECK(res.audit.closure_rel() < 1e-9);
    CHECK(ev.final_soc == Approx(r.soc.back()).epsilon(1e-9));  // DP's path is the kernel's path
    CHECK(std::abs(ev.final_soc - p.soc_start()) < 0.005);
    CHECK(ev.objective <= r.value);                              // the forward pass only gains
    CHECK(ev.objective == Approx(r.value).epsilon(0.05));
    // No other strategy on the same problem does better: the rule, zero and random controls.
    CHECK(ev.objective < p.evaluate_rule().objective);
    CHECK(ev.objective < p.evaluate(std::vector<double>(static_cast<std::size_t>(p.dimension()), 0.0)).objective);
    std::mt19937 g(4);
    for (int t = 0; t < 20; ++t) {
        std::vector<double> u(static_cast<std::size_t>(p.dimension()));
        for (std::size_t i = 0; i < u.size(); ++i)
            u[i] = std::uniform_real_distribution<double>(p.lower_bounds()[i], p.upper_bounds()[i])(g);
        CHECK(ev.objective < p.evaluate(u).objective);
    }
}

TEST_CASE("refining the SOC grid from 501 to 1001 points moves the fuel by < 0.2 %") {
    const auto p = quasi_static("nedc");
    optim::DpSettings coarse, fine;
    coarse.soc_points = 501;
    fine.soc_points = 1001;
    const double a = p.evaluate(optim::solve_dp(p, coarse).genes).fuel_kg;
    const double b = p.evaluate(optim::solve_dp(p, fine).genes).fuel_kg;
    CHECK(std::abs(a / b - 1) < 0.002);
}

TEST_CASE("DP refuses problems it cannot solve") {
    data::set_root(test::source(""));
    const ParallelProblem full(ParallelCar::load(data::vehicle_path("parallel-ci")), Cycle::load(data::cycle_path("nedc")));
    CHECK_THROWS_WITH_AS(optim::solve_dp(full), doctest::Contains("quasi_static"), InputError);
    CHECK_THROWS_WITH_AS(optim::solve_dp(quasi_static("nedc", 3)), doctest::Contains("hold_steps"), InputError);
    optim::DpSettings s;
    s.soc_points = 1;
    CHECK_THROWS_WITH_AS(optim::solve_dp(quasi_static("nedc"), s), doctest::Contains("soc_points"), InputError);
    double next;
    CHECK_THROWS_AS(full.stage(10, 0.6, 0.0, next), InputError);
}

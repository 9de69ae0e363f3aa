// Dynamic programming: it finds what the kernel confirms, beats every other strategy on the
// same problem, converges with the grid, and refuses problems it cannot solve; for the parallel
// and the series hybrid.
#include <doctest/doctest.h>

#include <cmath>
#include <memory>
#include <random>

#include "hev/io/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/optim/dp.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
ParallelProblem quasi_static(const std::string& cycle, int hold = 1) {
    data::set_root(test::source(""));
    HybridOptions o;
    o.quasi_static = true;
    o.hold_steps = hold;
    return ParallelProblem(io::load_parallel_car(data::vehicle_path("parallel-ci")), Cycle::load(data::cycle_path(cycle)), o);
}
/// series-ci on NEDC, hot, quasi-static; one OOP cube for all (its generation is the costly part).
SeriesProblem series_quasi_static(bool qs = true, int hold = 1) {
    data::set_root(test::source(""));
    static const SeriesCar car = io::load_series_car(data::vehicle_path("series-ci"));
    static const auto cube =
        std::make_shared<const OopCube>(OopCube::generate(car.engine, car.generator, oop_options(car, OopTarget::fuel)));
    HybridOptions o;
    o.sim.hot_start = true;
    o.quasi_static = qs;
    o.hold_steps = hold;
    return SeriesProblem(car, Cycle::load(data::cycle_path("nedc")), o, cube);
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
    const ParallelProblem full(io::load_parallel_car(data::vehicle_path("parallel-ci")), Cycle::load(data::cycle_path("nedc")));
    CHECK_THROWS_WITH_AS(optim::solve_dp(full), doctest::Contains("quasi_static"), InputError);
    CHECK_THROWS_WITH_AS(optim::solve_dp(quasi_static("nedc", 3)), doctest::Contains("hold_steps"), InputError);
    optim::DpSettings s;
    s.soc_points = 1;
    CHECK_THROWS_WITH_AS(optim::solve_dp(quasi_static("nedc"), s), doctest::Contains("soc_points"), InputError);
    double next;
    CHECK_THROWS_AS(full.stage(10, 0.6, 0.0, next), InputError);
}

TEST_CASE("series: the kernel confirms DP's optimum over engine speeds, and DP beats the rule and constant speeds") {
    const auto p = series_quasi_static();
    CHECK(p.dimension() == p.steps());  // every step carries a gene
    optim::DpSettings s;
    s.soc_points = 201;
    s.control_points = 31;
    const auto r = optim::solve_dp(p, s);
    REQUIRE(r.genes.size() == static_cast<std::size_t>(p.dimension()));
    REQUIRE(r.soc.size() == static_cast<std::size_t>(p.steps()) + 1);
    // The candidates: engine off or a speed of the documented grid.
    const double idle = p.idle_speed(), top = p.max_engine_speed(), h = (top - idle) / 29;
    for (double w : r.genes) {
        const double j = (w - idle) / h;
        CHECK((w == 0.0 || (j > -1e-9 && j < 29 + 1e-9 && std::abs(j - std::round(j)) < 1e-9)));
    }
    History hist;
    Evaluation ev;
    const auto res = p.simulate(r.genes, hist, &ev);
    MESSAGE("series DP 201x31: value " << r.value << ", kernel J " << ev.objective << ", fuel " << ev.fuel_kg * 1e3
                                       << " g, final SOC " << ev.final_soc << ", " << r.wall_seconds << " s");
    CHECK(res.audit.closure_rel() < 1e-9);
    CHECK(ev.final_soc == Approx(r.soc.back()).epsilon(1e-12));  // DP's path is the kernel's path
    CHECK(std::abs(ev.final_soc - p.soc_target()) < 0.01);
    CHECK(ev.not_supplied_share < 1e-9);
    // DP's value sits above the kernel's J of its own path by the linear interpolation of the
    // cost-to-go (chords over a convex function), the forward pass re-optimizing at the actual
    // SOC: measured 0.16 % here (403.16 vs 402.53), 0.01–0.37 % on grids from 201×31 to
    // 1001×101; 1 % leaves a sixfold margin.
    CHECK(ev.objective <= r.value);
    CHECK(ev.objective == Approx(r.value).epsilon(0.01));
    const auto rule = p.evaluate_rule();  // the default rule, above DP in J and in fuel
    CHECK(ev.objective < rule.objective);
    CHECK(ev.fuel_kg < rule.fuel_kg);
    for (double w : {0.0, idle, p.oop().best_point().speed, units::rpm_to_rad_s(2000), top}) {
        const auto c = p.evaluate(std::vector<double>(static_cast<std::size_t>(p.dimension()), w));
        INFO("constant " << w << " rad/s: J " << c.objective);
        CHECK(ev.objective < c.objective);
    }
}

TEST_CASE("series: stage() is the kernel over one step, and summed along a path it gives evaluate()'s J") {
    const auto p = series_quasi_static();
    optim::DpSettings s;
    s.soc_points = 101;
    s.control_points = 11;
    const auto r = optim::solve_dp(p, s);
    std::mt19937 g(9);
    std::vector<double> random(static_cast<std::size_t>(p.dimension()));
    for (auto& w : random) w = std::uniform_real_distribution<double>(0.0, p.max_engine_speed())(g);
    for (const std::vector<double>* u : {&r.genes, static_cast<const std::vector<double>*>(&random)}) {
        History h;
        Evaluation ev;
        p.simulate(*u, h, &ev);
        double soc = p.soc_start(), sum = 0;
        for (int k = 0; k < p.steps(); ++k) {
            double next;
            sum += p.stage(k, soc, (*u)[static_cast<std::size_t>(k)], next);
            CHECK(next == h.soc[static_cast<std::size_t>(k)]);  // bit for bit the kernel's step
            soc = next;
        }
        CHECK(soc == ev.final_soc);
        CHECK(sum + p.terminal_cost(soc) == Approx(ev.objective).epsilon(1e-9));
    }
    // One step changed: only that step's stage moves (the previous speed is no state).
    std::vector<double> u = r.genes;
    const int k = 400;
    double soc_a, soc_b;
    const double a = p.stage(k, r.soc[static_cast<std::size_t>(k)], 0.0, soc_a);
    const double b = p.stage(k, r.soc[static_cast<std::size_t>(k)], units::rpm_to_rad_s(2500), soc_b);
    CHECK(b > a);
    CHECK(soc_b > soc_a);
    u[static_cast<std::size_t>(k)] = units::rpm_to_rad_s(2500);
    History h;
    p.simulate(u, h);
    CHECK(h.soc[static_cast<std::size_t>(k)] == soc_b);
    CHECK(p.terminal_cost(p.soc_target()) == 0.0);
    CHECK(p.terminal_cost(p.soc_target() + 0.01) == Approx(50.0));
}

TEST_CASE("series: DP refuses problems it cannot solve") {
    const auto full = series_quasi_static(false);
    CHECK_THROWS_WITH_AS(optim::solve_dp(full), doctest::Contains("quasi_static"), InputError);
    double next;
    CHECK_THROWS_WITH_AS(full.stage(10, 0.6, 200.0, next), doctest::Contains("quasi_static"), InputError);
    CHECK_THROWS_WITH_AS(optim::solve_dp(series_quasi_static(true, 2)), doctest::Contains("hold_steps"), InputError);
    const auto p = series_quasi_static();
    optim::DpSettings s;
    s.control_points = 2;
    CHECK_THROWS_WITH_AS(optim::solve_dp(p, s), doctest::Contains("control_points: must be >= 3"), InputError);
    CHECK_THROWS_WITH_AS(p.stage(p.steps(), 0.6, 200.0, next), doctest::Contains("stage: k"), InputError);
    CHECK_THROWS_AS(p.stage(-1, 0.6, 200.0, next), InputError);
}

TEST_CASE("DP refuses thread counts beyond the cap and grids beyond its limits") {
    HybridOptions o;
    o.quasi_static = true;
    data::set_root(test::source(""));
    const ParallelProblem p(io::load_parallel_car(data::vehicle_path("parallel-ci")),
                            Cycle::from_speeds("short", 1.0, {0.0, 5.0, 10.0, 10.0, 0.0}), o);
    optim::DpSettings s;
    s.soc_points = 11;
    s.control_points = 5;
    s.threads = 100000;
    CHECK_THROWS_WITH_AS(optim::solve_dp(p, s), doctest::Contains("options: threads"), InputError);
    s.threads = 1;
    const auto one = optim::solve_dp(p, s);
    s.threads = 3;
    CHECK(optim::solve_dp(p, s).value == one.value);  // the thread count never changes the result
    s.soc_points = 1 << 30;
    CHECK_THROWS_AS(optim::solve_dp(p, s), InputError);
    s.soc_points = 11;
    s.infeasible_penalty = std::nan("");
    CHECK_THROWS_AS(optim::solve_dp(p, s), InputError);
}

// ---- The cold DP: SOC × θ_ICE × the engine's discrete state, in the full model ----

namespace {
/// The first urban segment of NEDC (195 s), from a cold or hot start, full model: short enough
/// for the cold DP's larger grid, long enough for the engine to warm and to stop several times.
Cycle ece_segment() {
    data::set_root(test::source(""));
    const Cycle c = Cycle::load(data::cycle_path("nedc"));
    const auto end = [](const auto& v, std::size_t n) { return std::vector(v.begin(), v.begin() + static_cast<long>(std::min(n, v.size()))); };
    return Cycle::from_speeds("ece", c.dt, end(c.speed, 196), end(c.grade, 196), end(c.gear, 196));
}
HybridOptions cold_options(bool hot = false, bool qs = false) {
    HybridOptions o;
    o.sim.hot_start = hot;
    o.quasi_static = qs;
    return o;
}
ParallelProblem parallel_ece(bool hot = false, bool qs = false) {
    return ParallelProblem(io::load_parallel_car(data::vehicle_path("parallel-ci")), ece_segment(), cold_options(hot, qs));
}
SeriesProblem series_ece(bool hot = false, bool qs = false) {
    data::set_root(test::source(""));
    static const SeriesCar car = io::load_series_car(data::vehicle_path("series-ci"));
    static const auto cube =
        std::make_shared<const OopCube>(OopCube::generate(car.engine, car.generator, oop_options(car, OopTarget::fuel)));
    return SeriesProblem(car, ece_segment(), cold_options(hot, qs), cube);
}
optim::DpColdSettings cold_grid(int soc, int temperature, int controls) {
    optim::DpColdSettings s;
    s.soc_points = soc;
    s.temperature_points = temperature;
    s.control_points = controls;
    return s;
}
/// The quasi-static DP's genes on the same cycle, evaluated in `full` (the optimum that does not
/// know the warm-up).
template <class Problem>
double quasi_static_path_in(const Problem& full, const Problem& qs, int controls) {
    optim::DpSettings s;
    s.soc_points = 401;
    s.control_points = controls;
    return full.evaluate(optim::solve_dp(qs, s).genes).objective;
}
}  // namespace

TEST_CASE("cold DP: stage() over a full state chained along a path is evaluate()'s J, cold and hot") {
    for (bool hot : {false, true}) {
        const auto p = parallel_ece(hot);
        const auto s = series_ece(hot);
        std::mt19937 g(3);
        std::vector<double> u(static_cast<std::size_t>(p.dimension())), w(static_cast<std::size_t>(s.dimension()));
        for (std::size_t i = 0; i < u.size(); ++i)
            u[i] = std::uniform_real_distribution<double>(p.lower_bounds()[i], p.upper_bounds()[i])(g);
        for (auto& x : w) x = std::uniform_real_distribution<double>(0.0, s.max_engine_speed())(g);
        auto st = p.initial_state();
        double sum = 0;
        for (int k = 0; k < p.steps(); ++k) sum += p.stage(k, st, p.genome().gene(k) >= 0 ? u[static_cast<std::size_t>(p.genome().gene(k))] : 0.0);
        const auto ev = p.evaluate(u);
        CHECK(st.battery.soc == ev.final_soc);  // the kernel's steps, bit for bit
        CHECK(sum + p.terminal_cost(st.battery.soc) == Approx(ev.objective).epsilon(1e-12));
        auto ss = s.initial_state();
        double sum_s = 0;
        for (int k = 0; k < s.steps(); ++k) sum_s += s.stage(k, ss, w[static_cast<std::size_t>(k)]);
        const auto es = s.evaluate(w);
        CHECK(ss.battery.soc == es.final_soc);
        CHECK(sum_s + s.terminal_cost(ss.battery.soc) == Approx(es.objective).epsilon(1e-12));
        CHECK_THROWS_WITH_AS(p.stage(p.steps(), st, 0.0), doctest::Contains("stage: k"), InputError);
    }
}

TEST_CASE("cold DP, parallel: the kernel confirms its path, it beats the quasi-static optimum cold, and the grid converges") {
    const auto p = parallel_ece();
    const auto coarse = optim::solve_dp_cold(p, cold_grid(201, 9, 11));
    const auto fine = optim::solve_dp_cold(p, cold_grid(401, 17, 11));
    const double qs_path = quasi_static_path_in(p, parallel_ece(false, true), 11);
    MESSAGE("parallel cold ECE: value " << coarse.value << " path " << coarse.kernel_objective << " | fine value " << fine.value
                                        << " path " << fine.kernel_objective << " | quasi-static DP path " << qs_path << " | "
                                        << coarse.wall_seconds + fine.wall_seconds << " s");
    REQUIRE(coarse.genes.size() == static_cast<std::size_t>(p.dimension()));
    REQUIRE(coarse.engine_temperature.size() == static_cast<std::size_t>(p.steps()) + 1);
    CHECK(coarse.modes == 2);
    CHECK(coarse.engine_temperature.back() > coarse.engine_temperature.front());  // it warms
    // The forward pass is the kernel's own path.
    CHECK(coarse.path_objective == Approx(coarse.kernel_objective).epsilon(1e-9));
    CHECK(fine.path_objective == Approx(fine.kernel_objective).epsilon(1e-9));
    // DP's value against the kernel's J of its path: the model and grid error. The value lies
    // above, by the SOC interpolation of the cost-to-go accumulated over the steps (measured
    // 30.3 vs 45.8 on 201 SOC points, 29.7 vs 38.3 on 401; on all of NEDC 4.5 % on 401): it
    // shrinks with the SOC grid, and the forward pass, re-optimizing at the actual state, gains.
    CHECK(coarse.kernel_objective < coarse.value);
    CHECK(fine.kernel_objective < fine.value);
    CHECK(fine.value - fine.kernel_objective < coarse.value - coarse.kernel_objective);
    // Refining the grid moves the path's J little (measured 1.9 %).
    CHECK(fine.kernel_objective == Approx(coarse.kernel_objective).epsilon(0.04));
    // Knowing the warm-up pays against the quasi-static optimum run cold.
    CHECK(fine.kernel_objective <= qs_path * 1.002);
    CHECK(fine.kernel_objective < p.evaluate_rule().objective);
}

TEST_CASE("cold DP, series: the kernel confirms its path and it beats the quasi-static optimum cold") {
    const auto p = series_ece();
    const auto r = optim::solve_dp_cold(p, cold_grid(201, 9, 7));
    const double qs_path = quasi_static_path_in(p, series_ece(false, true), 7);
    MESSAGE("series cold ECE: value " << r.value << " path " << r.kernel_objective << " | quasi-static DP path " << qs_path
                                      << " | " << r.wall_seconds << " s");
    CHECK(r.modes == 7);
    CHECK(r.path_objective == Approx(r.kernel_objective).epsilon(1e-9));
    // Here the value lies below the path (measured 40.5 vs 42.2): the backward pass holds the
    // battery's RC pair at rest, which the running engine's charging current does not leave it.
    CHECK(r.kernel_objective == Approx(r.value).epsilon(0.08));
    CHECK(r.kernel_objective <= qs_path * 1.002);
    CHECK(r.kernel_objective < p.evaluate_rule().objective);
}

TEST_CASE("cold DP with a hot start comes near the quasi-static DP") {
    const auto hot = parallel_ece(true);
    const auto qs = parallel_ece(true, true);
    const auto r = optim::solve_dp_cold(hot, cold_grid(401, 9, 11));
    optim::DpSettings s;
    s.soc_points = 401;
    s.control_points = 11;
    const auto q = optim::solve_dp(qs, s);
    const double q_kernel = qs.evaluate(q.genes).objective;
    MESSAGE("parallel hot ECE: cold DP path " << r.kernel_objective << ", quasi-static DP path (quasi-static kernel) " << q_kernel
                                             << ", its genes in the hot full kernel " << hot.evaluate(q.genes).objective);
    // Measured 25.2 against 23.8: the full model's engine inertia, spin-ups, cooling while off and
    // the battery's dynamics, which the quasi-static model leaves out.
    CHECK(r.kernel_objective == Approx(q_kernel).epsilon(0.08));
    CHECK(r.kernel_objective <= hot.evaluate(q.genes).objective * 1.002);
}

TEST_CASE("cold DP refuses problems and grids it cannot solve") {
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(parallel_ece(false, true)), doctest::Contains("quasi_static"), InputError);
    const auto p = parallel_ece();
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(p, cold_grid(1, 9, 11)), doctest::Contains("DpColdSettings: soc_points"), InputError);
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(p, cold_grid(11, 1, 11)), doctest::Contains("temperature_points"), InputError);
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(series_ece(), cold_grid(11, 5, 2)), doctest::Contains("control_points"), InputError);
    auto s = cold_grid(11, 5, 5);
    s.passes = 0;
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(p, s), doctest::Contains("passes"), InputError);
    s.passes = 1;
    s.infeasible_penalty = -1;
    CHECK_THROWS_AS(optim::solve_dp_cold(p, s), InputError);
    s = cold_grid(100001, 1001, 5);
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(p, s), doctest::Contains("cost-to-go table"), InputError);
    HybridOptions o;
    o.hold_steps = 2;
    const ParallelProblem held(io::load_parallel_car(data::vehicle_path("parallel-ci")), ece_segment(), o);
    CHECK_THROWS_WITH_AS(optim::solve_dp_cold(held), doctest::Contains("hold_steps"), InputError);
}

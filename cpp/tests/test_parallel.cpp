// Parallel hybrid: Eq. 3.12 by hand, electric-only, regeneration, the battery, the batch
// kernel's determinism, bad controls, and the energy audit for any control vector.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <random>

#include "hev/io/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
ParallelCar car(const std::string& name = "parallel-ci") {
    data::set_root(test::source(""));
    return io::load_parallel_car(data::vehicle_path(name));
}
Cycle nedc() { return Cycle::load(test::source("cycles/nedc.csv")); }
Cycle constant(double kmh, int samples) {
    std::vector<double> v(static_cast<std::size_t>(samples), kmh / 3.6);
    v.front() = v.back() = kmh / 3.6;
    return Cycle::from_speeds("constant", 1.0, v);
}
HybridOptions hot() {
    HybridOptions o;
    o.sim.hot_start = true;
    return o;
}
std::vector<double> random_controls(const ParallelProblem& p, unsigned seed) {
    std::mt19937 g(seed);
    std::vector<double> u(static_cast<std::size_t>(p.dimension()));
    for (std::size_t i = 0; i < u.size(); ++i)
        u[i] = std::uniform_real_distribution<double>(p.lower_bounds()[i], p.upper_bounds()[i])(g);
    return u;
}
}  // namespace

TEST_CASE("Eq. 3.12: the engine gives the demand minus the machine's power") {
    const ParallelProblem p(car(), constant(80, 61), hot());
    const auto& s = p.demand()[10];
    REQUIRE(s.kind == ParallelProblem::Kind::traction);
    const double v = 80 / 3.6;
    const auto& body = p.car().drivetrain.body;
    const double p_wheel = (body.rolling_resistance * body.mass_kg * units::g + 0.5 * 1.2 * 0.65 * v * v) * v;
    CHECK(s.p_wheel == Approx(p_wheel));
    std::vector<double> u(static_cast<std::size_t>(p.dimension()), -3000.0);  // load shift: charge 3 kW
    History h;
    p.simulate(u, h);
    // Step 10 (the engine already runs): P_ICE = p_gear/ε(θ_gb) − P_EM, no inertia at constant speed.
    const double eps = h.gearbox_efficiency[10];
    CHECK(eps == Approx(Gearbox::blend(s.eps_1, s.eps_2, p.car().drivetrain.gearbox.temperature_weight(
                                                              h.gearbox_temperature_k[10]))).epsilon(1e-6));
    CHECK(h.engine_torque_nm[10] == Approx((s.p_gear / eps + 3000.0) / s.w_e).epsilon(1e-9));
    CHECK(h.machine_power_w[10] == Approx(-3000.0));
    CHECK(h.battery_power_w[10] < -2000.0);  // charging, less the machine's losses, plus auxiliaries
    // Step 0 also spins the engine up from rest: ½·I·ω² more in that step.
    const auto& s0 = p.demand()[0];
    const double spin = s0.e_start;
    CHECK(h.engine_torque_nm[0] * s0.w_e ==
          Approx(s0.p_gear / h.gearbox_efficiency[0] + 3000.0 + spin + s0.p_engine_inertia).epsilon(1e-9));
}

TEST_CASE("electric-only: a control at the demand keeps the engine off") {
    const ParallelProblem p(car(), constant(30, 121), hot());
    std::vector<double> u(p.upper_bounds());
    History h;
    Evaluation ev;
    const auto r = p.simulate(u, h, &ev);
    CHECK(ev.fuel_kg == 0.0);
    CHECK(ev.final_soc < p.soc_start());
    CHECK(r.audit.fuel_chemical == 0.0);
    CHECK(r.audit.closure_rel() < 1e-9);
    for (int m : h.engine_mode) CHECK(m == static_cast<int>(EngineMode::off));
}

TEST_CASE("the pack kernel matches the reference battery model") {
    // Standstill: the battery supplies only the auxiliaries.
    const Cycle still = Cycle::from_speeds("still", 1.0, std::vector<double>(301, 0.0));
    const ParallelProblem p(car(), still, hot());
    History h;
    Evaluation ev;
    p.simulate(std::vector<double>{}, h, &ev);
    Battery::State s;
    s.soc = p.soc_start();
    s.temperature = 298.15;
    for (int k = 0; k < 300; ++k) p.car().battery.advance(s, p.car().drivetrain.auxiliary_power, 1.0, 298.15);
    CHECK(ev.final_soc == Approx(s.soc).epsilon(1e-9));
    CHECK(ev.fuel_kg == 0.0);
}

TEST_CASE("braking regenerates up to 90 % within the machine's limit") {
    std::vector<double> v;
    for (int k = 0; k <= 25; ++k) v.push_back((100.0 - 4.0 * k) / 3.6);
    const ParallelProblem p(car(), Cycle::from_speeds("brake", 1.0, v), hot());
    History h;
    const auto r = p.simulate(std::vector<double>(static_cast<std::size_t>(p.dimension()), 0.0), h);
    for (int k = 0; k < p.steps(); ++k) {
        const auto& s = p.demand()[static_cast<std::size_t>(k)];
        if (s.kind != ParallelProblem::Kind::braking) continue;
        const auto i = static_cast<std::size_t>(k);
        CHECK(h.machine_power_w[i] <= 0.0);
        CHECK(h.machine_power_w[i] >= -s.t_generator * s.w_m * (1 + 1e-12));
        CHECK(h.brake_power_w[i] >= -1e-9);
        CHECK(h.fuel_rate_kg_s[i] == 0.0);
    }
    CHECK(r.totals.final_soc > p.soc_start());
    CHECK(r.audit.friction_brakes > 0);
    CHECK(r.audit.closure_rel() < 1e-9);
}

TEST_CASE("energy audit closes for any control on every cycle, preset, cold and hot") {
    data::set_root(test::source(""));
    for (std::string name : {"parallel-ci", "parallel-si", "parallel-ci-plugin", "parallel-si-plugin"}) {
        const auto c = car(name);
        for (const auto& cn : data::cycle_presets()) {
            const auto cycle = Cycle::load(data::cycle_path(cn));
            for (bool warm : {false, true}) {
                HybridOptions o;
                o.sim.hot_start = warm;
                const ParallelProblem p(c, cycle, o);
                History h;
                INFO(name << " / " << cn << (warm ? " hot" : " cold"));
                CHECK(p.simulate(random_controls(p, 7), h).audit.closure_rel() < 1e-9);
                CHECK(p.simulate(p.lower_bounds(), h).audit.closure_rel() < 1e-9);
                CHECK(p.simulate(p.upper_bounds(), h).audit.closure_rel() < 1e-9);
                CHECK(p.simulate_rule(ParallelRule{}, h).audit.closure_rel() < 1e-9);
            }
        }
    }
}

TEST_CASE("the batch kernel equals single evaluations, bit for bit, with 1 and 2 threads") {
    const ParallelProblem p(car(), nedc());
    const int n = 16;
    std::vector<double> pop;
    for (int i = 0; i < n; ++i) {
        const auto u = random_controls(p, static_cast<unsigned>(i));
        pop.insert(pop.end(), u.begin(), u.end());
    }
    std::vector<Evaluation> one(n), two(n);
    p.evaluate_batch(pop, one, 1);
    p.evaluate_batch(pop, two, 2);
    for (int i = 0; i < n; ++i) {
        const auto single = p.evaluate(std::span<const double>(pop).subspan(static_cast<std::size_t>(i * p.dimension()),
                                                                          static_cast<std::size_t>(p.dimension())));
        CHECK(one[static_cast<std::size_t>(i)].objective == two[static_cast<std::size_t>(i)].objective);
        CHECK(one[static_cast<std::size_t>(i)].final_soc == two[static_cast<std::size_t>(i)].final_soc);
        CHECK(one[static_cast<std::size_t>(i)].objective == single.objective);
    }
}

TEST_CASE("bad controls: wrong length and NaN are errors, out-of-bounds values are saturated and reported") {
    const ParallelProblem p(car(), nedc(), hot());
    CHECK_THROWS_WITH_AS(p.evaluate(std::vector<double>(3, 0.0)), doctest::Contains("expected"), InputError);
    auto u = random_controls(p, 3);
    u[5] = std::nan("");
    CHECK_THROWS_WITH_AS(p.evaluate(u), doctest::Contains("controls: [5]: must be finite"), InputError);
    u[5] = std::numeric_limits<double>::infinity();
    CHECK_THROWS_AS(p.evaluate(u), InputError);
    auto wild = random_controls(p, 3);
    auto clamped = wild;
    for (std::size_t i = 0; i < wild.size(); i += 7) {
        wild[i] = 1e7;
        clamped[i] = p.upper_bounds()[i];
    }
    const auto a = p.evaluate(wild), b = p.evaluate(clamped);
    CHECK(a.saturated_j > b.saturated_j);
    CHECK(a.fuel_kg == b.fuel_kg);
    std::vector<Evaluation> out(1);
    CHECK_THROWS_AS(p.evaluate_batch(std::vector<double>(5, 0.0), out), InputError);

    // The batch checks rows as its threads read them, and names the first bad value of all.
    const auto dim = static_cast<std::size_t>(p.dimension());
    std::vector<double> pop;
    for (unsigned i = 0; i < 40; ++i) {
        const auto row = random_controls(p, i);
        pop.insert(pop.end(), row.begin(), row.end());
    }
    pop[33 * dim + 1] = std::nan("");
    pop[17 * dim + 9] = -std::numeric_limits<double>::infinity();
    pop[17 * dim + 4] = std::nan("");
    std::vector<Evaluation> rows(40);
    for (int threads : {1, 2})
        CHECK_THROWS_WITH_AS(p.evaluate_batch(pop, rows, threads), doctest::Contains("population: [17][4]: must be finite"),
                             InputError);
}

TEST_CASE("genome map: held genes and bounds") {
    HybridOptions o;
    o.hold_steps = 3;
    const ParallelProblem held(car(), nedc(), o);
    const ParallelProblem full(car(), nedc());
    CHECK(held.dimension() == (full.dimension() + 2) / 3);
    for (int g = 0; g < held.dimension(); ++g)
        CHECK(held.lower_bounds()[static_cast<std::size_t>(g)] <= held.upper_bounds()[static_cast<std::size_t>(g)]);
    // A held vector expands to the same per-step controls as a full vector that repeats them.
    std::vector<double> genes(static_cast<std::size_t>(held.dimension()));
    for (std::size_t i = 0; i < genes.size(); ++i) genes[i] = -1000.0 * static_cast<double>(i % 5);
    const auto steps = held.genome().expand(genes);
    std::vector<double> full_genes(static_cast<std::size_t>(full.dimension()));
    for (int k = 0; k < full.steps(); ++k)
        if (full.genome().gene(k) >= 0) full_genes[static_cast<std::size_t>(full.genome().gene(k))] = steps[static_cast<std::size_t>(k)];
    CHECK(held.evaluate(genes).objective == Approx(full.evaluate(full_genes).objective).epsilon(1e-12));
    o.hold_steps = 0;
    CHECK_THROWS_AS(ParallelProblem(car(), nedc(), o), InputError);
}

TEST_CASE("the default rule is charge-sustaining on NEDC and beats the conventional car") {
    for (std::string name : {"parallel-ci", "parallel-si"}) {
        const ParallelProblem p(car(name), nedc());
        const auto ev = p.evaluate_rule();
        INFO(name);
        CHECK(std::abs(ev.final_soc - p.soc_start()) < 0.005);  // docs/models.md: the default rules
        CHECK(ev.not_supplied_share == 0.0);
        const auto conv =
            ConventionalProblem(io::load_conventional_car(data::vehicle_path("conventional-" + name.substr(9))), nedc())
                .evaluate();
        CHECK(ev.fuel_kg < 0.95 * conv.totals.fuel_kg);
    }
}

TEST_CASE("a plug-in flag on a small battery is rejected") {
    const auto p = test::mutate(test::source("maps/vehicles/parallel-ci.json"), "pi_small.json", [](nlohmann::json& j) {
        for (const char* k : {"engine", "gearbox", "wheel", "machine"})
            j[k] = test::source("maps/" + j[k].get<std::string>().substr(3)).string();
        j["battery"]["cell"] = test::source("maps/cell_liion_4p5ah.json").string();
        j["plug_in"] = true;
    });
    CHECK_THROWS_WITH_AS(io::load_parallel_car(p), doctest::Contains("plug_in: needs a battery of at least 3 kWh"),
                         InputError);
}

namespace {
/// The rule strategy's run with its history: SOC within the window at every step, the traction
/// shortfall at most the demand, the audit closed.
void check_within_limits(const ParallelProblem& p) {
    History h;
    const Result r = p.simulate_rule(ParallelRule{}, h);
    const auto& l = p.car().battery.layout();
    for (double soc : h.soc) {
        REQUIRE(soc >= l.soc_min);
        REQUIRE(soc <= l.soc_max);
    }
    CHECK(r.totals.not_supplied_j <= r.totals.required_energy_j);
    CHECK(r.totals.energy_not_supplied_pct <= 100.0);
    CHECK(r.audit.closure_rel() < 1e-9);
    const Result quiet = p.result_rule(ParallelRule{});  // no history: the same numbers
    CHECK(quiet.totals.fuel_kg == r.totals.fuel_kg);
    CHECK(quiet.totals.final_soc == r.totals.final_soc);
    CHECK(quiet.audit.residual() == r.audit.residual());
}
ParallelCar with_window(ParallelCar c, double lo, double hi) {
    PackLayout l = c.battery.layout();
    l.soc_min = lo;
    l.soc_max = hi;
    c.battery = Battery(c.battery.cell(), l);
    return c;
}
}  // namespace

TEST_CASE("started on the SOC floor or ceiling the SOC stays in its window") {
    for (const char* name : {"parallel-ci", "parallel-si-plugin"}) {
        const auto c = car(name);
        HybridOptions o;
        o.soc_start = c.battery.layout().soc_min;
        check_within_limits(ParallelProblem(c, nedc(), o));
        o.soc_start = c.battery.layout().soc_max;
        check_within_limits(ParallelProblem(c, nedc(), o));
    }
}

TEST_CASE("a window of [1e-6, 1] started at 0.01 stays in it") {
    HybridOptions o;
    o.soc_start = 0.01;
    check_within_limits(ParallelProblem(with_window(car(), 1e-6, 1.0), Cycle::load(test::source("cycles/wltc-3b.csv")), o));
}

TEST_CASE("steps of 1e6 s and accessories beyond the pack's power keep the SOC in its window") {
    Cycle huge;  // built by hand: the kernel must be safe beyond what a cycle file may hold
    huge.name = "huge-steps";
    huge.dt = 1e6;
    huge.speed = {0.0, 10.0, 20.0, 5.0, 0.0};
    huge.grade.assign(huge.speed.size(), 0.0);
    check_within_limits(ParallelProblem(car(), huge, {}));
    auto c = car();
    c.drivetrain.auxiliary_power = 1e7;
    const ParallelProblem p(c, nedc(), {});
    check_within_limits(p);
    CHECK(p.result_rule().audit.not_supplied > 0);  // the accessories went short, and the balance says so
}

TEST_CASE("options outside their ranges and thread counts beyond the cap are InputErrors") {
    HybridOptions o;
    o.sim.ambient_k = std::nan("");
    CHECK_THROWS_WITH_AS(ParallelProblem(car(), nedc(), o), doctest::Contains("options: ambient_k: must be in"), InputError);
    o = {};
    o.objective.soc_weight = -1;
    CHECK_THROWS_WITH_AS(ParallelProblem(car(), nedc(), o), doctest::Contains("options: objective.soc_weight"), InputError);
    o = {};
    o.soc_start = std::numeric_limits<double>::infinity();
    CHECK_THROWS_WITH_AS(ParallelProblem(car(), nedc(), o), doctest::Contains("options: soc_start"), InputError);
    const ParallelProblem p(car(), nedc(), {});
    std::vector<double> pop(static_cast<std::size_t>(p.dimension()) * 3, 0.0);
    std::vector<Evaluation> out(3);
    for (int threads : {-1, 1025, 100000})
        CHECK_THROWS_WITH_AS(p.evaluate_batch(pop, out, threads), doctest::Contains("options: threads"), InputError);
    p.evaluate_batch(pop, out, 1);
    std::vector<Evaluation> wide(3);
    p.evaluate_batch(pop, wide, max_threads);
    for (std::size_t i = 0; i < 3; ++i) CHECK(wide[i].objective == out[i].objective);
}

// Reference forward mode of the hybrids (SPEC §4): the battery ODE against its closed-form
// solution at constant current, and the forward cars against the fast kernels on the NEDC for the
// same control sequence (the default rule's, recorded, and a constant one), hot and cold.
#include <doctest/doctest.h>

#include <chrono>
#include <cmath>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>

#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/forward/hybrid.hpp"
#include "hev/optim/benchmark.hpp"
#include "hev/units.hpp"
#include "hybrid_util.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
using test::nedc;
Cycle constant(double kmh, int samples) {
    return Cycle::from_speeds("constant", 1.0, std::vector<double>(static_cast<std::size_t>(samples), kmh / 3.6));
}
HybridOptions start(bool hot) { return test::options(hot); }
using test::parallel_car;
using test::series_car;
std::shared_ptr<const OopCube> cube(const SeriesCar& c) { return test::fuel_cube(c); }

/// Forward against kernel for one control vector: fuel (relative), final SOC, speed tracking.
template <class Problem>
void compare(const Problem& p, const std::vector<double>& u, const std::string& what) {
    const auto t0 = std::chrono::steady_clock::now();
    HybridForwardDetail detail;
    const ForwardResult r = simulate_forward(p, u, ForwardOptions{}, &detail);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    History h;
    Evaluation ev;
    const Result fast = p.simulate(u, h, &ev);
    const double fuel_rel = r.totals.fuel_kg / ev.fuel_kg - 1.0;
    const double dsoc = r.totals.final_soc - ev.final_soc;
    const double err_kmh = units::m_s_to_kmh(r.max_speed_error_m_s);
    MESSAGE(what << ": fuel " << r.totals.fuel_kg * 1e3 << " g vs kernel " << ev.fuel_kg * 1e3 << " g ("
                 << 100 * fuel_rel << " %), final SOC " << r.totals.final_soc << " vs " << ev.final_soc
                 << " (Δ " << dsoc << "), max |v* − v| " << err_kmh << " km/h, kernel's energy not supplied "
                 << 100 * ev.not_supplied_share << " %, " << r.internal_steps << " CVODE steps, " << seconds << " s");
    INFO(what);
    REQUIRE(ev.fuel_kg > 0);
    CHECK(std::abs(fuel_rel) <= 0.01);
    CHECK(std::abs(dsoc) <= 0.005);
    CHECK(err_kmh <= 2.0);
    CHECK(ev.not_supplied_share < 0.005);
    if (ev.nox_kg > 0) CHECK(std::abs(r.totals.nox_kg / ev.nox_kg - 1.0) <= 0.02);
    CHECK(r.totals.distance_m == Approx(p.cycle().distance()).epsilon(0.001));
    CHECK(std::abs(r.totals.final_engine_temperature_k - fast.totals.final_engine_temperature_k) < 1.0);
    if (std::isfinite(fast.totals.final_gearbox_temperature_k))
        CHECK(std::abs(r.totals.final_gearbox_temperature_k - fast.totals.final_gearbox_temperature_k) < 1.0);
    else
        CHECK(std::isnan(r.totals.final_gearbox_temperature_k));
    // Both modes take the same decisions: gear and engine on/off of every step are the kernel's.
    for (int k = 0; k < p.steps(); ++k) {
        const auto i = static_cast<std::size_t>(k);
        CHECK(r.history.gear[i] == h.gear[i]);
        CHECK((r.history.engine_mode[i] == 0) == (h.engine_mode[i] == 0));
    }
    CHECK(detail.history.soc.front() == p.soc_start());
    CHECK(detail.history.soc.back() == r.totals.final_soc);
}
}  // namespace

TEST_CASE("battery ODE at constant current: SOC, v_ct and temperature against their closed forms") {
    // A pack with constant circuit parameters: 10s2p of a 5 Ah cell.
    const Axis temp({250.0, 350.0}), soc({0.0, 1.0});
    auto flat = [&](double x) { return Table2D(temp, soc, {x, x, x, x}); };
    Cell cell;
    cell.capacity_c = 5.0 * 3600;
    cell.nominal_voltage = 3.6;
    cell.mass_kg = 0.25;
    cell.specific_heat = 1000;
    cell.max_discharge_power = 500;
    cell.max_charge_power = 500;
    cell.ocv = flat(3.7);
    cell.r_ohm = flat(0.004);
    cell.r_ct = flat(0.002);
    cell.c_dl = flat(5000.0);  // τ = 10 s
    PackLayout layout;
    layout.series = 10;
    layout.parallel = 2;
    layout.passive_conductance_w_per_k = 0.5;
    layout.fan_on_temperature_k = 400;  // the fan stays off
    const Battery pack(cell, layout);
    const double ambient = 298.15;
    const BatteryOde ode(pack, ambient);

    const double q = pack.capacity_c(), r_o = 0.004 * 10 / 2, r_ct = 0.002 * 10 / 2, c_dl = 5000.0 * 2 / 10;
    const double tau = r_ct * c_dl, heat_capacity = pack.mass_kg() * 1000, h = 0.5 / heat_capacity, lambda = 1 / tau;
    REQUIRE(tau == Approx(10.0));
    ForwardOptions o;
    o.relative_tolerance = 1e-10;
    o.absolute_tolerance = 1e-12;
    for (double current : {40.0, -25.0}) {
        Battery::State s0;
        s0.soc = 0.5;
        s0.v_ct = 0.03;
        s0.temperature = 300.0;
        const auto states = integrate_battery(ode, s0, current, 1.0, 60, o);
        REQUIRE(states.size() == 61);
        // v_ct(t) = i·R_ct + (v_0 − i·R_ct)·e^{−t/τ}; SOC(t) = SOC_0 − i·t/Q (Eq. 3.4).
        // C·dθ/dt = R_ohm·i² + v_ct²/R_ct − H·(θ − θ_air): v_ct² = a² + 2ab·e^{−λt} + b²·e^{−2λt}, so
        // θ − θ_air = (θ_0 − θ_air)·e^{−ht} + Σ_j (q_j/C)·(e^{−μ_j t} − e^{−ht})/(h − μ_j), μ = 0, λ, 2λ.
        const double a = current * r_ct, b = s0.v_ct - a;
        const double q0 = r_o * current * current + a * a / r_ct, q1 = 2 * a * b / r_ct, q2 = b * b / r_ct;
        auto term = [&](double qj, double mu, double t) {
            return qj / heat_capacity * (std::exp(-mu * t) - std::exp(-h * t)) / (h - mu);
        };
        for (int t : {1, 5, 10, 30, 60}) {
            const auto& s = states[static_cast<std::size_t>(t)];
            INFO("i = " << current << " A, t = " << t << " s");
            CHECK(s.soc == Approx(s0.soc - current * t / q).epsilon(1e-9));
            CHECK(s.v_ct == Approx(a + b * std::exp(-t / tau)).epsilon(1e-7));
            const double theta = ambient + (s0.temperature - ambient) * std::exp(-h * t) + term(q0, 0, t) +
                                 term(q1, lambda, t) + term(q2, 2 * lambda, t);
            CHECK(s.temperature == Approx(theta).epsilon(1e-9));
        }
    }
    // The quadratic current at a terminal power: V·i = P, V = V_oc − R_ohm·i − v_ct (SPEC §2.3).
    Battery::State s;
    s.soc = 0.5;
    s.v_ct = 0.4;
    for (double power : {8000.0, -6000.0}) {
        const auto p = ode.at_power(s, power, false);
        CHECK(p.feasible);
        CHECK(p.voltage * p.current == Approx(power).epsilon(1e-12));
        CHECK(p.voltage == Approx(37.0 - r_o * p.current - 0.4).epsilon(1e-12));
        CHECK(p.d_soc == Approx(-p.current / q));
        CHECK(p.d_v_ct == Approx((p.current - 0.4 / r_ct) / c_dl));
    }
    const double e = 37.0 - 0.4;
    const auto beyond = ode.at_power(s, e * e / (4 * r_o) * 1.5, false);
    CHECK_FALSE(beyond.feasible);
    CHECK(beyond.current == Approx(e / (2 * r_o)));
}

TEST_CASE("parallel hybrid on NEDC: forward and kernel agree for the rule's controls and load shifts, hot and cold") {
    for (const std::string name : {"parallel-ci", "parallel-si"}) {
        for (bool hot : {true, false}) {
            const ParallelProblem p(parallel_car(name), nedc(), start(hot));
            const std::string tag = name + (hot ? " hot" : " cold");
            // (a) the default rule's per-step machine power, recorded and mapped back to genes
            History rule;
            Evaluation rule_ev;
            p.simulate_rule({}, rule, &rule_ev);
            const auto u_rule = optim::genes_from_steps(p.genome(), rule.machine_power_w);
            CHECK(p.evaluate(u_rule).fuel_kg == Approx(rule_ev.fuel_kg).epsilon(1e-12));
            compare(p, u_rule, tag + ", rule");
            // (b) constant load shifts: the engine charges 2 kW (the SOC reaches the top of its window,
            // where the charge limit derates), or the machine assists with 1 kW (the SOC stays inside)
            for (double shift : {-2000.0, 1000.0})
                compare(p, std::vector<double>(static_cast<std::size_t>(p.dimension()), shift),
                        tag + ", " + std::to_string(static_cast<int>(shift)) + " W");
        }
    }
}

TEST_CASE("series hybrid on NEDC: forward and kernel agree for the rule's and a constant engine speed, hot and cold") {
    for (const std::string name : {"series-ci", "series-si"}) {
        for (bool hot : {true, false}) {
            const SeriesProblem p(series_car(name), nedc(), start(hot), cube(series_car(name)));
            const std::string tag = name + (hot ? " hot" : " cold");
            // (a) the default rule's per-step engine speed
            History rule;
            Evaluation rule_ev;
            p.simulate_rule({}, rule, &rule_ev);
            const auto u_rule = optim::genes_from_steps(p.genome(), rule.engine_speed_rad_s);
            CHECK(p.evaluate(u_rule).fuel_kg == Approx(rule_ev.fuel_kg).epsilon(1e-12));
            compare(p, u_rule, tag + ", rule");
            // (b) a constant engine speed, the one that sustains the charge on the kernel (bisection)
            double lo = p.idle_speed(), hi = units::rpm_to_rad_s(2500);
            auto ctl = [&](double w) { return std::vector<double>(static_cast<std::size_t>(p.dimension()), w); };
            for (int it = 0; it < 30; ++it) {
                const double mid = 0.5 * (lo + hi);
                (p.evaluate(ctl(mid)).final_soc > p.soc_start() ? hi : lo) = mid;
            }
            MESSAGE(tag << ": charge-sustaining constant speed " << units::rad_s_to_rpm(lo) << " rpm");
            compare(p, ctl(lo), tag + ", constant speed");
        }
    }
}

TEST_CASE("electric driving: the machine alone follows the trace, the battery pays, both modes agree") {
    const ParallelProblem p(parallel_car("parallel-ci"), constant(40, 121), start(true));
    HybridForwardDetail d;
    const auto r = simulate_forward(p, p.upper_bounds(), ForwardOptions{}, &d);
    Evaluation ev;
    History h;
    p.simulate(p.upper_bounds(), h, &ev);
    CHECK(r.totals.fuel_kg == 0.0);
    CHECK(ev.fuel_kg == 0.0);
    CHECK(units::m_s_to_kmh(r.max_speed_error_m_s) < 0.1);
    CHECK(r.totals.final_soc == Approx(ev.final_soc).epsilon(1e-4));
    // Steady cruise: the battery delivers what the kernel's battery delivers.
    CHECK(d.history.battery_power_w[60] == Approx(h.battery_power_w[60]).epsilon(0.01));
    CHECK(d.battery_chemical_j > 0);
    CHECK(d.battery_loss_j > 0);
    for (int m : r.history.engine_mode) CHECK(m == static_cast<int>(EngineMode::off));
}

TEST_CASE("bad controls and options throw") {
    const ParallelProblem p(parallel_car("parallel-ci"), constant(40, 11));
    CHECK_THROWS_AS(simulate_forward(p, std::vector<double>{1.0}), InputError);
    std::vector<double> u(static_cast<std::size_t>(p.dimension()), 0.0);
    u[0] = std::nan("");
    CHECK_THROWS_AS(simulate_forward(p, u), InputError);
    u[0] = 0.0;
    ForwardOptions o;
    o.clutch_open = true;
    CHECK_THROWS_AS(simulate_forward(p, u, o), std::invalid_argument);
    o = {};
    o.max_step_s = -1;
    CHECK_THROWS_AS(simulate_forward(p, u, o), std::invalid_argument);
    o = {};
    o.relative_tolerance = -1;
    try {
        simulate_forward(p, u, o);
        FAIL("no exception");
    } catch (const std::runtime_error& e) {
        CHECK(std::string(e.what()).find("CVodeSVtolerances") != std::string::npos);
    }
    const SeriesProblem s(series_car("series-ci"), constant(40, 11), {}, cube(series_car("series-ci")));
    CHECK_THROWS_AS(simulate_forward(s, std::vector<double>{}), InputError);
}

TEST_CASE("brake hold: the hybrids stand still on a 20 % grade and never roll back up a 30 % one") {
    std::vector<double> stand(21, 0.0);
    for (int k = 1; k <= 5; ++k) stand.push_back(k * 1.0);
    const Cycle udds = Cycle::load(test::source("cycles/udds.csv"));
    auto on_grade = [](const std::vector<double>& v, double grade) {
        return Cycle::from_speeds("grade", 1.0, v, std::vector<double>(v.size(), std::atan(grade)));
    };
    auto check = [&](const auto& problem, const auto& controls, const Cycle& c, bool standing) {
        const auto r = simulate_forward(problem, controls);
        double slowest = 0;
        for (double s : r.history.speed_m_s) slowest = std::min(slowest, s);
        CHECK(slowest > -1e-6);
        CHECK(r.totals.distance_m > 0.0);
        CHECK(r.totals.distance_m < c.distance() * 1.001);
        if (standing)
            for (int k = 0; k <= 20; ++k) CHECK(std::abs(r.history.speed_m_s[static_cast<std::size_t>(k)]) < 1e-9);
    };
    for (const Cycle& c : {on_grade(stand, 0.2), on_grade(udds.speed, 0.3)}) {
        const bool standing = c.samples() == static_cast<int>(stand.size());
        INFO((standing ? "standstill, 20 %" : "UDDS, 30 %"));
        const ParallelProblem par(parallel_car("parallel-ci"), c, start(false));
        History h;
        par.simulate_rule({}, h);
        check(par, optim::genes_from_steps(par.genome(), h.machine_power_w), c, standing);
        const SeriesProblem ser(series_car("series-si"), c, start(false), cube(series_car("series-si")));
        History hs;
        ser.simulate_rule({}, hs);
        check(ser, optim::genes_from_steps(ser.genome(), hs.engine_speed_rad_s), c, standing);
    }
}


// Reference forward mode: the virtual driver by hand, a coasting car against its closed-form
// solution, and the forward car against the fast kernel on the NEDC (SPEC §4).
#include <doctest/doctest.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "hev/io/vehicle.hpp"
#include "hev/forward/cvode.hpp"
#include "hev/forward/driver.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
ConventionalCar preset(const std::string& name) {
    return io::load_conventional_car(test::source("maps/vehicles/" + name + ".json"));
}
Cycle constant(double kmh, int samples) {
    return Cycle::from_speeds("constant", 1.0, std::vector<double>(static_cast<std::size_t>(samples), kmh / 3.6));
}

/// Coasting on a flat road: M_eq·dv/dt = −(F_0 + c·v²), F_0 = k_R·M·g (+ a constant brake force),
/// c = ½·ρ·c_W·A. With β = √(F_0·c)/M_eq and φ_0 = atan(v_0·√(c/F_0)):
///   v(t) = √(F_0/c)·tan(φ_0 − β·t),   x(t) = (M_eq/c)·ln(cos(φ_0 − β·t)/cos φ_0).
struct Coast {
    double m_eq, f0, c, v0;
    double beta() const { return std::sqrt(f0 * c) / m_eq; }
    double phi0() const { return std::atan(v0 * std::sqrt(c / f0)); }
    double speed(double t) const { return std::sqrt(f0 / c) * std::tan(phi0() - beta() * t); }
    double distance(double t) const { return m_eq / c * std::log(std::cos(phi0() - beta() * t) / std::cos(phi0())); }
};

ForwardOptions coasting(double brake) {
    ForwardOptions o;
    o.fixed_pedals = Pedals{0.0, brake};
    o.clutch_open = true;
    o.relative_tolerance = 1e-10;
    o.absolute_tolerance = 1e-12;
    return o;
}
}  // namespace

TEST_CASE("virtual driver: Eq. 3.11 by hand, pedal split, saturation and anti-windup") {
    const VirtualDriver d(DriverGains{0.5, 0.1, 2.0, true});
    CHECK(d.command(2.0, 3.0, 0.25) == Approx(0.25 + 0.5 * 2.0 + 0.1 * 3.0));
    const Pedals a = VirtualDriver::pedals(VirtualDriver::saturate(0.4, 1.0));
    CHECK(a.accelerator == 0.4);
    CHECK(a.brake == 0.0);
    const Pedals b = VirtualDriver::pedals(VirtualDriver::saturate(-1.7, 1.0));
    CHECK(b.accelerator == 0.0);
    CHECK(b.brake == 1.0);
    CHECK(VirtualDriver::saturate(0.6, 0.0) == 0.0);  // clutch open: the accelerator moves nothing
    // Unsaturated: the integral integrates the error; saturated: it is pulled back.
    CHECK(d.integral_rate(1.5, 0.3, 0.3) == 1.5);
    CHECK(d.integral_rate(1.5, 1.4, 1.0) == Approx(1.5 + (1.0 - 1.4) / (0.1 * 2.0)));
    // Brake hold: the deceleration a_free·clamp(v/v_ε, −1, 1) below v_ε, within the force left.
    CHECK(VirtualDriver::hold_force(0.005, -2.0, 1000.0, 0.01, 1e5) == Approx(1000.0));  // half of 2 m/s²
    CHECK(VirtualDriver::hold_force(0.0, -2.0, 1000.0, 0.01, 1e5) == Approx(2000.0));    // at rest: all of it
    CHECK(VirtualDriver::hold_force(-0.02, -2.0, 1000.0, 0.01, 1e5) == Approx(4000.0));  // rolling back: reversed
    CHECK(VirtualDriver::hold_force(-0.02, -2.0, 1000.0, 0.01, 3000.0) == 3000.0);        // the brakes' limit
    CHECK(VirtualDriver::hold_force(0.02, -2.0, 1000.0, 0.01, 1e5) == 0.0);              // moving: none
    CHECK(VirtualDriver::hold_force(0.0, 0.5, 1000.0, 0.01, 1e5) == 0.0);                // launching: none
    CHECK_THROWS_AS(VirtualDriver(DriverGains{-1.0, 0.1, 1.0, true}), std::invalid_argument);
    CHECK_THROWS_AS(VirtualDriver(DriverGains{0.5, 0.1, 0.0, true}), std::invalid_argument);
}

TEST_CASE("coasting with the clutch open matches the closed-form solution") {
    const ConventionalCar car = preset("conventional-ci");
    const ConventionalProblem p(car, constant(100, 31), SimOptions{true, 298.15});
    for (double brake : {0.0, 0.02}) {
        const auto r = simulate_forward(p, coasting(brake));
        const auto& b = car.body;
        const double f0 = (b.rolling_resistance + brake) * b.mass_kg * units::g;  // BPP·1 g·M on top of rolling
        const Coast oracle{b.equivalent_mass(), f0, 0.5 * b.air_density * b.cw_a_m2, 100 / 3.6};
        INFO("brake pedal " << brake);
        REQUIRE(oracle.speed(30) > 0);
        for (int t : {1, 10, 30})
            CHECK(r.history.speed_m_s[static_cast<std::size_t>(t)] == Approx(oracle.speed(t)).epsilon(1e-6));
        CHECK(r.totals.distance_m == Approx(oracle.distance(30)).epsilon(1e-6));
        CHECK(r.brake_energy_j == Approx(brake * units::g * b.mass_kg * oracle.distance(30)).epsilon(1e-6));
    }
}

TEST_CASE("bad options and failing SUNDIALS calls throw, naming the cause") {
    const ConventionalProblem p(preset("conventional-ci"), constant(50, 11));
    ForwardOptions o;
    o.max_step_s = 0;
    CHECK_THROWS_AS(simulate_forward(p, o), std::invalid_argument);
    o = {};
    o.fixed_pedals = Pedals{1.5, 0.0};
    CHECK_THROWS_AS(simulate_forward(p, o), std::invalid_argument);
    o = {};
    o.relative_tolerance = -1;
    try {
        simulate_forward(p, o);
        FAIL("no exception");
    } catch (const std::runtime_error& e) {
        CHECK(std::string(e.what()).find("CVodeSVtolerances") != std::string::npos);
    }
}

TEST_CASE("NEDC cold start: the driver follows within 2 km/h and fuel agrees with the kernel within 1 %") {
    const Cycle nedc = Cycle::load(test::source("cycles/nedc.csv"));
    for (std::string v : {"conventional-ci", "conventional-si"}) {
        const ConventionalProblem p(preset(v), nedc, SimOptions{false, 298.15});
        const auto fast = p.evaluate();
        const auto r = simulate_forward(p);
        const double max_err_kmh = units::m_s_to_kmh(r.max_speed_error_m_s);
        const double fuel_diff = r.totals.fuel_kg / fast.totals.fuel_kg - 1.0;
        MESSAGE(v << " NEDC cold: max |v_target - v| " << max_err_kmh << " km/h, rms "
                  << units::m_s_to_kmh(r.rms_speed_error_m_s) << " km/h; fuel " << r.totals.fuel_kg * 1e3 << " g vs "
                  << fast.totals.fuel_kg * 1e3 << " g (" << 100 * fuel_diff << " %); NOx " << r.totals.nox_kg * 1e6
                  << " mg vs " << fast.totals.nox_kg * 1e6 << " mg; " << r.internal_steps << " CVODE steps");
        INFO(v);
        CHECK(r.history.time_s.size() == static_cast<std::size_t>(p.steps()) + 1);
        CHECK(max_err_kmh <= 2.0);
        CHECK(std::abs(fuel_diff) <= 0.01);
        CHECK(r.totals.distance_m == Approx(nedc.distance()).epsilon(0.001));
        CHECK(std::abs(r.totals.final_engine_temperature_k - fast.totals.final_engine_temperature_k) < 0.1);
        // The kernel takes the overrun gearbox efficiency at the hot motoring torque; cold, the forward
        // car drags harder, so its gearbox loses a little less (about 0.7 K on the CI car).
        CHECK(std::abs(r.totals.final_gearbox_temperature_k - fast.totals.final_gearbox_temperature_k) < 1.0);
        CHECK(r.fuel_chemical_j > r.engine_work_j);
        // Both modes shift identically: the gear of every step is the kernel's.
        const auto gears = p.gears();
        for (int k = 0; k < p.steps(); ++k)
            CHECK(r.history.gear[static_cast<std::size_t>(k)] == gears[static_cast<std::size_t>(k)]);
    }
}

TEST_CASE("pure Eq. 3.11 (no feed-forward) still follows the NEDC within 2 km/h") {
    const ConventionalProblem p(preset("conventional-ci"), Cycle::load(test::source("cycles/nedc.csv")));
    ForwardOptions o;
    o.driver.feed_forward = false;
    const auto r = simulate_forward(p, o);
    const double fuel_diff = r.totals.fuel_kg / p.evaluate().totals.fuel_kg - 1.0;
    MESSAGE("PI only: max |v_target - v| " << units::m_s_to_kmh(r.max_speed_error_m_s) << " km/h, fuel "
                                          << 100 * fuel_diff << " % against the kernel");
    CHECK(units::m_s_to_kmh(r.max_speed_error_m_s) <= 2.0);
    CHECK(std::abs(fuel_diff) <= 0.01);
}

TEST_CASE("standstill: the driver holds the brake, the car launches when the trace does") {
    std::vector<double> v(11, 0.0);                    // 10 s at rest
    for (int k = 1; k <= 5; ++k) v.push_back(k * 1.0);  // then 1 … 5 m/s at 1 m/s²
    const ConventionalProblem p(preset("conventional-si"), Cycle::from_speeds("launch", 1.0, v));
    const auto r = simulate_forward(p);
    for (int k = 1; k < 10; ++k) {
        const auto i = static_cast<std::size_t>(k);
        CHECK(r.history.brake[i] == 1.0);
        CHECK(std::abs(r.history.speed_m_s[i]) < 1e-9);
    }
    CHECK(r.history.engine_mode[10] == static_cast<int>(EngineMode::slip));
    CHECK(r.history.accelerator[10] > 0);
    CHECK(r.history.speed_m_s.back() == Approx(5.0).epsilon(0.01));
    CHECK(r.totals.fuel_kg == Approx(p.evaluate().totals.fuel_kg).epsilon(0.01));
}

namespace {
/// The trace `speeds` [m/s] at 1 s on a constant grade.
Cycle on_grade(const std::vector<double>& speeds, double grade) {
    return Cycle::from_speeds("grade", 1.0, speeds, std::vector<double>(speeds.size(), std::atan(grade)));
}
}  // namespace

TEST_CASE("brake hold: on a 20 % grade the car stands still while the trace does, then launches") {
    std::vector<double> v(21, 0.0);                    // 20 s at rest
    for (int k = 1; k <= 5; ++k) v.push_back(k * 1.0);  // then 1 … 5 m/s at 1 m/s²
    const ConventionalProblem p(preset("conventional-si"), on_grade(v, 0.2));
    const auto r = simulate_forward(p);
    for (int k = 0; k <= 20; ++k) CHECK(std::abs(r.history.speed_m_s[static_cast<std::size_t>(k)]) < 1e-9);
    CHECK(r.history.speed_m_s.back() == Approx(5.0).epsilon(0.01));
    CHECK(r.totals.distance_m == Approx(12.5).epsilon(0.01));
}

TEST_CASE("brake hold: on a 30 % grade a car that cannot follow stops and is held, never rolls back") {
    // UDDS up a 30 % grade: the kernel's gears cannot climb it, the car falls behind and stops.
    const Cycle udds = Cycle::load(test::source("cycles/udds.csv"));
    for (std::string name : {"conventional-ci", "conventional-ci-ss"}) {
        const ConventionalProblem p(preset(name), on_grade(udds.speed, 0.3));
        const auto r = simulate_forward(p);
        INFO(name);
        double slowest = 0;
        for (double s : r.history.speed_m_s) slowest = std::min(slowest, s);
        MESSAGE(name << " up 30 %: " << r.totals.distance_m << " m of " << udds.distance() << " m, slowest "
                     << slowest << " m/s, friction brakes " << r.brake_energy_j << " J");
        CHECK(slowest > -1e-6);  // rolling back down the grade was −22 km over the cycle
        CHECK(r.totals.distance_m > 0.5 * udds.distance());
        CHECK(r.totals.distance_m < udds.distance());
        // The hold's band (below 1 cm/s) is the only place brakes may push forward: a few J at most.
        CHECK(r.brake_energy_j > -10.0);
    }
}

TEST_CASE("the engine's and gearbox's thermal rates are the derivatives of the kernels' exact steps") {
    // The forward mode integrates Engine::temperature_rate and Gearbox::temperature_rate; the kernels
    // step next_temperature, the exact solution of the same balances over dt.
    const ConventionalCar car = preset("conventional-ci");
    const double ambient = 290.0, dt = 1e-4;
    const auto& e = car.engine;
    for (double theta : {300.0, 340.0}) {
        INFO("engine at " << theta << " K");
        const double rate = e.temperature_rate(theta, 40e3, 12e3, ambient);
        CHECK(rate == Approx((e.next_temperature(theta, 40e3, 12e3, ambient, dt) - theta) / dt).epsilon(1e-4));
    }
    const double hot = e.warmup.warm_temperature_k + 1.0;  // the thermostat is open: no further rise
    CHECK(e.temperature_rate(hot, 80e3, 10e3, ambient) == 0.0);
    CHECK(e.temperature_rate(hot, 0.0, 0.0, ambient) < 0.0);
    const auto& g = car.gearbox;
    for (double v : {0.0, 25.0}) {
        INFO("gearbox at " << v << " m/s");
        const double rate = g.temperature_rate(310.0, 350.0, 800.0, v, ambient);
        CHECK(rate == Approx((g.next_temperature(310.0, 350.0, 800.0, v, ambient, dt) - 310.0) / dt).epsilon(1e-4));
    }
}


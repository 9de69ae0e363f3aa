// Series hybrid OOP cube (SPEC §3, thesis Eq. 3.13–3.14, Tab. 4.2, Fig. 4.24).
#include <doctest/doctest.h>
#include <omp.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "hev/errors.hpp"
#include "hev/powertrains/oop.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;
using units::rpm_to_rad_s;
using units::rad_s_to_rpm;

namespace {
// The synthetic pair (cpp/tests/data/oop_*.json):
//   engine  fuel = (T + 20)·ω/(0.4·Q_HV): brake efficiency 0.4·T/(T + 20) rises with T, so the
//           fuel optimum is full load (150 N·m); NOx = rpm/1000·g(T), T/g(T) peaks at 100 N·m;
//           I_ICE = 0.2, cold friction 10 N·m at 298.15 K, idle 800 rpm.
//   generator ε = 0.9 everywhere, I_EM2 = 0.05; generating limit 200 N·m to 3000 rpm, then
//           linear to 100 N·m at 4000 rpm (150 N·m at 3500 rpm).
const Engine& test_engine() {
    static const Engine e = Engine::load(test::data("oop_engine.json"));
    return e;
}
const Machine& test_generator() {
    static const Machine m = Machine::load(test::data("oop_generator.json"));
    return m;
}
const Engine& ci_engine() {
    static const Engine e = Engine::load(test::source("maps/engine_ci_1p7l.json"));
    return e;
}
const Engine& si_engine() {
    static const Engine e = Engine::load(test::source("maps/engine_si_1p8l.json"));
    return e;
}
const Machine& em2() {
    static const Machine m = Machine::load(test::source("maps/machine_pm_100kw.json"));
    return m;
}

constexpr double kInertia = 0.25;  // I_ICE + I_EM2 of the synthetic pair
constexpr double kWarm = 363.15, kCold = 298.15;

std::string describe(const OopPoint& p, bool nox) {
    return std::to_string(rad_s_to_rpm(p.speed)) + " rpm, P_ICE " + std::to_string(p.engine_power / 1e3) +
           " kW, P_EM2,el " + std::to_string(p.electric_power / 1e3) + " kW, T " + std::to_string(p.torque) +
           " N·m, " + (nox ? "NOx-equivalent " : "") + "efficiency: engine " + std::to_string(p.engine_efficiency) +
           ", generator " + std::to_string(p.generator_efficiency) + ", system " + std::to_string(p.system_efficiency);
}

void check_throws(const OopOptions& o, const std::string& field, const Engine& e = test_engine()) {
    try {
        (void)OopCube::generate(e, test_generator(), o);
        FAIL("no error for " << field);
    } catch (const InputError& err) {
        const std::string msg = err.what();
        CHECK_MESSAGE(msg.find("OopOptions: " + field + ":") != std::string::npos, msg);
    }
}
}  // namespace

TEST_CASE("Willans engine and constant-efficiency generator: the fuel OOP is full load") {
    const auto cube = OopCube::generate(test_engine(), test_generator());
    CHECK(cube.inertia() == Approx(kInertia));
    CHECK(cube.speed_axis().uniform());
    CHECK(cube.acceleration_axis().uniform());
    CHECK(cube.temperature_axis().uniform());
    CHECK(cube.speed_axis().front() == Approx(rpm_to_rad_s(800)));
    CHECK(cube.speed_axis().back() == Approx(rpm_to_rad_s(4000)));
    CHECK(cube.temperature_axis().back() == Approx(kWarm));
    CHECK(cube.blend_speed() == Approx(rpm_to_rad_s(1500)));  // CI, fuel target
    for (double rpm : {1500.0, 2000.0, 2500.0, 3000.0}) {
        const double w = rpm_to_rad_s(rpm);
        for (double theta : {kCold, 330.0, kWarm}) {
            CAPTURE(rpm);
            CAPTURE(theta);
            CHECK(cube.torque(w, 0, theta) == Approx(150).epsilon(1e-6));
            CHECK(cube.engine_power(w, 0, theta) == Approx(150 * w).epsilon(1e-6));
            CHECK(cube.electric_power(w, 0, theta) == Approx(0.9 * 150 * w).epsilon(1e-6));
            const double dt_fr = 10 * (kWarm - theta) / (kWarm - kCold);
            CHECK(cube.fuel_rate(w, 0, theta) == Approx((150 + 20 + dt_fr) * w / (0.4 * 42.5e6)).epsilon(1e-6));
        }
    }
    // The hot line: system efficiency 0.9·0.4·150/170 above the blend speed.
    const auto p = cube.point(rpm_to_rad_s(2500), 0, kWarm);
    CHECK(p.engine_efficiency == Approx(0.4 * 150 / 170).epsilon(1e-6));
    CHECK(p.generator_efficiency == Approx(0.9).epsilon(1e-9));
    CHECK(p.system_efficiency == Approx(0.9 * 0.4 * 150 / 170).epsilon(1e-6));
    CHECK(cube.best_point().system_efficiency == Approx(0.9 * 0.4 * 150 / 170).epsilon(1e-6));
    CHECK(cube.best_point().speed >= cube.blend_speed() - 1e-9);

    // The generator's limit binds above 3500 rpm: 100 N·m at 4000 rpm.
    const double w4 = rpm_to_rad_s(4000);
    CHECK(cube.torque(w4, 0, kWarm) == Approx(100).epsilon(1e-6));
    CHECK(cube.torque(rpm_to_rad_s(3750), 0, kWarm) == Approx(125).epsilon(1e-6));
}

TEST_CASE("NOx target on the synthetic engine: the OOP is at the T/g(T) peak, 100 N·m") {
    OopOptions o;
    o.target = OopTarget::nox;
    const auto cube = OopCube::generate(test_engine(), test_generator(), o);
    CHECK(cube.blend_speed() == Approx(rpm_to_rad_s(1100)));  // CI, NOx target
    for (double rpm : {1500.0, 2500.0, 3000.0}) {
        const double w = rpm_to_rad_s(rpm);
        CAPTURE(rpm);
        CHECK(cube.torque(w, 0, kWarm) == Approx(100).epsilon(1e-5));
        CHECK(cube.torque(w, o.max_acceleration, kWarm) == Approx(100).epsilon(1e-5));
        CHECK(cube.nox_rate(w, 0, kWarm) == Approx(rpm / 1000 * 2.0 * 1e-6).epsilon(1e-5));
    }
    // NOx-equivalent efficiency with Q_NOx = 220 MJ/kg.
    const double w = rpm_to_rad_s(2500);
    const auto p = cube.point(w, 0, kWarm);
    CHECK(p.system_efficiency == Approx(0.9 * 100 * w / (2.5 * 2.0 * 1e-6 * 220e6)).epsilon(1e-5));
}

TEST_CASE("linear transition: below the blend speed the power follows the line from idle") {
    OopOptions o;
    o.blend_speed = rpm_to_rad_s(2000);
    const auto cube = OopCube::generate(test_engine(), test_generator(), o);
    const double wi = rpm_to_rad_s(800), wb = rpm_to_rad_s(2000);
    const double p_blend = 150 * wb;  // full load at the blend speed
    for (double rpm : {800.0, 1000.0, 1400.0, 1750.0, 1950.0}) {
        const double w = rpm_to_rad_s(rpm);
        for (double dw : {-o.max_acceleration, 0.0, o.max_acceleration}) {
            CAPTURE(rpm);
            CAPTURE(dw);
            const double line = p_blend * (w - wi) / (wb - wi);
            CHECK(cube.engine_power(w, dw, kWarm) == Approx(line).epsilon(1e-6));
            CHECK(cube.engine_power(w, dw, kWarm) < 150 * w + 1e-9);  // below the unlimited OOP
            // Near idle an accelerating shaft takes more than the engine gives: EM2 motors (Eq. 3.1).
            const double shaft = line - kInertia * w * dw;
            CHECK(cube.electric_power(w, dw, kWarm) == Approx(shaft >= 0 ? 0.9 * shaft : shaft / 0.9).epsilon(1e-6));
        }
    }
    // At idle the engine gives no power; at and above the blend speed the OOP is back.
    CHECK(cube.engine_power(wi, 0, kWarm) == Approx(0.0));
    CHECK(cube.engine_power(wb, 0, kWarm) == Approx(p_blend).epsilon(1e-6));
    CHECK(cube.engine_power(rpm_to_rad_s(2500), 0, kWarm) == Approx(150 * rpm_to_rad_s(2500)).epsilon(1e-6));
    // Without the transition the OOP reaches down to idle.
    o.linear_transition = false;
    const auto flat = OopCube::generate(test_engine(), test_generator(), o);
    CHECK(flat.engine_power(rpm_to_rad_s(1000), 0, kWarm) == Approx(150 * rpm_to_rad_s(1000)).epsilon(1e-6));
}

TEST_CASE("inertia term: accelerating costs ε·(I_ICE + I_EM2)·ω·dω/dt of electric power (Eq. 3.13)") {
    const auto cube = OopCube::generate(test_engine(), test_generator());
    const auto& acc = cube.acceleration_axis();
    CHECK(acc.size() == 7);
    CHECK(acc[3] == 0.0);
    const double w = rpm_to_rad_s(2500);
    const double a = acc.back();
    CHECK(a == Approx(rpm_to_rad_s(300)));
    for (double dw : {-a, acc[4], a}) {
        CAPTURE(dw);
        CHECK(cube.engine_power(w, dw, kWarm) == Approx(cube.engine_power(w, 0, kWarm)).epsilon(1e-9));
        CHECK(cube.electric_power(w, 0, kWarm) - cube.electric_power(w, dw, kWarm) ==
              Approx(0.9 * kInertia * w * dw).epsilon(1e-6));
        CHECK(cube.point(w, dw, kWarm).generator_efficiency == Approx(0.9).epsilon(1e-9));
    }
    // Where the generating limit binds (4000 rpm, 100 N·m) the transient OOP shifts with dω/dt:
    // the generator torque T − I·dω/dt stays at its limit.
    const double w4 = rpm_to_rad_s(4000);
    CHECK(cube.torque(w4, a, kWarm) == Approx(100 + kInertia * a).epsilon(1e-6));
    CHECK(cube.torque(w4, -a, kWarm) == Approx(100 - kInertia * a).epsilon(1e-6));
    CHECK(cube.electric_power(w4, a, kWarm) == Approx(0.9 * 100 * w4).epsilon(1e-6));
    // A stationary choice (made at dω/dt = 0) keeps the torque when accelerating and is cut to
    // the generator's limit when decelerating.
    const auto stat = OopCube::generate(test_engine(), test_generator(), oop_variant(OopVariant::system_stationary));
    CHECK(stat.torque(w4, a, kWarm) == Approx(100).epsilon(1e-6));
    CHECK(stat.torque(w4, -a, kWarm) == Approx(100 - kInertia * a).epsilon(1e-6));
    CHECK(stat.electric_power(w4, a, kWarm) == Approx(0.9 * (100 - kInertia * a) * w4).epsilon(1e-6));
}

TEST_CASE("shipped CI engine + 100 kW generator: best system and NOx points (thesis Fig. 4.24)") {
    const auto t0 = std::chrono::steady_clock::now();
    const auto fuel = OopCube::generate(ci_engine(), em2());
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    OopOptions o;
    o.target = OopTarget::nox;
    const auto nox = OopCube::generate(ci_engine(), em2(), o);
    const auto& bf = fuel.best_point();
    const auto& bn = nox.best_point();
    MESSAGE("CI fuel cube " << fuel.speed_axis().size() << "×" << fuel.acceleration_axis().size() << "×"
                            << fuel.temperature_axis().size() << " generated in " << seconds << " s ("
                            << omp_get_max_threads() << " threads)");
    MESSAGE("CI best system point (thesis ≈ 2050 rpm, 36.1 kW, 34.8 %): " << describe(bf, false));
    MESSAGE("CI best NOx point (thesis ≈ 1100 rpm, 6.8 kW): " << describe(bn, true));

    CHECK(bf.system_efficiency > 0.30);
    CHECK(bf.system_efficiency < 0.40);
    CHECK(bf.engine_efficiency > bf.system_efficiency);
    CHECK(bf.engine_efficiency < 0.40);
    CHECK(bf.generator_efficiency > 0.80);
    CHECK(bf.generator_efficiency < 0.95);
    CHECK(rad_s_to_rpm(bf.speed) > 1500);
    CHECK(rad_s_to_rpm(bf.speed) < 3500);
    CHECK(bf.engine_power > 15e3);
    CHECK(bf.engine_power < 70e3);
    CHECK(bn.speed < bf.speed);
    CHECK(rad_s_to_rpm(bn.speed) >= 1000);
    CHECK(rad_s_to_rpm(bn.speed) < 1600);
    CHECK(bn.engine_power > 2e3);
    CHECK(bn.engine_power < 20e3);
    const double w15 = rpm_to_rad_s(1500);
    CHECK(nox.engine_power(w15, 0, kWarm) < fuel.engine_power(w15, 0, kWarm));
    // Along the line the generator stays in the thesis' 80–92 % band above 1200 rpm.
    for (const auto& p : fuel.line())
        if (rad_s_to_rpm(p.speed) >= 1200) {
            CAPTURE(rad_s_to_rpm(p.speed));
            CHECK(p.generator_efficiency > 0.78);
            CHECK(p.generator_efficiency < 0.93);
        }
    // A cold engine is less efficient at the same speed.
    const double w = bf.speed;
    CHECK(fuel.point(w, 0, kCold).system_efficiency < bf.system_efficiency);
    CHECK(seconds < 5.0);
}

TEST_CASE("shipped SI engine + 100 kW generator: best system point") {
    const auto fuel = OopCube::generate(si_engine(), em2());
    CHECK(fuel.blend_speed() == Approx(rpm_to_rad_s(1700)));
    const auto& b = fuel.best_point();
    MESSAGE("SI best system point: " << describe(b, false));
    CHECK(b.system_efficiency > 0.22);
    CHECK(b.system_efficiency < 0.32);
    CHECK(b.speed >= fuel.blend_speed() - 1e-9);
    // The SI map carries no NOx: the NOx target is refused.
    OopOptions o;
    o.target = OopTarget::nox;
    check_throws(o, "target", si_engine());
}

TEST_CASE("the five Tab. 4.2 variants generate and the full method beats the simplified ones") {
    OopCube cubes[5];
    for (int v = 1; v <= 5; ++v) cubes[v - 1] = OopCube::generate(ci_engine(), em2(), oop_variant(static_cast<OopVariant>(v)));
    const auto& engine_hot = cubes[0];
    const auto& system_hot = cubes[2];
    const auto& system_stat = cubes[3];
    const auto& full = cubes[4];
    CHECK(full.options().system);
    CHECK(full.options().warmup);
    CHECK(full.options().transient);
    CHECK_FALSE(engine_hot.options().system);
    CHECK_FALSE(engine_hot.options().warmup);
    CHECK_FALSE(engine_hot.options().transient);
    for (int v = 0; v < 5; ++v) MESSAGE("Tab. 4.2 case " << v + 1 << ": " << describe(cubes[v].best_point(), false));

    // Best system efficiency (through the generator for all of them).
    for (int v = 0; v < 4; ++v) CHECK(full.best_point().system_efficiency >= cubes[v].best_point().system_efficiency - 1e-12);

    // Node by node above the blend speed, the variant that optimizes the true objective there
    // does at least as well as the one that does not (same feasible torques).
    auto ratio = [](const OopCube& c, double w, double dw, double th) {
        return c.electric_power(w, dw, th) / c.fuel_rate(w, dw, th);
    };
    const auto& ws = full.speed_axis();
    const auto& as = full.acceleration_axis();
    const auto& ts = full.temperature_axis();
    int n = 0;
    for (int i = 0; i < ws.size(); ++i) {
        if (ws[i] < full.blend_speed()) continue;
        for (int j = 0; j < as.size(); ++j)
            for (int k = 0; k < ts.size(); ++k) {
                const double w = ws[i], dw = as[j], th = ts[k];
                const double r = ratio(full, w, dw, th) * (1 + 1e-9);
                CHECK(r >= ratio(system_stat, w, dw, th));
                CHECK(r >= ratio(system_hot, w, dw, th));
                CHECK(r >= ratio(engine_hot, w, dw, th));
                ++n;
            }
    }
    CHECK(n > 100);
}

TEST_CASE("the cube does not depend on the thread count") {
    const int threads = omp_get_max_threads();
    omp_set_num_threads(1);
    const auto one = OopCube::generate(ci_engine(), em2());
    omp_set_num_threads(std::max(threads, 3));
    const auto many = OopCube::generate(ci_engine(), em2());
    omp_set_num_threads(threads);
    const auto& ws = one.speed_axis();
    const auto& as = one.acceleration_axis();
    const auto& ts = one.temperature_axis();
    bool same = true;
    for (int i = 0; i < ws.size(); ++i)
        for (int j = 0; j < as.size(); ++j)
            for (int k = 0; k < ts.size(); ++k) {
                const auto a = one.point(ws[i], as[j], ts[k]), b = many.point(ws[i], as[j], ts[k]);
                same = same && a.torque == b.torque && a.electric_power == b.electric_power && a.fuel_rate == b.fuel_rate;
            }
    CHECK(same);
}

TEST_CASE("bad options throw InputError naming the option") {
    const double idle = test_engine().idle_speed;
    OopOptions o;
    o.min_speed = idle - 1;
    check_throws(o, "min_speed");
    o = {};
    o.max_speed = rpm_to_rad_s(4500);  // beyond the engine's 4000 rpm
    check_throws(o, "max_speed");
    o = {};
    o.max_speed = idle;
    check_throws(o, "max_speed");
    o = {};
    o.speed_step = 0;
    check_throws(o, "speed_step");
    o = {};
    o.acceleration_points = 6;
    check_throws(o, "acceleration_points");
    o = {};
    o.acceleration_points = 1;
    check_throws(o, "acceleration_points");
    o = {};
    o.max_acceleration = -1;
    check_throws(o, "max_acceleration");
    o = {};
    o.max_acceleration = 1e4;  // decelerating this hard leaves no torque under the generator's limit
    check_throws(o, "max_acceleration");
    o = {};
    o.cold_temperature = 400;
    check_throws(o, "cold_temperature");
    o = {};
    o.temperature_points = 1;
    check_throws(o, "temperature_points");
    o = {};
    o.torque_step = 0;
    check_throws(o, "torque_step");
    o = {};
    o.torque_step = std::nan("");
    check_throws(o, "torque_step");
    o = {};
    o.min_torque = 0;
    check_throws(o, "min_torque");
    o = {};
    o.min_torque = 500;
    check_throws(o, "min_torque");
    o = {};
    o.blend_speed = idle;
    check_throws(o, "blend_speed");
    o = {};
    o.blend_speed = rpm_to_rad_s(5000);
    check_throws(o, "blend_speed");
    o.linear_transition = false;  // the blend speed is unused then
    CHECK_NOTHROW((void)OopCube::generate(test_engine(), test_generator(), o));
    o = {};
    o.nox_heating_value = 0;
    check_throws(o, "nox_heating_value");
    CHECK_THROWS_AS((void)oop_variant(static_cast<OopVariant>(6)), InputError);
}

TEST_CASE("cached: equal content gives the one cube, whatever the objects' addresses") {
    OopOptions coarse;
    coarse.speed_step = rpm_to_rad_s(200);
    const auto a = OopCube::cached(test_engine(), test_generator(), coarse);
    const Engine engine_copy = test_engine();
    const Machine generator_copy = test_generator();
    CHECK(OopCube::cached(engine_copy, generator_copy, coarse) == a);
    const auto generated = OopCube::generate(test_engine(), test_generator(), coarse);
    REQUIRE(a->line().size() == generated.line().size());
    for (std::size_t i = 0; i < generated.line().size(); ++i) CHECK(a->line()[i].torque == generated.line()[i].torque);
}

TEST_CASE("cached: a table rebuilt with its values finds the cube, one with a changed value another") {
    OopOptions coarse;
    coarse.speed_step = rpm_to_rad_s(200);
    const auto base = OopCube::cached(test_engine(), test_generator(), coarse);
    auto fuel_map = [](std::vector<double> values) {
        const Table2D& f = test_engine().fuel;
        return Table2D(Axis(f.x().points()), Axis(f.y().points()), std::move(values));
    };
    Engine rebuilt = test_engine();
    rebuilt.fuel = fuel_map(test_engine().fuel.values());  // storage of its own, equal values
    REQUIRE(rebuilt.fuel.data() != test_engine().fuel.data());
    for (int i = 0; i < 2; ++i) CHECK(OopCube::cached(rebuilt, test_generator(), coarse) == base);
    CHECK(OopCube::cached(test_engine(), test_generator(), coarse) == base);
    std::vector<double> values = test_engine().fuel.values();
    values[values.size() / 2] *= 1.01;
    Engine changed = test_engine();
    changed.fuel = fuel_map(values);
    const auto other = OopCube::cached(changed, test_generator(), coarse);
    CHECK(other != base);
    CHECK(OopCube::cached(changed, test_generator(), coarse) == other);
}

TEST_CASE("cached: an engine, generator or option that differs in one value gives another cube") {
    OopOptions coarse;
    coarse.speed_step = rpm_to_rad_s(200);
    const auto base = OopCube::cached(test_engine(), test_generator(), coarse);
    Engine heavier = test_engine();
    heavier.inertia += 0.01;
    const auto other_engine = OopCube::cached(heavier, test_generator(), coarse);
    CHECK(other_engine != base);
    CHECK(other_engine->inertia() == doctest::Approx(base->inertia() + 0.01));
    Machine generator = test_generator();
    generator.inertia += 0.01;
    CHECK(OopCube::cached(test_engine(), generator, coarse) != base);
    OopOptions nox = coarse;
    nox.target = OopTarget::nox;
    CHECK(OopCube::cached(test_engine(), test_generator(), nox) != base);
    CHECK(OopCube::cached(test_engine(), test_generator(), coarse) == base);
}

TEST_CASE("cached: bad options throw every time, and threads asking at once share one cube") {
    OopOptions bad;
    bad.speed_step = 0;
    for (int i = 0; i < 2; ++i) CHECK_THROWS_AS((void)OopCube::cached(test_engine(), test_generator(), bad), InputError);
    OopOptions o;
    o.speed_step = rpm_to_rad_s(250);
    std::vector<std::shared_ptr<const OopCube>> got(4);
    std::vector<std::thread> threads;
    for (auto& g : got) threads.emplace_back([&g, &o] { g = OopCube::cached(test_engine(), test_generator(), o); });
    for (auto& t : threads) t.join();
    for (const auto& g : got) CHECK(g == got.front());
}

TEST_CASE("cached: at most cache_capacity cubes, the least recently used dropped first") {
    auto options = [](std::size_t i) {
        OopOptions o;
        o.speed_step = rpm_to_rad_s(400);
        o.torque_step = 1.0 + 0.01 * static_cast<double>(i);  // one distinct cube per i
        return o;
    };
    const auto first = OopCube::cached(test_engine(), test_generator(), options(0));
    const auto second = OopCube::cached(test_engine(), test_generator(), options(1));
    for (std::size_t i = 2; i <= OopCube::cache_capacity; ++i) {
        (void)OopCube::cached(test_engine(), test_generator(), options(i));
        (void)OopCube::cached(test_engine(), test_generator(), options(0));  // keeps the first in use
    }
    CHECK(OopCube::cached(test_engine(), test_generator(), options(0)) == first);
    CHECK(OopCube::cached(test_engine(), test_generator(), options(1)) != second);
}

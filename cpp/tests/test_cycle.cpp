// Cycle files: shipped cycles load, bad files are rejected naming file, line and rule; achieved
// cycles (SPEC §6.5) are reproducible, stay close to their reference and can be followed.
#include <doctest/doctest.h>

#include "hev/io/vehicle.hpp"
#include "hev/cycle.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/units.hpp"
#include <algorithm>
#include <cmath>
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

TEST_CASE("NEDC: samples, duration, distance") {
    const auto c = Cycle::load(test::source("cycles/nedc.csv"));
    CHECK(c.samples() == 1181);
    CHECK(c.dt == 1.0);
    CHECK(c.duration() == Approx(1180));
    CHECK(c.distance() == Approx(11013).epsilon(2e-4));
    // Step quantities: mean speed and backward difference (SPEC §1). NEDC: 0 → 15 km/h in 11–15 s.
    CHECK(c.step_speed(12) == Approx(units::kmh_to_m_s(0.5 * (3.75 + 7.5))));
    CHECK(c.step_acceleration(12) == Approx(units::kmh_to_m_s(3.75)));
}

TEST_CASE("optional grade and gear columns") {
    const auto p = test::write_file("graded.csv", "time_s,speed_kmh,grade_pct,gear\n0,0,0,1\n1,3.6,5,1\n2,7.2,5,2\n");
    const auto c = Cycle::load(p);
    CHECK(c.grade[1] == Approx(std::atan(0.05)));
    CHECK(c.gear[2] == 2);
}

TEST_CASE("bad cycle files name the file, the line and the rule") {
    auto fails = [](const std::string& name, const std::string& text, const std::string& rule) {
        const auto p = test::write_file(name, text);
        CHECK_THROWS_WITH_AS(Cycle::load(p), doctest::Contains(rule.c_str()), InputError);
        try {
            Cycle::load(p);
        } catch (const InputError& e) {
            CHECK(std::string(e.what()).find(p.string()) == 0);
        }
    };
    fails("neg.csv", "time_s,speed_kmh\n0,0\n1,-2\n", "line 3, speed_kmh: must be >= 0");
    fails("nonuni.csv", "time_s,speed_kmh\n0,0\n1,1\n3,2\n", "line 4, time_s: the time step must be uniform");
    fails("back.csv", "time_s,speed_kmh\n0,0\n1,1\n1,2\n", "line 4, time_s: must increase");
    fails("nan.csv", "time_s,speed_kmh\n0,0\n1,nan\n", "line 3, speed_kmh: must be finite");
    fails("text.csv", "time_s,speed_kmh\n0,0\n1,fast\n", "is not a number");
    fails("col.csv", "time_s,speed_mph\n0,0\n", "unknown column");
    fails("ragged.csv", "time_s,speed_kmh\n0,0\n1\n", "line 3: has 1 fields");
    fails("jump.csv", "time_s,speed_kmh\n0,0\n1,100\n", "faster than a car can follow");
    fails("short.csv", "time_s,speed_kmh\n0,0\n", "at least two samples");
    fails("grade.csv", "time_s,speed_kmh,grade_pct\n0,0,0\n1,1,45\n", "within ±30 %");
    CHECK_THROWS_WITH_AS(Cycle::load(test::temp_dir() / "missing.csv"), doctest::Contains("cannot be opened"),
                         InputError);
}

TEST_CASE("spreadsheet exports: a byte-order mark, ';' as separator, a decimal comma") {
    const auto bom = Cycle::load(test::write_file("cyc_bom.csv", "\xEF\xBB\xBFtime_s,speed_kmh\n0,0\n1,3.6\n"));
    CHECK(bom.speed[1] == Approx(1.0));
    const auto semi = Cycle::load(test::write_file("cyc_semi.csv", "time_s;speed_kmh;grade_pct\r\n0;0;0\r\n0,5;1,8;2,5\r\n"));
    CHECK(semi.dt == Approx(0.5));
    CHECK(semi.speed[1] == Approx(0.5));
    CHECK(semi.grade[1] == Approx(std::atan(0.025)));
    const auto amb = test::write_file("cyc_amb.csv", "time_s;speed_kmh\n0;0\n1;1.234,5\n");
    CHECK_THROWS_WITH_AS(Cycle::load(amb), doctest::Contains((amb.string() + ": line 3, speed_kmh: is ambiguous").c_str()),
                         InputError);
    const auto mixed = test::write_file("cyc_mixed.csv", "time_s;speed_kmh,gear\n0;0\n");
    CHECK_THROWS_WITH_AS(Cycle::load(mixed), doctest::Contains("mixes , and ;"), InputError);
}

TEST_CASE("cycle ranges: time step, speed, gear; a directory and bytes that are not UTF-8") {
    auto fails = [](const std::string& name, const std::string& text, const std::string& rule) {
        const auto p = test::write_file(name, text);
        CHECK_THROWS_WITH_AS(Cycle::load(p), doctest::Contains((p.string() + ": " + rule).c_str()), InputError);
    };
    fails("cyc_dt.csv", "time_s,speed_kmh\n0,0\n1000000,0\n", "line 3, time_s: the time step must be in [0.001, 10] s");
    fails("cyc_fast.csv", "time_s,speed_kmh\n0,600\n1,600\n", "line 2, speed_kmh: must be <= 500");
    fails("cyc_gear.csv", "time_s,speed_kmh,gear\n0,0,0\n1,1,31\n", "line 3, gear: must be a whole number in [0, 30]");
    fails("cyc_utf8.csv", "time_s,speed_kmh\n0,0\n1,\xFF\n", "line 3, byte 3: is not valid UTF-8 (byte \\xFF)");
    fails("cyc_still.csv", "time_s,speed_kmh\n0,0\n1,0\n2,0\n", "speed_kmh: is 0 throughout: a cycle must move");
    fails("cyc_long.csv", "time_s,speed_kmh\n0,0\n1," + std::string(5000, 'z') + "\n",
          "line 3, speed_kmh: is not a number (\"" + std::string(40, 'z') + "...\")");
    const auto dir = test::temp_dir() / "cyc_dir.csv";
    std::filesystem::create_directories(dir);
    CHECK_THROWS_WITH_AS(Cycle::load(dir), doctest::Contains("is a directory, not a file"), InputError);
    CHECK_THROWS_WITH_AS(Cycle::from_speeds("a", 1e6, {0, 1}), doctest::Contains("a: dt: must be in [0.001, 10] s"),
                         InputError);
}

TEST_CASE("a gear the gearbox does not have is an error naming the cycle file, the line and the gear count") {
    const auto p = test::write_file("cyc_gear99.csv", "time_s,speed_kmh,gear\n0,0,0\n1,3.6,1\n2,7.2,7\n");
    const auto c = Cycle::load(p);
    CHECK_NOTHROW(check_gears(c, 7));
    CHECK_THROWS_WITH_AS(check_gears(c, 6), (p.string() + ": line 4, gear: names gear 7, the gearbox has 6 gears").c_str(),
                         InputError);
    const auto car = io::load_conventional_car(test::source("maps/vehicles/conventional-ci.json"));
    CHECK_THROWS_WITH_AS(ConventionalProblem(car, c), doctest::Contains("the gearbox has 6 gears"), InputError);
}

namespace {
/// Maximal runs of zero speed at least `min_samples` long.
int stops(const Cycle& c, int min_samples) {
    int n = 0, run = 0;
    for (int k = 0; k <= c.samples(); ++k) {
        if (k < c.samples() && c.speed[static_cast<std::size_t>(k)] == 0) {
            ++run;
            continue;
        }
        n += run >= min_samples;
        run = 0;
    }
    return n;
}

double steepest(const Cycle& c) {
    double a = 0;
    for (int k = 0; k < c.steps(); ++k) a = std::max(a, std::abs(c.step_acceleration(k)));
    return a;
}
}  // namespace

TEST_CASE("achieved cycle: deterministic, close to the reference, a followable trace") {
    const auto ref = Cycle::load(test::source("cycles/nedc.csv"));
    const auto a = achieved_cycle(ref);
    CHECK(a.name == "nedc-achieved-1");
    CHECK(a.dt == ref.dt);
    CHECK(a.speed == achieved_cycle(ref).speed);
    AchievedCycleOptions other;
    other.seed = 2;
    CHECK(achieved_cycle(ref, other).speed != a.speed);
    CHECK(a.gear.empty());
    CHECK(a.distance() == Approx(ref.distance()).epsilon(0.15));
    CHECK(std::abs(a.duration() - ref.duration()) <= 0.15 * ref.duration());
    CHECK(a.speed.front() == 0);
    CHECK(a.speed.back() == 0);
    CHECK(steepest(a) <= max_cycle_acceleration);
    // Every reference stop (NEDC: 14, the first and last included, none shorter than 3 s) stays
    // a stretch of exactly zero speed, and the noise stops the car nowhere else.
    CHECK(stops(ref, 1) == 14);
    CHECK(stops(ref, 3) == 14);
    CHECK(stops(a, 1) == 14);
    CHECK(stops(achieved_cycle(ref, other), 1) == 14);
}

TEST_CASE("achieved cycle: without warp and noise it is the reference, with them grade follows") {
    const auto ref = Cycle::from_speeds("hill", 1.0, {0, 2, 4, 4, 4, 2, 0}, {0, 0.01, 0.02, 0.03, 0.02, 0.01, 0});
    AchievedCycleOptions none;
    none.time_warp = 0;
    none.speed_noise_kmh = 0;
    const auto same = achieved_cycle(ref, none);
    CHECK(same.speed == ref.speed);
    CHECK(same.grade == ref.grade);
    const auto warped = achieved_cycle(ref, {7, 0.3, 4, 0, 5});
    CHECK(*std::max_element(warped.grade.begin(), warped.grade.end()) == Approx(0.03).epsilon(0.2));
    CHECK(warped.speed != ref.speed);
    // Steps steeper than a car can follow come out limited, not rejected.
    const auto steep = achieved_cycle(Cycle::from_speeds("steep", 1.0, {0, 9.9, 9.9, 0}), {3, 0.4, 2, 5, 1});
    CHECK(steepest(steep) <= max_cycle_acceleration);
    CHECK(steepest(steep) > 0.95 * max_cycle_acceleration);
}

TEST_CASE("achieved cycle: bad options name the field and the rule") {
    const auto ref = Cycle::from_speeds("r", 1.0, {0, 1, 0});
    auto fails = [&](AchievedCycleOptions o, const char* rule) {
        CHECK_THROWS_WITH_AS(achieved_cycle(ref, o), doctest::Contains(rule), InputError);
    };
    fails({1, -0.1, 120, 1.5, 5}, "achieved_cycle: time_warp: must be within [0, 0.5)");
    fails({1, 0.5, 120, 1.5, 5}, "achieved_cycle: time_warp: must be within [0, 0.5)");
    fails({1, 0.08, 0, 1.5, 5}, "achieved_cycle: warp_period_s: must be finite and > 0");
    fails({1, 0.08, 120, -1, 5}, "achieved_cycle: speed_noise_kmh: must be finite and >= 0");
    fails({1, 0.08, 120, 1.5, 0}, "achieved_cycle: noise_period_s: must be finite and > 0");
    fails({1, 0.08, 120, std::nan(""), 5}, "speed_noise_kmh");
}

// Cycle files: shipped cycles load, bad files are rejected naming file, line and rule.
#include <doctest/doctest.h>

#include "hev/cycle.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"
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

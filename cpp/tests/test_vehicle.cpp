// Road load, Eq. 3.10, by hand.
#include <doctest/doctest.h>

#include <cmath>

#include "hev/components/vehicle.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

TEST_CASE("road load terms by hand") {
    Body b;
    b.mass_kg = 1500;
    b.cw_a_m2 = 0.65;
    b.rolling_resistance = 0.009;
    b.air_density = 1.2;
    b.wheel_inertia_mass = 40;
    const auto f = b.road_load(20.0, 0.5, 0.0);
    CHECK(f.rolling == Approx(0.009 * 1500 * 9.80665));
    CHECK(f.aero == Approx(0.5 * 1.2 * 0.65 * 400));
    CHECK(f.grade == 0.0);
    CHECK(f.inertia == Approx(1540 * 0.5));
    // 5 % grade.
    const double alpha = std::atan(0.05);
    const auto g = b.road_load(20.0, 0.0, alpha);
    CHECK(g.grade == Approx(1500 * 9.80665 * std::sin(alpha)));
    CHECK(g.rolling == Approx(0.009 * 1500 * 9.80665 * std::cos(alpha)));
    // Standing still: no rolling resistance.
    CHECK(b.road_load(0.0, 0.0, 0.0).rolling == 0.0);
}

TEST_CASE("wheel file") {
    const auto w = Wheel::load(test::data("wheel_test.json"));
    CHECK(w.dynamic_radius == Approx(0.3));
    CHECK(w.tyre == "205/55 R16");
}

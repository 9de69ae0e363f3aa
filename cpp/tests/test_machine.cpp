// Electric machine: Eq. 3.1/3.2 both quadrants, limits, rated power.
#include <doctest/doctest.h>

#include "hev/components/machine.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

TEST_CASE("motoring divides and generating multiplies by the efficiency") {
    const auto m = Machine::load(test::data("machine_test.json"));
    const double w = units::rpm_to_rad_s(1500);
    CHECK(m.electric_power(w, 50) == Approx(w * 50 / 0.9));
    CHECK(m.electric_power(w, -50) == Approx(-w * 50 * 0.9));
    // Between 2000 (0.9) and 3000 rpm (0.8): 2500 rpm → 0.85.
    const double w2 = units::rpm_to_rad_s(2500);
    CHECK(m.electric_power(w2, 40) == Approx(w2 * 40 / 0.85));
    CHECK(m.electric_power(0.0, 40) == 0.0);
}

TEST_CASE("torque limits and rated power") {
    const auto m = Machine::load(test::data("machine_test.json"));
    CHECK(m.max_motor_torque(units::rpm_to_rad_s(2500)) == Approx(70));
    CHECK(m.max_generator_torque(units::rpm_to_rad_s(500)) == Approx(100));
    CHECK(m.feasible(units::rpm_to_rad_s(2500), 69));
    CHECK_FALSE(m.feasible(units::rpm_to_rad_s(2500), 71));
    CHECK_FALSE(m.feasible(units::rpm_to_rad_s(2500), -71));
    CHECK_FALSE(m.feasible(units::rpm_to_rad_s(3500), 10));
    // Largest ω·T on the motoring curve: 3000 rpm × 60 N·m.
    CHECK(m.rated_power() == Approx(units::rpm_to_rad_s(3000) * 60));
}

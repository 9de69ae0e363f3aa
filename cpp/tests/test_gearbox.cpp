// Gearbox: Eq. 3.9 log interpolation in temperature, and the 0-D thermal model.
#include <doctest/doctest.h>

#include <cmath>

#include "hev/components/gearbox.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

TEST_CASE("efficiency interpolates logarithmically in temperature (Eq. 3.9)") {
    const auto g = Gearbox::load(test::data("gearbox_test.json"));
    CHECK(g.gears() == 2);
    CHECK(g.efficiency(0, 100, 200, 313.15) == Approx(0.90));
    CHECK(g.efficiency(1, 100, 200, 353.15) == Approx(0.95));
    // The geometric mean of θ_1 and θ_2 is halfway in ln θ.
    CHECK(g.efficiency(0, 100, 200, std::sqrt(313.15 * 353.15)) == Approx(0.925));
    // Extrapolation below θ_1: ln(298.15/313.15)/ln(353.15/313.15) of the difference.
    const double wgt = std::log(298.15 / 313.15) / std::log(353.15 / 313.15);
    CHECK(g.efficiency(0, 100, 200, 298.15) == Approx(0.9 + 0.05 * wgt));
    // Negative (reverse) torque uses |T|.
    CHECK(g.efficiency(0, -100, 200, 313.15) == Approx(0.90));
}

TEST_CASE("thermal model: closed form and equilibrium") {
    const auto g = Gearbox::load(test::data("gearbox_test.json"));
    const double v = 10.0;
    const double gsum = 2 + 3 + 5 + 0.5 * v;  // k_1 + k_3 + k_4(v)
    CHECK(g.conductance(v) == Approx(gsum));
    // Equilibrium: k_1·(θ_e − θ) + P_loss = (k_3 + k_4)·(θ − θ_air).
    const double eq = (2 * 360.0 + (gsum - 2) * 298.15 + 500.0) / gsum;
    CHECK(g.next_temperature(eq, 360.0, 500.0, v, 298.15, 100.0) == Approx(eq));
    const double t1 = g.next_temperature(298.15, 360.0, 500.0, v, 298.15, 100.0);
    CHECK(t1 == Approx(eq + (298.15 - eq) * std::exp(-gsum * 100.0 / 20000.0)));
}

// Battery pack: quadratic current solve, RC closed form, Coulomb counting, limits, derating.
#include <doctest/doctest.h>

#include <cmath>

#include "hev/components/battery.hpp"
#include "hev/errors.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
Battery pack(int series = 110, int parallel = 1) {
    PackLayout l;
    l.series = series;
    l.parallel = parallel;
    return Battery(Cell::load(test::data("cell_test.json")), l);
}
}  // namespace

TEST_CASE("pack scaling of the cell") {
    const auto b = pack(110, 2);
    CHECK(b.ocv(0.5, 298) == Approx(396));
    CHECK(b.r_ohm(0.5, 298) == Approx(0.002 * 110 / 2));
    CHECK(b.capacity_c() == Approx(2 * 4.5 * 3600));
    CHECK(b.nominal_energy_j() == Approx(2 * 4.5 * 3600 * 3.6 * 110));
    CHECK(b.mass_kg() == Approx(0.216 * 220));
}

TEST_CASE("current from the quadratic solve, hand value") {
    const auto b = pack();
    Battery::State s;
    // V_oc = 396 V, R = 0.22 Ω, P = 20 kW: i = (396 − sqrt(396² − 4·0.22·20000))/(2·0.22).
    const double i = (396 - std::sqrt(396.0 * 396 - 4 * 0.22 * 20000)) / 0.44;
    const auto step = b.solve(s, 20000);
    CHECK(step.feasible);
    CHECK(step.current == Approx(i).epsilon(1e-12));
    CHECK(step.voltage * step.current == Approx(20000).epsilon(1e-12));
    CHECK(step.chemical_power == Approx(396 * i));
    // Charging: negative power, negative current, terminal voltage above V_oc.
    const auto charge = b.solve(s, -20000);
    CHECK(charge.current < 0);
    CHECK(charge.voltage > 396);
    CHECK(charge.voltage * charge.current == Approx(-20000));
}

TEST_CASE("power beyond the circuit limit is flagged infeasible") {
    const auto b = pack();
    Battery::State s;
    const double limit = 396.0 * 396 / (4 * 0.22);
    CHECK_FALSE(b.solve(s, limit * 1.01).feasible);
    CHECK(b.solve(s, limit * 0.99).feasible);
}

TEST_CASE("RC pair at constant current follows the closed form, SOC counts coulombs") {
    const auto b = pack();
    Battery::State s;
    s.soc = 0.6;
    const double i = 50.0, r = 0.22, rct = 0.11, tau = rct * (10000.0 / 110.0);
    double t = 0;
    for (int k = 0; k < 30; ++k) {
        const double p = (396 - s.v_ct - r * i) * i;  // the power that draws exactly i now
        const auto step = b.advance(s, p, 1.0, 298.15);
        CHECK(step.current == Approx(i).epsilon(1e-10));
        t += 1.0;
    }
    CHECK(s.v_ct == Approx(i * rct * (1 - std::exp(-t / tau))).epsilon(1e-10));
    CHECK(s.soc == Approx(0.6 - i * t / (4.5 * 3600)).epsilon(1e-12));
}

TEST_CASE("thermal balance heats with the losses and the fan cools") {
    auto b = pack();
    Battery::State s;
    s.temperature = 300;
    const auto step = b.advance(s, 20000, 10.0, 298.15);
    CHECK(s.temperature > 300);
    // No fan, no passive loss: ΔT = heat·dt/(m·c_p).
    CHECK(s.temperature - 300 == Approx(step.heat * 10.0 / (0.216 * 110 * 1000)).epsilon(1e-9));
}

TEST_CASE("derating near the SOC bounds and the temperature limit") {
    const auto b = pack();
    Battery::State s;
    s.soc = 0.5;
    CHECK(b.derating(s, true) == Approx(1.0));
    s.soc = 0.225;  // halfway into the 0.05 band above SOC_min
    CHECK(b.derating(s, true) == Approx(0.5));
    CHECK(b.derating(s, false) == Approx(1.0));
    s.soc = 0.19;
    CHECK(b.derating(s, true) == 0.0);
    CHECK(b.max_discharge_power(s) == 0.0);
    s.soc = 0.5;
    s.temperature = 323.0;  // 5 K below θ_max in a 10 K band
    CHECK(b.derating(s, true) == Approx(0.5));
    CHECK(b.max_charge_power(s) == Approx(0.5 * 400 * 110));
}

TEST_CASE("bad pack layouts are rejected") {
    PackLayout l;
    l.soc_min = 0.8;
    l.soc_max = 0.2;
    CHECK_THROWS_AS(Battery(Cell::load(test::data("cell_test.json")), l), InputError);
}

// Battery pack: quadratic current solve, RC closed form, Coulomb counting, limits, derating.
#include <doctest/doctest.h>

#include <cmath>

#include "hev/components/battery.hpp"
#include "hev/components/thermal.hpp"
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

TEST_CASE("the kernels' pack step equals Battery::advance, and locating near the last cells changes nothing") {
    // A constant-parameter cell: the kernel's tabulated RC decay is then exact, and the two
    // must agree to rounding through heating, the fan switching on, charge and discharge.
    PackLayout l;
    l.series = 110;
    l.soc_min = 0;  // the run reaches SOC 0.05: only the kernel's window would stop it
    l.soc_max = 1;
    l.fan_on_temperature_k = 299.0;
    l.fan_conductance_w_per_k = 20.0;
    l.passive_conductance_w_per_k = 2.0;
    const Battery b(Cell::load(test::data("cell_test.json")), l);
    const double amb = 298.15;
    const PackKernel kernel(b, 1.0, amb);
    Battery::State ref, plain, near;
    ref.temperature = plain.temperature = near.temperature = 298.5;
    PackKernel::Point lim;
    Battery::Step out;
    bool fan_seen = false;
    for (int k = 0; k < 600; ++k) {
        const double p = 5000.0 + 30000.0 * std::sin(0.37 * k);
        b.advance(ref, p, 1.0, amb);
        kernel.advance(plain, p, out);
        lim = kernel.at(near, lim);
        kernel.advance(near, lim, p, out);
        fan_seen |= ref.temperature > l.fan_on_temperature_k;
        CHECK(near.soc == plain.soc);
        CHECK(near.v_ct == plain.v_ct);
        CHECK(near.temperature == plain.temperature);
    }
    CHECK(fan_seen);
    CHECK(plain.soc == Approx(ref.soc).epsilon(1e-12));
    CHECK(plain.v_ct == Approx(ref.v_ct).epsilon(1e-9));
    CHECK(plain.temperature == Approx(ref.temperature).epsilon(1e-12));

    // The shipped cell, discharged across several SOC cells: near or not, bit for bit.
    const Battery shipped(Cell::load(test::source("maps/cell_liion_4p5ah.json")), PackLayout{110, 1});
    const PackKernel pk(shipped, 1.0, amb);
    Battery::State a, c;
    a.soc = c.soc = 0.75;
    PackKernel::Point pc;
    int cells_crossed = 0;
    for (int k = 0; k < 1200; ++k) {
        const int before = pc.soc.i;
        pk.advance(a, 2500.0, out);
        pc = pk.at(c, pc);
        pk.advance(c, pc, 2500.0, out);
        cells_crossed += k > 0 && pc.soc.i != before;
        CHECK(a.soc == c.soc);
        CHECK(a.temperature == c.temperature);
    }
    CHECK(cells_crossed >= 2);
}

TEST_CASE("ThermalStep: the exact one-step solution, by hand") {
    // H = 10 W/K, C = 1000 J/K, θ_amb = 300 K, dt = 5 s, 50 W of heat from θ = 320 K:
    // θ_eq = 300 + 50/10 = 305 K, θ' = 305 + 15·exp(−0.05) = 319.268441367511 K.
    const ThermalStep cooled = ThermalStep::exact(10.0, 1000.0, 300.0, 5.0);
    CHECK(cooled.next(320.0, 50.0) == Approx(319.268441367511).epsilon(1e-14));
    CHECK(cooled.next(305.0, 50.0) == Approx(305.0).epsilon(1e-15));  // the equilibrium holds
    // Without a conductance: θ' = θ + heat·dt/C = 320 + 50·5/1000.
    const ThermalStep adiabatic = ThermalStep::exact(0.0, 1000.0, 300.0, 5.0);
    CHECK(adiabatic.next(320.0, 50.0) == Approx(320.25).epsilon(1e-15));
    CHECK(adiabatic.decay == 1.0);
}

namespace {
/// The test pack (110 s, V_oc 396 V, R 0.22 Ω, Q = 16200 C) with a [0.2, 0.8] window and no
/// derating band, so that only the one-step SOC limit acts near the bounds.
Battery sharp_pack() {
    PackLayout l;
    l.series = 110;
    l.soc_derating_band = 0;
    return Battery(Cell::load(test::data("cell_test.json")), l);
}
}  // namespace

TEST_CASE("the discharge limit lands the SOC on its floor in one step, by hand") {
    const auto b = sharp_pack();
    const double dt = 10;
    const PackKernel k(b, dt, 298.15);
    Battery::State s;
    s.soc = 0.201;  // 0.001 above the floor: i_b = 0.001·16200 C / 10 s = 1.62 A
    const auto p = k.at(s);
    CHECK(p.discharge == Approx(1.62 * (396 - 0.22 * 1.62)).epsilon(1e-12));
    Battery::Step out;
    k.advance(s, p, p.discharge, out);
    CHECK(out.feasible);
    CHECK(out.current == Approx(1.62).epsilon(1e-9));
    CHECK(s.soc >= 0.2);
    CHECK(s.soc == Approx(0.2).epsilon(1e-12));
    // At the floor nothing more comes out.
    CHECK(k.at(s).discharge == 0.0);
}

TEST_CASE("the charge limit lands the SOC on its ceiling in one step, by hand") {
    const auto b = sharp_pack();
    const PackKernel k(b, 10, 298.15);
    Battery::State s;
    s.soc = 0.799;
    const auto p = k.at(s);
    CHECK(p.charge == Approx(1.62 * (396 + 0.22 * 1.62)).epsilon(1e-12));
    Battery::Step out;
    k.advance(s, p, -p.charge, out);
    CHECK(out.current == Approx(-1.62).epsilon(1e-9));
    CHECK(s.soc <= 0.8);
    CHECK(s.soc == Approx(0.8).epsilon(1e-12));
    CHECK(k.at(s).charge == 0.0);
}

TEST_CASE("far from the bounds the ratings and the derating band rule as before") {
    const auto b = pack();  // 500 W and 400 W per cell, 0.05 band
    const PackKernel k(b, 1, 298.15);
    Battery::State s;
    s.soc = 0.5;
    CHECK(k.at(s).discharge == 500.0 * 110);
    CHECK(k.at(s).charge == 400.0 * 110);
    s.soc = 0.225;  // halfway into the band; one second at 55 kW moves the SOC by < 0.001
    CHECK(k.at(s).discharge == Approx(0.5 * 500 * 110));
}

TEST_CASE("a step of 1e6 s at the limit ends on the bound, not beyond it") {
    const auto b = pack();
    const PackKernel k(b, 1e6, 298.15);
    for (double soc : {0.6, 0.2, 0.8}) {
        Battery::State s;
        s.soc = soc;
        Battery::Step out;
        auto p = k.at(s);
        k.advance(s, p, p.discharge, out);
        CHECK(s.soc >= 0.2);
        CHECK(s.soc == Approx(0.2).epsilon(1e-12));
        s.soc = soc;
        p = k.at(s);
        k.advance(s, p, -p.charge, out);
        CHECK(s.soc <= 0.8);
        CHECK(s.soc == Approx(0.8).epsilon(1e-12));
    }
}

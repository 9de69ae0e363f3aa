// Engine: hand-computed fuel, NOx, cold friction and the warm-up balance (SPEC §2.1).
#include <doctest/doctest.h>

#include <cmath>

#include "hev/components/engine.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using doctest::Approx;

namespace {
const Engine& engine() {
    static const Engine e = Engine::load(test::data("engine_test.json"));
    return e;
}
// The test map: fuel = (T + 20)·ω/(0.4·Q_HV) [kg/s].
double hand_fuel(double w, double t) { return (t + 20) * w / (0.4 * 42.5e6); }
}  // namespace

TEST_CASE("units are converted once at load") {
    const auto& e = engine();
    CHECK(e.idle_speed == Approx(800 * units::pi / 30));
    CHECK(e.lhv_j_per_kg == Approx(42.5e6));
    CHECK(e.density_kg_per_m3 == Approx(835));
    CHECK(e.displacement_m3 == Approx(1.6e-3));
    CHECK(e.max_speed() == Approx(4000 * units::pi / 30));
}

TEST_CASE("hot fuel and NOx rates match the hand values") {
    const auto& e = engine();
    const double w = units::rpm_to_rad_s(1500);  // between grid speeds
    const double warm = e.warmup.warm_temperature_k;
    CHECK(e.fuel_rate(w, 50, warm) == Approx(hand_fuel(w, 50)).epsilon(1e-12));
    CHECK(e.nox_rate(w, 50, warm) == Approx(0.01 * 70 * 1.5 * 1e-6).epsilon(1e-12));
    // At and below motoring torque the fuel is cut.
    CHECK(e.fuel_rate(w, -20, warm) == 0.0);
    CHECK(e.fuel_rate(w, -35, warm) == 0.0);
    // Best brake efficiency at full load (150 N·m): 0.4·150/170.
    CHECK(e.best_efficiency(w) == Approx(0.4 * 150.0 / 170.0).epsilon(1e-9));
    CHECK(e.bsfc_g_per_kwh(w, 100) == Approx(hand_fuel(w, 100) * 1e3 / (100 * w / 3.6e6)));
}

TEST_CASE("cold friction raises the fuel as T + ΔT_fr") {
    const auto& e = engine();
    const double w = units::rpm_to_rad_s(2000);
    // θ = θ_cold: factor 1 → ΔT = 10 N·m; midway: factor 0.5 (n = 1) → 5 N·m; warm: 0.
    CHECK(e.cold_friction_factor(298.15) == Approx(1.0));
    CHECK(e.cold_friction_factor(330.65) == Approx(0.5));
    CHECK(e.cold_friction_factor(370.0) == 0.0);
    CHECK(e.fuel_rate(w, 50, 298.15) == Approx(hand_fuel(w, 60)));
    CHECK(e.fuel_rate(w, 50, 330.65) == Approx(hand_fuel(w, 55)));
    // A cold engine drags more: fuel stays cut down to T_mot − ΔT_fr.
    CHECK(e.fuel_rate(w, -30, 298.15) == 0.0);
    CHECK(e.fuel_rate(w, -25, 298.15) == Approx(hand_fuel(w, -15)));
    CHECK(e.fuel_rate(w, -25, 363.15) == 0.0);
}

TEST_CASE("warm-up follows the closed-form solution and stops at the thermostat") {
    const auto& e = engine();
    const double amb = 298.15, fuel_p = 30e3, brake_p = 10e3;
    // Closed form: θ(t) = θ_eq + (θ_0 − θ_eq)·exp(−h t/C), θ_eq = θ_air + x·(P_f − P_b)/h.
    const double eq = amb + 0.3 * (fuel_p - brake_p) / 10.0;
    const double expect = eq + (amb - eq) * std::exp(-10.0 * 100.0 / 50000.0);
    CHECK(e.next_temperature(amb, fuel_p, brake_p, amb, 100.0) == Approx(expect).epsilon(1e-12));
    // Two half steps equal one full step (the update is exact, not an Euler step).
    const double half = e.next_temperature(e.next_temperature(amb, fuel_p, brake_p, amb, 50.0), fuel_p, brake_p, amb, 50.0);
    CHECK(half == Approx(expect).epsilon(1e-12));
    // The thermostat holds θ_warm.
    CHECK(e.next_temperature(360.0, fuel_p, brake_p, amb, 1e4) == Approx(363.15));
    // With no heat input the engine cools toward ambient.
    CHECK(e.next_temperature(363.15, 0, 0, amb, 100.0) < 363.15);
}

// Engine: hand-computed fuel, NOx, cold friction and the warm-up balance (SPEC §2.1).
#include <doctest/doctest.h>

#include <cmath>
#include <functional>
#include <stdexcept>

#include "hev/components/engine.hpp"
#include "hev/errors.hpp"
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

// --- combustion noise (CI engines; docs/models.md, "Combustion noise") ---------------------------

namespace {
const Engine& shipped_ci() {
    static const Engine e = Engine::load(test::source("maps/engine_ci_1p7l.json"));
    return e;
}
double bmep_torque(const Engine& e, double bar) { return units::bmep_to_torque(units::bar_to_pa(bar), e.displacement_m3); }
}  // namespace

TEST_CASE("an engine file without combustion_noise_db has no noise map") {
    const auto& e = engine();
    CHECK_FALSE(e.has_combustion_noise());
    CHECK_THROWS_AS((void)e.combustion_noise_db(100.0, 50.0), std::logic_error);
}

TEST_CASE("combustion noise is loudest at low speed and intermediate load") {
    for (const char* file : {"maps/engine_ci_1p7l.json", "maps/engine_ci_1p4l.json"}) {
        CAPTURE(file);
        const auto e = Engine::load(test::source(file));
        REQUIRE(e.has_combustion_noise());
        const double low = units::rpm_to_rad_s(1250);
        // Intermediate load (premixed) is louder than high load (diffusion burn) at low speed.
        CHECK(e.combustion_noise_db(low, bmep_torque(e, 6)) > e.combustion_noise_db(low, bmep_torque(e, 14)) + 3.0);
        CHECK(e.combustion_noise_db(low, bmep_torque(e, 6)) > e.combustion_noise_db(low, bmep_torque(e, 1)) + 3.0);
        // At a fixed BMEP the noise falls with speed.
        for (double bar : {0.0, 2.0, 6.0, 10.0}) {
            CAPTURE(bar);
            double previous = e.combustion_noise_db(units::rpm_to_rad_s(850), bmep_torque(e, bar));
            for (double rpm : {1250.0, 1750.0, 2500.0, 3500.0, 4500.0}) {
                const double now = e.combustion_noise_db(units::rpm_to_rad_s(rpm), bmep_torque(e, bar));
                CHECK(now < previous);
                previous = now;
            }
        }
        // The map's loudest point lies at or below 1500 rpm and between 2 and 10 bar.
        const auto& m = e.combustion_noise;
        int bi = 0, bj = 0;
        for (int i = 0; i < m.x().size(); ++i)
            for (int j = 0; j < m.y().size(); ++j)
                if (m.y()[j] <= e.max_torque(m.x()[i]) && m.value(i, j) > m.value(bi, bj)) bi = i, bj = j;
        const double w = m.x()[bi], t = m.y()[bj];
        CHECK(units::rad_s_to_rpm(w) <= 1500.0);
        CHECK(t >= bmep_torque(e, 2));
        CHECK(t <= bmep_torque(e, 10));
    }
}

TEST_CASE("combustion noise: bilinear inside the grid, clamped outside, ΔCN from the idle reference") {
    const auto& e = shipped_ci();
    const auto& m = e.combustion_noise;
    const double w0 = m.x()[10], w1 = m.x()[11], t0 = m.y()[20], t1 = m.y()[21];
    const double mid = 0.25 * (m.value(10, 20) + m.value(11, 20) + m.value(10, 21) + m.value(11, 21));
    CHECK(e.combustion_noise_db(0.5 * (w0 + w1), 0.5 * (t0 + t1)) == Approx(mid).epsilon(1e-12));
    CHECK(e.combustion_noise_db(0.0, 1e6) == Approx(m.value(0, m.y().size() - 1)));
    CHECK(e.combustion_noise_db(1e6, -1e6) == Approx(m.value(m.x().size() - 1, 0)));
    // In overrun (fuel cut) the engine is motored: the model's L_0 = 70 dB.
    CHECK(e.combustion_noise_db(units::rpm_to_rad_s(2000), -40.0) == Approx(70.0));
    CHECK(e.combustion_noise_reference_db() == Approx(e.combustion_noise_db(e.idle_speed, 0.0)));
    CHECK(e.combustion_noise_delta_db(e.idle_speed, 0.0) == Approx(0.0));
    CHECK(e.combustion_noise_delta_db(units::rpm_to_rad_s(1250), bmep_torque(e, 6)) > 5.0);
}

TEST_CASE("a bad combustion_noise_db table is a FILE: FIELD: RULE error") {
    const auto src = test::source("maps/engine_ci_1p7l.json");
    struct Case {
        const char* name;
        std::function<void(nlohmann::json&)> edit;
        const char* rule;
    };
    const Case cases[] = {
        {"noise_rows.json", [](nlohmann::json& j) { j["combustion_noise_db"].erase(0); },
         "combustion_noise_db: must have 85 rows (got 84)"},
        {"noise_cols.json", [](nlohmann::json& j) { j["combustion_noise_db"][4].erase(0); },
         "combustion_noise_db[4]: must be a row of 65 numbers (ragged table)"},
        {"noise_high.json", [](nlohmann::json& j) { j["combustion_noise_db"][3][7] = 1e308; },
         "combustion_noise_db[3][7]: must be <= 120 (range [40, 120]"},
        {"noise_low.json", [](nlohmann::json& j) { j["combustion_noise_db"][2][1] = 0.5; },
         "combustion_noise_db[2][1]: must be >= 40 (range [40, 120]"},
        {"noise_null.json", [](nlohmann::json& j) { j["combustion_noise_db"][0][0] = nullptr; },
         "combustion_noise_db[0][0]"},
        {"noise_flat.json", [](nlohmann::json& j) { j["combustion_noise_db"] = 85.0; }, "combustion_noise_db"},
    };
    for (const auto& c : cases) {
        CAPTURE(c.name);
        const auto p = test::mutate(src, c.name, c.edit);
        CHECK_THROWS_WITH_AS(Engine::load(p), doctest::Contains((p.string() + ": " + c.rule).c_str()), InputError);
    }
}

// The component forms FASTSim vehicles need: the efficiency-curve engine, the gearless gearbox,
// the fuel cut-off switch, electrical accessories behind an alternator and the road load's g.
#include <doctest/doctest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <unistd.h>

#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/cycle.hpp"
#include "hev/errors.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;
using nlohmann::json;

namespace {

// FASTSim's 2012 Ford Fusion curve (2012_Ford_Fusion.yaml, fc.eff_interp_from_pwr_out).
const std::vector<double> fraction{0, 0.005, 0.015, 0.04, 0.06, 0.1, 0.14, 0.2, 0.4, 0.6, 0.8, 1.0};
const std::vector<double> efficiency{0.1, 0.12, 0.16, 0.22, 0.28, 0.33, 0.35, 0.36, 0.35, 0.34, 0.32, 0.3};
constexpr double rated_w = 130.5e3;
constexpr double lhv = 43.2e6;

// ctest runs every case as its own process, side by side: each writes its own files.
std::string unique(const std::string& name) { return std::to_string(::getpid()) + "_" + name; }

json curve_engine() {
    return {{"format", "hevcpp-engine"}, {"format_version", 1}, {"form", "efficiency_curve"},
            {"fuel_type", "gasoline"}, {"fuel_lhv_mj_per_kg", 43.2}, {"fuel_density_kg_per_l", 0.749},
            {"idle_speed_rpm", 2000}, {"inertia_kg_m2", 0}, {"speed_rpm", {1000, 2000, 3000}},
            {"rated_power_kw", rated_w / 1e3}, {"power_fraction", fraction}, {"efficiency", efficiency},
            {"motoring_torque_nm", {-12, -12, -12}},
            {"warmup", {{"thermal_capacity_j_per_k", 1e5}, {"heat_fraction", 0.3}, {"heat_loss_w_per_k", 10},
                        {"warm_temperature_k", 363.15}, {"cold_temperature_k", 298.15},
                        {"cold_friction_torque_nm", {0, 0, 0}}, {"cold_friction_exponent", 1}}}};
}

json gearless_box() {
    return {{"format", "hevcpp-gearbox"}, {"format_version", 1}, {"form", "gearless"},
            {"fixed_input_speed_rpm", 2000}, {"efficiency", 0.875}, {"input_inertia_kg_m2", 0},
            {"output_inertia_kg_m2", 0}};
}

json gearless_car() {
    return {{"format", "hevcpp-vehicle"}, {"format_version", 1}, {"architecture", "conventional"},
            {"mass_kg", 1644.27}, {"cw_a_m2", 0.83316}, {"rolling_resistance", 0.007},
            {"air_density_kg_per_m3", 1.17284769}, {"gravity_m_per_s2", 9.8},
            {"engine", unique("fs_engine.json")}, {"gearbox", unique("fs_gearbox.json")}, {"wheel", test::data("wheel_test.json").string()},
            {"wheel_count", 4}, {"final_drive_ratio", 1}, {"final_drive_efficiency", 1},
            {"auxiliary_power_w", 700}, {"auxiliary_load", "electrical"}, {"alternator_efficiency", 0.5},
            {"fuel_cutoff", false}};
}

std::filesystem::path write(const std::string& name, const json& j) { return test::write_file(unique(name), j.dump(1)); }

/// FASTSim's fuel power at output power p: max(P/η(P/P_rated), P_idle), η linear in P/P_rated.
double fastsim_fuel_power(double p, double idle = 0) {
    const double x = p / rated_w;
    std::size_t i = 1;
    while (i + 1 < fraction.size() && x > fraction[i]) ++i;
    const double eta = efficiency[i - 1] + (efficiency[i] - efficiency[i - 1]) * (x - fraction[i - 1]) / (fraction[i] - fraction[i - 1]);
    return std::max(p / eta, idle);
}

std::string error_of(const std::function<void()>& f) {
    try {
        f();
    } catch (const InputError& e) {
        return e.what();
    }
    return "";
}

ConventionalCar load_gearless(const std::function<void(json&)>& edit = {}) {
    write("fs_engine.json", curve_engine());
    write("fs_gearbox.json", gearless_box());
    json car = gearless_car();
    if (edit) edit(car);
    return io::load_conventional_car(write("fs_car.json", car));
}

}  // namespace

TEST_CASE("efficiency-curve engine: fuel is FASTSim's P/η(P/P_rated) over the whole map") {
    const Engine e = Engine::load(write("fs_engine.json", curve_engine()));
    REQUIRE(e.efficiency_curve.has_value());
    CHECK(e.fuel.y().uniform());  // located in O(1) by the kernels
    // At the engine's speeds and between them, at the curve's points and between them.
    double worst = 0;
    for (double rpm : {1000.0, 1500.0, 2000.0, 2600.0, 3000.0}) {
        const double w = units::rpm_to_rad_s(rpm);
        for (int k = 2; k <= 400; ++k) {  // from 0.5 % of rated power up (docs/file-formats.md)
            const double p = rated_w * k / 400.0;
            if (p / w > e.max_torque(w)) break;
            const double exact = fastsim_fuel_power(p) / lhv;
            worst = std::max(worst, std::abs(e.fuel_rate(w, p / w, 363.15) / exact - 1));
        }
    }
    MESSAGE("largest relative fuel error over the map: " << worst);
    CHECK(worst < 1.3e-2);  // 1 % along the rows, up to 0.3 % more between them
    // At the rows' speed, FASTSim's idle point (700 W) within the rows' 1 %.
    const double w0 = units::rpm_to_rad_s(2000);
    CHECK(e.fuel_rate(w0, 700 / w0, 363.15) * lhv == doctest::Approx(fastsim_fuel_power(700)).epsilon(1e-2));
    // Full load defaults to the rated power, P/ω.
    CHECK(e.max_torque(w0) * w0 == doctest::Approx(rated_w));
    CHECK(e.fuel_rate(w0, -12.0, 363.15) == 0.0);
}

TEST_CASE("efficiency-curve engine: idle fuel power is the running engine's floor") {
    auto j = curve_engine();
    j["idle_fuel_power_kw"] = 3.0;
    const Engine e = Engine::load(write("fs_engine_idle.json", j));
    const double w0 = units::rpm_to_rad_s(2000);
    CHECK(e.fuel_rate(w0, 0.0, 363.15) * lhv == doctest::Approx(3000.0));
    CHECK(e.fuel_rate(w0, 100.0 / w0, 363.15) * lhv == doctest::Approx(3000.0));
    CHECK(e.fuel_rate(w0, 40e3 / w0, 363.15) * lhv == doctest::Approx(fastsim_fuel_power(40e3)).epsilon(1e-3));
}

TEST_CASE("efficiency-curve engine: bad curves name the field") {
    auto bad = [](const std::function<void(json&)>& edit) {
        auto j = curve_engine();
        edit(j);
        const auto p = write("fs_engine_bad.json", j);
        return error_of([&] { Engine::load(p); });
    };
    const std::string first = bad([](json& j) { j["power_fraction"][0] = 0.001; });
    CHECK_MESSAGE(first.find("power_fraction: must run from 0 to 1") != std::string::npos, first);
    CHECK(bad([](json& j) { j["efficiency"][3] = 0; }).find("efficiency[3]") != std::string::npos);
    CHECK(bad([](json& j) { j["efficiency"].erase(0); }).find("efficiency") != std::string::npos);
    CHECK(bad([](json& j) { j["form"] = "curve"; }).find("form") != std::string::npos);
    CHECK(bad([](json& j) { j["full_load_torque_nm"] = {700, 700, 700}; }).find("full_load_torque_nm[1]: must not exceed rated_power_kw") !=
          std::string::npos);
    CHECK(bad([](json& j) { j["fuel_g_per_s"] = json::array(); }).find("fuel_g_per_s") != std::string::npos);  // a map key: unknown here
}

TEST_CASE("gearless gearbox: constant or torque-curve efficiency, fixed input speed") {
    const Gearbox g = Gearbox::load(write("fs_gearbox.json", gearless_box()));
    CHECK(g.gearless());
    CHECK(g.gears() == 1);
    CHECK(g.efficiency(0, 50.0, units::rpm_to_rad_s(2000), 300.0) == doctest::Approx(0.875));
    CHECK(g.efficiency(0, 50.0, units::rpm_to_rad_s(2000), 400.0) == doctest::Approx(0.875));  // no temperature effect
    auto j = gearless_box();
    j["input_torque_nm"] = {0, 100, 200};
    j["efficiency"] = {0.8, 0.9, 0.95};
    const Gearbox t = Gearbox::load(write("fs_gearbox_table.json", j));
    CHECK(t.efficiency(0, 150.0, units::rpm_to_rad_s(2000), 350.0) == doctest::Approx(0.925));
    j["efficiency"] = 0.9;
    const auto p = write("fs_gearbox_bad.json", j);
    CHECK(error_of([&] { Gearbox::load(p); }).find("input_torque_nm: goes with an efficiency curve") != std::string::npos);
}

TEST_CASE("gearless car: engine at the fixed speed, no launch slip, no engine braking, accessories through the alternator") {
    const ConventionalCar car = load_gearless();
    CHECK(car.auxiliary_power == doctest::Approx(1400.0));  // 700 W electrical at η_alt = 0.5
    CHECK(std::isinf(car.fuel_cutoff_min_speed));
    CHECK(car.body.gravity == 9.8);
    const Cycle cyc = Cycle::from_speeds("launch", 1.0, {0, 0, 2, 5, 8, 8, 4, 0, 0});
    const ConventionalProblem pb(car, cyc, SimOptions{true, 298.15});
    History h;
    const Result r = pb.simulate(h);
    const double w0 = units::rpm_to_rad_s(2000);
    const auto& steps = pb.demand();
    for (std::size_t k = 0; k < steps.size(); ++k) {
        const auto& s = steps[k];
        CHECK(s.w_e == doctest::Approx(w0));
        CHECK(s.slip == doctest::Approx(1.0).epsilon(1e-12));  // never slips (1 while idling, too)
        if (s.p_wheel < 0) CHECK(s.mode == EngineMode::idle);  // braking: the engine only carries the accessories
        if (s.mode == EngineMode::idle)
            CHECK(h.fuel_rate_kg_s[k] * lhv == doctest::Approx(fastsim_fuel_power(1400.0)).epsilon(1e-2));
    }
    CHECK(r.audit.clutch_slip == 0.0);
    CHECK(r.totals.not_supplied_j == 0.0);
}

TEST_CASE("vehicle file: fuel cut-off switch, accessories and gearless keys are checked") {
    auto msg = [](const std::function<void(json&)>& edit) { return error_of([&] { load_gearless(edit); }); };
    CHECK(msg([](json& j) { j["fuel_cutoff_min_speed_rpm"] = 1000; }).find("fuel_cutoff_min_speed_rpm: goes with \"fuel_cutoff\": true") !=
          std::string::npos);
    CHECK(msg([](json& j) { j.erase("fuel_cutoff"); }).find("fuel_cutoff_min_speed_rpm") != std::string::npos);  // default on: needs it
    CHECK(msg([](json& j) { j["auxiliary_load"] = "mechanical"; }).find("alternator_efficiency: goes with") != std::string::npos);
    CHECK(msg([](json& j) { j["alternator_efficiency"] = 0; }).find("alternator_efficiency") != std::string::npos);
    CHECK(msg([](json& j) { j["launch"] = {{"clutch_engage_speed_rpm", 1000}}; }).find("launch: has no meaning with a gearless") !=
          std::string::npos);
    CHECK(msg([](json& j) { j["gravity_m_per_s2"] = 98; }).find("gravity_m_per_s2") != std::string::npos);
    // With the switch on, fuel is cut in overrun as before.
    const auto on = load_gearless([](json& j) {
        j["fuel_cutoff"] = true;
        j["fuel_cutoff_min_speed_rpm"] = 1100;
    });
    CHECK(on.fuel_cutoff_min_speed == doctest::Approx(units::rpm_to_rad_s(1100)));
    const auto mech = load_gearless([](json& j) {
        j["auxiliary_load"] = "mechanical";
        j.erase("alternator_efficiency");
    });
    CHECK(mech.auxiliary_power == doctest::Approx(700.0));
}

TEST_CASE("road load uses the vehicle's g") {
    const ConventionalCar a = load_gearless();
    const ConventionalCar b = load_gearless([](json& j) { j.erase("gravity_m_per_s2"); });
    const double v = 10.0;
    CHECK(a.body.road_load(v, 0, 0).rolling == doctest::Approx(1644.27 * 9.8 * 0.007));
    CHECK(b.body.road_load(v, 0, 0).rolling == doctest::Approx(1644.27 * units::g * 0.007));
}

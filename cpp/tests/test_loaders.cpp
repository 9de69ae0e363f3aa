// Component files: every broken rule is an InputError naming the file and the field.
#include <doctest/doctest.h>

#include <nlohmann/json.hpp>

#include "hev/components/battery.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/machine.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/conventional.hpp"
#include "test_util.hpp"

using namespace hev;
using nlohmann::json;

namespace {
template <class Load>
void rejects(const std::string& src, const std::string& name, const std::function<void(json&)>& edit,
             const std::string& field, const std::string& rule, Load load) {
    const auto p = test::mutate(test::data(src), name, edit);
    try {
        load(p);
        FAIL("accepted a broken file: " << name);
    } catch (const InputError& e) {
        const std::string msg = e.what();
        CHECK_MESSAGE(msg.find(p.string() + ": " + field) == 0, msg);
        CHECK_MESSAGE(msg.find(rule) != std::string::npos, msg);
    }
}
const auto engine = [](const std::filesystem::path& p) { return Engine::load(p); };
}  // namespace

TEST_CASE("engine file: NaN, axis order, ragged table, missing field, unknown key") {
    rejects("engine_test.json", "e_nan.json", [](json& j) { j["fuel_g_per_s"][2][3] = nullptr; },
            "fuel_g_per_s[2][3]", "must be a finite number", engine);
    rejects("engine_test.json", "e_axis.json", [](json& j) { j["speed_rpm"][2] = 900; }, "speed_rpm[2]",
            "strictly increasing", engine);
    rejects("engine_test.json", "e_ragged.json", [](json& j) { j["fuel_g_per_s"][1].erase(0); }, "fuel_g_per_s[1]",
            "ragged", engine);
    rejects("engine_test.json", "e_missing.json", [](json& j) { j.erase("inertia_kg_m2"); }, "inertia_kg_m2",
            "missing", engine);
    rejects("engine_test.json", "e_unit.json", [](json& j) { j["idle_speed_rad_s"] = 80; }, "idle_speed_rad_s",
            "unknown key", engine);
    rejects("engine_test.json", "e_idle.json", [](json& j) { j["idle_speed_rpm"] = 100; }, "idle_speed_rpm",
            "inside speed_rpm", engine);
    rejects("engine_test.json", "e_neg.json", [](json& j) { j["fuel_g_per_s"][0][4] = -1; }, "fuel_g_per_s",
            "must be >= 0", engine);
    rejects("engine_test.json", "e_warm.json", [](json& j) { j["warmup"]["cold_temperature_k"] = 400; },
            "warmup.cold_temperature_k", "below warm_temperature_k", engine);
    rejects("engine_test.json", "e_fmt.json", [](json& j) { j["format_version"] = 2; }, "format_version",
            "must be 1", engine);
    rejects("engine_test.json", "e_mot.json", [](json& j) { j["motoring_torque_nm"][1] = 5; }, "motoring_torque_nm[1]",
            "must be < 0", engine);
}

TEST_CASE("engine file in BMEP is converted with T = BMEP·V_d/(4π)") {
    const auto p = test::mutate(test::data("engine_test.json"), "e_bmep.json", [](json& j) {
        const double k = 1e5 * 1.6e-3 / (4 * 3.14159265358979323846);  // N·m per bar
        json bmep = json::array();
        for (double t : j["torque_nm"]) bmep.push_back(t / k);
        j.erase("torque_nm");
        j["bmep_bar"] = bmep;
    });
    const auto e = Engine::load(p);
    const auto ref = Engine::load(test::data("engine_test.json"));
    CHECK(e.fuel.y().back() == doctest::Approx(ref.fuel.y().back()));
    CHECK(e.fuel_rate(200, 50, 363.15) == doctest::Approx(ref.fuel_rate(200, 50, 363.15)));
}

TEST_CASE("machine, cell and gearbox files") {
    auto machine = [](const std::filesystem::path& p) { return Machine::load(p); };
    rejects("machine_test.json", "m_eff.json", [](json& j) { j["efficiency"][1][1] = 1.2; }, "efficiency",
            "(0, 1]", machine);
    rejects("machine_test.json", "m_speed.json", [](json& j) { j["speed_rpm"][0] = 10; }, "speed_rpm", "start at 0",
            machine);
    auto cell = [](const std::filesystem::path& p) { return Cell::load(p); };
    rejects("cell_test.json", "c_soc.json", [](json& j) { j["soc"] = {0.5, 0.2}; }, "soc[1]", "strictly increasing",
            cell);
    rejects("cell_test.json", "c_r.json", [](json& j) { j["r_ohm_ohm"][0][0] = 0; }, "r_ohm_ohm", "> 0", cell);
    auto gearbox = [](const std::filesystem::path& p) { return Gearbox::load(p); };
    rejects("gearbox_test.json", "g_ratio.json", [](json& j) { j["ratios"] = {1.0, 2.0}; }, "ratios[1]",
            "below the previous", gearbox);
    rejects("gearbox_test.json", "g_nan.json", [](json& j) { j["efficiency"][1][0][0][1] = "NaN"; },
            "efficiency[1][0][0][1]", "finite number", gearbox);
    rejects("gearbox_test.json", "g_th.json", [](json& j) { j["thermal"].erase("body_conductance_w_per_k"); },
            "thermal.body_conductance_w_per_k", "missing", gearbox);
}

TEST_CASE("vehicle file: missing component file and bad values") {
    const auto car = [](const std::filesystem::path& p) { return ConventionalCar::load(p); };
    // Component paths are relative to the vehicle file: make them absolute for the mutated copy.
    auto absolute = [](json& j) {
        for (const char* k : {"engine", "gearbox", "wheel"}) j[k] = test::data(j[k].get<std::string>()).string();
    };
    rejects("car_test.json", "v_missing.json", [&](json& j) { absolute(j); j["engine"] = "/nonexistent/engine.json"; },
            "engine", "does not exist", car);
    rejects("car_test.json", "v_arch.json", [&](json& j) { absolute(j); j["architecture"] = "steam"; },
            "architecture", "must be one of", car);
    rejects("car_test.json", "v_eff.json", [&](json& j) { absolute(j); j["final_drive_efficiency"] = 1.5; },
            "final_drive_efficiency", "(0, 1]", car);
    rejects("car_test.json", "v_launch.json",
            [&](json& j) { absolute(j); j["launch"]["clutch_engage_speed_rpm"] = 500; },
            "launch.clutch_engage_speed_rpm", "idle speed", car);
    CHECK_THROWS_WITH_AS(Engine::load(test::temp_dir() / "none.json"), doctest::Contains("cannot be opened"), InputError);
    CHECK_THROWS_WITH_AS(Engine::load(test::write_file("bad.json", "{ not json")), doctest::Contains("not valid JSON"),
                         InputError);
}

TEST_CASE("presets resolve by name and list the valid ones otherwise") {
    data::set_root(test::source(""));
    CHECK(data::vehicle_path("conventional-ci").filename() == "conventional-ci.json");
    CHECK(data::cycle_path("nedc").filename() == "nedc.csv");
    CHECK_THROWS_WITH_AS(data::vehicle_path("tractor"), doctest::Contains("valid: conventional-ci"), InputError);
    CHECK_THROWS_WITH_AS(data::cycle_path("ftp99"), doctest::Contains("nedc"), InputError);
}

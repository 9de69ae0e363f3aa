// Component files: every broken rule is an InputError naming the file and the field.
#include <doctest/doctest.h>

#include <cmath>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "hev/io/vehicle.hpp"
#include "hev/components/battery.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/machine.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/strategies/strategy.hpp"
#include "../src/json_reader.hpp"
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
    rejects("engine_test.json", "e_neg.json", [](json& j) { j["fuel_g_per_s"][0][4] = -1; }, "fuel_g_per_s[0][4]",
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
    rejects("machine_test.json", "m_eff.json", [](json& j) { j["efficiency"][1][1] = 1.2; }, "efficiency[1][1]",
            "must be <= 1 (range [0.01, 1]; got 1.2)", machine);
    rejects("machine_test.json", "m_speed.json", [](json& j) { j["speed_rpm"][0] = 10; }, "speed_rpm", "start at 0",
            machine);
    auto cell = [](const std::filesystem::path& p) { return Cell::load(p); };
    rejects("cell_test.json", "c_soc.json", [](json& j) { j["soc"] = {0.5, 0.2}; }, "soc[1]", "strictly increasing",
            cell);
    rejects("cell_test.json", "c_r.json", [](json& j) { j["r_ohm_ohm"][0][0] = 0; }, "r_ohm_ohm[0][0]", "must be >= 1e-06", cell);
    auto gearbox = [](const std::filesystem::path& p) { return Gearbox::load(p); };
    rejects("gearbox_test.json", "g_ratio.json", [](json& j) { j["ratios"] = {1.0, 2.0}; }, "ratios[1]",
            "below the previous", gearbox);
    rejects("gearbox_test.json", "g_nan.json", [](json& j) { j["efficiency"][1][0][0][1] = "NaN"; },
            "efficiency[1][0][0][1]", "finite number", gearbox);
    rejects("gearbox_test.json", "g_th.json", [](json& j) { j["thermal"].erase("body_conductance_w_per_k"); },
            "thermal.body_conductance_w_per_k", "missing", gearbox);
}

TEST_CASE("vehicle file: missing component file and bad values") {
    const auto car = [](const std::filesystem::path& p) { return io::load_conventional_car(p); };
    // Component paths are relative to the vehicle file: make them absolute for the mutated copy.
    auto absolute = [](json& j) {
        for (const char* k : {"engine", "gearbox", "wheel"}) j[k] = test::data(j[k].get<std::string>()).string();
    };
    rejects("car_test.json", "v_missing.json", [&](json& j) { absolute(j); j["engine"] = "/nonexistent/engine.json"; },
            "engine", "does not exist", car);
    rejects("car_test.json", "v_arch.json", [&](json& j) { absolute(j); j["architecture"] = "steam"; },
            "architecture", "must be one of", car);
    rejects("car_test.json", "v_eff.json", [&](json& j) { absolute(j); j["final_drive_efficiency"] = 1.5; },
            "final_drive_efficiency", "must be <= 1 (range [0.5, 1]; got 1.5)", car);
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
    CHECK_THROWS_WITH_AS(data::vehicle_path("tractor"), doctest::Contains("valid: bas-ci, bas-ci-downsized, conventional-ci,"), InputError);
    CHECK_THROWS_WITH_AS(data::cycle_path("ftp99"), doctest::Contains("nedc"), InputError);
}

TEST_CASE("ranges: open and closed ends, the broken side named, a hint for Celsius in a kelvin key") {
    using io::Range;
    CHECK(Range::closed(0, 1).contains(0));
    CHECK(Range::closed(0, 1).contains(1));
    CHECK_FALSE(Range::left_open(0, 1).contains(0));
    CHECK_FALSE(Range::right_open(0, 1).contains(1));
    CHECK_FALSE(Range::open(0, 1).contains(std::nan("")));
    CHECK(Range::left_open(0, 100000).text() == "(0, 100000]");
    CHECK(Range::right_open(-10000, 0).text() == "[-10000, 0)");
    CHECK(Range::left_open(0, 100000).rule(1e308) == "must be <= 100000 (range (0, 100000]; got 1e+308)");
    CHECK(Range::left_open(0, 100000).rule(-5) == "must be > 0 (range (0, 100000]; got -5)");
    CHECK(Range::kelvin_closed(200, 400).rule(25).find("looks like degrees Celsius") != std::string::npos);
    CHECK(Range::kelvin_closed(200, 400).rule(1000).find("Celsius") == std::string::npos);
}

TEST_CASE("reader: whole numbers may be written as floats, and are range-checked before conversion") {
    const json doc = {{"a", 2.0}, {"b", 1e9}, {"c", 2.5}, {"d", 1e300}, {"e", 7}};
    const io::JsonReader r("f.json", "", &doc, nullptr);
    CHECK(r.integer_in("a", 2, 1001) == 2);
    CHECK(r.integer_in("e", 2, 1001) == 7);
    CHECK_THROWS_WITH_AS(r.integer_in("b", 2, 1001), "f.json: b: must be <= 1001 (range [2, 1001]; got 1000000000)",
                         InputError);
    CHECK_THROWS_WITH_AS(r.integer_in("c", 2, 1001), doctest::Contains("f.json: c: must be a whole number"), InputError);
    CHECK_THROWS_WITH_AS(r.integer_in("d", 2, 1001), doctest::Contains("must be <= 1001"), InputError);
    CHECK_THROWS_WITH_AS(r.in_range("d", io::Range::closed(0, 1)), doctest::Contains("f.json: d: must be <= 1"),
                         InputError);
}

TEST_CASE("table errors name the real index: [speed][torque], and [gear][temperature][speed][torque]") {
    rejects("engine_test.json", "e_huge.json", [](json& j) { j["fuel_g_per_s"][3][2] = 1e308; }, "fuel_g_per_s[3][2]",
            "must be <= 100 (range [0, 100]; got 1e+308)", engine);
    rejects("engine_test.json", "e_nox.json", [](json& j) { j["nox_mg_per_s"][4][1] = -1; }, "nox_mg_per_s[4][1]",
            "must be >= 0", engine);
    auto gearbox = [](const std::filesystem::path& p) { return Gearbox::load(p); };
    rejects("gearbox_test.json", "g_eff4.json", [](json& j) { j["efficiency"][1][0][1][1] = 1.5; },
            "efficiency[1][0][1][1]", "must be <= 1 (range [0.01, 1]; got 1.5)", gearbox);
    auto cell = [](const std::filesystem::path& p) { return Cell::load(p); };
    rejects("cell_test.json", "c_ocv.json", [](json& j) { j["ocv_v"][1][0] = 1e6; }, "ocv_v[1][0]", "must be <= 60",
            cell);
    rejects("cell_test.json", "c_degc.json", [](json& j) { j["temperature_k"] = {-20, 40}; }, "temperature_k[0]",
            "looks like degrees Celsius", cell);
}

TEST_CASE("machine torque axis without 0 is refused") {
    auto machine = [](const std::filesystem::path& p) { return Machine::load(p); };
    rejects("machine_test.json", "m_zero.json", [](json& j) { j["torque_nm"] = {-100, 50, 100}; }, "torque_nm",
            "must contain 0", machine);
}

TEST_CASE("vehicle file: every value at 1e308 or 1e-308 that crashed a run is an InputError") {
    const auto car = [](const std::filesystem::path& p) { return io::load_conventional_car(p); };
    auto absolute = [](json& j) {
        for (const char* k : {"engine", "gearbox", "wheel"}) j[k] = test::data(j[k].get<std::string>()).string();
    };
    const std::vector<std::pair<std::string, std::string>> huge = {
        {"mass_kg", "must be <= 100000 (range [50, 100000]"}, {"cw_a_m2", "must be <= 20"},
        {"rolling_resistance", "must be <= 0.1"},  {"air_density_kg_per_m3", "must be <= 2"},
        {"final_drive_ratio", "must be <= 30"},    {"auxiliary_power_w", "must be <= 50000"}};
    for (const auto& [key, rule] : huge)
        rejects("car_test.json", "v_huge_" + key + ".json", [&, key = key](json& j) { absolute(j); j[key] = 1e308; }, key,
                rule, car);
    rejects("car_test.json", "v_clutch.json", [&](json& j) { absolute(j); j["launch"]["clutch_engage_speed_rpm"] = 1e308; },
            "launch.clutch_engage_speed_rpm", "must be <= 30000", car);
    rejects("car_test.json", "v_fde.json", [&](json& j) { absolute(j); j["final_drive_efficiency"] = 1e-308; },
            "final_drive_efficiency", "must be >= 0.5", car);
    rejects("car_test.json", "v_wheels.json", [&](json& j) { absolute(j); j["wheel_count"] = 1e10; }, "wheel_count",
            "must be <= 64", car);
    auto wheel = [](const std::filesystem::path& p) { return Wheel::load(p); };
    rejects("wheel_test.json", "w_inertia.json", [](json& j) { j["inertia_kg_m2"] = 1e308; }, "inertia_kg_m2",
            "must be <= 50", wheel);
}

TEST_CASE("a hybrid vehicle file with stop_start is refused (the key would be ignored)") {
    const auto preset = test::source("maps/vehicles/parallel-ci.json");
    const auto p = test::mutate(preset, "v_ss_parallel.json", [&](json& j) {
        for (const char* k : {"engine", "gearbox", "wheel", "machine"})
            j[k] = (preset.parent_path() / j[k].get<std::string>()).string();
        j["battery"]["cell"] = (preset.parent_path() / j["battery"]["cell"].get<std::string>()).string();
        j["stop_start"] = true;
    });
    CHECK_THROWS_WITH_AS(io::load_parallel_car(p), doctest::Contains((p.string() + ": stop_start: is for conventional cars only").c_str()),
                         InputError);
}

TEST_CASE("files: a directory, bytes that are not UTF-8, and every message stays valid UTF-8") {
    CHECK(escape_invalid_utf8("a\xFF" "b") == "a\\xFFb");
    CHECK(escape_invalid_utf8("N\xC2\xB7m") == "N\xC2\xB7m");    // a valid two-byte sequence stays
    CHECK(escape_invalid_utf8("\xC0\xAF") == "\\xC0\\xAF");      // overlong '/'
    CHECK(escape_invalid_utf8("\xED\xA0\x80") == "\\xED\\xA0\\x80");  // a UTF-16 surrogate
    CHECK(escape_invalid_utf8("\xE2\x82") == "\\xE2\\x82");      // truncated
    CHECK(std::string(InputError("f\xFF", "k", "r").what()) == "f\\xFF: k: r");

    const auto dir = test::temp_dir() / "loaders_dir.json";
    std::filesystem::create_directories(dir);
    CHECK_THROWS_WITH_AS(Engine::load(dir), (dir.string() + ": (file): is a directory, not a file").c_str(), InputError);

    const auto bad = test::write_file("loaders_ff.json", "{\"format\": \"hevcpp-engine\", \"name\": \"x\xFFy\"}");
    try {
        Engine::load(bad);
        FAIL("accepted a file that is not UTF-8");
    } catch (const InputError& e) {
        const std::string msg = e.what();
        CHECK_MESSAGE(msg.find(bad.string() + ": line 1, byte 39: is not valid UTF-8 (byte \\xFF)") == 0, msg);
        CHECK(first_invalid_utf8(msg) == std::string::npos);
    }
    // Deep nesting is refused before any recursive walk; a nested value is named by its kind.
    const auto deep = test::write_file("loaders_deep.json", "{\"a\": " + std::string(100000, '[') + std::string(100000, ']') + "}");
    CHECK_THROWS_WITH_AS(Engine::load(deep), doctest::Contains("nests arrays and objects deeper than 64 levels"),
                         InputError);
    rejects("engine_test.json", "e_long.json", [](json& j) { j["fuel_type"] = std::string(5000, 'x'); }, "fuel_type",
            "must be one of diesel, gasoline (got \"" + std::string(40, 'x') + "\"...)", engine);
    rejects("engine_test.json", "e_nested.json", [](json& j) { j["fuel_g_per_s"][1][2] = json::array({json::array()}); },
            "fuel_g_per_s[1][2]", "must be a finite number (got an array)", engine);
    // A byte-order mark carries no data.
    std::ifstream in(test::data("wheel_test.json"));
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    CHECK(Wheel::load(test::write_file("loaders_bom.json", "\xEF\xBB\xBF" + text)).dynamic_radius == 0.3);
}

TEST_CASE("strategy parameter file: ranges, and candidates capped at 1001 (also as a float)") {
    auto write = [](const std::string& name, const std::string& candidates, const std::string& s) {
        return test::write_file(name, "{\"format\": \"hevcpp-strategy\", \"format_version\": 1, \"strategy\": \"ecms\", "
                                      "\"architecture\": \"parallel\", \"parameters\": {\"s\": " + s +
                                      ", \"candidates\": " + candidates + "}}");
    };
    CHECK(StrategyParams::load(write("loaders_ok.json", "101.0", "2.5")).ecms.candidates == 101);
    for (const char* n : {"1e9", "1000000000", "1002"}) {
        const auto p = write("loaders_cand.json", n, "2.5");
        CHECK_THROWS_WITH_AS(StrategyParams::load(p),
                             doctest::Contains((p.string() + ": parameters.candidates: must be <= 1001").c_str()), InputError);
    }
    const auto p = write("loaders_s.json", "51", "1e308");
    CHECK_THROWS_WITH_AS(StrategyParams::load(p), doctest::Contains((p.string() + ": parameters.s: must be <= 1000").c_str()),
                         InputError);
}

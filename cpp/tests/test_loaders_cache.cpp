// The component cache of the loaders: a second load reuses parsed components, an edited file is
// parsed again, a broken one keeps its error.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "../src/io/component_cache.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/vehicle.hpp"
#include "hev/data.hpp"
#include "hev/errors.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/units.hpp"
#include "test_util.hpp"

using namespace hev;

namespace {
std::string read(const std::filesystem::path& p) {
    std::ifstream in(p);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
}
void write(const std::filesystem::path& p, const std::string& text) { std::ofstream(p, std::ios::trunc) << text; }

/// conventional-si with its own copy of the engine file (`engine.json` beside it), the other
/// components where the preset has them.
std::filesystem::path vehicle_with_own_engine(const std::string& name, const std::filesystem::path& engine) {
    const auto src = data::vehicle_path("conventional-si");
    nlohmann::json j = nlohmann::json::parse(read(src));
    for (const char* key : {"gearbox", "wheel"})
        j[key] = (src.parent_path() / j[key].get<std::string>()).lexically_normal().string();
    write(engine, read((src.parent_path() / j["engine"].get<std::string>()).lexically_normal()));
    j["engine"] = engine.filename().string();
    const auto p = engine.parent_path() / name;
    write(p, j.dump(1));
    return p;
}
}  // namespace

TEST_CASE("a second load of a vehicle reuses its parsed components and gives the same car") {
    io::clear_component_cache();
    const auto path = data::vehicle_path("conventional-si");
    const auto first = std::get<ConventionalCar>(io::load_vehicle(path));
    CHECK(io::component_cache_stats().misses == 3);  // engine, gearbox, wheel
    CHECK(io::component_cache_stats().hits == 0);
    const auto second = std::get<ConventionalCar>(io::load_vehicle(path));
    CHECK(io::component_cache_stats().hits == 3);
    CHECK(io::component_cache_stats().entries == 3);
    CHECK(second.engine.fuel.values() == first.engine.fuel.values());
    CHECK(second.gearbox.ratios == first.gearbox.ratios);
    CHECK(second.wheel.dynamic_radius == first.wheel.dynamic_radius);
}

TEST_CASE("a component file rewritten with the same size and time is parsed again") {
    const auto engine = test::temp_dir() / "cache_engine.json";
    const auto vehicle = vehicle_with_own_engine("cache_car.json", engine);
    const auto before = std::get<ConventionalCar>(io::load_vehicle(vehicle));
    const std::string text = read(engine);
    const auto stamp = std::filesystem::last_write_time(engine);
    std::string changed = text;
    const auto at = changed.find("\"idle_speed_rpm\": 800.0");
    REQUIRE(at != std::string::npos);
    changed.replace(at, 23, "\"idle_speed_rpm\": 810.0");
    write(engine, changed);
    std::filesystem::last_write_time(engine, stamp);
    REQUIRE(std::filesystem::file_size(engine) == text.size());
    const auto after = std::get<ConventionalCar>(io::load_vehicle(vehicle));
    CHECK(after.engine.idle_speed == doctest::Approx(before.engine.idle_speed + units::rpm_to_rad_s(10)));
    write(engine, text);
    CHECK(std::get<ConventionalCar>(io::load_vehicle(vehicle)).engine.idle_speed == before.engine.idle_speed);
}

TEST_CASE("a broken component file gives its loader's error every time, also after a good load") {
    const auto engine = test::temp_dir() / "cache_broken_engine.json";
    const auto vehicle = vehicle_with_own_engine("cache_broken_car.json", engine);
    (void)io::load_vehicle(vehicle);
    auto j = nlohmann::json::parse(read(engine));
    j["idle_speed_rpm"] = -5;
    write(engine, j.dump(1));
    std::string direct;
    try {
        (void)Engine::load(engine);
    } catch (const InputError& e) {
        direct = e.what();
    }
    REQUIRE(direct.find(engine.string() + ": idle_speed_rpm: ") == 0);
    for (int i = 0; i < 2; ++i) CHECK_THROWS_WITH_AS((void)io::load_vehicle(vehicle), direct.c_str(), InputError);
}

TEST_CASE("the cache holds a bounded number of components per kind") {
    io::clear_component_cache();
    const auto wheel = read(test::source("maps/wheel_205_55r16.json"));
    const std::size_t files = io::component_cache_capacity + 5;
    for (std::size_t i = 0; i < files; ++i) {
        const auto p = test::temp_dir() / ("cache_wheel_" + std::to_string(i) + ".json");
        write(p, wheel);
        (void)io::load_cached<Wheel>(p);
    }
    CHECK(io::component_cache_stats().misses == files);
    CHECK(io::component_cache_stats().entries == io::component_cache_capacity);
    // The newest entries survived: loading the last file again is a hit.
    (void)io::load_cached<Wheel>(test::temp_dir() / ("cache_wheel_" + std::to_string(files - 1) + ".json"));
    CHECK(io::component_cache_stats().hits == 1);
}

TEST_CASE("threads loading one vehicle at once all get the same car") {
    io::clear_component_cache();
    const auto path = data::vehicle_path("parallel-si");
    const auto reference = std::get<ParallelCar>(io::load_vehicle(path));
    constexpr int threads = 4, loads = 10;
    std::vector<std::thread> pool;
    std::vector<int> same(threads, 0);
    for (int t = 0; t < threads; ++t)
        pool.emplace_back([&, t] {
            for (int i = 0; i < loads; ++i) {
                const auto car = std::get<ParallelCar>(io::load_vehicle(path));
                same[static_cast<std::size_t>(t)] += car.drivetrain.gearbox.ratios == reference.drivetrain.gearbox.ratios &&
                                                     car.machine.efficiency.values() == reference.machine.efficiency.values() &&
                                                     car.battery.cell().name == reference.battery.cell().name;
            }
        });
    for (auto& t : pool) t.join();
    for (const int n : same) CHECK(n == loads);
    const auto stats = io::component_cache_stats();
    CHECK(stats.hits + stats.misses == static_cast<std::size_t>(5 * (threads * loads + 1)));  // engine, gearbox, wheel, machine, cell
    CHECK(stats.entries == 5);
}

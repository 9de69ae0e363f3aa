#include "hev/io/vehicle.hpp"

#include <string>

#include "../vehicle_reader.hpp"
#include "hev/errors.hpp"
#include "hev/units.hpp"

namespace hev {

Architecture architecture_of(const AnyCar& car) {
    return std::visit([](const auto& c) { return architecture_of(c); }, car);
}

namespace io {
namespace {

// A hybrid's own rule stops the engine at standstill: the key would be ignored.
void refuse_stop_start(const JsonReader& r) {
    if (r.has("stop_start"))
        r.fail("stop_start", "is for conventional cars only (a hybrid's engine is off at standstill anyway); remove it");
}

ConventionalCar read_conventional(const JsonReader& r, const std::filesystem::path& path) {
    return read_drivetrain(r, path);
}

ParallelCar read_parallel(const JsonReader& r, const std::filesystem::path& path) {
    refuse_stop_start(r);
    ParallelCar c;
    c.drivetrain = read_drivetrain(r, path);
    c.machine = load_component<Machine>(r, "machine");
    c.battery = read_battery(r);
    c.plug_in = read_plug_in(r, c.battery);
    c.soc_start = read_soc_start(r, c.battery);
    c.regen_share = r.in_range("regenerative_braking_share", vehicle_range::regenerative_braking_share);
    return c;
}

SeriesCar read_series(const JsonReader& r, const std::filesystem::path& path) {
    refuse_stop_start(r);
    namespace range = vehicle_range;
    SeriesCar c;
    c.name = r.has("name") ? r.text("name") : path.stem().string();
    read_body(r, c.body);
    c.engine = load_component<Engine>(r, "engine");
    c.wheel = load_component<Wheel>(r, "wheel");
    c.wheel_count = r.integer_in("wheel_count", 1, range::max_wheels);
    c.final_drive_ratio = r.in_range("final_drive_ratio", range::final_drive_ratio);
    c.final_drive_efficiency = r.in_range("final_drive_efficiency", range::final_drive_efficiency);
    c.auxiliary_power = r.in_range("auxiliary_power_w", range::auxiliary_power_w);
    c.traction = load_component<Machine>(r, "traction_machine");
    c.generator = load_component<Machine>(r, "generator");
    c.battery = read_battery(r);
    c.plug_in = read_plug_in(r, c.battery);
    c.soc_start = read_soc_start(r, c.battery);
    c.regen_share = r.in_range("regenerative_braking_share", range::regenerative_braking_share);
    auto blend = [&](const std::string& key) -> std::optional<double> {
        if (!r.has(key)) return std::nullopt;
        const double w = units::rpm_to_rad_s(r.in_range(key, range::engine_speed_rpm));
        if (!(w > c.engine.idle_speed) || w > std::min(c.engine.max_speed(), c.generator.max_speed()))
            r.fail(key, "must lie above the engine's idle speed and within the engine's and the generator's speed range");
        return w;
    };
    c.oop_blend_speed = blend("oop_blend_speed_rpm");
    c.oop_nox_blend_speed = blend("oop_nox_blend_speed_rpm");
    // The wheels and EM1 (through the reduction) always turn with the car: lumped into M_eq.
    const double radius = c.wheel.dynamic_radius;
    c.body.wheel_inertia_mass = (c.wheel_count * c.wheel.inertia +
                                 c.traction.inertia * c.final_drive_ratio * c.final_drive_ratio) /
                                (radius * radius);
    return c;
}

/// The file parsed once, its architecture among `allowed`, read by that architecture's reader.
AnyCar read(const std::filesystem::path& path, const std::vector<std::string>& allowed) {
    auto r = JsonReader::open(path);
    r.expect_format("hevcpp-vehicle", 1);
    const auto a = r.choice("architecture", allowed);
    AnyCar car = a == "conventional" ? AnyCar(read_conventional(r, path))
                 : a == "parallel"   ? AnyCar(read_parallel(r, path))
                                     : AnyCar(read_series(r, path));
    r.finish();
    return car;
}

}  // namespace

AnyCar load_vehicle(const std::filesystem::path& path) { return read(path, {"conventional", "parallel", "series"}); }
ConventionalCar load_conventional_car(const std::filesystem::path& path) {
    return std::get<ConventionalCar>(read(path, {"conventional"}));
}
ParallelCar load_parallel_car(const std::filesystem::path& path) { return std::get<ParallelCar>(read(path, {"parallel"})); }
SeriesCar load_series_car(const std::filesystem::path& path) { return std::get<SeriesCar>(read(path, {"series"})); }

}  // namespace io
}  // namespace hev

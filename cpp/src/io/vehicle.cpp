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

// A hybrid draws its auxiliaries from the battery: no crankshaft load, no alternator.
void refuse_engine_accessories(const JsonReader& r) {
    for (const char* key : {"auxiliary_load", "alternator_efficiency"})
        if (r.has(key)) r.fail(key, "is for conventional cars only (a hybrid draws its auxiliaries from the battery); remove it");
}

ConventionalCar read_conventional(const JsonReader& r, const std::filesystem::path& path) {
    return read_drivetrain(r, path);
}

ParallelCar read_parallel(const JsonReader& r, const std::filesystem::path& path) {
    refuse_stop_start(r);
    refuse_engine_accessories(r);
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
    refuse_engine_accessories(r);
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

/// The BAS's regenerative braking (docs/file-formats.md): the per-gear driveability limit on
/// accelerator release and the machine's share once the driver brakes.
void read_bas_braking(const JsonReader& r, BasCar& c) {
    const auto b = r.object("regenerative_braking");
    const auto rel = b.object("release_limit");
    const Axis speed = rel.axis_in("engine_speed_rpm", vehicle_range::engine_speed_rpm, units::rpm_to_rad_s(1.0));
    const auto gears = static_cast<std::size_t>(c.drivetrain.gearbox.gears());
    const auto& rows = rel.node("torque_nm");
    if (rows.is_array() && rows.size() != gears)
        rel.fail("torque_nm", "needs one row per gear of the gearbox (" + std::to_string(gears) + " rows, gear 1 first; got " +
                                  std::to_string(rows.size()) + ")");
    const auto torque = rel.matrix_in("torque_nm", gears, static_cast<std::size_t>(speed.size()), Range::closed(0, 10000));
    for (std::size_t g = 0; g < gears; ++g) {
        const auto first = torque.begin() + static_cast<std::ptrdiff_t>(g * static_cast<std::size_t>(speed.size()));
        c.release_braking_torque.emplace_back(speed, std::vector<double>(first, first + speed.size()),
                                              rel.file() + ": " + rel.field("torque_nm"));
    }
    rel.finish();
    const auto sh = b.object("brake_share");
    c.max_braking_deceleration = sh.in_range("max_deceleration_m_s2", Range::left_open(0, 30));
    const Axis pedal = sh.axis_in("pedal", Range::closed(0, 1));
    const Axis v = sh.axis_in("speed_kmh", Range::closed(0, 1000), units::kmh_to_m_s(1.0));
    auto share = sh.matrix_in("share", static_cast<std::size_t>(pedal.size()), static_cast<std::size_t>(v.size()),
                              Range::closed(0, 1));
    c.brake_share = Table2D(pedal, v, std::move(share), sh.file() + ": " + sh.field("share"));
    sh.finish();
    b.finish();
}

BasCar read_bas(const JsonReader& r, const std::filesystem::path& path) {
    refuse_stop_start(r);
    BasCar c;
    c.drivetrain = read_drivetrain(r, path);
    c.machine = load_component<Machine>(r, "machine");
    const auto belt = r.object("belt");
    c.belt_ratio = belt.in_range("ratio", Range::left_open(0, 10));
    c.belt_efficiency = belt.in_range("efficiency", Range::left_open(0, 1));
    // The machine turns with the engine: it must reach the engine's top speed through the belt.
    if (c.belt_ratio * c.drivetrain.engine.max_speed() > c.machine.max_speed() * (1 + 1e-9))
        belt.fail("ratio", "turns the machine beyond its speed range at the engine's top speed (" +
                               show(c.belt_ratio * units::rad_s_to_rpm(c.drivetrain.engine.max_speed())) + " rpm > " +
                               show(units::rad_s_to_rpm(c.machine.max_speed())) + " rpm)");
    belt.finish();
    c.battery = read_battery(r);
    c.plug_in = read_plug_in(r, c.battery);
    c.soc_start = read_soc_start(r, c.battery);
    read_bas_braking(r, c);
    return c;
}

/// The file parsed once, its architecture among `allowed`, read by that architecture's reader.
AnyCar read(const std::filesystem::path& path, const std::vector<std::string>& allowed) {
    auto r = JsonReader::open(path);
    r.expect_format("hevcpp-vehicle", 1);
    const auto a = r.choice("architecture", allowed);
    AnyCar car = a == "conventional" ? AnyCar(read_conventional(r, path))
                 : a == "parallel"   ? AnyCar(read_parallel(r, path))
                 : a == "series"     ? AnyCar(read_series(r, path))
                                     : AnyCar(read_bas(r, path));
    r.finish();
    return car;
}

}  // namespace

AnyCar load_vehicle(const std::filesystem::path& path) { return read(path, {"conventional", "parallel", "series", "bas"}); }
ConventionalCar load_conventional_car(const std::filesystem::path& path) {
    return std::get<ConventionalCar>(read(path, {"conventional"}));
}
ParallelCar load_parallel_car(const std::filesystem::path& path) { return std::get<ParallelCar>(read(path, {"parallel"})); }
SeriesCar load_series_car(const std::filesystem::path& path) { return std::get<SeriesCar>(read(path, {"series"})); }
BasCar load_bas_car(const std::filesystem::path& path) { return std::get<BasCar>(read(path, {"bas"})); }

}  // namespace io
}  // namespace hev

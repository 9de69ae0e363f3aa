#pragma once
// Reading the parts of a vehicle file that several architectures share. Internal to the loaders.
#include <filesystem>
#include <string>

#include "hev/components/battery.hpp"
#include "hev/vehicle/cars.hpp"
#include "io/component_cache.hpp"
#include "json_reader.hpp"

namespace hev::io {

/// Loads the component file named by `key`, a path relative to the vehicle file (parsed once
/// while its bytes stay the same: io/component_cache.hpp).
template <class Component>
Component load_component(const JsonReader& r, const std::string& key) {
    const auto p = r.path(key);
    if (!path_exists(p)) r.fail(key, "refers to a file that does not exist: " + p.string());
    return load_cached<Component>(p);
}

/// The physical ranges of the vehicle file's keys that every architecture shares
/// (docs/file-formats.md lists the same numbers).
namespace vehicle_range {
inline const Range mass_kg = Range::closed(50, 100000);
inline const Range cw_a_m2 = Range::left_open(0, 20);
inline const Range rolling_resistance = Range::closed(0, 0.1);
inline const Range air_density_kg_per_m3 = Range::closed(0.5, 2);
inline constexpr int max_wheels = 64;
inline const Range final_drive_ratio = Range::closed(0.2, 30);
inline const Range final_drive_efficiency = Range::closed(0.5, 1);
inline const Range auxiliary_power_w = Range::closed(0, 50000);
inline const Range engine_speed_rpm = Range::closed(0, 30000);
inline const Range soc_start = Range::closed(0, 1);
inline const Range regenerative_braking_share = Range::left_open(0, 1);
}  // namespace vehicle_range

/// Mass, drag, rolling resistance and air density into `body` (wheel inertia not yet).
void read_body(const JsonReader& r, Body& body);

/// Body, wheels, engine, gearbox, final drive, auxiliaries and driver settings.
ConventionalCar read_drivetrain(const JsonReader& r, const std::filesystem::path& path);

/// The `battery` object: cell file, layout, SOC window, thermal and derating settings.
Battery read_battery(const JsonReader& r);

/// `soc_start`, within [0, 1] and the battery's SOC window.
double read_soc_start(const JsonReader& r, const Battery& battery);

/// `plug_in`: a plug-in car must store enough to drive on electricity, at least 3 kWh nominal.
bool read_plug_in(const JsonReader& r, const Battery& battery);

}  // namespace hev::io

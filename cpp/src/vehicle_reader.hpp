#pragma once
// Reading the parts of a vehicle file that several architectures share. Internal to the loaders.
#include <filesystem>
#include <string>

#include "hev/components/battery.hpp"
#include "hev/powertrains/conventional.hpp"
#include "json_reader.hpp"

namespace hev::io {

/// Loads the component file named by `key`, a path relative to the vehicle file.
template <class Component>
Component load_component(const JsonReader& r, const std::string& key) {
    const auto p = r.path(key);
    if (!std::filesystem::exists(p)) r.fail(key, "refers to a file that does not exist: " + p.string());
    return Component::load(p);
}

/// Body, wheels, engine, gearbox, final drive, auxiliaries and driver settings.
ConventionalCar read_drivetrain(const JsonReader& r, const std::filesystem::path& path);

/// The `battery` object: cell file, layout, SOC window, thermal and derating settings.
Battery read_battery(const JsonReader& r);

}  // namespace hev::io

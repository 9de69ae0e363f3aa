#pragma once
// Reading `hevcpp-vehicle` files (docs/file-formats.md) into cars (hev/vehicle/cars.hpp). The
// one place that maps a file to its architecture: the file is parsed once, its component files
// read and every key checked; errors are InputError `FILE: FIELD: RULE`.
#include <filesystem>
#include <variant>

#include "hev/vehicle/cars.hpp"

namespace hev {

enum class Architecture { conventional, parallel, series, bas };

/// A car of any architecture, as a vehicle file describes it.
using AnyCar = std::variant<ConventionalCar, ParallelCar, SeriesCar, BasCar>;

constexpr Architecture architecture_of(const ConventionalCar&) { return Architecture::conventional; }
constexpr Architecture architecture_of(const ParallelCar&) { return Architecture::parallel; }
constexpr Architecture architecture_of(const SeriesCar&) { return Architecture::series; }
constexpr Architecture architecture_of(const BasCar&) { return Architecture::bas; }
Architecture architecture_of(const AnyCar& car);

namespace io {

/// The car a vehicle file describes, of the architecture its `architecture` key names.
AnyCar load_vehicle(const std::filesystem::path& path);

/// A vehicle file that must describe a car of one architecture (InputError otherwise).
ConventionalCar load_conventional_car(const std::filesystem::path& path);
ParallelCar load_parallel_car(const std::filesystem::path& path);
SeriesCar load_series_car(const std::filesystem::path& path);
BasCar load_bas_car(const std::filesystem::path& path);

}  // namespace io
}  // namespace hev

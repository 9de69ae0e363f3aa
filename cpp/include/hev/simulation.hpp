#pragma once
// Any vehicle file over any cycle with the vehicle's default strategy: the one entry point the
// CLI and the Python `simulate` share. Conventional cars follow their own driving rules;
// hybrids run their default rule-based strategy.
#include <filesystem>
#include <string>

#include "hev/cycle.hpp"
#include "hev/io/vehicle.hpp"
#include "hev/kernel.hpp"

namespace hev {

std::string to_string(Architecture a);
/// Reads only the `architecture` key of a vehicle file (InputError when missing or unknown).
Architecture architecture_of(const std::filesystem::path& vehicle_file);

struct Run {
    std::string vehicle;             ///< the vehicle's name
    Architecture architecture = Architecture::conventional;
    Result result;
    History history;                 ///< empty unless asked for
};

/// A loaded car over `cycle` with its default strategy; the car is copied into the problem.
Run simulate_default(const ConventionalCar& car, const Cycle& cycle, const SimOptions& options, bool with_history);
Run simulate_default(const ParallelCar& car, const Cycle& cycle, const SimOptions& options, bool with_history);
Run simulate_default(const SeriesCar& car, const Cycle& cycle, const SimOptions& options, bool with_history);
Run simulate_default(const BasCar& car, const Cycle& cycle, const SimOptions& options, bool with_history);
Run simulate_default(const AnyCar& car, const Cycle& cycle, const SimOptions& options, bool with_history);
/// A vehicle file, loaded once (io::load_vehicle), over `cycle` with its default strategy.
Run simulate_default(const std::filesystem::path& vehicle_file, const Cycle& cycle, const SimOptions& options,
                     bool with_history);

}  // namespace hev

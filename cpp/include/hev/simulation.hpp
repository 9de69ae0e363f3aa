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

Run simulate_default(const std::filesystem::path& vehicle_file, const Cycle& cycle, const SimOptions& options,
                     bool with_history);

}  // namespace hev

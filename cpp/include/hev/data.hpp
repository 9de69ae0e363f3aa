#pragma once
// Where the shipped defaults live, and how names become files.
//
// The data root holds `maps/` (components and `maps/vehicles/NAME.json`) and `cycles/NAME.csv`.
// It is, in order: the root set with set_root (the Python package sets its own), the
// environment variable HEVCPP_DATA, `../data` beside the running executable (the installed
// package), and the source tree this library was built from.
#include <filesystem>
#include <string>
#include <vector>

namespace hev::data {

void set_root(const std::filesystem::path& root);
std::filesystem::path root();

std::vector<std::string> vehicle_presets();
std::vector<std::string> cycle_presets();

/// A preset name (`conventional-ci`) or a path to a vehicle file; throws InputError listing
/// the presets when the name is unknown.
std::filesystem::path vehicle_path(const std::string& name_or_path);
/// A preset name (`nedc`) or a path to a cycle CSV.
std::filesystem::path cycle_path(const std::string& name_or_path);

}  // namespace hev::data

#pragma once
// Helpers shared by the ctest suites: test data paths and mutated copies of JSON files.
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>

namespace hev::test {

inline std::filesystem::path data(const std::string& name) { return std::filesystem::path(HEV_TEST_DATA) / name; }
inline std::filesystem::path source(const std::string& rel) { return std::filesystem::path(HEV_SOURCE_DIR) / rel; }

inline std::filesystem::path temp_dir() {
    auto d = std::filesystem::temp_directory_path() / "hevcpp-tests";
    std::filesystem::create_directories(d);
    return d;
}

inline std::filesystem::path write_file(const std::string& name, const std::string& text) {
    const auto p = temp_dir() / name;
    std::ofstream(p) << text;
    return p;
}

/// Copies `src` (JSON) to the temp folder as `name` after applying `edit`; relative component
/// paths keep working because the copy records absolute ones where asked.
inline std::filesystem::path mutate(const std::filesystem::path& src, const std::string& name,
                                    const std::function<void(nlohmann::json&)>& edit) {
    nlohmann::json j;
    std::ifstream(src) >> j;
    edit(j);
    return write_file(name, j.dump(1));
}

}  // namespace hev::test

#include "hev/data.hpp"

#include <algorithm>
#include <cstdlib>
#include <mutex>
#include <system_error>

#include "hev/errors.hpp"

namespace hev::data {

namespace {
std::mutex root_mutex;
std::filesystem::path explicit_root;

bool is_root(const std::filesystem::path& p) {
    std::error_code ec;
    return std::filesystem::is_directory(p / "maps" / "vehicles", ec) && std::filesystem::is_directory(p / "cycles", ec);
}

std::vector<std::string> names(const std::filesystem::path& dir, const std::string& ext) {
    std::vector<std::string> out;
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec))
        if (entry.path().extension() == ext) out.push_back(entry.path().stem().string());
    std::sort(out.begin(), out.end());
    return out;
}

std::filesystem::path resolve(const std::string& name, const std::filesystem::path& dir, const std::string& ext,
                              const std::string& what) {
    const std::filesystem::path p(name);
    const bool looks_like_path = name.find('/') != std::string::npos || p.extension() == ext;
    // Lookups that cannot even be made (a name too long, say) count as "does not exist".
    std::error_code ec;
    const bool exists = std::filesystem::exists(p, ec) && !ec;
    if (looks_like_path || exists) {
        if (!exists) throw InputError(name, "(file)", "does not exist");
        return p;
    }
    const auto candidate = dir / (name + ext);
    if (std::filesystem::exists(candidate, ec) && !ec) return candidate;
    std::string list;
    for (const auto& n : names(dir, ext)) list += (list.empty() ? "" : ", ") + n;
    throw InputError(name, what, "unknown preset (valid: " + list + ") and no such file");
}
}  // namespace

void set_root(const std::filesystem::path& r) {
    std::lock_guard lock(root_mutex);
    explicit_root = r;
}

std::filesystem::path root() {
    {
        std::lock_guard lock(root_mutex);
        if (!explicit_root.empty()) return explicit_root;
    }
    if (const char* env = std::getenv("HEVCPP_DATA"); env && *env) return env;
    std::error_code ec;
    const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
    if (!ec && is_root(exe.parent_path().parent_path() / "data")) return exe.parent_path().parent_path() / "data";
    // An installed C++ package: PREFIX/bin/hevsim beside PREFIX/share/hevcpp, or where it was installed.
    if (!ec && is_root(exe.parent_path().parent_path() / "share" / "hevcpp"))
        return exe.parent_path().parent_path() / "share" / "hevcpp";
#ifdef HEV_INSTALL_DATA_DIR
    if (is_root(HEV_INSTALL_DATA_DIR)) return HEV_INSTALL_DATA_DIR;
#endif
#ifdef HEV_SOURCE_DATA_DIR
    if (is_root(HEV_SOURCE_DATA_DIR)) return HEV_SOURCE_DATA_DIR;
#endif
    throw InputError("(data)", "root", "shipped data not found: set HEVCPP_DATA to the folder holding maps/ and cycles/");
}

std::vector<std::string> vehicle_presets() { return names(root() / "maps" / "vehicles", ".json"); }
std::vector<std::string> cycle_presets() { return names(root() / "cycles", ".csv"); }

std::filesystem::path vehicle_path(const std::string& name) {
    return resolve(name, root() / "maps" / "vehicles", ".json", "vehicle");
}
std::filesystem::path cycle_path(const std::string& name) {
    return resolve(name, root() / "cycles", ".csv", "cycle");
}

}  // namespace hev::data

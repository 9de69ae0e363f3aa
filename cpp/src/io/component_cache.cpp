#include "component_cache.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <typeindex>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/vehicle.hpp"

namespace hev::io {

namespace {

/// The bytes of a regular file; nullopt where it cannot be read (the loader then reports why).
/// Opened without blocking and checked on the descriptor, so that a FIFO put in a file's place
/// never stalls the lookup.
std::optional<std::string> file_bytes(const std::filesystem::path& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) return std::nullopt;
    std::optional<std::string> bytes;
    struct stat st {};
    if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) {
        std::string text(static_cast<std::size_t>(st.st_size), '\0');
        std::size_t got = 0;
        bool failed = false;
        while (true) {
            if (got == text.size()) text.resize(got + 4096);  // the file grew since fstat
            const ssize_t n = ::read(fd, text.data() + got, text.size() - got);
            if (n < 0) {
                failed = true;
                break;
            }
            if (n == 0) break;
            got += static_cast<std::size_t>(n);
        }
        if (!failed) {
            text.resize(got);
            bytes = std::move(text);
        }
    }
    ::close(fd);
    return bytes;
}

struct Entry {
    std::type_index kind;
    std::string path;
    std::string bytes;
    std::shared_ptr<const void> component;
    std::uint64_t last_use = 0;
};

class Cache {
public:
    std::shared_ptr<const void> find(std::type_index kind, const std::string& path, const std::string& bytes) {
        const std::lock_guard lock(mutex_);
        for (auto& e : entries_)
            if (e.kind == kind && e.path == path && e.bytes == bytes) {
                e.last_use = ++clock_;
                ++hits_;
                return e.component;
            }
        ++misses_;
        return nullptr;
    }

    /// Replaces the entry of the same kind and path, else evicts that kind's least recently used
    /// entry when the kind is full.
    void insert(std::type_index kind, const std::string& path, std::string bytes, std::shared_ptr<const void> c) {
        const std::lock_guard lock(mutex_);
        auto same = [&](const Entry& e) { return e.kind == kind && e.path == path; };
        entries_.erase(std::remove_if(entries_.begin(), entries_.end(), same), entries_.end());
        const auto of_kind = std::count_if(entries_.begin(), entries_.end(), [&](const Entry& e) { return e.kind == kind; });
        if (static_cast<std::size_t>(of_kind) >= component_cache_capacity) {
            auto oldest = entries_.end();
            for (auto it = entries_.begin(); it != entries_.end(); ++it)
                if (it->kind == kind && (oldest == entries_.end() || it->last_use < oldest->last_use)) oldest = it;
            entries_.erase(oldest);
        }
        entries_.push_back({kind, path, std::move(bytes), std::move(c), ++clock_});
    }

    ComponentCacheStats stats() {
        const std::lock_guard lock(mutex_);
        return {hits_, misses_, entries_.size()};
    }

    void clear() {
        const std::lock_guard lock(mutex_);
        entries_.clear();
        hits_ = misses_ = 0;
    }

private:
    std::mutex mutex_;
    std::vector<Entry> entries_;  // a few dozen at most: a linear search beats hashing 100 kB keys
    std::uint64_t clock_ = 0;
    std::size_t hits_ = 0, misses_ = 0;
};

Cache& cache() {
    static Cache c;
    return c;
}

}  // namespace

template <class Component>
Component load_cached(const std::filesystem::path& path) {
    const std::type_index kind(typeid(Component));
    const std::string key = path.string();
    auto before = file_bytes(path);
    if (before)
        if (auto hit = cache().find(kind, key, *before)) return *static_cast<const Component*>(hit.get());
    auto parsed = std::make_shared<const Component>(Component::load(path));
    // Cached only if the file did not change while it was parsed: the entry's bytes must be
    // the ones its component was made of.
    const auto after = file_bytes(path);
    if (before && after && *before == *after) cache().insert(kind, key, std::move(*before), parsed);
    return *parsed;
}

template Engine load_cached<Engine>(const std::filesystem::path&);
template Gearbox load_cached<Gearbox>(const std::filesystem::path&);
template Wheel load_cached<Wheel>(const std::filesystem::path&);
template Machine load_cached<Machine>(const std::filesystem::path&);
template Cell load_cached<Cell>(const std::filesystem::path&);

ComponentCacheStats component_cache_stats() { return cache().stats(); }
void clear_component_cache() { cache().clear(); }

}  // namespace hev::io

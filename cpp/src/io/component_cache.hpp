#pragma once
// Parsed component files, reused while a file's bytes stay the same. Internal to the loaders.
//
// Reading a vehicle costs almost only the parse of its component maps (a gearbox file is
// 100 kB of numbers); a second load of the same preset, or of a vehicle file that names the same
// component files, copies the parsed components instead. An entry is the path as the loader
// names it, the file's bytes and the component `Component::load` made of them: a lookup reads
// the file and compares every byte, so an edited file is always parsed again, however fast it
// was rewritten (a timestamp can miss a same-size rewrite within its resolution). A file that
// fails to load is never cached, so errors stay those of `Component::load`.
//
// Thread-safe; at most `component_cache_capacity` entries per component kind, the least
// recently used evicted first.
#include <cstddef>
#include <filesystem>

namespace hev::io {

inline constexpr std::size_t component_cache_capacity = 32;

/// `Component::load(path)`, or a copy of the component parsed from the same bytes at `path`.
/// Instantiated for Engine, Gearbox, Wheel, Machine and Cell.
template <class Component>
Component load_cached(const std::filesystem::path& path);

struct ComponentCacheStats {
    std::size_t hits = 0;     ///< loads answered from the cache
    std::size_t misses = 0;   ///< loads that parsed the file
    std::size_t entries = 0;  ///< components held, all kinds together
};
ComponentCacheStats component_cache_stats();
/// Drops every entry (and resets the counters).
void clear_component_cache();

}  // namespace hev::io

#pragma once
// Validating reader over one JSON document: every error names the file, the field and the
// rule; every key must be consumed (unknown keys are typos); every number is checked against
// a physical range. Internal to the loaders.
#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "hev/errors.hpp"
#include "hev/table.hpp"

namespace hev::io {

/// \brief The physical range of a value, with open or closed ends, printed as docs/file-formats.md
/// writes it: `[0, 0.1]`, `(0, 100000]`. A range of temperatures in K adds a hint to values
/// that look like degrees Celsius.
struct Range {
    double lo = 0, hi = 0;
    bool lo_open = false, hi_open = false;
    bool kelvin = false;

    static Range closed(double lo, double hi) { return {lo, hi, false, false, false}; }      ///< [lo, hi]
    static Range left_open(double lo, double hi) { return {lo, hi, true, false, false}; }    ///< (lo, hi]
    static Range right_open(double lo, double hi) { return {lo, hi, false, true, false}; }   ///< [lo, hi)
    static Range open(double lo, double hi) { return {lo, hi, true, true, false}; }          ///< (lo, hi)
    static Range kelvin_closed(double lo, double hi) { return {lo, hi, false, false, true}; }  ///< [lo, hi] K

    bool contains(double v) const;
    std::string text() const;
    /// "must be > lo (range (lo, hi]; got v)", naming the broken side, plus the °C hint where it applies.
    std::string rule(double v) const;
};

/// Formats a number for messages: shortest of %g with up to 10 significant digits.
std::string show(double v);

/// Whether `path` names an existing file system entry; false (never an exception) also where
/// the name cannot be looked up at all (too long, a component not a folder, no permission).
bool path_exists(const std::filesystem::path& path) noexcept;

/// The bytes of a text file: refuses a missing file, a directory and bytes that are not UTF-8
/// (naming the line and the byte), and drops a leading UTF-8 byte-order mark.
std::string read_text_file(const std::filesystem::path& path);

class JsonReader {
public:
    /// Parses `path`; a missing file, a directory, bytes that are not UTF-8 or a syntax error is
    /// an InputError naming the file.
    static JsonReader open(const std::filesystem::path& path);
    JsonReader(std::string file, std::string prefix, const nlohmann::json* node,
               std::shared_ptr<nlohmann::json> owner);

    /// Checks the `format` and `format_version` keys.
    void expect_format(const std::string& format, int version);
    /// Throws on keys that were never read (except the free-text ones).
    void finish() const;

    bool has(const std::string& key) const;
    [[noreturn]] void fail(const std::string& key, const std::string& rule) const;

    /// A finite number, without a range: only for values checked against others right after.
    double number(const std::string& key) const;
    /// A finite number within `range`.
    double in_range(const std::string& key, const Range& range) const;
    /// A whole number within [lo, hi]; a whole-valued float (2.0, 1e3) counts, as JSON writers
    /// of some languages emit them.
    int integer_in(const std::string& key, int lo, int hi) const;
    bool boolean(const std::string& key) const;
    std::string text(const std::string& key) const;
    std::string choice(const std::string& key, const std::vector<std::string>& allowed) const;
    /// Arrays of finite numbers within `range`, of any length or of `n` values.
    std::vector<double> vector_in(const std::string& key, const Range& range) const;
    std::vector<double> vector_in(const std::string& key, std::size_t n, const Range& range) const;
    /// Rectangular rows × cols matrix within `range`, flattened row-major; errors name [i][j].
    std::vector<double> matrix_in(const std::string& key, std::size_t rows, std::size_t cols,
                                  const Range& range) const;
    /// Strictly increasing axis within `range` (in the file's unit), then multiplied by `scale`.
    Axis axis_in(const std::string& key, const Range& range, double scale = 1.0) const;
    JsonReader object(const std::string& key) const;
    /// Resolves a path relative to this file's folder.
    std::filesystem::path path(const std::string& key) const;

    const std::string& file() const { return file_; }
    std::string field(const std::string& key) const { return prefix_ + key; }
    const nlohmann::json& node(const std::string& key) const;

    /// Checks each value of a 1-D array (e.g. one derived from the file's values), naming key[i].
    void check_each(const std::string& key, const std::vector<double>& v, const Range& range) const;
    void check_each(const std::string& key, const std::vector<double>& v,
                    const std::function<bool(double)>& ok, const std::string& rule) const;

private:
    double element(const nlohmann::json& e, const std::string& at, const Range& range) const;

    std::string file_;
    std::string prefix_;
    const nlohmann::json* node_;
    std::shared_ptr<nlohmann::json> owner_;
    mutable std::set<std::string> used_;
};

}  // namespace hev::io

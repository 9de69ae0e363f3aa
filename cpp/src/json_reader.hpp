#pragma once
// Validating reader over one JSON document: every error names the file, the field and the
// rule; every key must be consumed (unknown keys are typos). Internal to the loaders.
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

class JsonReader {
public:
    /// Parses `path`; a missing file or a syntax error is an InputError naming the file.
    static JsonReader open(const std::filesystem::path& path);
    JsonReader(std::string file, std::string prefix, const nlohmann::json* node,
               std::shared_ptr<nlohmann::json> owner);

    /// Checks the `format` and `format_version` keys.
    void expect_format(const std::string& format, int version);
    /// Throws on keys that were never read (except the free-text ones).
    void finish() const;

    bool has(const std::string& key) const;
    [[noreturn]] void fail(const std::string& key, const std::string& rule) const;

    double number(const std::string& key) const;
    double positive(const std::string& key) const;
    double non_negative(const std::string& key) const;
    double fraction(const std::string& key) const;  ///< in (0, 1]
    int integer(const std::string& key, int min_value) const;
    bool boolean(const std::string& key) const;
    std::string text(const std::string& key) const;
    std::string choice(const std::string& key, const std::vector<std::string>& allowed) const;
    std::vector<double> vector(const std::string& key) const;
    std::vector<double> vector(const std::string& key, std::size_t n) const;
    /// Rectangular rows × cols matrix, flattened row-major.
    std::vector<double> matrix(const std::string& key, std::size_t rows, std::size_t cols) const;
    /// Strictly increasing finite axis.
    Axis axis(const std::string& key, double scale = 1.0) const;
    JsonReader object(const std::string& key) const;
    /// Resolves a path relative to this file's folder.
    std::filesystem::path path(const std::string& key) const;

    const std::string& file() const { return file_; }
    std::string field(const std::string& key) const { return prefix_ + key; }
    const nlohmann::json& node(const std::string& key) const;

    /// Checks each value with `ok`, naming the first offender.
    void check_each(const std::string& key, const std::vector<double>& v,
                    const std::function<bool(double)>& ok, const std::string& rule) const;

private:
    std::string file_;
    std::string prefix_;
    const nlohmann::json* node_;
    std::shared_ptr<nlohmann::json> owner_;
    mutable std::set<std::string> used_;
};

}  // namespace hev::io

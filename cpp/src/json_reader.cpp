#include "json_reader.hpp"

#include <cmath>
#include <fstream>
#include <sstream>

namespace hev::io {

namespace {
const std::set<std::string> free_text = {"name", "description", "provenance", "notes"};

std::string show(double v) {
    std::ostringstream s;
    s << v;
    return s.str();
}
}  // namespace

JsonReader JsonReader::open(const std::filesystem::path& path) {
    std::ifstream in(path);
    if (!in) throw InputError(path.string(), "(file)", "cannot be opened (missing or unreadable)");
    auto doc = std::make_shared<nlohmann::json>();
    try {
        in >> *doc;
    } catch (const nlohmann::json::exception& e) {
        throw InputError(path.string(), "(file)", std::string("is not valid JSON: ") + e.what());
    }
    if (!doc->is_object()) throw InputError(path.string(), "(file)", "must hold a JSON object");
    return JsonReader(path.string(), "", doc.get(), doc);
}

JsonReader::JsonReader(std::string file, std::string prefix, const nlohmann::json* node,
                       std::shared_ptr<nlohmann::json> owner)
    : file_(std::move(file)), prefix_(std::move(prefix)), node_(node), owner_(std::move(owner)) {}

void JsonReader::fail(const std::string& key, const std::string& rule) const {
    throw InputError(file_, field(key), rule);
}

bool JsonReader::has(const std::string& key) const { return node_->contains(key); }

const nlohmann::json& JsonReader::node(const std::string& key) const {
    auto it = node_->find(key);
    if (it == node_->end()) fail(key, "is required but missing");
    used_.insert(key);
    return *it;
}

void JsonReader::expect_format(const std::string& format, int version) {
    const std::string got = text("format");
    if (got != format) fail("format", "must be \"" + format + "\" (got \"" + got + "\")");
    const int v = integer("format_version", 1);
    if (v != version)
        fail("format_version", "must be " + std::to_string(version) + " (got " + std::to_string(v) + ")");
}

void JsonReader::finish() const {
    for (auto it = node_->begin(); it != node_->end(); ++it)
        if (!used_.count(it.key()) && !free_text.count(it.key()))
            fail(it.key(), "unknown key (check its spelling and unit suffix)");
}

double JsonReader::number(const std::string& key) const {
    const auto& n = node(key);
    if (!n.is_number()) fail(key, "must be a number");
    const double v = n.get<double>();
    if (!std::isfinite(v)) fail(key, "must be finite");
    return v;
}

double JsonReader::positive(const std::string& key) const {
    const double v = number(key);
    if (!(v > 0)) fail(key, "must be > 0 (got " + show(v) + ")");
    return v;
}

double JsonReader::non_negative(const std::string& key) const {
    const double v = number(key);
    if (!(v >= 0)) fail(key, "must be >= 0 (got " + show(v) + ")");
    return v;
}

double JsonReader::fraction(const std::string& key) const {
    const double v = number(key);
    if (!(v > 0 && v <= 1)) fail(key, "must be in (0, 1] (got " + show(v) + ")");
    return v;
}

int JsonReader::integer(const std::string& key, int min_value) const {
    const auto& n = node(key);
    if (!n.is_number_integer()) fail(key, "must be an integer");
    const auto v = n.get<long long>();
    if (v < min_value) fail(key, "must be >= " + std::to_string(min_value) + " (got " + std::to_string(v) + ")");
    return static_cast<int>(v);
}

bool JsonReader::boolean(const std::string& key) const {
    const auto& n = node(key);
    if (!n.is_boolean()) fail(key, "must be true or false");
    return n.get<bool>();
}

std::string JsonReader::text(const std::string& key) const {
    const auto& n = node(key);
    if (!n.is_string()) fail(key, "must be a string");
    return n.get<std::string>();
}

std::string JsonReader::choice(const std::string& key, const std::vector<std::string>& allowed) const {
    const std::string v = text(key);
    std::string list;
    for (const auto& a : allowed) {
        if (a == v) return v;
        list += (list.empty() ? "" : ", ") + a;
    }
    fail(key, "must be one of " + list + " (got \"" + v + "\")");
}

std::vector<double> JsonReader::vector(const std::string& key) const {
    const auto& n = node(key);
    if (!n.is_array()) fail(key, "must be an array of numbers");
    std::vector<double> out;
    out.reserve(n.size());
    for (std::size_t i = 0; i < n.size(); ++i) {
        const auto& e = n[i];
        const std::string at = key + "[" + std::to_string(i) + "]";
        // JSON has no NaN; files written by tools often carry null or the string "NaN" instead.
        if (!e.is_number()) fail(at, "must be a finite number (got " + e.dump() + ")");
        const double v = e.get<double>();
        if (!std::isfinite(v)) fail(at, "must be finite");
        out.push_back(v);
    }
    return out;
}

std::vector<double> JsonReader::vector(const std::string& key, std::size_t n) const {
    auto v = vector(key);
    if (v.size() != n)
        fail(key, "must have " + std::to_string(n) + " values (got " + std::to_string(v.size()) + ")");
    return v;
}

std::vector<double> JsonReader::matrix(const std::string& key, std::size_t rows, std::size_t cols) const {
    const auto& n = node(key);
    if (!n.is_array()) fail(key, "must be an array of rows");
    if (n.size() != rows)
        fail(key, "must have " + std::to_string(rows) + " rows (got " + std::to_string(n.size()) + ")");
    std::vector<double> out;
    out.reserve(rows * cols);
    for (std::size_t i = 0; i < rows; ++i) {
        const auto& row = n[i];
        const std::string at = key + "[" + std::to_string(i) + "]";
        if (!row.is_array() || row.size() != cols)
            fail(at, "must be a row of " + std::to_string(cols) + " numbers (ragged table)");
        for (std::size_t j = 0; j < cols; ++j) {
            const auto& e = row[j];
            const std::string atj = at + "[" + std::to_string(j) + "]";
            if (!e.is_number()) fail(atj, "must be a finite number (got " + e.dump() + ")");
            const double v = e.get<double>();
            if (!std::isfinite(v)) fail(atj, "must be finite");
            out.push_back(v);
        }
    }
    return out;
}

Axis JsonReader::axis(const std::string& key, double scale) const {
    auto v = vector(key);
    if (v.size() < 2) fail(key, "needs at least 2 points");
    for (std::size_t i = 1; i < v.size(); ++i)
        if (!(v[i] > v[i - 1]))
            fail(key + "[" + std::to_string(i) + "]", "must be strictly increasing (" + show(v[i - 1]) +
                                                          " then " + show(v[i]) + ")");
    for (double& x : v) x *= scale;
    return Axis(std::move(v), file_ + ": " + field(key));
}

JsonReader JsonReader::object(const std::string& key) const {
    const auto& n = node(key);
    if (!n.is_object()) fail(key, "must be an object");
    return JsonReader(file_, prefix_ + key + ".", &n, owner_);
}

std::filesystem::path JsonReader::path(const std::string& key) const {
    const std::filesystem::path p = text(key);
    return p.is_absolute() ? p : std::filesystem::path(file_).parent_path() / p;
}

void JsonReader::check_each(const std::string& key, const std::vector<double>& v,
                            const std::function<bool(double)>& ok, const std::string& rule) const {
    for (std::size_t i = 0; i < v.size(); ++i)
        if (!ok(v[i])) fail(key + "[" + std::to_string(i) + "]", rule + " (got " + show(v[i]) + ")");
}

}  // namespace hev::io

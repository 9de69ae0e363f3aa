#include "json_reader.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <system_error>

namespace hev::io {

namespace {
const std::set<std::string> free_text = {"name", "description", "provenance", "notes"};

std::string index(const std::string& key, std::size_t i) { return key + "[" + std::to_string(i) + "]"; }

/// A JSON value as a message quotes it: scalars as written (long strings cut), arrays and objects
/// by kind only, because dumping a deeply nested one would recurse without bound.
std::string describe(const nlohmann::json& e) {
    if (e.is_array()) return "an array";
    if (e.is_object()) return "an object";
    if (e.is_string() && e.get_ref<const std::string&>().size() > 40) {
        const auto& text = e.get_ref<const std::string&>();
        std::size_t cut = 40;
        while (cut > 0 && (static_cast<unsigned char>(text[cut]) & 0xC0) == 0x80) --cut;  // not inside a character
        return nlohmann::json(text.substr(0, cut)).dump() + "...";
    }
    return e.dump();
}

/// The deepest file kind, the gearbox, nests 5 levels (file, efficiency, gear, temperature, speed
/// row); far deeper documents are refused before parsing, so that no recursive walk over them
/// can exhaust the stack.
constexpr int max_json_depth = 64;

int nesting_depth(const std::string& text) {
    int depth = 0, deepest = 0;
    bool in_string = false;
    for (std::size_t i = 0; i < text.size(); ++i) {
        const char c = text[i];
        if (in_string) {
            if (c == '\\') ++i;
            else if (c == '"') in_string = false;
        } else if (c == '"') {
            in_string = true;
        } else if (c == '[' || c == '{') {
            deepest = std::max(deepest, ++depth);
        } else if (c == ']' || c == '}') {
            --depth;
        }
    }
    return deepest;
}
}  // namespace

std::string show(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return buf;
}

bool Range::contains(double v) const {
    const bool above = lo_open ? v > lo : v >= lo;
    const bool below = hi_open ? v < hi : v <= hi;
    return above && below;  // false for NaN
}

std::string Range::text() const {
    return std::string(lo_open ? "(" : "[") + show(lo) + ", " + show(hi) + (hi_open ? ")" : "]");
}

std::string Range::rule(double v) const {
    // The side that is broken first, then the whole range: "must be > 0 (range (0, 100000]; got -5)".
    const bool low = lo_open ? !(v > lo) : !(v >= lo);
    const std::string side = low ? std::string(lo_open ? "> " : ">= ") + show(lo)
                                 : std::string(hi_open ? "< " : "<= ") + show(hi);
    std::string r = "must be " + side + " (range " + text() + "; got " + show(v) + ")";
    // Below 150 K nothing in a car works; such a value is almost always a Celsius reading.
    if (kelvin && v > -100 && v < 150)
        r += "; this looks like degrees Celsius, the key is in kelvin (K = °C + 273.15)";
    return r;
}

bool path_exists(const std::filesystem::path& path) noexcept {
    std::error_code ec;
    return std::filesystem::exists(path, ec) && !ec;
}

std::string read_text_file(const std::filesystem::path& path) {
    const std::string file = path.string();
    std::error_code ec;
    const auto status = std::filesystem::status(path, ec);
    if (!std::filesystem::exists(status)) {
        const bool missing = !ec || ec == std::errc::no_such_file_or_directory;
        throw InputError(file, "(file)", "cannot be opened (" + (missing ? std::string("no such file") : ec.message()) + ")");
    }
    if (std::filesystem::is_directory(status)) throw InputError(file, "(file)", "is a directory, not a file");
    // A FIFO or a device could block or never end.
    if (!std::filesystem::is_regular_file(status)) throw InputError(file, "(file)", "is not a regular file");
    std::ifstream in(path, std::ios::binary);
    if (!in) throw InputError(file, "(file)", "cannot be opened (unreadable)");
    std::string bytes;
    try {
        bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    } catch (const std::exception& e) {
        throw InputError(file, "(file)", std::string("cannot be read: ") + e.what());
    }
    if (in.bad()) throw InputError(file, "(file)", "cannot be read");
    const std::size_t bad = first_invalid_utf8(bytes);
    if (bad != std::string::npos) {
        const auto line_start = bytes.rfind('\n', bad == 0 ? 0 : bad - 1);
        const auto line = 1 + std::count(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(bad), '\n');
        const auto column = bad - (line_start == std::string::npos || bad == 0 ? 0 : line_start + 1) + 1;
        throw InputError(file, "line " + std::to_string(line) + ", byte " + std::to_string(column),
                         "is not valid UTF-8 (byte " + escape_invalid_utf8(bytes.substr(bad, 1)) +
                             "); save the file as UTF-8");
    }
    // Spreadsheets and some editors write a byte-order mark; it carries no data.
    if (bytes.rfind("\xEF\xBB\xBF", 0) == 0) bytes.erase(0, 3);
    return bytes;
}

namespace {
// JSON parsers keep the last of two equal keys; a file that sets a value twice is a mistake whose
// intended value we cannot know, so the parse records the first repeated key (with its object path).
struct DuplicateKeyFinder {
    struct Frame {
        std::string prefix;
        std::set<std::string> keys;
    };
    std::vector<Frame> frames;
    std::string last_key;
    std::string first;

    bool operator()(int, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
        using E = nlohmann::json::parse_event_t;
        if (event == E::object_start) {
            const std::string parent = frames.empty() ? "" : frames.back().prefix + last_key + ".";
            frames.push_back({frames.empty() ? "" : parent, {}});
        } else if (event == E::object_end) {
            if (!frames.empty()) frames.pop_back();
        } else if (event == E::key && !frames.empty()) {
            last_key = parsed.get<std::string>();
            if (!frames.back().keys.insert(last_key).second && first.empty())
                first = frames.back().prefix + last_key;
        }
        return true;
    }
};
}  // namespace

JsonReader JsonReader::open(const std::filesystem::path& path) {
    const std::string bytes = read_text_file(path);
    if (nesting_depth(bytes) > max_json_depth)
        throw InputError(path.string(), "(file)",
                         "nests arrays and objects deeper than " + std::to_string(max_json_depth) + " levels");
    auto doc = std::make_shared<nlohmann::json>();
    DuplicateKeyFinder duplicates;
    try {
        *doc = nlohmann::json::parse(bytes, std::ref(duplicates));
    } catch (const nlohmann::json::exception& e) {
        throw InputError(path.string(), "(file)", std::string("is not valid JSON: ") + e.what());
    }
    if (!duplicates.first.empty())
        throw InputError(path.string(), duplicates.first, "appears twice in one object (which one was meant?)");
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
    if (got != format) fail("format", "must be \"" + format + "\" (got " + describe(nlohmann::json(got)) + ")");
    const int v = integer_in("format_version", 1, 1000000);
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

double JsonReader::in_range(const std::string& key, const Range& range) const {
    const double v = number(key);
    if (!range.contains(v)) fail(key, range.rule(v));
    return v;
}

int JsonReader::integer_in(const std::string& key, int lo, int hi) const {
    const auto& n = node(key);
    if (!n.is_number()) fail(key, "must be a whole number");
    // Compared as a double before any conversion, so that 1e9 or 1e300 cannot overflow an int.
    const double v = n.get<double>();
    if (!std::isfinite(v) || v != std::floor(v)) fail(key, "must be a whole number (got " + describe(n) + ")");
    if (v < lo || v > hi) fail(key, Range::closed(lo, hi).rule(v));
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
    fail(key, "must be one of " + list + " (got " + describe(nlohmann::json(v)) + ")");
}

double JsonReader::element(const nlohmann::json& e, const std::string& at, const Range& range) const {
    // JSON has no NaN; files written by tools often carry null or the string "NaN" instead.
    if (!e.is_number()) fail(at, "must be a finite number (got " + describe(e) + ")");
    const double v = e.get<double>();
    if (!std::isfinite(v)) fail(at, "must be finite");
    if (!range.contains(v)) fail(at, range.rule(v));
    return v;
}

std::vector<double> JsonReader::vector_in(const std::string& key, const Range& range) const {
    const auto& n = node(key);
    if (!n.is_array()) fail(key, "must be an array of numbers");
    std::vector<double> out;
    out.reserve(n.size());
    for (std::size_t i = 0; i < n.size(); ++i) out.push_back(element(n[i], index(key, i), range));
    return out;
}

std::vector<double> JsonReader::vector_in(const std::string& key, std::size_t n, const Range& range) const {
    const auto& node_n = node(key);
    if (node_n.is_array() && node_n.size() != n)
        fail(key, "must have " + std::to_string(n) + " values (got " + std::to_string(node_n.size()) + ")");
    return vector_in(key, range);
}

std::vector<double> JsonReader::matrix_in(const std::string& key, std::size_t rows, std::size_t cols,
                                          const Range& range) const {
    const auto& n = node(key);
    if (!n.is_array()) fail(key, "must be an array of rows");
    if (n.size() != rows)
        fail(key, "must have " + std::to_string(rows) + " rows (got " + std::to_string(n.size()) + ")");
    std::vector<double> out;
    out.reserve(rows * cols);
    for (std::size_t i = 0; i < rows; ++i) {
        const auto& row = n[i];
        const std::string at = index(key, i);
        if (!row.is_array() || row.size() != cols)
            fail(at, "must be a row of " + std::to_string(cols) + " numbers (ragged table)");
        for (std::size_t j = 0; j < cols; ++j) out.push_back(element(row[j], index(at, j), range));
    }
    return out;
}

Axis JsonReader::axis_in(const std::string& key, const Range& range, double scale) const {
    auto v = vector_in(key, range);
    if (v.size() < 2) fail(key, "needs at least 2 points");
    for (std::size_t i = 1; i < v.size(); ++i)
        if (!(v[i] > v[i - 1]))
            fail(index(key, i), "must be strictly increasing (" + show(v[i - 1]) + " then " + show(v[i]) + ")");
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

void JsonReader::check_each(const std::string& key, const std::vector<double>& v, const Range& range) const {
    for (std::size_t i = 0; i < v.size(); ++i)
        if (!range.contains(v[i])) fail(index(key, i), range.rule(v[i]));
}

void JsonReader::check_each(const std::string& key, const std::vector<double>& v,
                            const std::function<bool(double)>& ok, const std::string& rule) const {
    for (std::size_t i = 0; i < v.size(); ++i)
        if (!ok(v[i])) fail(index(key, i), rule + " (got " + show(v[i]) + ")");
}

}  // namespace hev::io

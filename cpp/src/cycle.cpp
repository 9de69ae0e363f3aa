#include "hev/cycle.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "hev/errors.hpp"
#include "hev/units.hpp"

namespace hev {

namespace {

std::vector<std::string> split(const std::string& line) {
    std::vector<std::string> out;
    std::stringstream s(line);
    std::string cell;
    while (std::getline(s, cell, ',')) {
        const auto b = cell.find_first_not_of(" \t\r");
        const auto e = cell.find_last_not_of(" \t\r");
        out.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
    }
    return out;
}

double parse_number(const std::string& text, const std::string& where, const std::string& field) {
    double v = 0;
    const auto* end = text.data() + text.size();
    auto [p, ec] = std::from_chars(text.data(), end, v);
    if (ec != std::errc() || p != end) throw InputError(where, field, "is not a number (\"" + text + "\")");
    if (!std::isfinite(v)) throw InputError(where, field, "must be finite (got \"" + text + "\")");
    return v;
}

}  // namespace

Cycle Cycle::load(const std::filesystem::path& path) {
    std::ifstream in(path);
    const std::string file = path.string();
    if (!in) throw InputError(file, "(file)", "cannot be opened (missing or unreadable)");
    std::string line;
    if (!std::getline(in, line)) throw InputError(file, "line 1", "the file is empty (expected a header)");
    const auto header = split(line);
    int col_t = -1, col_v = -1, col_grade = -1, col_gear = -1;
    for (int i = 0; i < static_cast<int>(header.size()); ++i) {
        const auto& h = header[static_cast<std::size_t>(i)];
        int* slot = h == "time_s" ? &col_t : h == "speed_kmh" ? &col_v : h == "grade_pct" ? &col_grade
                  : h == "gear" ? &col_gear : nullptr;
        if (!slot)
            throw InputError(file, "line 1, column \"" + h + "\"",
                             "unknown column (expected time_s, speed_kmh, grade_pct, gear)");
        if (*slot >= 0) throw InputError(file, "line 1, column \"" + h + "\"", "appears twice");
        *slot = i;
    }
    if (col_t < 0 || col_v < 0) throw InputError(file, "line 1", "the header needs time_s and speed_kmh");

    std::vector<double> time, speed, grade;
    std::vector<int> gear;
    int line_no = 1;
    while (std::getline(in, line)) {
        ++line_no;
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        const auto cells = split(line);
        const std::string at = "line " + std::to_string(line_no);
        if (cells.size() != header.size())
            throw InputError(file, at, "has " + std::to_string(cells.size()) + " fields, the header has " +
                                           std::to_string(header.size()));
        const double t = parse_number(cells[static_cast<std::size_t>(col_t)], file, at + ", time_s");
        const double v = parse_number(cells[static_cast<std::size_t>(col_v)], file, at + ", speed_kmh");
        if (v < 0) throw InputError(file, at + ", speed_kmh", "must be >= 0 (got " + cells[static_cast<std::size_t>(col_v)] + ")");
        if (!time.empty()) {
            const double step = t - time.back();
            if (!(step > 0)) throw InputError(file, at + ", time_s", "must increase");
            if (time.size() >= 2) {
                const double dt0 = time[1] - time[0];
                if (std::abs(step - dt0) > 1e-6 * dt0)
                    throw InputError(file, at + ", time_s", "the time step must be uniform (" +
                                                                std::to_string(dt0) + " s expected)");
            }
        }
        time.push_back(t);
        speed.push_back(units::kmh_to_m_s(v));
        if (col_grade >= 0) {
            const double gp = parse_number(cells[static_cast<std::size_t>(col_grade)], file, at + ", grade_pct");
            if (std::abs(gp) > 30) throw InputError(file, at + ", grade_pct", "must be within ±30 %");
            grade.push_back(std::atan(gp / 100.0));
        }
        if (col_gear >= 0) {
            const double g = parse_number(cells[static_cast<std::size_t>(col_gear)], file, at + ", gear");
            if (g < 0 || g != std::floor(g)) throw InputError(file, at + ", gear", "must be a whole number >= 0");
            gear.push_back(static_cast<int>(g));
        }
        if (speed.size() >= 2 && time.size() >= 2) {
            const double a = (speed[speed.size() - 1] - speed[speed.size() - 2]) / (time[1] - time[0]);
            if (std::abs(a) > max_cycle_acceleration)
                throw InputError(file, at + ", speed_kmh",
                                 "changes faster than a car can follow (" + std::to_string(a) + " m/s², limit ±" +
                                     std::to_string(max_cycle_acceleration) + ")");
        }
    }
    if (time.size() < 2) throw InputError(file, "(data)", "needs at least two samples");
    auto c = from_speeds(path.stem().string(), time[1] - time[0], std::move(speed), std::move(grade), std::move(gear));
    return c;
}

Cycle Cycle::from_speeds(std::string name, double dt, std::vector<double> speed_m_s, std::vector<double> grade_rad,
                         std::vector<int> gear) {
    if (!(dt > 0) || !std::isfinite(dt)) throw InputError(name, "dt", "must be > 0");
    if (speed_m_s.size() < 2) throw InputError(name, "speed", "needs at least two samples");
    for (std::size_t i = 0; i < speed_m_s.size(); ++i)
        if (!std::isfinite(speed_m_s[i]) || speed_m_s[i] < 0)
            throw InputError(name, "speed[" + std::to_string(i) + "]", "must be finite and >= 0");
    if (grade_rad.empty()) grade_rad.assign(speed_m_s.size(), 0.0);
    if (grade_rad.size() != speed_m_s.size()) throw InputError(name, "grade", "must have one value per sample");
    if (!gear.empty() && gear.size() != speed_m_s.size()) throw InputError(name, "gear", "must have one value per sample");
    Cycle c;
    c.name = std::move(name);
    c.dt = dt;
    c.speed = std::move(speed_m_s);
    c.grade = std::move(grade_rad);
    c.gear = std::move(gear);
    return c;
}

double Cycle::distance() const {
    double d = 0;
    for (int k = 0; k < steps(); ++k) d += step_speed(k) * dt;
    return d;
}

}  // namespace hev

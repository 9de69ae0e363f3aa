#include "hev/cycle.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <random>

#include "hev/errors.hpp"
#include "hev/units.hpp"
#include "csv_reader.hpp"
#include "json_reader.hpp"

namespace hev {

namespace {
// Speeds below 1 µm/s are the numeric noise of exported traces (1e-320 km/h, say): they are
// read as standstill, because shaft speeds derived from them would be subnormal and the torques
// that deliver a power at them infinite.
constexpr double standstill_below_m_s = 1e-6;


using io::show;
using io::csv::clip;
using io::csv::split;

/// Where a message points: "line N, COLUMN".
struct CellRef {
    int line_no;
    const char* column;
    std::string operator()() const { return "line " + std::to_string(line_no) + ", " + column; }
};

}  // namespace

Cycle Cycle::load(const std::filesystem::path& path) {
    const std::string file = path.string();
    const auto lines = io::csv::lines_of(io::read_text_file(path));
    if (lines.empty()) throw InputError(file, "line 1", "the file is empty (expected a header)");
    const auto dialect = io::csv::dialect_of(lines[0], file, "line 1");
    const auto header = split(lines[0], dialect.separator);
    int col_t = -1, col_v = -1, col_grade = -1, col_gear = -1;
    for (int i = 0; i < static_cast<int>(header.size()); ++i) {
        const auto& h = header[static_cast<std::size_t>(i)];
        int* slot = h == "time_s" ? &col_t : h == "speed_kmh" ? &col_v : h == "grade_pct" ? &col_grade
                  : h == "gear" ? &col_gear : nullptr;
        if (!slot)
            throw InputError(file, "line 1, column \"" + clip(h) + "\"",
                             "unknown column (expected time_s, speed_kmh, grade_pct, gear)");
        if (*slot >= 0) throw InputError(file, "line 1, column \"" + clip(h) + "\"", "appears twice");
        *slot = i;
    }
    if (col_t < 0 || col_v < 0) throw InputError(file, "line 1", "the header needs time_s and speed_kmh");

    std::vector<double> time, speed, grade;
    std::vector<int> gear, sample_line;
    for (std::size_t n = 1; n < lines.size(); ++n) {
        const std::string& line = lines[n];
        const int line_no = static_cast<int>(n) + 1;
        if (line.find_first_not_of(" \t") == std::string::npos) continue;
        const auto cells = split(line, dialect.separator);
        if (cells.size() != header.size())
            throw InputError(file, "line " + std::to_string(line_no), "has " + std::to_string(cells.size()) + " fields, the header has " +
                                           std::to_string(header.size()));
        auto cell = [&](int col) -> const std::string& { return cells[static_cast<std::size_t>(col)]; };
        const std::string at_line = "line " + std::to_string(line_no);  // for the messages below only
        const std::string& at = at_line;
        const double t = io::csv::parse_number(cell(col_t), dialect, file, CellRef{line_no, "time_s"});
        if (t < 0 || t > max_cycle_time_s)
            throw InputError(file, at + ", time_s", "must be in [0, " + show(max_cycle_time_s) + "] s (got " + clip(cell(col_t)) + ")");
        const double v = io::csv::parse_number(cell(col_v), dialect, file, CellRef{line_no, "speed_kmh"});
        if (v < 0) throw InputError(file, at + ", speed_kmh", "must be >= 0 (got " + clip(cell(col_v)) + ")");
        if (v > max_cycle_speed_kmh)
            throw InputError(file, at + ", speed_kmh",
                             "must be <= " + show(max_cycle_speed_kmh) + " (got " + clip(cell(col_v)) + ")");
        if (!time.empty()) {
            const double step = t - time.back();
            if (!(step > 0)) throw InputError(file, at + ", time_s", "must increase");
            if (time.size() == 1 && !(step >= min_cycle_dt && step <= max_cycle_dt))
                throw InputError(file, at + ", time_s",
                                 "the time step must be in [" + show(min_cycle_dt) + ", " + show(max_cycle_dt) +
                                     "] s (got " + show(step) + " s)");
            if (time.size() >= 2) {
                const double dt0 = time[1] - time[0];
                if (std::abs(step - dt0) > 1e-6 * dt0)
                    throw InputError(file, at + ", time_s", "the time step must be uniform (" +
                                                                std::to_string(dt0) + " s expected)");
            }
        }
        time.push_back(t);
        speed.push_back(units::kmh_to_m_s(v));
        sample_line.push_back(line_no);
        if (col_grade >= 0) {
            const double gp = io::csv::parse_number(cell(col_grade), dialect, file, CellRef{line_no, "grade_pct"});
            if (std::abs(gp) > 30) throw InputError(file, at + ", grade_pct", "must be within ±30 %");
            grade.push_back(std::atan(gp / 100.0));
        }
        if (col_gear >= 0) {
            const double g = io::csv::parse_number(cell(col_gear), dialect, file, CellRef{line_no, "gear"});
            if (g < 0 || g > max_cycle_gear || g != std::floor(g))
                throw InputError(file, at + ", gear",
                                 "must be a whole number in [0, " + std::to_string(max_cycle_gear) + "] (got " +
                                     clip(cell(col_gear)) + ")");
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
    // A trip that never moves has no distance: every per-km result would be 0/0.
    if (std::all_of(speed.begin(), speed.end(), [](double v) { return v < standstill_below_m_s; }))
        throw InputError(file, "speed_kmh", "is 0 throughout: a cycle must move (per-km results need a distance)");
    auto c = from_speeds(path.stem().string(), time[1] - time[0], std::move(speed), std::move(grade), std::move(gear));
    c.file = file;
    c.line = std::move(sample_line);
    return c;
}

void check_gears(const Cycle& cycle, int gear_count) {
    for (std::size_t i = 0; i < cycle.gear.size(); ++i) {
        if (cycle.gear[i] <= gear_count) continue;
        const std::string where = cycle.file.empty() ? cycle.name : cycle.file;
        const std::string at = i < cycle.line.size() ? "line " + std::to_string(cycle.line[i]) + ", gear"
                                                     : "gear[" + std::to_string(i) + "]";
        throw InputError(where, at,
                         "names gear " + std::to_string(cycle.gear[i]) + ", the gearbox has " +
                             std::to_string(gear_count) + " gears");
    }
}

Cycle Cycle::from_speeds(std::string name, double dt, std::vector<double> speed_m_s, std::vector<double> grade_rad,
                         std::vector<int> gear) {
    if (!(dt >= min_cycle_dt && dt <= max_cycle_dt))
        throw InputError(name, "dt", "must be in [" + show(min_cycle_dt) + ", " + show(max_cycle_dt) + "] s (got " +
                                         show(dt) + ")");
    if (speed_m_s.size() < 2) throw InputError(name, "speed", "needs at least two samples");
    const double max_speed = units::kmh_to_m_s(max_cycle_speed_kmh);
    for (std::size_t i = 0; i < speed_m_s.size(); ++i) {
        if (!std::isfinite(speed_m_s[i]) || speed_m_s[i] < 0)
            throw InputError(name, "speed[" + std::to_string(i) + "]", "must be finite and >= 0");
        if (speed_m_s[i] > max_speed)
            throw InputError(name, "speed[" + std::to_string(i) + "]",
                             "must be <= " + show(max_speed) + " m/s (" + show(max_cycle_speed_kmh) + " km/h)");
    }
    for (std::size_t i = 0; i < grade_rad.size(); ++i)
        if (!(std::abs(grade_rad[i]) <= std::atan(0.3)))
            throw InputError(name, "grade[" + std::to_string(i) + "]", "must be finite and within ±0.2915 rad (±30 %)");
    for (std::size_t i = 0; i < gear.size(); ++i)
        if (gear[i] < 0 || gear[i] > max_cycle_gear)
            throw InputError(name, "gear[" + std::to_string(i) + "]",
                             "must be in [0, " + std::to_string(max_cycle_gear) + "]");
    for (double& v : speed_m_s)
        if (v < standstill_below_m_s) v = 0;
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

namespace {

// The generator of achieved cycles draws from std::mt19937_64, whose sequence the standard
// fixes, through its own transforms: std::*_distribution outputs are implementation-defined.

/// Uniform in (0, 1) from the top 53 bits.
double uniform(std::mt19937_64& g) { return (static_cast<double>(g() >> 11) + 0.5) * 0x1p-53; }

/// Standard normal by Box–Muller, cosine branch only.
double normal(std::mt19937_64& g) {
    const double u1 = uniform(g), u2 = uniform(g);
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * units::pi * u2);
}

/// Reference time τ(t) = ∫₀ᵗ r for the pace r(t) = 1 + amplitude·mean_j sin(2πt/P_j + φ_j):
/// smooth, within 1 ± amplitude, integrated exactly.
struct Warp {
    double amplitude = 0;
    std::array<double, 3> period{}, phase{};

    double operator()(double t) const {
        double sum = 0;
        for (std::size_t j = 0; j < period.size(); ++j)
            sum += period[j] / (2.0 * units::pi) *
                   (std::cos(phase[j]) - std::cos(2.0 * units::pi * t / period[j] + phase[j]));
        return t + amplitude * sum / static_cast<double>(period.size());
    }
};

/// Per-sample values interpolated linearly at time `tau` (between two zeros: exactly zero).
double at(const std::vector<double>& v, double dt, double tau) {
    const auto i = std::min(static_cast<std::size_t>(tau / dt), v.size() - 2);
    const double f = tau / dt - static_cast<double>(i);
    return v[i] + f * (v[i + 1] - v[i]);
}

/// Lowers speeds until no step rises or falls by more than `dv`; only lowering, so zeros stay.
void limit_steps(std::vector<double>& v, double dv) {
    for (std::size_t k = 1; k < v.size(); ++k) v[k] = std::min(v[k], v[k - 1] + dv);
    for (std::size_t k = v.size() - 1; k-- > 0;) v[k] = std::min(v[k], v[k + 1] + dv);
}

void check(const AchievedCycleOptions& o) {
    const char* where = "achieved_cycle";
    // r ≥ 0.5 keeps time running forward and no phase stretched beyond twice its length.
    if (!(o.time_warp >= 0 && o.time_warp < 0.5)) throw InputError(where, "time_warp", "must be within [0, 0.5)");
    if (!(o.warp_period_s > 0 && std::isfinite(o.warp_period_s)))
        throw InputError(where, "warp_period_s", "must be finite and > 0");
    if (!(o.speed_noise_kmh >= 0 && std::isfinite(o.speed_noise_kmh)))
        throw InputError(where, "speed_noise_kmh", "must be finite and >= 0");
    if (!(o.noise_period_s > 0 && std::isfinite(o.noise_period_s)))
        throw InputError(where, "noise_period_s", "must be finite and > 0");
}

}  // namespace

Cycle achieved_cycle(const Cycle& reference, const AchievedCycleOptions& options) {
    check(options);
    const Cycle& ref = reference;
    if (ref.samples() < 2 || ref.grade.size() != ref.speed.size())
        throw InputError(ref.name, "(cycle)", "needs at least two samples and one grade per sample");
    std::mt19937_64 gen(options.seed);
    Warp warp{options.time_warp, {}, {}};
    for (std::size_t j = 0; j < warp.period.size(); ++j) {
        warp.period[j] = options.warp_period_s * (0.5 + uniform(gen));
        warp.phase[j] = 2.0 * units::pi * uniform(gen);
    }
    // Sample k (t = k·dt) shows the reference at τ(t) until τ reaches its end, which is the last.
    std::vector<double> speed, grade;
    for (int k = 0;; ++k) {
        const double tau = warp(k * ref.dt);
        if (tau >= ref.duration()) break;
        speed.push_back(at(ref.speed, ref.dt, tau));
        grade.push_back(at(ref.grade, ref.dt, tau));
    }
    speed.push_back(ref.speed.back());
    grade.push_back(ref.grade.back());
    // AR(1) noise of stationary deviation σ, drawn at every sample so that the sequence does not
    // depend on where the stops fall; added only while moving, never to the first and last, and
    // floored at half the speed so that it cannot stop a car the reference has moving.
    const double a = std::exp(-ref.dt / options.noise_period_s);
    const double sigma = units::kmh_to_m_s(options.speed_noise_kmh);
    double noise = sigma * normal(gen);
    for (std::size_t k = 1; k + 1 < speed.size(); ++k) {
        noise = a * noise + std::sqrt(1.0 - a * a) * sigma * normal(gen);
        if (speed[k] > 0) speed[k] = std::max(0.5 * speed[k], speed[k] + noise);
    }
    // A hair inside the loaders' limit, so that rounding cannot cross it.
    limit_steps(speed, 0.999 * max_cycle_acceleration * ref.dt);
    return Cycle::from_speeds(ref.name + "-achieved-" + std::to_string(options.seed), ref.dt, std::move(speed),
                              std::move(grade));
}

}  // namespace hev

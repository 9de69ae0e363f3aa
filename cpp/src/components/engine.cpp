#include "hev/components/engine.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

namespace {
// Physical ranges of the engine file (docs/file-formats.md lists the same numbers): wide enough
// for any passenger car, truck or bench engine, narrow enough to catch a wrong unit.
const io::Range speed_range = io::Range::closed(0, 30000);         // rpm
const io::Range torque_range = io::Range::closed(-10000, 10000);   // N·m
const io::Range bmep_range = io::Range::closed(-50, 50);           // bar
const io::Range temperature_range = io::Range::kelvin_closed(200, 450);
// Combustion noise as the AVL meter reports it: a motored engine reads about 60-70 dB, a loud diesel
// point about 100 dB; outside [40, 120] the file is in another unit (Pa, bar/deg) or wrong.
const io::Range combustion_noise_range = io::Range::closed(40, 120);  // dB

// A torque-like quantity may come as N·m or as BMEP [bar]; exactly one of the two keys. The
// ranges apply to the file's values, in the file's unit.
std::vector<double> torque_values(const io::JsonReader& r, const std::string& nm_key, const io::Range& nm_range,
                                  const std::string& bar_key, const io::Range& bar_range, std::size_t n, double vd) {
    const bool nm = r.has(nm_key), bar = r.has(bar_key);
    if (nm == bar) r.fail(nm_key, "give exactly one of " + nm_key + " and " + bar_key);
    if (nm) return r.vector_in(nm_key, n, nm_range);
    auto v = r.vector_in(bar_key, n, bar_range);
    for (double& x : v) x = units::bmep_to_torque(units::bar_to_pa(x), vd);
    return v;
}
}  // namespace

namespace {

// The efficiency-curve form's generated tables (docs/file-formats.md, "Engine described by
// efficiency versus output power"): the kernels read one speed x torque map for every engine, so
// the curve becomes that map. Fuel depends on P = T·ω only, so a row is exact at every node; the
// torque axis is uniform (the kernels locate torque every step, in O(1) on a uniform axis) with
// zero torque on a node, and the speed axis keeps the file's nodes, subdivided so that neighbouring
// rows differ by at most 3 % in speed (the kernels locate speed once per step, outside the hot loop).
// The torque axis has as few cells as keep linear interpolation along every row within
// curve_tolerance of the curve from curve_tolerance_from of rated power up: the kernels' cost grows
// with the cells (consecutive steps share fewer cache lines of the map), so a finer axis than the
// curve needs is paid for on every step.
constexpr double curve_speed_ratio = 1.03;      // neighbouring rows at most 3 % apart
constexpr double curve_tolerance = 0.01;        // relative fuel error along a row ...
constexpr double curve_tolerance_from = 0.005;  // ... at output powers from 0.5 % of rated up
constexpr int curve_cell_step = 32;             // cell counts tried: 64, 96, ..., 4096
constexpr int curve_min_cells = 64;
constexpr int curve_max_cells = 4096;           // over (0, highest full-load torque]; the bound may fail here

// The displacement only converts BMEP: the efficiency-curve form may leave it out.
void read_fuel_properties(const io::JsonReader& r, Engine& e, const std::filesystem::path& path, bool needs_displacement) {
    using io::Range;
    e.name = r.has("name") ? r.text("name") : path.stem().string();
    e.fuel_type = r.choice("fuel_type", {"diesel", "gasoline"}) == "diesel" ? FuelType::diesel : FuelType::gasoline;
    e.lhv_j_per_kg = units::mj_to_j(r.in_range("fuel_lhv_mj_per_kg", Range::closed(10, 150)));
    e.density_kg_per_m3 = r.in_range("fuel_density_kg_per_l", Range::closed(0.01, 1.5)) * 1e3;
    if (needs_displacement || r.has("displacement_l"))
        e.displacement_m3 = units::litre_to_m3(r.in_range("displacement_l", Range::closed(0.01, 30)));
    e.inertia = r.in_range("inertia_kg_m2", Range::closed(0, 50));
}

void read_warmup(const io::JsonReader& r, Engine& e, const Axis& speed) {
    using io::Range;
    const auto w = r.object("warmup");
    auto& wu = e.warmup;
    wu.thermal_capacity_j_per_k = w.in_range("thermal_capacity_j_per_k", Range::closed(1000, 1e7));
    wu.heat_fraction = w.in_range("heat_fraction", Range::left_open(0, 1));
    wu.heat_loss_w_per_k = w.in_range("heat_loss_w_per_k", Range::closed(0, 10000));
    wu.warm_temperature_k = w.in_range("warm_temperature_k", temperature_range);
    wu.cold_temperature_k = w.in_range("cold_temperature_k", temperature_range);
    if (!(wu.cold_temperature_k < wu.warm_temperature_k))
        w.fail("cold_temperature_k", "must be below warm_temperature_k");
    wu.cold_friction_exponent = w.in_range("cold_friction_exponent", Range::left_open(0, 10));
    auto extra = w.vector_in("cold_friction_torque_nm", static_cast<std::size_t>(speed.size()), Range::closed(0, 10000));
    wu.cold_friction_torque = Table1D(speed, std::move(extra), r.file() + ": warmup.cold_friction_torque_nm");
    w.finish();
}

void read_idle_speed(const io::JsonReader& r, Engine& e, const Axis& speed) {
    e.idle_speed = units::rpm_to_rad_s(r.in_range("idle_speed_rpm", io::Range::closed(100, 5000)));
    if (!speed.contains(e.idle_speed)) r.fail("idle_speed_rpm", "must lie inside speed_rpm");
}

void read_map(const io::JsonReader& r, Engine& e) {
    using io::Range;
    const Axis speed = r.axis_in("speed_rpm", speed_range, units::rpm_to_rad_s(1.0));
    const auto ns = static_cast<std::size_t>(speed.size());
    Axis torque;
    if (r.has("torque_nm") == r.has("bmep_bar")) r.fail("torque_nm", "give exactly one of torque_nm and bmep_bar");
    if (r.has("torque_nm")) {
        torque = r.axis_in("torque_nm", torque_range);
    } else {
        torque = r.axis_in("bmep_bar", bmep_range, units::bmep_to_torque(units::bar_to_pa(1.0), e.displacement_m3));
    }
    const auto nt = static_cast<std::size_t>(torque.size());
    const std::string where = r.file();

    auto fuel = r.matrix_in("fuel_g_per_s", ns, nt, Range::closed(0, 100));
    for (double& v : fuel) v = units::g_to_kg(v);
    std::vector<double> nox(ns * nt, 0.0);
    if (r.has("nox_mg_per_s")) {
        nox = r.matrix_in("nox_mg_per_s", ns, nt, Range::closed(0, 10000));
        for (double& v : nox) v = units::mg_to_kg(v);
    }
    e.fuel = Table2D(speed, torque, std::move(fuel), where + ": fuel_g_per_s");
    e.nox = Table2D(speed, torque, std::move(nox), where + ": nox_mg_per_s");
    if (r.has("combustion_noise_db"))
        e.combustion_noise = Table2D(speed, torque, r.matrix_in("combustion_noise_db", ns, nt, combustion_noise_range),
                                     where + ": combustion_noise_db");

    auto tmax = torque_values(r, "full_load_torque_nm", Range::left_open(0, 10000), "full_load_bmep_bar",
                              Range::left_open(0, 50), ns, e.displacement_m3);
    auto tmot = torque_values(r, "motoring_torque_nm", Range::right_open(-10000, 0), "motoring_bmep_bar",
                              Range::right_open(-50, 0), ns, e.displacement_m3);
    if (*std::min_element(tmot.begin(), tmot.end()) < torque.front() ||
        *std::max_element(tmax.begin(), tmax.end()) > torque.back())
        r.fail(r.has("torque_nm") ? "torque_nm" : "bmep_bar",
               "must reach from the lowest motoring torque to the highest full-load torque");
    e.full_load = Table1D(speed, std::move(tmax), where + ": full_load_torque_nm");
    e.motoring = Table1D(speed, std::move(tmot), where + ": motoring_torque_nm");
    read_idle_speed(r, e, speed);
    read_warmup(r, e, speed);
}

/// The file's speed nodes with every interval cut into parts whose speeds differ by at most the
/// ratio `ratio` (equal ratios: the power at one torque then changes by the same share across
/// every part, and so does the interpolation error); an interval from 0 is cut into equal parts
/// of at most (ratio − 1) times its end.
Axis refined_speed_axis(const Axis& speed, double ratio) {
    std::vector<double> x{speed.front()};
    for (int i = 1; i < speed.size(); ++i) {
        const double a = speed[i - 1], b = speed[i];
        if (a > 0) {
            const int parts = std::max(1, static_cast<int>(std::ceil(std::log(b / a) / std::log(ratio) - 1e-9)));
            for (int k = 1; k < parts; ++k) x.push_back(a * std::pow(b / a, static_cast<double>(k) / parts));
        } else {
            const int parts = std::max(1, static_cast<int>(std::ceil(1.0 / (ratio - 1.0) - 1e-9)));
            for (int k = 1; k < parts; ++k) x.push_back(b * k / parts);
        }
        x.push_back(b);
    }
    return Axis(std::move(x));
}

/// Uniform torque axis of `cells` cells over (0, highest] (highest > 0), extended below zero to at
/// most `lowest` (< 0), with zero on a node.
Axis curve_torque_axis(double lowest, double highest, int cells) {
    const double step = highest / cells;
    const int below = static_cast<int>(std::ceil(-lowest / step - 1e-9));
    std::vector<double> t(static_cast<std::size_t>(below + cells + 1));
    for (std::size_t i = 0; i < t.size(); ++i) t[i] = step * (static_cast<double>(i) - below);
    return Axis(std::move(t));
}

/// Whether the map row at speed w, nodes every `step` N·m from zero torque, holds the curve's fuel
/// power within `tolerance` (relative) at every output power from p_from to full load t_max·w.
/// The error is sampled at each cell's quarter points (curvature peaks near the middle) and at the
/// curve's breakpoints (a kink's error peaks on it).
bool row_within(const EngineEfficiencyCurve& c, double w, double t_max, double step, double p_from, double tolerance) {
    if (!(w > 0)) return true;  // at standstill every torque gives no output power: the row is the idle fuel
    // Relative error at torque t of the chord over the cell [t0, t0 + step] with node values f0, f1.
    auto within = [&](double t, double t0, double f0, double f1) {
        if (t * w < p_from || t > t_max) return true;
        const double interpolated = f0 + (f1 - f0) * (t - t0) / step;
        return std::abs(interpolated / c.fuel_power(t * w) - 1) <= tolerance;
    };
    auto node = [&](double j) { return c.fuel_power(j * step * w); };
    const Axis& fraction = c.efficiency.axis();
    for (int k = 0; k < fraction.size(); ++k) {
        const double t = fraction[k] * c.rated_power_w / w, j = std::floor(t / step);
        if (!within(t, j * step, node(j), node(j + 1))) return false;
    }
    const double cells = std::ceil(t_max / step);  // t_max ≤ highest: at most the axis' cells
    const int first = static_cast<int>(std::min(std::floor(p_from / w / step), cells)), last = static_cast<int>(cells);
    double f1 = node(first);
    for (int j = first; j < last; ++j) {
        const double f0 = f1;
        f1 = node(j + 1);
        for (double q : {0.25, 0.5, 0.75})
            if (!within((j + q) * step, j * step, f0, f1)) return false;
    }
    return true;
}

bool rows_within(const EngineEfficiencyCurve& c, const Axis& rows, const Table1D& full_load, double highest, int cells) {
    // The fastest row first: its cells span the most power, so it fails soonest.
    for (int i = rows.size() - 1; i >= 0; --i)
        if (!row_within(c, rows[i], full_load(rows[i]), highest / cells, curve_tolerance_from * c.rated_power_w, curve_tolerance))
            return false;
    return true;
}

/// The fewest torque cells (a multiple of curve_cell_step) that keep every row within the tolerance;
/// curve_max_cells when none does. Bisection: the result holds the bound and one step fewer does not
/// (or it is curve_min_cells).
int curve_torque_cells(const EngineEfficiencyCurve& c, const Axis& rows, const Table1D& full_load, double highest) {
    int fails = curve_min_cells / curve_cell_step - 1, holds = curve_max_cells / curve_cell_step;  // in steps
    if (!rows_within(c, rows, full_load, highest, holds * curve_cell_step)) return curve_max_cells;
    while (holds - fails > 1) {
        const int mid = (fails + holds) / 2;
        (rows_within(c, rows, full_load, highest, mid * curve_cell_step) ? holds : fails) = mid;
    }
    return holds * curve_cell_step;
}

void read_efficiency_curve(const io::JsonReader& r, Engine& e) {
    using io::Range;
    const Axis speed = r.axis_in("speed_rpm", speed_range, units::rpm_to_rad_s(1.0));
    const auto ns = static_cast<std::size_t>(speed.size());
    EngineEfficiencyCurve c;
    c.rated_power_w = units::kw_to_w(r.in_range("rated_power_kw", Range::left_open(0, 5000)));
    const Axis fraction = r.axis_in("power_fraction", Range::closed(0, 1));
    if (fraction.front() != 0.0 || fraction.back() != 1.0)
        r.fail("power_fraction", "must run from 0 to 1 (output power over rated_power_kw)");
    c.efficiency = Table1D(fraction, r.vector_in("efficiency", static_cast<std::size_t>(fraction.size()), Range::closed(0.01, 1)),
                           r.file() + ": efficiency");
    c.idle_fuel_power_w = r.has("idle_fuel_power_kw") ? units::kw_to_w(r.in_range("idle_fuel_power_kw", Range::closed(0, 1000))) : 0.0;

    if (e.displacement_m3 == 0 && (r.has("full_load_bmep_bar") || r.has("motoring_bmep_bar")))
        r.fail("displacement_l", "is needed to convert BMEP to torque");
    std::vector<double> tmax(ns);
    if (r.has("full_load_torque_nm") || r.has("full_load_bmep_bar")) {
        tmax = torque_values(r, "full_load_torque_nm", Range::left_open(0, 10000), "full_load_bmep_bar",
                             Range::left_open(0, 50), ns, e.displacement_m3);
    } else {
        // Absent: the rated power at every speed, T_max = P_rated/ω.
        if (!(speed.front() > 0)) r.fail("speed_rpm", "must start above 0 rpm when full_load_torque_nm is absent (T_max = P/ω)");
        for (std::size_t i = 0; i < ns; ++i) tmax[i] = std::min(10000.0, c.rated_power_w / speed[static_cast<int>(i)]);
    }
    for (std::size_t i = 0; i < ns; ++i)
        if (tmax[i] * speed[static_cast<int>(i)] > c.rated_power_w * (1 + 1e-9))
            r.fail("full_load_torque_nm[" + std::to_string(i) + "]", "must not exceed rated_power_kw at its speed (got " +
                                                                   io::show(tmax[i] * speed[static_cast<int>(i)] / 1e3) + " kW)");
    auto tmot = torque_values(r, "motoring_torque_nm", Range::right_open(-10000, 0), "motoring_bmep_bar",
                              Range::right_open(-50, 0), ns, e.displacement_m3);

    const Axis rows = refined_speed_axis(speed, curve_speed_ratio);
    const double highest = *std::max_element(tmax.begin(), tmax.end());
    const int cells = curve_torque_cells(c, rows, Table1D(speed, tmax), highest);
    const Axis torque = curve_torque_axis(*std::min_element(tmot.begin(), tmot.end()), highest, cells);
    const Table1D motoring(speed, tmot);
    const auto nt = static_cast<std::size_t>(torque.size());
    std::vector<double> fuel(static_cast<std::size_t>(rows.size()) * nt);
    for (int i = 0; i < rows.size(); ++i) {
        const double t_mot = motoring(rows[i]);
        for (std::size_t j = 0; j < nt; ++j) {
            const double t = torque[static_cast<int>(j)];
            // Below zero torque the map convention: fuel falls linearly to zero at the motoring torque.
            const double p_fuel = t > 0 ? c.fuel_power(t * rows[i])
                                        : c.idle_fuel_power_w * std::max(0.0, (t - t_mot) / -t_mot);
            fuel[static_cast<std::size_t>(i) * nt + j] = p_fuel / e.lhv_j_per_kg;
        }
    }
    const std::string where = r.file();
    e.fuel = Table2D(rows, torque, std::move(fuel), where + ": efficiency");
    e.nox = Table2D(rows, torque, std::vector<double>(static_cast<std::size_t>(rows.size()) * nt, 0.0), where + ": nox");
    e.full_load = Table1D(speed, std::move(tmax), where + ": full_load_torque_nm");
    e.motoring = Table1D(speed, std::move(tmot), where + ": motoring_torque_nm");
    e.efficiency_curve = std::move(c);
    read_idle_speed(r, e, speed);
    read_warmup(r, e, speed);
}

}  // namespace

double EngineEfficiencyCurve::fuel_power(double p_out) const {
    if (!(p_out > 0)) return idle_fuel_power_w;
    const double eta = efficiency(p_out / rated_power_w, OutOfRange::clamp);
    return std::max(p_out / eta, idle_fuel_power_w);
}

Engine Engine::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-engine", 1);
    Engine e;
    const std::string form = r.has("form") ? r.choice("form", {"map", "efficiency_curve"}) : "map";
    read_fuel_properties(r, e, path, form == "map");
    if (form == "map") read_map(r, e);
    else read_efficiency_curve(r, e);
    e.fuel_nox = Table2DSet<2>({&e.fuel, &e.nox});
    r.finish();
    return e;
}

double Engine::cold_friction_factor(double theta) const {
    const auto& wu = warmup;
    if (theta >= wu.warm_temperature_k) return 0.0;
    const double x = (wu.warm_temperature_k - theta) / (wu.warm_temperature_k - wu.cold_temperature_k);
    return std::pow(x, wu.cold_friction_exponent);
}

double Engine::fuel_rate(double w, double torque, double theta) const {
    const double fr = cold_friction(w, theta);
    if (torque <= motoring_torque(w) - fr) return 0.0;
    return std::max(0.0, fuel(w, torque + fr));
}

double Engine::nox_rate(double w, double torque, double theta) const {
    const double fr = cold_friction(w, theta);
    if (torque <= motoring_torque(w) - fr) return 0.0;
    return std::max(0.0, nox(w, torque + fr));
}

double Engine::combustion_noise_db(double w, double torque) const {
    if (!has_combustion_noise()) throw std::logic_error(name + ": the engine file has no combustion_noise_db map");
    return combustion_noise(w, torque);
}

double Engine::temperature_decay(double dt) const {
    return std::exp(-warmup.heat_loss_w_per_k * dt / warmup.thermal_capacity_j_per_k);
}

double Engine::next_temperature(double theta, double fuel_power, double brake_power, double ambient,
                                double dt) const {
    const auto& wu = warmup;
    const double heat = wu.heat_fraction * (fuel_power - brake_power);
    double next;
    if (wu.heat_loss_w_per_k > 0) {
        const double equilibrium = ambient + heat / wu.heat_loss_w_per_k;
        next = equilibrium + (theta - equilibrium) * temperature_decay(dt);
    } else {
        next = theta + heat * dt / wu.thermal_capacity_j_per_k;
    }
    return std::min(next, std::max(theta, wu.warm_temperature_k));
}

double Engine::temperature_rate(double theta, double fuel_power, double brake_power, double ambient) const {
    const auto& wu = warmup;
    const double heat = wu.heat_fraction * (fuel_power - brake_power);
    const double rate = (heat - wu.heat_loss_w_per_k * (theta - ambient)) / wu.thermal_capacity_j_per_k;
    return theta >= wu.warm_temperature_k ? std::min(rate, 0.0) : rate;
}

double Engine::bsfc_g_per_kwh(double w, double torque) const {
    if (torque <= 0 || w <= 0) return std::numeric_limits<double>::infinity();
    return fuel(w, torque) * 1e3 / (torque * w / 3.6e6);
}

double Engine::best_efficiency(double w) const {
    double best = 0.0;
    const double tmax = max_torque(w);
    for (int j = 0; j < fuel.y().size(); ++j) {
        const double t = std::min(fuel.y()[j], tmax);
        if (t <= 0) continue;
        const double f = fuel(w, t);
        if (f > 0) best = std::max(best, t * w / (f * lhv_j_per_kg));
    }
    return best;
}

}  // namespace hev

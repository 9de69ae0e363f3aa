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

Engine Engine::load(const std::filesystem::path& path) {
    using io::Range;
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-engine", 1);
    Engine e;
    e.name = r.has("name") ? r.text("name") : path.stem().string();
    e.fuel_type = r.choice("fuel_type", {"diesel", "gasoline"}) == "diesel" ? FuelType::diesel : FuelType::gasoline;
    e.lhv_j_per_kg = units::mj_to_j(r.in_range("fuel_lhv_mj_per_kg", Range::closed(10, 150)));
    e.density_kg_per_m3 = r.in_range("fuel_density_kg_per_l", Range::closed(0.01, 1.5)) * 1e3;
    e.displacement_m3 = units::litre_to_m3(r.in_range("displacement_l", Range::closed(0.01, 30)));
    e.inertia = r.in_range("inertia_kg_m2", Range::closed(0, 50));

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
    e.fuel_nox = Table2DSet<2>({&e.fuel, &e.nox});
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

    e.idle_speed = units::rpm_to_rad_s(r.in_range("idle_speed_rpm", Range::closed(100, 5000)));
    if (!speed.contains(e.idle_speed)) r.fail("idle_speed_rpm", "must lie inside speed_rpm");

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
    auto extra = w.vector_in("cold_friction_torque_nm", ns, Range::closed(0, 10000));
    wu.cold_friction_torque = Table1D(speed, std::move(extra), where + ": warmup.cold_friction_torque_nm");
    w.finish();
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

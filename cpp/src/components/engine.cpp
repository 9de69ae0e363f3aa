#include "hev/components/engine.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "../json_reader.hpp"
#include "hev/units.hpp"

namespace hev {

namespace {
// A torque-like quantity may come as N·m or as BMEP [bar]; exactly one of the two keys.
std::vector<double> torque_values(const io::JsonReader& r, const std::string& nm_key,
                                  const std::string& bar_key, std::size_t n, double vd) {
    const bool nm = r.has(nm_key), bar = r.has(bar_key);
    if (nm == bar) r.fail(nm_key, "give exactly one of " + nm_key + " and " + bar_key);
    if (nm) return r.vector(nm_key, n);
    auto v = r.vector(bar_key, n);
    for (double& x : v) x = units::bmep_to_torque(units::bar_to_pa(x), vd);
    return v;
}
}  // namespace

Engine Engine::load(const std::filesystem::path& path) {
    auto r = io::JsonReader::open(path);
    r.expect_format("hevcpp-engine", 1);
    Engine e;
    e.name = r.has("name") ? r.text("name") : path.stem().string();
    e.fuel_type = r.choice("fuel_type", {"diesel", "gasoline"}) == "diesel" ? FuelType::diesel : FuelType::gasoline;
    e.lhv_j_per_kg = units::mj_to_j(r.positive("fuel_lhv_mj_per_kg"));
    e.density_kg_per_m3 = r.positive("fuel_density_kg_per_l") * 1e3;
    e.displacement_m3 = units::litre_to_m3(r.positive("displacement_l"));
    e.inertia = r.non_negative("inertia_kg_m2");

    const Axis speed = r.axis("speed_rpm", units::rpm_to_rad_s(1.0));
    const auto ns = static_cast<std::size_t>(speed.size());
    Axis torque;
    if (r.has("torque_nm") == r.has("bmep_bar")) r.fail("torque_nm", "give exactly one of torque_nm and bmep_bar");
    if (r.has("torque_nm")) {
        torque = r.axis("torque_nm");
    } else {
        torque = r.axis("bmep_bar", units::bmep_to_torque(units::bar_to_pa(1.0), e.displacement_m3));
    }
    const auto nt = static_cast<std::size_t>(torque.size());
    const std::string where = r.file();

    auto fuel = r.matrix("fuel_g_per_s", ns, nt);
    r.check_each("fuel_g_per_s", fuel, [](double v) { return v >= 0; }, "must be >= 0 (flattened index)");
    for (double& v : fuel) v = units::g_to_kg(v);
    std::vector<double> nox(ns * nt, 0.0);
    if (r.has("nox_mg_per_s")) {
        nox = r.matrix("nox_mg_per_s", ns, nt);
        r.check_each("nox_mg_per_s", nox, [](double v) { return v >= 0; }, "must be >= 0 (flattened index)");
        for (double& v : nox) v = units::mg_to_kg(v);
    }
    e.fuel = Table2D(speed, torque, std::move(fuel), where + ": fuel_g_per_s");
    e.nox = Table2D(speed, torque, std::move(nox), where + ": nox_mg_per_s");
    e.fuel_nox = Table2DSet<2>({&e.fuel, &e.nox});

    auto tmax = torque_values(r, "full_load_torque_nm", "full_load_bmep_bar", ns, e.displacement_m3);
    r.check_each("full_load_torque_nm", tmax, [](double v) { return v > 0; }, "must be > 0");
    auto tmot = torque_values(r, "motoring_torque_nm", "motoring_bmep_bar", ns, e.displacement_m3);
    r.check_each("motoring_torque_nm", tmot, [](double v) { return v < 0; }, "must be < 0 (friction torque)");
    if (*std::min_element(tmot.begin(), tmot.end()) < torque.front() ||
        *std::max_element(tmax.begin(), tmax.end()) > torque.back())
        r.fail(r.has("torque_nm") ? "torque_nm" : "bmep_bar",
               "must reach from the lowest motoring torque to the highest full-load torque");
    e.full_load = Table1D(speed, std::move(tmax), where + ": full_load_torque_nm");
    e.motoring = Table1D(speed, std::move(tmot), where + ": motoring_torque_nm");

    e.idle_speed = units::rpm_to_rad_s(r.positive("idle_speed_rpm"));
    if (!speed.contains(e.idle_speed)) r.fail("idle_speed_rpm", "must lie inside speed_rpm");

    const auto w = r.object("warmup");
    auto& wu = e.warmup;
    wu.thermal_capacity_j_per_k = w.positive("thermal_capacity_j_per_k");
    wu.heat_fraction = w.fraction("heat_fraction");
    wu.heat_loss_w_per_k = w.non_negative("heat_loss_w_per_k");
    wu.warm_temperature_k = w.positive("warm_temperature_k");
    wu.cold_temperature_k = w.positive("cold_temperature_k");
    if (!(wu.cold_temperature_k < wu.warm_temperature_k))
        w.fail("cold_temperature_k", "must be below warm_temperature_k");
    wu.cold_friction_exponent = w.positive("cold_friction_exponent");
    auto extra = w.vector("cold_friction_torque_nm", ns);
    w.check_each("cold_friction_torque_nm", extra, [](double v) { return v >= 0; }, "must be >= 0");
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

#include "hev/kernel.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <omp.h>

#include "hev/errors.hpp"

namespace hev {

namespace {
std::string number(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}
}  // namespace

int thread_count(int requested) {
    if (requested < 0 || requested > max_threads)
        throw InputError("options", "threads",
                         "must be in [1, " + std::to_string(max_threads) + "], or 0 for the OpenMP default (got " +
                             std::to_string(requested) + ")");
    return requested > 0 ? requested : std::clamp(omp_get_max_threads(), 1, max_threads);
}

void SimOptions::validate() const {
    // The negated test also refuses NaN.
    if (!(ambient_k >= min_ambient_k && ambient_k <= max_ambient_k)) {
        const bool celsius = std::isfinite(ambient_k) && ambient_k > -60.0 && ambient_k < 70.0;
        throw InputError("options", "ambient_k",
                         "must be in [" + number(min_ambient_k) + ", " + number(max_ambient_k) + "] K (got " +
                             number(ambient_k) + (celsius ? "; a temperature in °C?)" : ")"));
    }
}

double EnergyAudit::closure_rel() const {
    // Relative to the energy turnover: the sources, or the stored energy released when the
    // car coasts on its own momentum (sources can then be zero).
    double turnover = 0;
    for (double t : {engine_losses, auxiliaries, speed_changes, clutch_slip, gearbox_losses, final_drive_losses,
                     machine_losses, battery_losses, friction_brakes, rolling, aero, potential, kinetic, rotational})
        turnover += std::abs(t);
    const double scale = std::max(sources(), 0.5 * turnover);
    return scale > 0 ? std::abs(residual()) / scale : 0.0;
}

void History::resize(std::size_t n) {
    for (auto* v : {&time_s, &speed_m_s, &wheel_power_w, &brake_power_w, &engine_speed_rad_s, &engine_torque_nm,
                    &fuel_rate_kg_s, &nox_rate_kg_s, &engine_temperature_k, &gearbox_temperature_k,
                    &gearbox_efficiency, &machine_power_w, &machine_electric_power_w, &battery_power_w, &soc,
                    &battery_temperature_k, &combustion_noise_delta_db})
        v->assign(n, 0.0);
    gear.assign(n, 0);
    engine_mode.assign(n, 0);
}

void finish_totals(Totals& t, double fuel_density_kg_per_m3, double x_co2_g_per_l) {
    t.distance_km = t.distance_m / 1e3;
    t.fuel_g = t.fuel_kg * 1e3;
    t.fuel_l = t.fuel_kg / fuel_density_kg_per_m3 * 1e3;
    t.nox_mg = t.nox_kg * 1e6;
    const double km = t.distance_km > 0 ? t.distance_km : std::numeric_limits<double>::quiet_NaN();
    t.fuel_l_per_100km = t.fuel_l / km * 100.0;
    t.nox_mg_per_km = t.nox_mg / km;
    t.co2_wtw_g_per_km = t.fuel_l * x_co2_g_per_l / km;  // Eq. 4.3; the battery term joins with the hybrids
    t.energy_not_supplied_pct = t.required_energy_j > 0 ? 100.0 * t.not_supplied_j / t.required_energy_j : 0.0;
}

}  // namespace hev

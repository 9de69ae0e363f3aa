#pragma once
// What every fast-kernel evaluation returns: totals, the energy audit (SPEC §7) and, on
// request, the time history. One result struct feeds the CLI's JSON, Python and the tests.
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace hev {

/// Largest thread count any entry point accepts (evaluate_batch, DP, the GA). More threads
/// than cores only cost memory; far more make the OpenMP runtime fail to start them.
inline constexpr int max_threads = 1024;
/// The OpenMP team size for a requested thread count: 0 is the runtime's default, 1..max_threads
/// are taken as given; anything else throws InputError `options: threads: ...`.
int thread_count(int requested);

/// Simulation options shared by all powertrains.
struct SimOptions {
    bool hot_start = false;          ///< engine at θ_warm and gearbox at θ_2 instead of ambient
    double ambient_k = 298.15;       ///< θ_air; also the cold-start temperature of every part

    /// Range of ambient_k: −50 °C to +60 °C, where the maps and the warm-up model hold.
    static constexpr double min_ambient_k = 223.15, max_ambient_k = 333.15;
    /// Throws InputError `options: FIELD: RULE` for a value outside its documented range.
    void validate() const;
};

/// Energy balance over a cycle [J]. Sources are what went in, sinks where it went, stored the
/// change of what the car holds. Each term is computed from its own model equation, so a
/// missing or mis-signed term shows as a residual.
struct EnergyAudit {
    // sources
    double fuel_chemical = 0;        ///< Σ ṁ_f·Q_HV·dt
    double battery_chemical = 0;     ///< Σ V_oc·i·dt (net, discharge positive)
    double not_supplied = 0;         ///< demand beyond the powertrain's limits (the trace is imposed)
    // sinks
    double engine_losses = 0;        ///< fuel chemical energy not turned into brake work
    double auxiliaries = 0;          ///< accessory load on the running engine
    double speed_changes = 0;        ///< rotational energy dropped at gear changes, declutching, stops
    double clutch_slip = 0;          ///< launch clutch
    double gearbox_losses = 0;
    double final_drive_losses = 0;
    double machine_losses = 0;       ///< electric machines (and inverters): |P_elec − P_mech|
    double battery_losses = 0;       ///< (V_oc − V)·i: ohmic and charge-transfer
    double friction_brakes = 0;
    double rolling = 0;
    double aero = 0;
    // stored (end minus start)
    double potential = 0;            ///< M·g·Δh from the grade
    double kinetic = 0;              ///< ½·M_eq·v²
    double rotational = 0;           ///< engine and gearbox input shaft, ½·I·ω²

    double sources() const { return fuel_chemical + battery_chemical + not_supplied; }
    double sinks() const {
        return engine_losses + auxiliaries + speed_changes + clutch_slip + gearbox_losses + final_drive_losses +
               machine_losses + battery_losses + friction_brakes + rolling + aero + potential + kinetic + rotational;
    }
    double residual() const { return sources() - sinks(); }
    /// |residual| / max(sources, half the sum of |terms|)
    double closure_rel() const;
};

/// Totals of one cycle, in SI and in the customary per-km forms.
struct Totals {
    double fuel_kg = 0, nox_kg = 0;
    double distance_m = 0, duration_s = 0;
    double required_energy_j = 0;        ///< Σ max(P_req, 0)·dt at the wheels
    /// Traction energy not delivered: Σ min(shortfall, max(P_req, 0))·dt, so at most
    /// required_energy_j. EnergyAudit::not_supplied is the whole shortfall at its source
    /// (accessory load and losses that no source could carry included), for the balance.
    double not_supplied_j = 0;
    double final_soc = std::numeric_limits<double>::quiet_NaN();  ///< NaN without a traction battery
    double final_engine_temperature_k = 0, final_gearbox_temperature_k = 0;
    // derived
    double fuel_g = 0, fuel_l = 0, fuel_l_per_100km = 0;
    double nox_mg = 0, nox_mg_per_km = 0;
    double co2_wtw_g_per_km = 0;         ///< Eq. 4.2–4.4
    double distance_km = 0;
    double energy_not_supplied_pct = 0;
};

/// Engine state in a step.
enum class EngineMode : std::uint8_t { off = 0, idle = 1, drive = 2, slip = 3 };

/// Per-step time history (arrays of steps() values; step k runs from t_k to t_k + dt).
struct History {
    std::vector<double> time_s, speed_m_s, wheel_power_w, brake_power_w;
    std::vector<double> engine_speed_rad_s, engine_torque_nm, fuel_rate_kg_s, nox_rate_kg_s;
    std::vector<double> engine_temperature_k, gearbox_temperature_k, gearbox_efficiency;
    std::vector<double> machine_power_w, machine_electric_power_w, battery_power_w, soc, battery_temperature_k;
    /// ΔCN = CN − CN_ref [dB] where the engine fires (BAS mild hybrid; 0 elsewhere and for the other cars)
    std::vector<double> combustion_noise_delta_db;
    std::vector<int> gear;           ///< from 1; 0 = neutral
    std::vector<int> engine_mode;    ///< EngineMode
    void resize(std::size_t n);
};

struct Result {
    Totals totals;
    EnergyAudit audit;
};

/// Fills the derived per-km fields of `t` (Eq. 4.2–4.4). x_co2 in g/l of fuel.
void finish_totals(Totals& t, double fuel_density_kg_per_m3, double x_co2_g_per_l);

}  // namespace hev

#pragma once
// Internal combustion engine [2.2.1, 3.1.1], SPEC §2.1.
//
//   fuel rate   ṁ_f = fuel_map(ω, T + ΔT_fr(ω, θ))                  (hot map, cold friction added)
//   cold friction ΔT_fr = T_fr,extra(ω)·((θ_warm − θ)/(θ_warm − θ_cold))^n   for θ < θ_warm, else 0
//   warm-up     C·dθ/dt = x_heat·(ṁ_f·Q_HV − T·ω) − h·(θ − θ_air)  while θ < θ_warm (thermostat)
//
// Combustion noise (CI engines, optional): CN(ω, T) [dB] on the fuel map's grid, hot engine, looked up at
// the brake torque; ΔCN = CN − CN_ref with CN_ref the noise at idle speed and zero torque (docs/models.md).
//
// Two forms of the file (docs/file-formats.md): a speed × torque fuel map, or FASTSim's efficiency
// versus output power η(P/P_rated) with an optional idle fuel power,
//   fuel power = max(P/η(P/P_rated), P_idle)   for P > 0,
// which the loader turns into the same speed × torque map (exact at the map's nodes, within 1 % of the
// curve along every row from 0.5 % of rated power up, on a uniform torque axis no finer than that
// needs: the kernels' cost grows with the cells), so that every kernel reads one kind of engine.
//
// Maps span from the motoring torque (zero fuel) to beyond full load; the speed range of the
// maps is the engine's speed range. Operating points outside it are infeasible for the callers.
#include <filesystem>
#include <optional>
#include <string>

#include "hev/table.hpp"

namespace hev {

enum class FuelType { diesel, gasoline };

struct EngineWarmup {
    double thermal_capacity_j_per_k = 0;  ///< C_ICE
    double heat_fraction = 0;             ///< x_heat: share of the losses that heats the engine
    double heat_loss_w_per_k = 0;         ///< h_ICE
    double warm_temperature_k = 363.15;   ///< θ_warm: thermostat opening
    double cold_temperature_k = 298.15;   ///< θ_cold: where the penalty equals T_fr,extra
    double cold_friction_exponent = 1;    ///< n
    Table1D cold_friction_torque;         ///< T_fr,extra(ω) [N·m]
};

/// The efficiency-versus-power description an `"efficiency_curve"` file gives (kept for reports and tests).
struct EngineEfficiencyCurve {
    double rated_power_w = 0;      ///< P_rated
    Table1D efficiency;            ///< η over P/P_rated, from 0 to 1 (linear, clamped beyond)
    double idle_fuel_power_w = 0;  ///< fuel power floor of the running engine [W]
    /// Fuel power [W] at output power p_out [W]: max(P/η(P/P_rated), P_idle); P_idle at p_out ≤ 0.
    double fuel_power(double p_out) const;
};

class Engine {
public:
    /// Reads an `hevcpp-engine` file (docs/file-formats.md); throws InputError.
    static Engine load(const std::filesystem::path& path);

    std::string name;
    FuelType fuel_type = FuelType::diesel;
    double lhv_j_per_kg = 0;         ///< lower heating value Q_HV
    double density_kg_per_m3 = 0;    ///< fuel density (for litres and CO2)
    double displacement_m3 = 0;
    double idle_speed = 0;           ///< [rad/s]
    double inertia = 0;              ///< I_ICE [kg·m²]
    Table2D fuel;                    ///< ṁ_f [kg/s] over speed [rad/s] × torque [N·m]
    Table2D nox;                     ///< ṁ_NOx [kg/s], same grid (zeros when the file has none)
    Table2DSet<2> fuel_nox;          ///< both maps interleaved: one lookup in the kernels
    Table2D combustion_noise;        ///< CN [dB], same grid (empty when the file has none)
    Table1D full_load;               ///< T_max(ω) [N·m]
    Table1D motoring;                ///< T_mot(ω) < 0 [N·m]
    EngineWarmup warmup;
    std::optional<EngineEfficiencyCurve> efficiency_curve;  ///< set for the `"efficiency_curve"` form

    double min_speed() const { return fuel.x().front(); }
    double max_speed() const { return fuel.x().back(); }
    double max_torque(double w) const { return full_load(w); }
    double motoring_torque(double w) const { return motoring(w); }
    /// ((θ_warm − θ)/(θ_warm − θ_cold))^n, zero once warm.
    double cold_friction_factor(double theta) const;
    /// ΔT_fr(ω, θ) [N·m].
    double cold_friction(double w, double theta) const {
        return warmup.cold_friction_torque(w) * cold_friction_factor(theta);
    }
    /// Fuel rate [kg/s] at brake torque T, engine temperature θ; zero at or below motoring torque.
    double fuel_rate(double w, double torque, double theta) const;
    double nox_rate(double w, double torque, double theta) const;
    /// Whether the file carries a `combustion_noise_db` map.
    bool has_combustion_noise() const { return combustion_noise.x().size() > 0; }
    /// Combustion noise CN [dB] at speed w [rad/s] and brake torque [N·m]: bilinear, clamped to the
    /// grid. Throws std::logic_error when the engine has no noise map.
    double combustion_noise_db(double w, double torque) const;
    /// CN_ref [dB]: the noise at idle speed and zero brake torque, the zero of ΔCN (thesis Fig. 4.45).
    double combustion_noise_reference_db() const { return combustion_noise_db(idle_speed, 0.0); }
    /// ΔCN = CN − CN_ref [dB].
    double combustion_noise_delta_db(double w, double torque) const {
        return combustion_noise_db(w, torque) - combustion_noise_reference_db();
    }
    /// Exact one-step solution of the warm-up balance with constant heat input, capped at θ_warm.
    double next_temperature(double theta, double fuel_power, double brake_power, double ambient,
                            double dt) const;
    /// dθ/dt of the same balance (the forward mode integrates it): C·dθ/dt = x_heat·(P_fuel − P_brake)
    /// − h·(θ − θ_air), never rising once θ ≥ θ_warm (the thermostat opens).
    double temperature_rate(double theta, double fuel_power, double brake_power, double ambient) const;
    /// exp(−h·dt/C): the warm-up decay over one step (precomputed by the kernels).
    double temperature_decay(double dt) const;
    /// ṁ·Q_HV/(T·ω) minimum over the map at speed w: best brake efficiency at that speed.
    double best_efficiency(double w) const;
    /// Brake-specific fuel consumption [g/kWh] at a point (inf at T ≤ 0).
    double bsfc_g_per_kwh(double w, double torque) const;
};

}  // namespace hev

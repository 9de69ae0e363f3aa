#pragma once
// Reference forward mode (SPEC §4) of the conventional car, integrated with SUNDIALS CVODE (BDF).
//
// The virtual driver (driver.hpp, Eq. 3.11) follows the trace, interpolated linearly in time;
// the car answers its pedals. Gear and engine mode (off / idle / drive / slip) of step k,
// t in [t_k, t_k+1), are those of the fast kernel's demand (ConventionalProblem::demand()[k]),
// so both modes shift identically. States:
//
//   y = [v, ∫Δv dt, θ_ICE, θ_gb, m_fuel, m_NOx, distance, engine work, brake energy, gearbox losses]
//
// Vehicle, clutch engaged (drive, or slip in 1st gear below the clutch engage speed):
//   k = ω_in/v = r_gb·r_fd/r_wheel,  ω_in = k·v,  ω_ICE = ω_in (drive) or max(ω_in, ω_engage) (slip)
//   T_ICE = T_lo + APP·(T_max(ω) − T_lo),  T_lo = T_mot(ω) − ΔT_fr(ω, θ) where the kernel's step
//   allows the overrun fuel cut-off, else 0 (fuelled at zero load)
//   T_mesh = T_ICE − P_fixed/ω_ICE − J·k·dv/dt,  J = I_in + I_ICE (I_ICE only when it turns with ω_in)
//   M_eq·dv/dt = η·k·T_mesh − F_road(v, α) − F_brake                         (Eq. 3.7, 3.10)
//   η = ε_gb·ε_fd when T_mesh ≥ 0, 1/(ε_gb·ε_fd) in overrun; ε_gb(gear, |T_clutch|, ω_in, θ_gb) Eq. 3.9
// Clutch open (idle, off): M_eq·dv/dt = −F_road − F_brake; the engine idles on P_fixed or is off.
//   F_brake = BPP·F_brake,max·σ(v); rolling resistance k_R·M·g·cos α·σ(v); σ(v) = clamp(v/v_ε, −1, 1):
//   below the standstill speed v_ε both build up linearly (regularized Coulomb friction), so the car
//   rests at v = 0 without a switch in the right-hand side. While the trace stands still (a step
//   with zero speed at both ends) the driver holds the brake pedal fully down.
//   P_fixed = auxiliaries + the rotational energy the engine must supply when a gear change or
//   clutch engagement raises shaft speeds, spread over the step, as in the kernel.
// Engine and gearbox temperatures: the kernel's equations (SPEC §2.1, §2.4) as ODEs:
//   C_ICE·dθ_ICE/dt = x_heat·(ṁ_f·Q_HV − T·ω) − h_ICE·(θ_ICE − θ_air), held once θ_warm is reached
//   C_gb·dθ_gb/dt = k_1·(θ_ICE − θ_gb) + loss_gb − (k_3 + k_4(v))·(θ_gb − θ_air)
// Fuel and NOx rates: Engine::fuel_rate / nox_rate (hot map at T + ΔT_fr).
//
// CVODE is restarted (CVodeReInit) at every cycle sample: the trace's acceleration, hence the
// feed-forward, and the gear or mode may jump there; inside a step the right-hand side is
// piecewise smooth. Failures of any SUNDIALS call throw std::runtime_error naming the call.
#include <cstddef>
#include <optional>
#include <vector>

#include "hev/forward/driver.hpp"
#include "hev/kernel.hpp"
#include "hev/powertrains/conventional.hpp"

namespace hev {

struct ForwardOptions {
    DriverGains driver;
    double relative_tolerance = 1e-6;
    /// Per state, in its natural unit: m/s, m, K, K, g of fuel, mg of NOx, m, kJ, kJ, kJ (CVodeSVtolerances).
    double absolute_tolerance = 1e-8;
    double max_step_s = 0.5;            ///< CVodeSetMaxStep
    long max_steps_per_sample = 5000;   ///< CVodeSetMaxNumSteps, per cycle step
    double max_brake_deceleration = 9.80665;  ///< F_brake,max = this·M [m/s²] at BPP = 1
    double standstill_speed_m_s = 0.01; ///< v_ε of the friction regularization
    /// Open loop: these pedals on every step instead of the driver (the PI is bypassed).
    std::optional<Pedals> fixed_pedals;
    /// Keep the clutch open on every step: the engine idles (or is off), the car coasts or brakes.
    bool clutch_open = false;
};

/// Instantaneous values at the cycle samples t_k = k·dt, k = 0 … steps() (steps() + 1 entries).
/// Gear and mode are those of the step that starts at the sample (the last step at the end).
struct ForwardHistory {
    std::vector<double> time_s, target_speed_m_s, speed_m_s, accelerator, brake;
    std::vector<double> engine_speed_rad_s, engine_torque_nm, fuel_rate_kg_s, nox_rate_kg_s;
    std::vector<double> engine_temperature_k, gearbox_temperature_k;
    std::vector<double> fuel_kg;     ///< cumulative fuel mass
    std::vector<int> gear;           ///< from 1; 0 = neutral
    std::vector<int> engine_mode;    ///< EngineMode
    void resize(std::size_t n);
};

struct ForwardResult {
    /// fuel, NOx, distance (∫v dt of the car, not of the trace), duration, final temperatures and
    /// the per-km forms; required/not-supplied energy stay 0 (the forward car has no imposed demand).
    Totals totals;
    double fuel_chemical_j = 0;      ///< ∫ṁ_f·Q_HV dt
    double engine_work_j = 0;        ///< ∫T_ICE·ω_ICE dt
    double brake_energy_j = 0;       ///< ∫F_brake·v dt
    double gearbox_loss_j = 0;       ///< ∫loss_gb dt (the heat input of the gearbox thermal model)
    double max_speed_error_m_s = 0;  ///< max over the samples of |v_target − v|
    double rms_speed_error_m_s = 0;  ///< root mean square over the samples
    long internal_steps = 0;         ///< CVODE steps, all cycle steps together
    long rhs_evaluations = 0;
    ForwardHistory history;
};

/// Drives `problem`'s car over its cycle with the virtual driver (SPEC §4, Eq. 3.11), from the
/// problem's start temperatures (SimOptions::hot_start, ambient_k). Throws std::invalid_argument
/// for bad options and std::runtime_error when a SUNDIALS call fails.
ForwardResult simulate_forward(const ConventionalProblem& problem, const ForwardOptions& options = {});

}  // namespace hev

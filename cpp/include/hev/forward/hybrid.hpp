#pragma once
// Reference forward mode (SPEC §4) of the hybrids, integrated with SUNDIALS CVODE (BDF), for a
// given control sequence. It validates the fast kernels (ParallelProblem, SeriesProblem): for the
// same controls both must agree on fuel and final SOC.
//
// The virtual driver is the one of the conventional forward mode (driver.hpp): PI on the speed
// error with the trace's feed-forward and back-calculation anti-windup,
//
//   u = u_ff + c_1·Δv + c_2·∫Δv dt                                                  Eq. 3.11
//
// u > 0 is the accelerator (APP = u), u < 0 the brake pedal (BPP = −u). The driver's traction
// demand replaces the kernels' imposed one; the control sets the power split as the kernel reads
// it. CVODE restarts (CVodeReInit) at every cycle sample, where the trace's acceleration, the gear
// and the mode may jump. Continuous states:
//
//   y = [v, ∫Δv dt, θ_ICE, θ_gb, SOC, v_ct, θ_batt, m_fuel, m_NOx, distance, engine work,
//        brake energy, gearbox losses, ∫V_oc·i dt, ∫(V_oc − V)·i dt, ∫P_EM,el dt, ∫P_EM2,el dt]
//
// Battery (SPEC §2.3, Fig. 3.3), an ODE at the present state, the current from the quadratic:
//   i = (e − sqrt(e² − 4·R_ohm·P)) / (2·R_ohm),  e = V_oc(SOC, θ) − v_ct,  P = P_batt  (e²/(4R) at most)
//   dSOC/dt = −i/Q                                                                    Eq. 3.4
//   C_dl·dv_ct/dt = i − v_ct/R_ct
//   c_p·M·dθ_batt/dt = R_ohm·i² + R_ct·i_ct² − H·(θ_batt − θ_air),  i_ct = v_ct/R_ct    Eq. 3.5/3.6
// with H the fan's conductance when θ_batt is above the fan-on temperature at the step's start,
// the passive one otherwise (held over the step, as in the kernels). The power limits (SOC and
// temperature derating, Fig. 3.5) are taken at each step's start, as the kernels do.
// Engine and gearbox temperatures: as in the conventional forward mode (cvode.hpp).
//
// ── Parallel hybrid (P2, Eq. 3.12) ──────────────────────────────────────────────────────────
// Gear, launch slip and the step kind (standstill / traction / braking) come from the kernel's
// demand (ParallelProblem::demand()); whether the engine runs in step k is what the kernel does
// with the same controls (a kernel run with them), so both modes take the same decisions, also
// where a control sits exactly at the demand. The machine turns with the gearbox input,
// ω_in = k·v, k = r_gb·r_fd/r_wheel; J = I_in + I_EM (+ I_ICE when the engine turns with ω_in).
//   Engine on: the machine's power is the control as the kernel reads it, P_EM = clamp(u_k, lo_k,
//     hi_k) scaled into the battery's limits, applied as the constant torque T_EM = P_EM/ω̄_k
//     (ω̄_k the step's mean machine speed, so that ∫P_EM dt = P_EM·dt on the trace). The engine
//     covers the driver's demand minus the machine (Eq. 3.12):
//       T_ICE = APP·T_max(ω_ICE),  ω_ICE = ω_in, or ω_engage while a launch clutch slips;
//     the brake pedal works the friction brakes.
//   Engine off (electric traction and braking steps): the machine alone,
//       APP > 0:  T_EM = APP·min(T_mot,EM(ω_in), P_dis/ω_in)
//       BPP > 0:  F_dem = BPP·F_brake,max·σ(v);  T_EM = max(−ρ·F_dem·η/k, −min(T_gen,EM(ω_in), P_chg/ω_in)),
//                 F_friction = F_dem + T_EM·k/η  (the friction brakes take the rest),
//     ρ the regenerative braking share, η = ε_gb·ε_fd, P_dis and P_chg the machine powers at which
//     the battery reaches its discharge and charge limits (auxiliaries included). Over the trace
//     the machine then regenerates ρ·(P_req·η + (I_in + I_EM)·ω·dω/dt), the kernel's share.
//   Motion (Eq. 3.7, 3.10):  M_eq·dv/dt = η^±1·k·(T_avail − J·k·dv/dt) − F_road − F_friction,
//     T_avail = T_ICE − P_start/ω_ICE + T_EM − P_jump/ω̄_k; η in traction, 1/η in overrun;
//     ε_gb(gear, |T_mesh + (I_in + I_EM)·k·dv/dt|, ω_in, θ_gb) of Eq. 3.9 (the kernel's argument).
//   P_start: the engine's spin-up ½·I_ICE·ω_ICE² at a start (or its rise at a gear change), P_jump
//     the rise of ½·(I_in + I_EM)·ω_in² at a gear change, both spread over the step, as the kernel.
//   Battery: P_batt = P_EM,el + P_aux, P_EM,el from Eq. 3.1/3.2 at (ω_in, T_EM).
// Standstill: engine off, the machine idle, the battery carries the auxiliaries; the driver holds
// the brake while the trace stands still.
//
// ── Series hybrid (Eq. 3.13–3.15) ───────────────────────────────────────────────────────────
// The engine speed of step k is the control as the kernel reads it: ω_k = clamp(u_k, 0, ω_max),
// off below idle. The engine–generator pair runs at ω_k over the step, on the OOP cube:
//   T_ICE = min(OOP(ω_k, (ω_k − ω_{k−1})/dt, θ_ICE(t)), T_max(ω_k)), within the generator limit,
//   P_EM2,mech = (E_k − E_{k−1})/dt − T_ICE·ω_k,  P_EM2,el by Eq. 3.1/3.2                  Eq. 3.13
// with E = ½·(I_ICE + I_EM2)·ω² (0 when off), curtailed at the battery's charge limit as in the
// kernel. The traction machine EM1 turns at ω_1 = v·r_fd/r_wheel, its inertia lumped into M_eq:
//   APP > 0: T_EM1 = APP·min(T_mot,EM1(ω_1), P_dis/ω_1), P_dis counting the generator's output at
//   the step's start;  BPP > 0: as the parallel car's machine (the charge limit on EM1 alone, as the kernel)
//   M_eq·dv/dt = ε_fd^±1·(r_fd/r_wheel)·T_EM1 − F_road − F_friction
//   P_batt = P_EM1,el + P_EM2,el + P_aux                                                 Eq. 3.15
// (P_EM2,el < 0 while generating). No gearbox: θ_gb is not integrated and reported as NaN.
//
// Results: ForwardResult (cvode.hpp) with totals.final_soc; the battery and machine details in
// the optional HybridForwardDetail. ForwardOptions as for the conventional car; `clutch_open` is
// for the conventional car only and rejected here.
#include <span>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/forward/cvode.hpp"
#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev {

/// The battery of SPEC §2.3 as an ODE: the right-hand side both hybrids integrate.
class BatteryOde {
public:
    BatteryOde(const Battery& battery, double ambient_k);

    /// Instantaneous values and state derivatives at one state and current.
    struct Point {
        double current = 0;        ///< i [A], positive discharging
        double voltage = 0;        ///< V = V_oc − R_ohm·i − v_ct [V]
        double ocv = 0;            ///< V_oc [V]
        double heat = 0;           ///< R_ohm·i² + v_ct²/R_ct [W]
        bool feasible = true;      ///< false: the power asked was beyond e²/(4·R_ohm), clipped to it
        double d_soc = 0;          ///< −i/Q [1/s]                       Eq. 3.4
        double d_v_ct = 0;         ///< (i − v_ct/R_ct)/C_dl [V/s]
        double d_temperature = 0;  ///< (heat − H·(θ − θ_air))/(c_p·M) [K/s]   Eq. 3.5/3.6
    };
    /// At terminal power P [W] (positive discharging): i from the quadratic solve.
    Point at_power(const Battery::State& s, double power, bool fan) const;
    /// At an imposed current i [A].
    Point at_current(const Battery::State& s, double current, bool fan) const;
    /// The fan runs above the fan-on temperature.
    bool fan(const Battery::State& s) const { return s.temperature > battery_.layout().fan_on_temperature_k; }

    const Battery& battery() const { return battery_; }
    double ambient_k() const { return ambient_; }

private:
    const Battery& battery_;
    double ambient_;
};

/// Integrates the battery ODE alone at a constant current with CVODE through BatteryOde::at_current
/// (the hybrids' right-hand side), restarting every `dt` seconds with the fan latched as in the
/// hybrids. Returns the state at t = 0, dt, …, steps·dt (steps + 1 entries).
std::vector<Battery::State> integrate_battery(const BatteryOde& ode, Battery::State start, double current_a,
                                              double dt, int steps, const ForwardOptions& options = {});

/// Samples k = 0 … steps() of the battery and the machines (steps() + 1 entries each).
struct HybridForwardHistory {
    std::vector<double> soc, v_ct_v, battery_temperature_k, battery_current_a, battery_power_w;
    std::vector<double> machine_power_w;           ///< P_EM (parallel) or P_EM1 (series), mechanical [W]
    std::vector<double> machine_electric_power_w;  ///< its electric power [W]
    std::vector<double> generator_electric_power_w;///< P_EM2,el (series, motoring positive), 0 for the parallel car
    void resize(std::size_t n);
};

struct HybridForwardDetail {
    double final_v_ct_v = 0;
    double final_battery_temperature_k = 0;
    double battery_chemical_j = 0;   ///< ∫V_oc·i dt (net, discharge positive)
    double battery_loss_j = 0;       ///< ∫(V_oc − V)·i dt
    double machine_electric_j = 0;   ///< ∫P_EM,el dt (EM1 for the series car)
    double generator_electric_j = 0; ///< ∫P_EM2,el dt (series; negative while generating)
    HybridForwardHistory history;
};

/// Drives the parallel hybrid over its cycle with the virtual driver for the control vector
/// `controls` (ParallelProblem::dimension() genes, expanded per step by problem.genome()), from the
/// problem's start SOC and temperatures. Throws InputError for a control vector of the wrong
/// length or with non-finite values, std::invalid_argument for bad options and std::runtime_error
/// when a SUNDIALS call fails. `detail`, when given, receives the battery and machine results.
ForwardResult simulate_forward(const ParallelProblem& problem, std::span<const double> controls,
                               const ForwardOptions& options = {}, HybridForwardDetail* detail = nullptr);

/// The series hybrid, the controls being the engine speeds of SeriesProblem (one gene per
/// `hold_steps` steps). Same errors as above.
ForwardResult simulate_forward(const SeriesProblem& problem, std::span<const double> controls,
                               const ForwardOptions& options = {}, HybridForwardDetail* detail = nullptr);

/// The BAS mild hybrid: the conventional car's engine, clutch and driveline (the engine turns
/// whenever the car moves, off at standstill) with the machine's torque on the crank through the
/// belt, T_crank = r_belt·ε_belt^±1·T_EM, held over each step at the kernel's P_EM for these
/// controls (its control, its regeneration, a restart's spin-up): APP moves the engine between
/// its lowest torque (motoring in cut-off) and full load, BPP the friction brakes; J = I_in +
/// I_ICE + r_belt²·I_EM with the clutch closed. Same errors as above.
ForwardResult simulate_forward(const BasProblem& problem, std::span<const double> controls,
                               const ForwardOptions& options = {}, HybridForwardDetail* detail = nullptr);

/// A forward run beside the fast kernel's run of the same car, cycle and controls: the check of
/// SPEC §4 that Python (`hevcpp.simulate_forward`) and `hevsim run --forward` report.
struct ForwardComparison {
    ForwardResult forward;
    HybridForwardDetail detail;    ///< battery and machines; empty for the conventional car
    Result kernel;                 ///< the kernel's totals and audit for the same controls
    std::vector<double> controls;  ///< the genes both ran; empty for the conventional car
};

/// The conventional car: its kernel follows the same driving rules (gears, modes).
ForwardComparison compare_forward(const ConventionalProblem& problem, const ForwardOptions& options = {});
/// A hybrid for `controls` (the problem's genes); the errors of simulate_forward. Instantiated
/// for each topology that has a forward car (hybrid.cpp).
template <class Topology>
ForwardComparison compare_forward(const HybridProblem<Topology>& problem, std::span<const double> controls,
                                  const ForwardOptions& options = {});

}  // namespace hev

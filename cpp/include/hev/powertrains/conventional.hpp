#pragma once
// Conventional car (SPEC §3): engine — launch clutch — manual gearbox — final drive — wheels,
// with or without Stop&Start.
//
// Backward, quasi-static (SPEC §4): the cycle is imposed, so gear, shaft speeds, inertia
// powers and the road load of every step are fixed by the cycle and computed once
// (ConventionalProblem's constructor). Only the thermal states (engine warm-up, gearbox oil)
// couple the steps; `evaluate` runs them without allocating.
//
// Decisions the thesis leaves open, written down in docs/models.md:
// - Gear: the cycle's gear column where given, else the highest gear that keeps the engine
//   above `min_engine_speed` with torque within `max_load_fraction` of full load.
// - Launch clutch: in first gear below `clutch_engage_speed` the clutch slips, the engine turns
//   at that speed and transmits the input-shaft torque; the slip power is a loss.
// - Braking: in gear the engine drags at motoring torque with fuel cut off (above the cut-off
//   speed); friction brakes take the rest. When the engine would fall below idle the clutch
//   opens and the engine idles.
// - Rotational energy that jumps at a gear change, declutch or stop is dissipated when it
//   falls and supplied by the engine in the next step when it rises.
#include <filesystem>
#include <string>
#include <vector>

#include "hev/components/engine.hpp"
#include "hev/components/gearbox.hpp"
#include "hev/components/thermal.hpp"
#include "hev/components/vehicle.hpp"
#include "hev/cycle.hpp"
#include "hev/kernel.hpp"
#include "hev/vehicle/cars.hpp"

namespace hev {

/// The per-cycle demand of a conventional car and its fast kernel.
class ConventionalProblem {
public:
    ConventionalProblem(ConventionalCar car, Cycle cycle, SimOptions options = {});

    /// Totals and energy audit; no allocation, thread-safe.
    Result evaluate() const;
    /// Same as evaluate, filling `history` (resized to steps()).
    Result simulate(History& history) const;

    int steps() const { return static_cast<int>(steps_.size()); }
    const ConventionalCar& car() const { return car_; }
    const Cycle& cycle() const { return cycle_; }
    const SimOptions& options() const { return options_; }
    /// Gear per step from 1 (0 = neutral), as chosen by the schedule.
    std::vector<int> gears() const;

    /// One step of precomputed demand (public for tests and the forward mode).
    struct Step {
        double w_e = 0;             ///< mean engine speed [rad/s] (0 when off)
        double inv_w_e = 0;         ///< 1/w_e (the kernel multiplies instead of dividing)
        AxisPos speed_pos;          ///< w_e on the engine map's speed axis
        double t_max = 0, t_mot = 0, t_fr_extra = 0;  ///< full load, motoring, cold extra friction at w_e [N·m]
        double p_engine_fixed = 0;  ///< auxiliaries + engine rotational power + speed-jump supply [W]
        double p_in_inertia = 0;    ///< gearbox input-shaft rotational power [W]
        double p_gear = 0;          ///< power at the gearbox output [W]
        double p_wheel = 0;         ///< P_req at the wheels [W]
        double eps_1 = 1, eps_2 = 1;///< gearbox efficiency at θ_1 and θ_2
        double slip = 1;            ///< ω_e/ω_in (> 1 while the launch clutch slips)
        ThermalStep gearbox_thermal;///< Eq. 3.10 with G = k_1 + k_3 + k_4(v); heat: loss + k_1·(θ_ICE − θ_amb)
        double v = 0;               ///< mean speed [m/s]
        int gear = 0;               ///< from 1, 0 = neutral
        EngineMode mode = EngineMode::idle;
        bool cutoff = false;        ///< overrun fuel cut-off allowed
    };
    const std::vector<Step>& demand() const { return steps_; }

private:
    template <bool Record>
    Result run(History* history) const;
    void build();

    ConventionalCar car_;
    Cycle cycle_;
    SimOptions options_;
    std::vector<Step> steps_;
    Table1D friction_factor_;       ///< cold-friction factor over θ_ICE, tabulated at 0.05 K
    Table1D gearbox_weight_;        ///< Eq. 3.9 weight over θ_gb, tabulated at 0.05 K
    ThermalStep engine_thermal_;    ///< Eq. 3.1, capped at θ_warm by the thermostat
    EnergyAudit fixed_audit_;       ///< the control-independent terms (road load, stored energy)
    double required_energy_ = 0;
    double auxiliary_energy_ = 0;
};

}  // namespace hev

#pragma once
// Series hybrid [3.2, Eq. 3.13–3.15], SPEC §3: engine — generator EM2 on one shaft — DC bus —
// traction machine EM1 — fixed reduction (the final drive) — wheels. No clutch, no gearbox;
// the battery sits on the DC bus.
//
// Control: the engine speed ω_k [rad/s] of each step. Below the idle speed the engine is off
// (no fuel, no drag, the shaft stands still). Otherwise the engine–generator pair runs on its
// Optimal Operating Points (OopCube, Eq. 3.14a fuel or 3.14b NOx target):
//
//   T_ICE = OOP_torque(ω_k, dω/dt, θ_ICE),  dω/dt = (ω_k − ω_{k−1})/dt  (clamped to the cube)
//
// with ω_{k−1} = 0 when the engine was off. The shaft's rotational energy is
// E_k = ½·(I_ICE + I_EM2)·ω_k²; the generator takes what the engine gives beyond its change
// (Eq. 3.13, written with the step's energy change so that the energy audit closes exactly):
//
//   P_EM2,mech = −(T_ICE·ω_k − (E_k − E_{k−1})/dt)                  (motoring positive)
//   P_EM2,el   = ε_EM2(ω_k, T_EM2) · (−P_EM2,mech)                    (delivered to the bus)   // Eq. 3.13
//
// A start draws the spin-up ½·I·ω_k² from the engine's own work; at a stop the rotational
// energy is dissipated (audit `speed_changes`).
//
// Traction machine EM1 at ω_1 = v̄·r_fd/R_wheel, its inertia lumped into M_eq as I_EM1·r_fd²/R²:
//   traction  P_EM1,mech = P_req/ε_fd, capped at T_EM1,max(ω_1)·ω_1; P_req,el = P_EM1,mech/ε_EM1 (Eq. 3.1)
//   braking   P_EM1,mech = max(share·P_req·ε_fd, −T_EM1,gen(ω_1)·ω_1), within the battery's
//             charge limit; P_req,el = P_EM1,mech·ε_EM1 (Eq. 3.2); friction brakes take the rest.
//
// DC bus (Eq. 3.15, with the electric auxiliaries):
//   P_batt = P_req,el − P_EM2,el + P_aux
//
// Limits. EM1 beyond its motoring limit (or beyond its top speed) and a battery beyond its
// discharge limit: the shortfall is energy not supplied (ΔE_req of Eq. 3.16). Regeneration
// beyond the battery's charge limit is cut to it (the friction brakes take the rest). A
// generator that would push the battery beyond its charge limit is curtailed: the bus takes
// exactly P_batt = −P_charge,max, EM2's torque for that electric power comes from its map
// (Eq. 3.2 solved exactly on the bilinear map, detail::GeneratorInverse), the engine torque
// at that speed follows, T_ICE = (E_k − E_{k−1})/(dt·ω_k) − T_EM2, no lower than the engine's
// drag (fuel cut off); rotational energy released beyond what the drag and the battery take
// is dissipated (`speed_changes`). Fuel and NOx are read from the engine maps at the lowered
// torque. `Evaluation::saturated_j` counts the cut engine work (T_OOP − T_ICE)·ω·dt, the same
// for a torque cut to EM2's generating limit, and ½·I·|ω_req² − ω²| for a control clamped
// into [0, ω_max].
//
// Fuel and NOx come from the engine maps at (ω_k, T_ICE + ΔT_fr(ω_k, θ_ICE)) with the cold
// friction and the warm-up balance exactly as in the parallel hybrid (SPEC §2.1); battery as
// PackKernel. Objective J of Eq. 3.16 as in ParallelProblem.
//
// Fast kernel (SPEC §4): everything that does not depend on the control is precomputed per
// step (road load, EM1's mechanical and electric power, its map position). Everything read at
// the engine speed (OOP torque, full-load, motoring and cold-friction curves, EM2's map and
// generating limit, fuel and NOx maps) is resampled at construction onto one speed grid, the
// cube's speed axis refined (up to 16×) until the maps' own speed nodes lie on it, so that one
// location per step serves all of them and the resampled tables are the same piecewise-linear
// functions of speed (resampling_exact(); true for the shipped maps).
//
// Real-time strategies (hev/strategies/) are SeriesLaw objects: the kernel calls one per step
// with what a controller knows then (SeriesNow), and candidate() weighs an engine speed with the
// kernel's own step code (apply(): OOP point, curtailment, fuel and NOx, the bus), so a strategy
// sees exactly what the kernel will do.
//
// Quasi-static model (HybridOptions::quasi_static, the model dynamic programming solves): the
// engine is held at θ_warm (the cube's warm slice, no cold friction), the battery at ambient
// with its RC pair at rest (v_ct = 0 and θ_batt = θ_air after every step), and the shaft has no
// inertia: the OOP is read at dω/dt = 0, and no rotational energy, spin-up or stop loss is
// charged. A step then depends only on (k, SOC, ω_k): SOC is the only state. stage() is the
// kernel over one step from a given SOC.
//
// Decisions (SPEC silent): the OOP cube's speed axis (idle to the lower of the engine's and
// the generator's top speeds) bounds the control, ω_max = its top; the cube's acceleration and
// temperature axes clamp what lies beyond them (after a start dω/dt = ω_k/dt, clamped); a cube
// passed in is used as it is (its target may differ from the objective's). The OOP torque is
// held within full load and EM2's generating limit at the step's actual inertia power.
// Auxiliaries are electric, on the DC bus. The history has no gearbox: gear 0, gearbox
// temperature and efficiency NaN.
#include <cstdint>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/thermal.hpp"
#include "hev/components/engine.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/vehicle.hpp"
#include "hev/cycle.hpp"
#include "hev/powertrains/hybrid.hpp"
#include "hev/powertrains/hybrid_problem.hpp"
#include "hev/powertrains/oop.hpp"
#include "hev/vehicle/cars.hpp"

namespace hev {

namespace detail {
/// A generator's efficiency map solved for the torque that delivers a given electric power
/// (Eq. 3.2 inverted): within a torque cell ε = α + β·T at a speed, so P_el/ω = T·ε(T) is a
/// quadratic in T. The cell comes from a table over P_el/ω per speed cell; a root outside it
/// (rare) moves one cell. Exact on the map's bilinear interpolation.
class GeneratorInverse {
public:
    GeneratorInverse() = default;
    /// `efficiency`: a generator's map over speed × torque.
    explicit GeneratorInverse(const Table2D& efficiency);
    /// Torque [N·m] (< 0, generating) whose electric power is `p_el` (< 0) at the speed whose
    /// position on the map's speed axis is `speed`, 1/ω = `inv_w`.
    double torque(AxisPos speed, double p_el, double inv_w) const noexcept;

private:
    // The tables, shared by copies (immutable), and read through the pointers held here: a
    // kernel holding a copy reaches them in one load, as from arrays of its own.
    struct Nodes {
        std::vector<double> coef, torque;
        std::vector<std::uint16_t> cell;
    };
    std::shared_ptr<const Nodes> nodes_;
    const double* coef_ = nullptr;         ///< α, β per speed node and generating cell
    const double* torque_ = nullptr;       ///< the map's torque nodes
    const std::uint16_t* cell_ = nullptr;  ///< first-guess cell [speed cell][bin of P_el/ω]
    int cells_ = 0, bins_ = 0, last_cell_ = 0;
    double q_lo_ = 0, inv_bin_ = 0;
};
}  // namespace detail

/// OOP options for `target` with the car's blend speed.
OopOptions oop_options(const SeriesCar& car, OopTarget target);

/// The default rule-based strategy (charge sustaining). The SOC reference is lowered by the
/// kinetic energy braking is expected to return (Eq. 3.28):
///   SOC* = SOC_sustain − ε_reg,br·½·M_eq·v²/E_batt
/// The engine starts when SOC < SOC* − soc_band (or the bus asks for more than
/// `start_above_w`) and stops when SOC > SOC* + soc_band (and the demand is below it). While
/// it runs it aims at the electric power P* = P_req,el + P_aux + soc_gain_w·(SOC* − SOC), held
/// within [min_power_w, the line's top], at the speed of the optimal operating line
/// (dω/dt = 0, hot) whose electric power matches P*.
struct SeriesRule {
    double soc_band = 0.002;         ///< hysteresis half-width around SOC*
    double soc_gain_w = 4.0e6;       ///< power per unit SOC error [W]
    double min_power_w = 8000;       ///< least electric power while running [W]
    double start_above_w = 40000;    ///< bus demand that starts the engine whatever the SOC [W]
    double regen_credit = 0.7;       ///< ε_reg,br of Eq. 3.28
    /// SOC to sustain; NaN: the problem's target, raised to at least the top of the lower SOC
    /// derating band (soc_min + soc_derating_band) so that the pack keeps its power.
    double sustain_soc = std::numeric_limits<double>::quiet_NaN();
};

/// What a real-time strategy knows at a step before it decides (SPEC §6.2–6.4). Every step is
/// a control step (the engine may charge at standstill too).
struct SeriesNow {
    int k = 0;                       ///< step
    double soc = 0;
    double engine_temperature = 0;   ///< θ_ICE [K]
    double v_ct = 0;                 ///< battery RC-pair voltage [V]
    double engine_speed = 0;         ///< ω_{k−1} at the end of the last step [rad/s], 0 when off
    PackKernel::Point battery;       ///< the pack's circuit and power limits now
    double p_traction = 0;           ///< P_req,el: EM1's electric power, regeneration within the charge limit [W]
    double p_bus = 0;                ///< P_req,el + P_aux: what the bus asks for before the generator [W]
};

/// What one engine speed at a step would give: the kernel's own arithmetic, no state changed.
/// Strategies compare candidates with it.
struct SeriesCandidate {
    double w = 0;                    ///< engine speed as applied (clamped to [0, ω_max]; 0: off) [rad/s]
    double fuel = 0, nox = 0;        ///< [kg/s]
    double p_ice = 0;                ///< engine brake power [W]
    double p_gen = 0;                ///< P_EM2,el delivered to the bus (positive generating) [W]
    double p_batt = 0;               ///< battery terminal power (within its discharge limit) [W]
    double p_chem = 0;               ///< battery chemical power V_oc·i [W]
    /// (I_ICE + I_EM2)·ω·dω/dt as the kernel charges it: the shaft's energy change over the step,
    /// (E_k − E_{k−1})/dt (0 quasi-static, and when off) [W]
    double p_inertia = 0;
    double not_supplied = 0;         ///< bus power the battery cannot give [W] (EM1's own shortfall excluded)
    bool engine_on = false;
};

/// The series topology: its demand, states and step physics (HybridProblem<SeriesTopology> is
/// the problem). The OOP cube comes as the constructor's fourth argument (Extra): generated for
/// the objective's target (NOx when nox_weight > 0 and fuel_weight == 0, else fuel) when null.
class SeriesTopology : public HybridCore<SeriesCar> {
public:
    using Car = SeriesCar;
    using Now = SeriesNow;
    using Candidate = SeriesCandidate;
    using Rule = SeriesRule;
    using Kind = StepKind;
    using Extra = std::shared_ptr<const OopCube>;
    /// The History column of the control (ω_ICE), which control_genes averages back into genes.
    static constexpr auto control_history = &History::engine_speed_rad_s;

    /// One step of precomputed, control-independent demand.
    struct Step {
        Kind kind = Kind::standstill;
        bool active = true;              ///< every step carries a control: the engine may charge at standstill too
        double v = 0, p_wheel = 0;       ///< mean speed [m/s], P_req at the wheels [W]
        double p_mech = 0;               ///< EM1 shaft power as delivered (traction capped, braking the regen share) [W]
        double p_el = 0;                 ///< EM1 electric power P_req,el [W]
        double p_brake = 0;              ///< friction-brake power with the full regen share [W]
        double p_short = 0;              ///< EM1's shortfall beyond its motoring limit (not supplied) [W]
        double w_m = 0, inv_w_m = 0;     ///< EM1 speed [rad/s] and its inverse
        AxisPos machine_speed_pos;       ///< ω_1 on EM1's efficiency map
        double kinetic_credit = 0;       ///< ½·M_eq·v² [J] (rule, Eq. 3.28)
        double lo = 0, hi = 0;           ///< control bounds: 0 (off) to ω_max [rad/s]
    };

    /// The states carried from step to step.
    struct State {
        double engine_temperature;
        Battery::State battery;
        bool engine_on;
        double shaft_speed, shaft_energy;  ///< ω and ½·(I_ICE + I_EM2)·ω² at the last step's end (0 when off)
    };
    /// The state at the start of the cycle (hot or cold as the options say).
    State initial_state() const;

    /// Applying engine speed `w` (clamped to [0, ω_max]; below idle: off) at step now.k.
    SeriesCandidate candidate(const SeriesNow& now, double w) const;

    double max_engine_speed() const { return w_max_; }
    /// True when the engine and generator maps' speed nodes lie on the kernel's speed grid
    /// (the OOP cube's, refined up to 16×), so that resampling them onto it is exact (the
    /// shipped maps); otherwise the kernel reads their linear interpolation at the grid's nodes.
    bool resampling_exact() const;
    double idle_speed() const { return car_.engine.idle_speed; }

    /// The speed of the optimal operating line (dω/dt = 0, hot) whose electric power is `p_el`,
    /// held within the line's ends [rad/s].
    double line_speed(double p_el) const;
    /// The line's best points (strategies: Eq. 3.23b, 3.25b, 3.30a/b). From the cube's line, so
    /// of the target it was generated for; `best_efficiency` is the fuel one whatever the target.
    struct LineBest {
        double best_efficiency = 0;      ///< ε_ICE&EM2,max: the highest P_EM2,el/(Q_HV·ṁ_fuel)
        double best_power = 0;           ///< P_EM2,el there [W]
        double best_power_per_nox = 0;   ///< the highest P_EM2,el/ṁ_NOx [J/kg]
        double best_nox_power = 0;       ///< P_EM2,el there (the system's minimum BSNOx) [W]
    };
    const LineBest& line_best() const;

    const OopCube& oop() const { return *oop_; }
    std::shared_ptr<const OopCube> oop_ptr() const { return oop_; }

    struct SpeedMaps;  ///< defined in series.cpp

protected:
    SeriesTopology(SeriesCar car, Cycle cycle, HybridOptions options, Extra oop);

    /// A step's outcome, as the problem's run accumulates and records it.
    struct Flows {
        double fuel = 0, nox = 0;        ///< [kg/s]
        double p_ice = 0, p_batt = 0;    ///< engine brake power, battery terminal power [W]
        double short_w = 0;              ///< bus power not supplied [W]
        double w = 0, torque = 0;        ///< engine speed and torque
        double p_m1 = 0, p_el1 = 0, p_brake = 0;  ///< EM1 after the charge limit, friction brakes [W]
        bool on = false;
    };
    /// Per run: the constants the steps read (held apart from the problem so that they stay in
    /// registers) and this layout's audit terms.
    struct Scratch {
        double dt, p_aux;
        double speed_j = 0, generator_loss_j = 0;
        double em1_loss_delta = 0, brake_delta = 0, final_drive_delta = 0;  ///< regeneration cut by the charge limit
    };
    Scratch scratch() const {
        Scratch sc;
        sc.dt = cycle_.dt;
        sc.p_aux = car_.auxiliary_power;
        return sc;
    }
    struct RuleControl;
    RuleControl make_rule(const SeriesRule& rule) const;

    template <bool Full, class Control>
    Flows step(int k, const Step& s, State& st, const Battery::State& batt, const PackKernel::Point& lim, Control& control, Scratch& sc,
               double& saturated) const;
    void record(History& h, std::size_t i, const Step& s, const Flows& f, const State& st) const;
    void heat(const Step& /*s*/, State& /*st*/, const Flows& /*f*/, const Scratch& /*sc*/) const {}  // no gearbox
    void finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const;

    std::vector<Step> steps_;

private:
    struct Lookups;
    struct Applied;
    void build();
    /// The speed maps of `car` over `cube`: those of an earlier problem over the same maps and
    /// cube where one is still kept (a few, the most recently used), else built.
    static std::shared_ptr<const SpeedMaps> speed_maps(const SeriesCar& car, const std::shared_ptr<const OopCube>& cube);
    /// "Apply engine speed w_req at a step from this state": the OOP point, the generator within
    /// the battery's charge limit, fuel and NOx, the bus. Shared by step() and candidate().
    Applied apply(const Lookups& l, double w_req, double th_e, double w_prev, double e_prev,
                  const PackKernel::Point& lim, double p_el1, double& saturated, double& released) const;

    std::shared_ptr<const OopCube> oop_;
    /// The maps the kernel reads at the control's speed, resampled onto one grid (SpeedMaps),
    /// shared by the problems over one car and cube.
    std::shared_ptr<const SpeedMaps> maps_;
    std::shared_ptr<const Lookups> lookups_;  ///< the kernel's axis locators (shared: immutable)
    double w_max_ = 0;
};

/// The series hybrid's problem. Control: the engine speed ω_k [rad/s] of each step (see the top
/// of this file).
using SeriesProblem = HybridProblem<SeriesTopology>;
/// A real-time control law for the series hybrid (hev/strategies/): the engine speed of each
/// step from what a controller knows then.
using SeriesLaw = HybridLaw<SeriesTopology>;
extern template class HybridProblem<SeriesTopology>;

}  // namespace hev

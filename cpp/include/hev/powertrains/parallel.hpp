#pragma once
// Parallel hybrid, P2 layout [3.2], SPEC §3: engine — clutch 1 — EM — clutch 2 — 6-speed
// manual gearbox — final drive — wheels.
//
// Control: the machine's mechanical power P_EM(t) in each traction step. The engine gives the
// rest (Eq. 3.12):  P_ICE = P_req,cs − P_EM + (I_ICE + I_EM)·ω·dω/dt,
// with P_req,cs the power the gearbox input asks for. A control at or above P_req,cs means
// electric-only: engine off, clutch 1 open. Braking: the machine regenerates up to
// `regen_share` (90 %) of the braking power within its torque and the battery's charge limit;
// friction brakes take the rest. Standstill: engine off.
//
// Decisions (docs/models.md): the EM turns with the gearbox input in every mode; at launch
// speeds a running engine couples through a slipping clutch 1. Auxiliaries are electric and
// drawn from the battery. Controls beyond a limit (machine torque, battery power with its SOC
// and temperature derating, engine full load) are saturated; the shortfall counts in the
// energy not supplied, and the cut control energy in `Evaluation::saturated_j`.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/thermal.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/hybrid.hpp"
#include "hev/powertrains/hybrid_problem.hpp"

namespace hev {

/// The default rule-based strategy (docs/models.md): regenerate, drive electrically below a
/// power threshold while the SOC lies above its reference, otherwise engine with a load shift
/// proportional to the SOC error. The reference is the SOC to sustain lowered by what braking
/// from the present speed will bring back (Eq. 3.28), so that the SOC returns to the target when
/// the car stops. A plug-in car drives electrically first (the engine only beyond the machine's
/// or the battery's limits) until its SOC reaches the reference, then sustains there.
struct ParallelRule {
    double electric_below_w = 12000;    ///< electric-only when the demand is below this
    double soc_gain_w = 3.0e6;          ///< load shift per unit SOC error [W]
    double max_shift_w = 20000;         ///< load-shift magnitude limit [W]
    double regen_credit = 0.5;          ///< ε_reg,br of Eq. 3.28: the kinetic energy's share braking returns
    double floor_margin = 0.01;         ///< a plug-in sustains this far above its SOC floor target
};

/// What a real-time strategy knows at a traction step before it decides (SPEC §6.2–6.4).
struct ParallelNow {
    int k = 0;                       ///< step
    double soc = 0;
    double p_need = 0;               ///< power the gearbox input asks for at the machine's shaft [W]
    double engine_temperature = 0;   ///< θ_ICE [K]
    double v_ct = 0;                 ///< battery RC-pair voltage [V]
    bool engine_was_on = false;
    double engine_energy = 0;        ///< engine rotational energy at the end of the last step [J]
    PackKernel::Point battery;       ///< the pack's circuit and power limits now
};

/// What one machine power at a traction step would give: the kernel's own arithmetic, no state
/// changed. Strategies compare candidates with it.
struct ParallelCandidate {
    double p_em = 0;                 ///< machine power as applied (saturated) [W]
    double p_el = 0;                 ///< its electric power [W]
    double p_batt = 0;               ///< battery terminal power, auxiliaries included [W]
    double p_chem = 0;               ///< battery chemical power V_oc·i [W]
    double p_ice = 0;                ///< engine brake power [W]
    double fuel = 0, nox = 0;        ///< [kg/s]
    double not_supplied = 0;         ///< power the powertrain cannot give [W]
    bool engine_on = false;
};

/// The engine's best hot points at a step's engine speed w_e (strategies: Eq. 3.18b, 3.22b,
/// 3.27, 4.5), searched on the fuel map's torque nodes refined 4× up to full load. The P2 and
/// the BAS share them, and the two structs below.
struct EngineBestPoints {
    double best_efficiency = 0;      ///< ε_max(ω): the highest P_ICE/(Q_HV·ṁ_fuel)
    double best_power = 0;           ///< P_ICE there: the optimal operating line [W]
    double best_power_per_nox = 0;   ///< the highest P_ICE/ṁ_NOx [J/kg]
    double best_nox_power = 0;       ///< P_ICE there (minimum BSNOx) [W]
};

/// The states carried from step to step by a hybrid with its machine on the engine's side of the gearbox.
struct GearboxSideState {
    double engine_temperature, gearbox_temperature;
    Battery::State battery;
    bool engine_on;
    double engine_energy;            ///< the engine's (with the BAS: the crank's) rotational energy [J]
};

/// A step's outcome, as the problem's run accumulates and records it.
struct GearboxSideFlows {
    double fuel = 0, nox = 0;        ///< [kg/s]
    double p_ice = 0, p_batt = 0;    ///< engine brake power, battery terminal power [W]
    double short_w = 0;              ///< power not supplied [W]
    double p_em = 0, p_el = 0, p_brake = 0, eps = 1, p_gb_loss = 0, torque = 0;
    bool on = false;
};

/// The core of a hybrid whose one machine sits on the engine's side of the gearbox (the P2 on
/// the input shaft, the BAS on the crank): the machine's electric power and the battery's limits,
/// which their steps and candidates share. A Step gives inv_w_m and machine_speed_pos.
template <class Car>
class GearboxSideCore : public HybridCore<Car> {
protected:
    using HybridCore<Car>::HybridCore;

    /// The machine's electric power for mechanical power p at the step's speed (Eq. 3.1/3.2).
    template <class Step>
    [[gnu::always_inline]] double machine_electric(const Step& s, double p) const {
        const auto& m = this->car_.machine;
        const double t = p * s.inv_w_m;
        const double eta = m.efficiency.at(s.machine_speed_pos, m.efficiency.y().locate(t, OutOfRange::clamp));
        return p >= 0 ? p / eta : p * eta;
    }

    /// Scales the machine's power into the battery's limits (its efficiency barely moves);
    /// returns the power cut [W].
    template <class Step>
    [[gnu::always_inline]] double fit_battery(const Step& s, const PackKernel::Point& lim, double& p_em, double& p_el) const {
        const double p_aux = this->car_.drivetrain.auxiliary_power;
        double cut = 0;
        for (int it = 0; it < 2; ++it) {
            const double p_batt = p_el + p_aux;
            double limit_el;
            if (p_batt > lim.discharge) limit_el = lim.discharge - p_aux;
            else if (p_batt < -lim.charge) limit_el = -lim.charge - p_aux;
            else return cut;
            // Never more regeneration than asked to carry the accessories: they go short instead
            // (battery_power).
            if (p_el < 0 && limit_el < p_el) return cut;
            const double scaled = (p_el != 0 && limit_el * p_el > 0) ? p_em * (limit_el / p_el) * 0.999 : 0.0;
            cut += std::abs(p_em - scaled);
            p_em = scaled;
            p_el = machine_electric(s, p_em);
        }
        // A scaling or two land within the limits unless the machine's efficiency moves a lot with
        // its power: then the machine is left out of this step (the engine or the brakes take its part).
        if (p_el > std::max(lim.discharge - p_aux, 0.0) || p_el + p_aux < -lim.charge) [[unlikely]] {
            cut += std::abs(p_em);
            p_em = 0;
            p_el = 0;
        }
        return cut;
    }

    /// The battery's terminal power for machine power p_el with the accessories: what lies beyond
    /// the discharge limit (only the accessories can still be there after fit_battery) is not
    /// supplied, added to `short_w` [W].
    [[gnu::always_inline]] double battery_power(const PackKernel::Point& lim, double p_el, double& short_w) const {
        const double p_batt = p_el + this->car_.drivetrain.auxiliary_power;
        if (p_batt > lim.discharge) [[unlikely]] {
            short_w += p_batt - lim.discharge;
            return lim.discharge;
        }
        return p_batt;
    }
};

/// The P2 topology: its demand, states and step physics (HybridProblem<P2Topology> is the problem).
class P2Topology : public GearboxSideCore<ParallelCar> {
public:
    using Car = ParallelCar;
    using Now = ParallelNow;
    using Candidate = ParallelCandidate;
    using Rule = ParallelRule;
    using Kind = StepKind;
    struct Extra {};
    /// The History column of the control (P_EM), which control_genes averages back into genes.
    static constexpr auto control_history = &History::machine_power_w;

    /// One step of precomputed demand.
    struct Step {
        Kind kind = Kind::standstill;
        int gear = 0;                    ///< from 1, 0 at standstill
        bool engine_allowed = false;     ///< false where the engine would overspeed
        bool slip = false;               ///< a running engine couples through a slipping clutch 1
        bool active = false;             ///< the step carries a control (traction, engine allowed)
        double v = 0, p_wheel = 0, p_gear = 0;
        double p_in_inertia = 0;         ///< input shaft + EM rotational power, jumps included [W]
        double eps_1 = 1, eps_2 = 1;
        // machine at the gearbox input speed
        double w_m = 0, inv_w_m = 0, t_motor = 0, t_generator = 0;
        AxisPos machine_speed_pos;
        // engine when running
        double w_e = 0, inv_w_e = 0, slip_ratio = 1;
        AxisPos engine_speed_pos;
        double t_max = 0, t_mot = 0, t_fr_extra = 0;
        double p_engine_inertia = 0;     ///< within-step engine rotational power when running
        double e_start = 0, e_end = 0;   ///< engine rotational energy at the step's ends when running
        ThermalStep gearbox_thermal;     ///< Eq. 3.10 at this step's speed; heat: loss + k_1·(θ_ICE − θ_amb)
        // control bounds [W]
        double lo = 0, hi = 0;
        bool hi_is_demand = false;       ///< hi is the demand itself: asking for hi means electric-only
    };

    using BestPoints = EngineBestPoints;
    /// Step k's best points. Only strategies read them and they cost most of the demand's build,
    /// so they are computed for every step at the first call (thread-safe) and shared by copies.
    const BestPoints& best_points(int k) const;

    using State = GearboxSideState;
    /// The state at the start of the cycle (hot or cold as the options say).
    State initial_state() const;

    /// Applying machine power `p_em` (clamped to the step's bounds) at traction step now.k.
    ParallelCandidate candidate(const ParallelNow& now, double p_em) const;

protected:
    P2Topology(ParallelCar car, Cycle cycle, HybridOptions options, Extra);

    using Flows = GearboxSideFlows;
    /// Per run: the constants the steps read (held apart from the problem so that they stay in
    /// registers), the audit terms of this layout and where the gearbox temperature lay a step ago.
    struct Scratch {
        double dt, eps_fd, regen, k_engine_gb, ambient;
        bool qs;
        double gearbox_j = 0, final_drive_j = 0, slip_j = 0, brake_j = 0, machine_j = 0, engine_speed_j = 0;
        AxisPos gearbox_pos;
    };
    Scratch scratch() const;
    struct RuleControl;
    RuleControl make_rule(const ParallelRule& rule) const;

    template <bool Full, class Control>
    Flows step(int k, const Step& s, State& st, const Battery::State& batt, const PackKernel::Point& lim, Control& control, Scratch& sc,
               double& saturated) const;
    void record(History& h, std::size_t i, const Step& s, const Flows& f, const State& st) const;
    /// The gearbox oil over the step (Eq. 3.10), from the engine's temperature at its start.
    void heat(const Step& s, State& st, const Flows& f, const Scratch& sc) const;
    void finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const;

    std::vector<Step> steps_;

private:
    struct EngineOut;
    struct BestTable;
    void build();
    // One traction step's engine, shared by the kernel and candidate().
    EngineOut engine_step(const Step& s, double p_clutch, double th_e, bool was_on, double e_prev_end) const;

    Table1D gearbox_weight_;
    std::shared_ptr<BestTable> best_;  ///< filled at the first best_points() call
};

/// The parallel hybrid's problem. Control: the machine's power P_EM [W] of each traction step
/// where the engine may run (see the top of this file).
using ParallelProblem = HybridProblem<P2Topology>;
/// A real-time control law for the parallel hybrid (hev/strategies/): the machine power of each
/// traction step from what a controller knows then.
using ParallelLaw = HybridLaw<P2Topology>;
extern template class HybridProblem<P2Topology>;

}  // namespace hev

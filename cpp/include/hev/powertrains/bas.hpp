#pragma once
// BAS mild hybrid [4.3], SPEC §3: engine + belt alternator starter (the machine on the
// crankshaft through a belt, ω_EM = r_belt·ω_ICE) — clutch — 6-speed manual gearbox — final
// drive — wheels.
//
// Power balance at the crankshaft (Eq. 4.8 as the thesis intends it, docs/models.md):
//   P_req,cs + I_crank·ω·dω/dt = P_ICE + P_belt(P_EM),   P_req,cs = ε_dl^±1·P_wheel + I_in·ω_in·dω_in/dt
// with the rotor's inertia lumped into the crankshaft's (I_crank = I_ICE + r_belt²·I_EM) and the
// belt's efficiency taken in the direction the power flows: P_belt = ε_belt·P_EM when the machine
// motors, P_EM/ε_belt when it generates. Through a slipping launch clutch the crank gives
// P_req,cs·ω_ICE/ω_in.
//
// Control: the machine's mechanical power P_EM(t) in each traction step with the clutch closed or
// slipping (load-point shift both ways, electric assist), bounded by the machine's torque at
// r_belt·ω_ICE, the battery's limits, and never so much that the engine would be dragged below
// its lowest torque (its motoring torque in fuel cut-off, zero below the cut-off speed). The
// machine turns with the engine: there is no electric-only driving, and no engine-off coasting.
// Standstill: engine off (Stop&Start); the restart spins the crank up from rest, and the machine
// gives that energy (the step's lower bound is the spin-up power through the belt). Braking with
// the clutch engaged: the engine drags in fuel cut-off, the machine brakes up to the per-gear
// driveability limit on accelerator release, and once the driver brakes it takes its share of the
// braking power (a table over pedal position and speed); friction brakes take the rest. Below
// idle speed the clutch opens: the engine idles and the brakes take all.
//
// Combustion noise: where the engine fires, CN(ω, T) from the engine's map and ΔCN = CN − CN_ref
// per step (the history's combustion_noise_delta_db; 0 where it does not fire), and the noise
// dose Σ 10^(0.1·ΔCN)·dt that the objective's noise weight prices (Objective::noise_weight).
#include <limits>
#include <memory>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/thermal.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/hybrid.hpp"
#include "hev/powertrains/hybrid_problem.hpp"
#include "hev/powertrains/parallel.hpp"

namespace hev {

/// The BAS's default rule (docs/models.md): a load-point shift proportional to the SOC error
/// (charging below the reference, assisting above it), the reference lowered by what braking from
/// the present speed will bring back (Eq. 3.28); the machine takes what lies beyond 95 % of the
/// engine's full load. The battery is small (a cycle's last stop returns some 10 % of its SOC),
/// so no reference known on the road meets the end SOC within ±0.005 on every cycle: the rule's
/// reference is offset once per cycle (`soc_offset` NaN: a secant search over the offset, at most
/// four runs of the rule) so that the run ends at its target.
struct BasRule {
    double soc_gain_w = 3.0e6;          ///< load shift per unit SOC error [W]
    double max_shift_w = 8000;          ///< load-shift magnitude limit [W]
    double regen_credit = 0.4;          ///< ε_reg,br of Eq. 3.28: the kinetic energy's share braking returns
    double soc_offset = std::numeric_limits<double>::quiet_NaN();  ///< reference offset; NaN: found per cycle
};

/// What a real-time strategy knows at a traction step before it decides: the parallel hybrid's
/// fields, so that laws written over both read the same names (p_need: the power the gearbox
/// input asks for; engine_energy: the crank's rotational energy at the end of the last step).
using BasNow = ParallelNow;

/// What one machine power at a traction step would give: the kernel's own arithmetic, no state
/// changed. The parallel hybrid's fields (engine_on always true: the engine turns with the
/// machine) and the combustion noise.
struct BasCandidate : ParallelCandidate {
    double cn_db = 0;                ///< combustion noise CN where the engine fires, else 0 [dB]
    double dcn_db = 0;               ///< ΔCN = CN − CN_ref where it fires, else 0 [dB]
};

/// The BAS topology: its demand, states and step physics (HybridProblem<BasTopology> is the problem).
class BasTopology : public GearboxSideCore<BasCar> {
public:
    using Car = BasCar;
    using Now = BasNow;
    using Candidate = BasCandidate;
    using Rule = BasRule;
    using Kind = StepKind;
    using BestPoints = P2Topology::BestPoints;
    struct Extra {};
    static constexpr auto control_history = &History::machine_power_w;

    /// One step of precomputed demand.
    struct Step {
        Kind kind = Kind::standstill;
        EngineMode mode = EngineMode::off;  ///< off at standstill, idle with the clutch open, else drive or slip
        int gear = 0;                    ///< from 1, 0 at standstill
        bool active = false;             ///< the step carries a control (traction, clutch closed or slipping)
        bool cutoff = false;             ///< the engine may cut its fuel (clutch closed, above the cut-off speed)
        double v = 0, p_wheel = 0, p_gear = 0;
        double p_in_inertia = 0;         ///< gearbox input shaft rotational power, jumps included [W]
        double eps_1 = 1, eps_2 = 1;
        double slip_ratio = 1;           ///< ω_ICE/ω_in (1 unless a launch clutch slips)
        // engine
        double w_e = 0, inv_w_e = 0;
        AxisPos engine_speed_pos;
        double t_max = 0, t_mot = 0, t_fr_extra = 0;
        double t_low = 0;                ///< lowest brake torque, hot: t_mot in cut-off, else 0
        double p_crank_inertia = 0;      ///< crank + rotor rotational power, a rise at the step's start included [W]
        double p_start = 0;              ///< a restart's spin-up from rest, which the machine gives [W]
        double p_crank_fixed = 0;        ///< p_crank_inertia + p_start: what the crank needs besides the gearbox [W]
        double e_end = 0;                ///< crank rotational energy at the step's end [J]
        // machine at r_belt·ω_ICE
        double w_m = 0, inv_w_m = 0, t_motor = 0, t_generator = 0;
        AxisPos machine_speed_pos;
        double p_release = 0;            ///< the driveability limit: the machine's crank braking power on release [W]
        double share = 0;                ///< the machine's share of the braking power at this step's pedal and speed
        ThermalStep gearbox_thermal;
        double lo = 0, hi = 0;           ///< control bounds [W]
    };

    /// The engine's best hot points at step k's engine speed (strategies), as the parallel hybrid's.
    const BestPoints& best_points(int k) const;

    using State = GearboxSideState;
    State initial_state() const;

    /// Applying machine power `p_em` (clamped to the step's bounds) at traction step now.k.
    BasCandidate candidate(const BasNow& now, double p_em) const;

    /// Crank-side power of machine power p [W] through the belt, and back (multiplications by
    /// ε_belt or its stored inverse: no division on the kernel's dependency chain).
    double belt_power(double p) const { return p * (p >= 0 ? car_.belt_efficiency : inv_belt_efficiency_); }
    double machine_power_for_belt(double p_belt) const {
        return p_belt * (p_belt >= 0 ? inv_belt_efficiency_ : car_.belt_efficiency);
    }

protected:
    BasTopology(BasCar car, Cycle cycle, HybridOptions options, Extra);

    struct Flows : GearboxSideFlows {
        double cn_db = 0, dcn_db = 0;    ///< combustion noise and ΔCN where the engine fires, else 0 [dB]
        double noise_dose = 0;           ///< 10^(0.1·ΔCN) where it fires, else 0 (priced per second)
    };
    struct Scratch {
        double dt, eps_fd, k_engine_gb, ambient, cn_ref;
        bool noise;                      ///< the noise is computed in evaluations too (its weight > 0)
        double gearbox_j = 0, final_drive_j = 0, slip_j = 0, brake_j = 0, machine_j = 0, belt_j = 0;
        AxisPos gearbox_pos;
    };
    Scratch scratch() const;
    struct RuleControl;
    RuleControl make_rule(const BasRule& rule) const;

    template <bool Full, class Control>
    Flows step(int k, const Step& s, State& st, const Battery::State& batt, const PackKernel::Point& lim, Control& control,
               Scratch& sc, double& saturated) const;
    void record(History& h, std::size_t i, const Step& s, const Flows& f, const State& st) const;
    void heat(const Step& s, State& st, const Flows& f, const Scratch& sc) const;
    void finish(EnergyAudit& a, Totals& t, const Scratch& sc, const State& st) const;

    std::vector<Step> steps_;

private:
    struct EngineOut;
    struct BestTable;
    void build();
    double cold_friction(const Step& s, double th_e) const;
    EngineOut traction(const Step& s, double p_total, double fr, double& p_em, double& p_el) const;

    Table1D gearbox_weight_;
    /// Fuel and NOx rates of the idling engine at zero torque over θ_ICE (the cold-friction
    /// table's axis): the clutch-open steps read one 1-D table instead of the 2-D map.
    Table1D idle_fuel_, idle_nox_;
    double cn_ref_ = 0;                  ///< CN_ref [dB] (0 without a noise map)
    double inv_belt_efficiency_ = 1;     ///< 1/ε_belt
    std::shared_ptr<BestTable> best_;
};

/// The BAS mild hybrid's problem. Control: the belt machine's power P_EM [W] of each traction step.
using BasProblem = HybridProblem<BasTopology>;
using BasLaw = HybridLaw<BasTopology>;
extern template class HybridProblem<BasTopology>;

}  // namespace hev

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
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/machine.hpp"
#include "hev/components/thermal.hpp"
#include "hev/powertrains/conventional.hpp"
#include "hev/powertrains/hybrid.hpp"

namespace hev {

/// The default rule-based strategy: regenerate, drive electrically below a power threshold,
/// otherwise engine with a load shift proportional to the SOC error (charge sustaining).
struct ParallelRule {
    double electric_below_w = 5000;     ///< electric-only when the demand is below this
    double soc_gain_w = 2.0e5;          ///< load shift per unit SOC error [W]
    double max_shift_w = 10000;         ///< load-shift magnitude limit [W]
};

class ParallelProblem;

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

/// A real-time control law for the parallel hybrid (hev/strategies/): the machine power of each
/// traction step from what a controller knows then. One object per run, as it may carry state
/// (an integrator, a charge-depleting latch).
class ParallelLaw {
public:
    virtual ~ParallelLaw() = default;
    virtual double control(const ParallelProblem& problem, const ParallelNow& now) = 0;
};

class ParallelProblem {
public:
    ParallelProblem(ParallelCar car, Cycle cycle, HybridOptions options = {});

    int steps() const { return static_cast<int>(steps_.size()); }
    /// Genes of a control vector (one per `hold_steps` traction steps).
    int dimension() const { return genome_.genes(); }
    const GenomeMap& genome() const { return genome_; }
    /// Per-gene bounds [W]: the machine's generating and motoring limits and the demand.
    const std::vector<double>& lower_bounds() const { return lower_; }
    const std::vector<double>& upper_bounds() const { return upper_; }
    double soc_start() const { return soc_start_; }
    double soc_target() const { return soc_target_; }

    /// J and its parts for one control vector; no allocation, thread-safe. Throws InputError
    /// for a vector of the wrong length or with NaN or infinite values.
    Evaluation evaluate(std::span<const double> controls) const;
    /// `population` holds n × dimension() controls row-major; OpenMP over individuals, results
    /// bit-identical for any thread count (threads ≤ 0: OpenMP's default).
    void evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads = 0) const;
    /// Full result (totals, audit) and time history of one control vector.
    Result simulate(std::span<const double> controls, History& history, Evaluation* evaluation = nullptr) const;

    /// One step of the quasi-static model (options.quasi_static): the stage cost of Eq. 3.16
    /// (fuel, NOx, energy not supplied) of `control` at step k from `soc`, and the SOC after it.
    /// Dynamic programming's model: the same kernel code, one step at a time.
    double stage(int k, double soc, double control, double& soc_next) const;
    /// The SOC term of Eq. 3.16 at the end of the cycle.
    double terminal_cost(double soc) const;

    /// The states carried from step to step.
    struct State {
        double engine_temperature, gearbox_temperature;
        Battery::State battery;
        bool engine_on;
        double engine_energy;
    };
    /// The state at the start of the cycle (hot or cold as the options say).
    State initial_state() const;

    /// A real-time strategy over the cycle: J and its parts, or the full result and history.
    Evaluation evaluate_law(ParallelLaw& law) const;
    Result simulate_law(ParallelLaw& law, History& history, Evaluation* evaluation = nullptr) const;
    /// Steps [k0, k1) from `state`, which is left at the state after them (on-road
    /// recalibration runs the rest of a cycle from where the car is).
    Evaluation evaluate_law(ParallelLaw& law, State& state, int k0, int k1) const;
    /// Applying machine power `p_em` (clamped to the step's bounds) at traction step now.k.
    ParallelCandidate candidate(const ParallelNow& now, double p_em) const;

    Evaluation evaluate_rule(const ParallelRule& rule = {}) const;
    Result simulate_rule(const ParallelRule& rule, History& history, Evaluation* evaluation = nullptr) const;
    /// simulate_rule's totals and audit without the history: no per-step storage.
    Result result_rule(const ParallelRule& rule = {}, Evaluation* evaluation = nullptr) const;

    const ParallelCar& car() const { return car_; }
    const Cycle& cycle() const { return cycle_; }
    const HybridOptions& options() const { return options_; }

    enum class Kind : std::uint8_t { standstill, traction, braking };
    /// One step of precomputed demand.
    struct Step {
        Kind kind = Kind::standstill;
        int gear = 0;                    ///< from 1, 0 at standstill
        bool engine_allowed = false;     ///< false where the engine would overspeed
        bool slip = false;               ///< a running engine couples through a slipping clutch 1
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
        // the engine's best points at w_e, hot (strategies, Eq. 3.18b, 3.22b, 3.27, 4.5)
        double best_efficiency = 0;      ///< ε_max(ω): the highest P_ICE/(Q_HV·ṁ_fuel)
        double best_power = 0;           ///< P_ICE there: the optimal operating line [W]
        double best_power_per_nox = 0;   ///< the highest P_ICE/ṁ_NOx [J/kg]
        double best_nox_power = 0;       ///< P_ICE there (minimum BSNOx) [W]
    };
    const std::vector<Step>& demand() const { return steps_; }

private:
    struct Output;
    struct EngineOut;
    using RunState = State;
    /// Full: the energy audit too; Record: the time history too. With `from`, steps [k0, k1)
    /// start from that state and leave the final state in it.
    template <class Control, bool Full, bool Record>
    Output run(const Control& control, History* history, RunState* from = nullptr, int k0 = 0, int k1 = -1) const;
    void build();
    void check(std::span<const double> controls) const;
    // One traction step's physics, shared by the kernel and candidate().
    double machine_electric(const Step& s, double p_em) const;
    double fit_battery(const Step& s, const PackKernel::Point& lim, double& p_em, double& p_el) const;
    double battery_power(const PackKernel::Point& lim, double p_el, double& short_w) const;
    EngineOut engine_step(const Step& s, double p_clutch, double th_e, bool was_on, double e_prev_end) const;

    ParallelCar car_;
    Cycle cycle_;
    HybridOptions options_;
    std::vector<Step> steps_;
    GenomeMap genome_;
    std::vector<double> lower_, upper_;
    PackKernel pack_;
    Table1D friction_factor_, gearbox_weight_;
    ThermalStep engine_thermal_;    ///< Eq. 3.1, capped at θ_warm by the thermostat
    double soc_start_ = 0.6, soc_target_ = 0.6;
    EnergyAudit fixed_audit_;
    double required_energy_ = 0;
    double distance_ = 0;
};

}  // namespace hev

#pragma once
// One hybrid problem over a powertrain topology. HybridProblem<Topology> is written once: the
// genome and the bounds, the entry points (a control vector, a batch, a real-time law, the
// default rule, a dynamic-programming stage), the run over the cycle with its accumulation,
// the objective (Eq. 3.16), the energy audit, the totals and the time history. A topology
// (P2Topology in parallel.hpp, SeriesTopology in series.hpp) supplies only what differs: its
// car, its per-cycle demand, its states and the physics of one step, which returns the flows
// the template accumulates. The step is inlined into the template's loop: the kernel stays
// fully specialised, with no virtual call and no allocation per step.
//
// What a topology T provides (besides deriving from HybridCore<T::Car>):
//   types   Car, Now (what a controller knows at a step), Candidate, Rule, Extra (a further
//           constructor argument), Step (one step of demand: kind, v, p_wheel, lo, hi, active,
//           and p_short where some shortfall is fixed by the demand), State (engine_temperature, battery, engine_on, and its own), Scratch (per
//           run: its audit sums and table hints), Flows (a step's outcome: fuel, nox [kg/s],
//           p_ice, p_batt, short_w [W], and its own), RuleControl
//   members steps_ (the demand), initial_state(), candidate(now, u), make_rule(rule),
//           step<Full>(k, s, state, limits, control, scratch, saturated),
//           record(history, i, s, flows, state), heat(s, state, flows) (the states other than
//           the engine's temperature, before it moves), finish(audit, totals, scratch, state)
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "hev/components/battery.hpp"
#include "hev/components/thermal.hpp"
#include "hev/cycle.hpp"
#include "hev/kernel.hpp"
#include "hev/powertrains/hybrid.hpp"

namespace hev {

enum class StepKind : std::uint8_t { standstill, traction, braking };

/// What every hybrid keeps whatever its topology: the car, the cycle and the options, the
/// battery's kernel, the engine's warm-up, the start and target SOC, and the control-independent
/// parts of the audit. The topologies derive from it and read it directly.
template <class Car>
class HybridCore {
public:
    int steps() const { return cycle_.steps(); }
    double soc_start() const { return soc_start_; }
    double soc_target() const { return soc_target_; }
    const Car& car() const { return car_; }
    const Cycle& cycle() const { return cycle_; }
    const HybridOptions& options() const { return options_; }

protected:
    /// Validates the options and the cycle, places the start and target SOC within the
    /// battery's window (a plug-in car's default target is its SOC floor).
    HybridCore(Car car, Cycle cycle, HybridOptions options);

    /// The road's demand at one step (Eq. 3.7): mean speed and the power at the wheels.
    struct Road {
        double v = 0, p_wheel = 0;
        bool standstill = true;
    };
    /// The road load of every step; sums the road-load energies, the kinetic energy change and
    /// the required traction energy into fixed_audit_ and required_energy_.
    std::vector<Road> road_demand();

    Car car_;
    Cycle cycle_;
    HybridOptions options_;
    PackKernel pack_;
    Table1D friction_factor_;        ///< the engine's cold-friction factor over θ_ICE
    ThermalStep engine_thermal_;     ///< Eq. 3.1, capped at θ_warm by the thermostat
    double soc_start_ = 0.6, soc_target_ = 0.6;
    EnergyAudit fixed_audit_;        ///< the control-independent terms
    double required_energy_ = 0;     ///< Σ max(P_req, 0)·dt [J]
    double fixed_not_supplied_ = 0;  ///< shortfalls no control changes, whole cycle [J]
    double fixed_traction_short_ = 0;///< their part within each step's demand [J]
};

template <class Topology>
class HybridProblem;

/// A real-time control law (hev/strategies/): the control of each step from what a controller
/// knows then. One object per run, as it may carry state (an integrator, a latch).
template <class Topology>
class HybridLaw {
public:
    virtual ~HybridLaw() = default;
    virtual double control(const HybridProblem<Topology>& problem, const typename Topology::Now& now) = 0;
};

template <class Topology>
class HybridProblem : public Topology {
public:
    using Car = typename Topology::Car;
    using Now = typename Topology::Now;
    using Rule = typename Topology::Rule;
    using Step = typename Topology::Step;
    using State = typename Topology::State;
    using Kind = StepKind;
    using Law = HybridLaw<Topology>;

    HybridProblem(Car car, Cycle cycle, HybridOptions options = {}, typename Topology::Extra extra = {});

    /// Genes of a control vector (one per `hold_steps` steps that carry a control).
    int dimension() const { return genome_.genes(); }
    const GenomeMap& genome() const { return genome_; }
    /// Per-gene bounds: the widest of its steps' bounds.
    const std::vector<double>& lower_bounds() const { return lower_; }
    const std::vector<double>& upper_bounds() const { return upper_; }
    const std::vector<Step>& demand() const { return this->steps_; }

    /// J and its parts for one control vector; no allocation, thread-safe. Throws InputError
    /// for a vector of the wrong length or with NaN or infinite values.
    Evaluation evaluate(std::span<const double> controls) const;
    /// `population` holds n × dimension() controls row-major; OpenMP over individuals, results
    /// bit-identical for any thread count (threads ≤ 0: OpenMP's default).
    void evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads = 0) const;
    /// Full result (totals, audit) and time history of one control vector.
    Result simulate(std::span<const double> controls, History& history, Evaluation* evaluation = nullptr) const;

    /// One step of the quasi-static model (options.quasi_static; InputError otherwise): the stage
    /// cost of Eq. 3.16 (fuel, NOx, energy not supplied) of `control` at step k from `soc`, and
    /// the SOC after it. Dynamic programming's model: the kernel's own code over steps [k, k + 1),
    /// so summed along a path it gives evaluate()'s J less the terminal cost.
    double stage(int k, double soc, double control, double& soc_next) const;
    /// One step of whatever model the options choose (full or quasi-static) from a full state:
    /// the stage cost of Eq. 3.16 (fuel, NOx, energy not supplied) of `control` at step k, with
    /// `state` advanced over the step. The kernel's own code over steps [k, k + 1): chained along
    /// a path from initial_state() it gives evaluate()'s J less the terminal cost (the cold
    /// dynamic programming's model).
    double stage(int k, State& state, double control) const;
    /// The SOC term of Eq. 3.16 at the end of the cycle (zero for a plug-in car ending above its target).
    double terminal_cost(double soc) const;

    /// A real-time strategy over the cycle: J and its parts, or the full result and history.
    Evaluation evaluate_law(Law& law) const;
    Result simulate_law(Law& law, History& history, Evaluation* evaluation = nullptr) const;
    /// Steps [k0, k1) from `state`, which is left at the state after them (on-road
    /// recalibration runs the rest of a cycle from where the car is).
    Evaluation evaluate_law(Law& law, State& state, int k0, int k1) const;

    /// The default rule-based strategy.
    Evaluation evaluate_rule(const Rule& rule = {}) const;
    Result simulate_rule(const Rule& rule, History& history, Evaluation* evaluation = nullptr) const;
    /// simulate_rule's totals and audit without the history: no per-step storage.
    Result result_rule(const Rule& rule = {}, Evaluation* evaluation = nullptr) const;

private:
    struct Output {
        Evaluation evaluation;
        Result result;
        double noise_dose_s = 0;  ///< the combustion-noise dose, where the topology has one [s]
    };
    /// Full: the energy audit and totals too; Record: the time history too. With `from`, steps
    /// [k0, k1) start from that state and leave the final state in it (k1 < 0: to the end); the
    /// audit and totals (Full) are meant for the whole cycle from the start.
    template <bool Full, bool Record, class Control>
    Output run(Control control, History* history, State* from, int k0, int k1) const;
    /// run() over the whole cycle from the initial state: the range fixed at compile time, so
    /// that the kernel's loop is compiled for it.
    template <bool Full, bool Record, class Control>
    Output run(Control control, History* history) const;
    void build_genome();

    GenomeMap genome_;
    std::vector<double> lower_, upper_;
};

}  // namespace hev

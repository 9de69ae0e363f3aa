#pragma once
// Calibration of a real-time strategy per (vehicle, cycle, target), SPEC §6.2: the optimizers
// see "evaluate this parameter vector", exactly as the benchmark optimizer sees control vectors.
//
// Fitness: the objective J (Eq. 3.16) of one strategy run. Not plug-in, the final SOC must
// end within ±`soc_window` of the target: J's SOC term (weight w_3) and a steep penalty beyond
// the window drive the search there, and `finish()` then shoots the SOC-steering parameter
// (TLM c1, TLST c2, ECMS s; plug-in: SOC_CS,start is left alone) so that the final SOC meets
// the target within the shooting tolerance. Any topology: the calibration keeps a strategy run
// on the problem, which must outlive it. The functions over a problem are templates over its
// topology, instantiated for each in calibration.cpp.
#include <functional>
#include <span>
#include <string>
#include <vector>

#include "hev/strategies/strategy.hpp"

namespace hev {

class Calibration {
public:
    /// `free`: the parameters to calibrate with their bounds; the rest keep `base`'s values.
    struct Parameter {
        std::string name;
        double lower, upper;
    };
    template <class Topology>
    Calibration(const HybridProblem<Topology>& problem, StrategyParams base, std::vector<Parameter> free,
                double soc_window = 0.005);
    /// Free parameters and bounds per strategy. Series: TLST frees c1 ∈ [0, 40 kW] (NOx target: from −40 kW),
    /// c2 ∈ [0, 2·10⁶ W], c3 ∈ [0, 1] for either target; ECMS s ∈ [s0/3, 2·s0] around the
    /// defaults' exchange rate s0 (NOx target: to 8·s0; A-ECMS kp to 4·kp0, ki to 20·ki0). TLM, NOx
    /// target: c1 from 0, c5 (series: c4 and c5 up to 20), and Q_NOx within [0.3, 1.5] of its default.
    template <class Topology>
    static std::vector<Parameter> default_parameters(StrategyKind kind, const HybridProblem<Topology>& problem);

    int dimension() const { return static_cast<int>(free_.size()); }
    const std::vector<double>& lower_bounds() const { return lower_; }
    const std::vector<double>& upper_bounds() const { return upper_; }
    const std::vector<Parameter>& parameters() const { return free_; }
    const StrategyParams& base() const { return base_; }

    StrategyParams params(std::span<const double> x) const;
    /// J of the run plus the window penalty in `objective`; no state kept, thread-safe. TLST on the
    /// NOx target (not plug-in): the run of x with its SOC parameter shot within its bounds first
    /// (shoot_soc), as J's SOC term would otherwise outweigh the NOx.
    Evaluation evaluate(std::span<const double> x) const;
    void evaluate_batch(std::span<const double> population, std::span<Evaluation> out, int threads = 0) const;
    /// The current vector of `params` (the free parameters' values).
    std::vector<double> vector(const StrategyParams& params) const;

private:
    void init();
    /// One strategy run on the problem (evaluate_strategy of its topology); thread-safe.
    std::function<Evaluation(const StrategyParams&)> run_;
    /// TLST, NOx target: the run with its SOC parameter shot first (empty: run_ alone).
    std::function<Evaluation(const StrategyParams&)> shot_;
    double soc_target_;
    bool plug_in_;
    StrategyParams base_;
    std::vector<Parameter> free_;
    std::vector<double> lower_, upper_;
    double window_;
};

/// The parameter that steers the final SOC for a strategy: "c1" (TLM: the engine losses' weight;
/// TLST: the electric-only threshold), "s" (ECMS, A-ECMS s0). Series TLM-REC: "soc_low" (the
/// lower edge of the SOC cost's free band), as its engine-and-generator loss is nearly zero
/// along the whole OOP line (3.23b) and c1 barely moves the final SOC there.
std::string soc_parameter(StrategyKind kind, Architecture architecture = Architecture::parallel);

struct ShootResult {
    StrategyParams params;
    Evaluation evaluation;
    int runs = 0;
    bool converged = false;  ///< |final SOC − target| ≤ tolerance
};
/// Adjusts soc_parameter(kind, architecture) within [lower, upper] until the final SOC meets the problem's
/// target within `tolerance`: the given value first, then regula falsi (Illinois) on the
/// bracket [lower, upper] (at most `max_runs` runs); where the bounds do not bracket the target
/// or the regula falsi stalls, a scan of 16 cells over the range (the final SOC may go up and
/// down with the parameter) and bisection of up to 4 of its sign changes, the smallest miss
/// first (30 runs each). The final SOC of a constant-factor strategy can jump with the parameter
/// (steps of a repetitive cycle switch together), so the best run seen is returned with
/// `converged` false when no value meets the tolerance.
/// Plug-in problems with cs_start_soc set: returns params unchanged (their final SOC is free).
template <class Topology>
ShootResult shoot_soc(const HybridProblem<Topology>& problem, StrategyParams params, double lower, double upper,
                      double tolerance = 1e-3, int max_runs = 40);

/// The end of a calibration: shoot_soc on the SOC-steering parameter within its `bounds`
/// (a calibration's parameters); for TLM, where that leaves the final SOC off the target, then
/// on the SOC cost's band edges soc_high and soc_low (within theirs), and, not plug-in, last on
/// the four SOC knots moved together by one offset (within ±0.25, the knots inside (0, 1)): the
/// band wholly below the target where a cycle's last braking returns more than its edges may
/// move. The best run is kept.
template <class Topology>
ShootResult steer_soc(const HybridProblem<Topology>& problem, StrategyParams params,
                      const std::vector<Calibration::Parameter>& bounds, double tolerance = 1e-3);

}  // namespace hev

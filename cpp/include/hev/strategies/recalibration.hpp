#pragma once
// On-road recalibration [4.1, Fig. 4.19–4.20], SPEC §6.5. The car drives an achieved cycle
// that differs from the reference (predicted) one the strategy was calibrated on. Every
// `interval_s` the coefficient that steers the final SOC (soc_parameter(): TLM c1, TLST c1,
// ECMS s) is recalibrated by golden-section search for the rest of the reference cycle,
// run from the car's present state (SOC, temperatures): the coefficient minimizing J
// (Eq. 3.16, whose SOC term pulls the final SOC to its target) over that remainder wins.
// The position on the reference is the one with the same distance driven.
#include <vector>

#include "hev/optim/golden.hpp"
#include "hev/strategies/strategy.hpp"

namespace hev {

struct RecalibrationSettings {
    double interval_s = 10.0;            ///< Δt between recalibrations
    double lower = 0.1, upper = 3.0;     ///< bounds of the coefficient
    optim::GoldenSettings golden{1e-3, 20};
};

struct RecalibrationResult {
    Evaluation with, without;            ///< the achieved cycle with and without recalibration
    std::vector<double> time_s;          ///< when each search ran
    std::vector<double> coefficient;     ///< what it chose
    int strategy_runs = 0;               ///< reference-remainder runs, all searches together
    double wall_seconds = 0;
};

/// `reference` and `achieved`: the same car on the two cycles; `params` as calibrated on the reference.
RecalibrationResult recalibrate_on_road(const ParallelProblem& reference, const ParallelProblem& achieved,
                                        const StrategyParams& params, const RecalibrationSettings& settings = {});

}  // namespace hev

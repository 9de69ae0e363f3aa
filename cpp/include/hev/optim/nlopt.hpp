#pragma once
// NLopt alternatives to the genetic algorithm on the same genome (a global method such as
// GN_CRS2_LM or GN_ESCH, or a local refinement such as LN_BOBYQA or LN_COBYLA from the GA's
// best). Like the GA, they see only "evaluate this vector".
#include <atomic>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

namespace hev::optim {

struct NloptSettings {
    std::string algorithm = "LN_BOBYQA";  ///< any NLopt name, e.g. GN_CRS2_LM, GN_ESCH, LN_COBYLA
    long max_evaluations = 20000;          ///< > 0
    double max_seconds = 60.0;             ///< > 0
    double relative_tolerance = 1e-10;     ///< on x, ≥ 0
    int population = 0;                    ///< global methods' population; 0: NLopt's default
    std::uint64_t seed = 0;                ///< NLopt's random seed (stochastic methods)
};

struct NloptResult {
    std::vector<double> best;
    double best_fitness = 0;
    long evaluations = 0;
    double wall_seconds = 0;
    std::string algorithm;
    std::string status;                    ///< NLopt's result, or "interrupted"
};

using Fitness = std::function<double(std::span<const double>)>;

/// Minimizes `fitness` within [lower, upper] from `start` (clamped into the bounds). Bad
/// settings, an unknown algorithm or mismatched sizes throw InputError; `stop` ends the run
/// early with the best point so far.
NloptResult nlopt_minimize(const Fitness& fitness, const std::vector<double>& lower, const std::vector<double>& upper,
                           std::vector<double> start, const NloptSettings& settings,
                           const std::atomic<bool>* stop = nullptr);

}  // namespace hev::optim

#pragma once
// The two workflows both front ends run: the benchmark optimizer (SPEC §6.1, the GA over a
// hybrid's whole control vector) and the calibration of a real-time strategy (SPEC §6.2, a
// search over its parameters, then the SOC shot). `hevsim optimize bo`, `hevsim calibrate`,
// hevcpp.benchmark_optimize and hevcpp.calibrate call these and differ only in how they report.
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include "hev/optim/benchmark.hpp"
#include "hev/optim/ga.hpp"
#include "hev/optim/nlopt.hpp"
#include "hev/optim/refine.hpp"
#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"
#include "hev/simulation.hpp"
#include "hev/strategies/calibration.hpp"
#include "hev/strategies/strategy.hpp"

namespace hev {

/// A hybrid problem of either architecture: the one place that maps a vehicle file to the
/// problem class of its architecture; callers std::visit it.
using AnyHybridProblem = std::variant<ParallelProblem, SeriesProblem, BasProblem>;

/// The hybrid problem of the vehicle file over `cycle`. A conventional car throws
/// InputError(vehicle, "architecture", "<what> needs a hybrid (parallel, series or bas)").
AnyHybridProblem load_hybrid_problem(const std::filesystem::path& vehicle, const Cycle& cycle,
                                     const HybridOptions& options, const std::string& what);

template <class Topology>
const std::string& vehicle_name(const HybridProblem<Topology>& problem) {
    return name_of(problem.car());
}
template <class Topology>
constexpr Architecture architecture_of(const HybridProblem<Topology>& problem) {
    return architecture_of(problem.car());
}

/// The controls a run applied, as the problem's genes (each gene the mean of its steps): the
/// topology's control column (Topology::control_history: P_EM for the parallel hybrid, the
/// engine speed for the series) per step. A seed for the benchmark optimizer.
template <class Topology>
std::vector<double> control_genes(const HybridProblem<Topology>& problem, const History& history);

/// How a caller watches and stops a workflow. Every member may be empty.
struct WorkflowHooks {
    /// Once set, the search ends after its current generation (NLopt: evaluation; the benchmark
    /// optimizer's refinements: sweep, its DP seeds: once solved) with the best so far; set
    /// before the search starts, the workflow computes and writes nothing.
    const std::atomic<bool>* stop = nullptr;
    std::function<void(const optim::GaGeneration&)> progress;  ///< after each GA generation
    std::function<void()> poll;  ///< NLopt: every 2000 evaluations; refinements: every sweep (e.g. to look at signals)
    std::function<void()> search_finished;  ///< after the search, before the final runs
};

// ---- benchmark optimizer --------------------------------------------------------------------

/// GA settings that suit a whole-cycle control vector of `dimension` genes: about two mutated
/// genes per child with a wide first step (0.3 of the range), no stall test, so that children
/// explore single time steps rather than blur the whole sequence.
optim::GaSettings benchmark_settings(int dimension);

struct BenchmarkSettings {
    /// Population, budget, seed, threads and checkpoint path; `ga.fingerprint` holds the
    /// caller's own fields, placed before the problem's (the workflow's settings follow).
    /// `ga.max_evaluations` bounds the kernel runs of the whole call (DP seeds aside), and
    /// `ga.checkpoint_every` applies to refinement sweeps as to generations.
    optim::GaSettings ga;
    /// Digests of the files the problem was read from (and named options such as the target),
    /// recorded in the checkpoint with the problem's fingerprint.
    optim::FingerprintExtras extras;
    bool seed_with_rule = true;  ///< the default rule-based strategy as one first individual
    std::vector<double> seeds;   ///< more first individuals, k × dimension genes row-major
    /// Dynamic programming's paths as first individuals, each of them a different basin: in the
    /// full model the cold DP's (SOC × θ_ICE, coarse grid) and the quasi-static DP's (hot
    /// engine, SOC alone); in the quasi-static model the latter alone. The optimizer still sees
    /// only genomes: the workflow solves the DPs and hands it their genes.
    bool seed_with_dp = true;
    /// The balanced coordinate search (hev/optim/refine.hpp, the final SOC's deviation from its
    /// target as the budget) on every first individual before the GA, and on the GA's best
    /// after it. `refine_settings.max_seconds` bounds each refinement.
    bool refine = true;
    optim::RefineSettings refine_settings;
    /// Non-empty: continue from this checkpoint, written by this workflow with the same problem
    /// and settings. It records the phase it stopped in (seeding: the first individuals, the DPs'
    /// paths among them, and each refinement's state; the GA's generation; the final refinement's
    /// sweep), and the resumed run ends with the uninterrupted run's controls bit for bit
    /// (wall-time limits aside).
    std::filesystem::path resume;
};

/// One first individual before the GA: where it came from and what the refinement made of it.
struct BenchmarkSeed {
    std::string origin;      ///< "rule", "given", "dp-cold", "dp-quasi-static"
    double objective = 0;    ///< J as given
    double refined = 0;      ///< J after the refinement (= objective without it): a race of a few
                             ///< sweeps for every seed, then the leader's to convergence
    double seconds = 0;      ///< building it (a DP) and refining it
};

struct BenchmarkResult {
    bool started = false;  ///< false: stopped before the first generation; nothing else is set
    /// The GA's run; its `best` and `best_fitness` are the workflow's best, the final refinement
    /// included (ga_best_objective keeps the GA's own).
    optim::GaResult ga;
    double ga_best_objective = 0;
    std::vector<BenchmarkSeed> seeds;   ///< the first individuals (resumed: from the checkpoint)
    optim::RefineResult final_refinement;  ///< of the GA's best (sweeps = 0: not run)
    long long refine_evaluations = 0;   ///< kernel runs of every refinement
    double seed_seconds = 0;            ///< DPs and seed refinements
    double wall_seconds = 0;            ///< the whole workflow
    /// Empty when the workflow ran to its end; else the phase it stopped in ("seeding", "ga",
    /// "final refinement"), by Ctrl-C or ga.max_evaluations, with ga.status `interrupted`.
    std::string stopped_in;
    bool checkpoint_written = false;  ///< stopped with a checkpoint path: resume continues from there
    Evaluation evaluation;  ///< of the best controls
    Result result;          ///< the best controls simulated
    History history;
};

template <class Topology>
BenchmarkResult benchmark_optimize(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings,
                                   const WorkflowHooks& hooks = {});

// ---- calibration of a real-time strategy ----------------------------------------------------

enum class CalibrationMethod { ga, nlopt };

struct CalibrationSettings {
    CalibrationMethod method = CalibrationMethod::ga;
    int population = 40, generations = 60;  ///< GA
    std::uint64_t seed = 0;                 ///< GA and NLopt's stochastic algorithms
    int threads = 0;                        ///< GA: threads breeding and evaluating (0: OpenMP's default)
    double max_seconds = std::numeric_limits<double>::infinity();  ///< the search's wall time
    optim::NloptSettings nlopt;  ///< algorithm and evaluations; its seed and time limit come from above
    /// The parameters to calibrate with their bounds; empty: Calibration::default_parameters.
    std::optional<std::vector<Calibration::Parameter>> free;
    double soc_window = 0.005;  ///< the search keeps the final SOC within ± this of the target
};

struct CalibrationResult {
    bool started = false;  ///< false: stopped before the search; nothing else is set
    StrategyParams params;  ///< calibrated, the SOC parameter shot
    Evaluation evaluation;  ///< of `params`
    std::string method;     ///< "ga", "nlopt", or "shooting" (ECMS: the shot alone)
    optim::GaStatus status = optim::GaStatus::generations;  ///< why the search ended (interrupted: Ctrl-C)
    long long evaluations = 0;  ///< strategy runs, search and shot
    double search_seconds = 0;  ///< the search's wall time (0 for the shot alone)
    double wall_seconds = 0;    ///< search and shot
    bool soc_converged = false;
    std::vector<optim::GaGeneration> history;  ///< GA: per generation
};

/// Calibrates `kind` on the problem (its vehicle, cycle and objective) from the defaults:
/// ECMS, whose only parameter steers the SOC, by the shot alone; the others by the search, then
/// steer_soc within the free parameters' bounds.
template <class Topology>
CalibrationResult calibrate(const HybridProblem<Topology>& problem, StrategyKind kind,
                            const CalibrationSettings& settings, const WorkflowHooks& hooks = {});

}  // namespace hev

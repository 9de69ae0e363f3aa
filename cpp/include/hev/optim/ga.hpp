#pragma once
// Generic real-valued genetic algorithm of the benchmark optimizer (SPEC §6.1, thesis [3.2.1]).
//
// The algorithm knows nothing of vehicles: it minimizes a batch fitness over a box
// lower ≤ x ≤ upper. One generation is
//
//   rank the population by fitness (NaN ranks as +∞, ties by row)
//   copy the `elite` best rows unchanged into the next population (they are not re-evaluated)
//   for every other row i:  pick two parents (tournament or stochastic universal sampling)
//                           cross them with probability `crossover_rate` (else copy parent 1)
//                           mutate each gene with probability `mutation_rate`:
//                               x_j += σ_g·(upper_j − lower_j)·N(0, 1)
//                           clamp to the bounds
//   evaluate all new rows with ONE call of the fitness callback
//
// The mutation scale σ_g shrinks from `mutation_scale_start` (generation 1) to
// `mutation_scale_end` (generation `generations`), with t = (g − 1)/(generations − 1):
//   linear:     σ_g = σ_0 + (σ_end − σ_0)·t
//   geometric:  σ_g = σ_0·(σ_end/σ_0)^t
//
// Reproducibility. Every random number comes from a counter-based stream keyed by
// (seed, generation, row, purpose) (SplitMix64 hashing), so the offspring of generation g depend
// only on the seed and the population of generation g − 1: not on the order in which rows are
// bred or evaluated, nor on any thread count. All random numbers are drawn before the fitness
// callback runs. A run resumed from a checkpoint reproduces the uninterrupted run bit for bit.
//
// Example, with the parallel-hybrid problem (hev/powertrains/parallel.hpp):
//
//   hev::optim::GaSettings s;  s.population = 1000;  s.generations = 4000;  s.seed = 7;
//   hev::optim::GeneticAlgorithm ga(s, lower, upper);
//   std::vector<hev::Evaluation> ev;
//   auto r = ga.run([&](std::span<const double> pop, std::span<double> f) {
//       ev.resize(f.size());
//       problem.evaluate_batch(pop, ev, threads);          // OpenMP inside, bit-identical
//       for (std::size_t i = 0; i < f.size(); ++i) f[i] = ev[i].objective;
//   });
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace hev::optim {

class ByteWriter;  // hev/optim/bytes.hpp

/// What a run optimizes, as named fields in a fixed order ("vehicle" → "parallel-ci",
/// "hot_start" → "true", "vehicle.engine" → a content digest, ...). A checkpoint stores it, and
/// resume refuses one written for a different problem, naming the first field that differs.
/// Values are compared as text, so doubles are written exactly (fingerprint_value).
struct Fingerprint {
    std::vector<std::pair<std::string, std::string>> fields;

    void add(std::string name, std::string value) { fields.emplace_back(std::move(name), std::move(value)); }
    bool empty() const { return fields.empty(); }
};

/// A double as text that reads back to the same bits (%.17g); true/false for a bool.
std::string fingerprint_value(double v);
std::string fingerprint_value(bool v);
/// FNV-1a 64-bit digest of bytes, as 16 hex digits.
std::string digest(std::span<const char> bytes);
/// The digest of a file's bytes; throws InputError naming the file if it cannot be read.
std::string file_digest(const std::filesystem::path& file);

/// How parents are picked from the ranked population.
enum class Selection : std::uint8_t {
    tournament,            ///< best of `tournament_size` rows drawn uniformly with replacement
    stochastic_universal,  ///< SUS on rank expectations ∝ 1/√(rank + 1), then shuffled into pairs
};

/// How two parents a, b make one child.
enum class Crossover : std::uint8_t {
    uniform,    ///< "scattered": each gene from a or b with probability ½
    blend,      ///< BLX-α: gene ~ U(min − α·d, max + α·d), d = |a_j − b_j|, then clamped
    two_point,  ///< b's genes on a segment [c1, c2) with uniform cut points, a's elsewhere; keeps
                ///< runs of a time series intact
};

/// How the mutation scale goes from `mutation_scale_start` to `mutation_scale_end`.
enum class MutationSchedule : std::uint8_t { linear, geometric };

/// Why a run ended.
enum class GaStatus : std::uint8_t {
    generations,  ///< reached `generations`
    stall,        ///< best_so_far[g − K] − best_so_far[g] ≤ stall_tolerance·|best_so_far[g − K]|, K = stall_generations
    time,         ///< wall time passed `max_seconds`
    interrupted,  ///< the stop flag was set
};

std::string to_string(Selection v);
std::string to_string(Crossover v);
std::string to_string(MutationSchedule v);
std::string to_string(GaStatus v);
/// Parse the names printed by to_string; an unknown name throws InputError listing the choices.
Selection selection_from_string(const std::string& s);
Crossover crossover_from_string(const std::string& s);
MutationSchedule mutation_schedule_from_string(const std::string& s);
GaStatus ga_status_from_string(const std::string& s);

/// Settings of a run; the GeneticAlgorithm constructor rejects bad values with InputError quoting
/// them. "Trajectory" settings (marked T) decide the result: a checkpoint only resumes with the
/// same values of these, and the same bounds.
struct GaSettings {
    int population = 200;                         ///< T rows per generation, ≥ 2
    int generations = 1000;                       ///< T generations bred after the initial one, ≥ 1
    int elite = 2;                                ///< T best rows copied unchanged, 0 ≤ elite < population
    Selection selection = Selection::tournament;  ///< T parent selection
    int tournament_size = 3;                      ///< T rows per tournament, 1 ≤ k ≤ population
    Crossover crossover = Crossover::uniform;     ///< T crossover operator
    double crossover_rate = 0.8;                  ///< T probability that a child is a crossover, [0, 1]
    double blend_alpha = 0.5;                     ///< T α of BLX-α, ≥ 0
    double mutation_rate = 0.05;                  ///< T probability that a gene mutates, [0, 1]
    double mutation_scale_start = 0.1;            ///< T σ_0 in units of (upper − lower), ≥ 0
    double mutation_scale_end = 1e-3;             ///< T σ_end, 0 ≤ σ_end ≤ σ_0 (> 0 if geometric)
    MutationSchedule mutation_schedule = MutationSchedule::geometric;  ///< T σ schedule
    int stall_generations = 50;                   ///< T stall window K; 0: no stall test
    double stall_tolerance = 1e-6;                ///< T relative improvement over K counted as stall, ≥ 0
    std::uint64_t seed = 0;                       ///< T seed of every random stream
    double max_seconds = std::numeric_limits<double>::infinity();  ///< wall-time limit of one call, > 0
    /// Fitness evaluations one call may make, ≥ 0 (0: no limit). Checked between generations
    /// like `stop`, and ends the call as `stop` does (status `interrupted`, checkpoint written):
    /// an interruption at a point that does not depend on the clock.
    std::int64_t max_evaluations = 0;
    int checkpoint_every = 0;                     ///< write a checkpoint every K generations; 0: only at the end
    std::filesystem::path checkpoint_path;        ///< empty: no checkpoints; required if checkpoint_every > 0
    int threads = 0;                              ///< threads breeding offspring, 1..1024 (0: OpenMP
                                                  ///< default); results do not depend on it
    /// The problem this run optimizes (see Fingerprint); written into checkpoints and compared
    /// on resume before the trajectory settings. Empty: nothing is checked beyond the settings.
    Fingerprint fingerprint;
    /// Bytes the caller stores in every checkpoint this GA writes (a workflow's own state, such
    /// as what it did before the GA); not compared on resume, returned by GeneticAlgorithm::read.
    std::string checkpoint_note;
};

/// Batch fitness to minimize: `population` holds n × dimension genes row-major, `fitness` n slots.
/// Called once per generation with every new row; parallelize inside (e.g. OpenMP). It must not
/// keep the spans. NaN counts as +∞. Exceptions propagate out of run/resume unchanged.
using BatchFitness = std::function<void(std::span<const double> population, std::span<double> fitness)>;

/// One generation of the history (thesis Fig. 4.2).
struct GaGeneration {
    int generation = 0;               ///< 0: the initial population
    std::int64_t evaluations = 0;     ///< fitness evaluations so far
    double best = 0;                  ///< best fitness in this population
    double best_so_far = 0;           ///< best fitness seen up to here (= best with elite ≥ 1)
    double mean = 0;                  ///< mean fitness of this population (+∞ if any row is)
    double worst = 0;                 ///< worst fitness of this population
    double seconds = 0;               ///< wall seconds since the start of the run (across resumes)
};

/// Optional hooks of one call.
struct GaHooks {
    /// Called after every generation, the initial one included, from the calling thread.
    std::function<void(const GaGeneration&)> progress;
    /// Checked between generations; when true the run stops with status `interrupted` (a
    /// checkpoint is written first if a path is set). The GA only reads it.
    const std::atomic<bool>* stop = nullptr;
};

struct GaResult {
    std::vector<double> best;                  ///< best individual seen
    double best_fitness = std::numeric_limits<double>::infinity();
    GaStatus status = GaStatus::generations;
    int generations = 0;                       ///< index of the last generation (0 = initial only)
    std::int64_t evaluations = 0;              ///< fitness evaluations
    std::vector<GaGeneration> history;         ///< generations 0..`generations`
    std::vector<double> population;            ///< final population, row-major
    std::vector<double> fitness;               ///< its fitness
    // Seconds, summed over the run and the runs it resumed:
    double wall_seconds = 0;                   ///< everything
    double fitness_seconds = 0;                ///< inside the fitness callback
    double operator_seconds = 0;               ///< ranking, selection, crossover, mutation, history
    double checkpoint_seconds = 0;             ///< writing checkpoints
    /// operator / (operator + fitness) seconds: the share of compute the GA itself costs.
    double operator_share() const {
        const double t = operator_seconds + fitness_seconds;
        return t > 0 ? operator_seconds / t : 0.0;
    }
};

/// A checkpoint as read back: the caller's note and, once the run has started, its state.
struct GaCheckpoint {
    bool started = false;  ///< false: written before the first generation; `state` is empty
    std::string note;      ///< GaSettings::checkpoint_note (or write's) as it was written
    /// The saved run: generation, evaluations, population, fitness, best, history and clocks.
    /// A checkpoint does not say why a call ended, so `status` is `generations`.
    GaResult state;
};

/// \brief Box-bounded real-valued GA; owns its settings, bounds and seed.
///
/// Checkpoints (binary, native byte order) hold the fingerprint, the trajectory settings, the bounds, the
/// generation, population, fitness, best, history, counters and a checksum. They are written
/// to PATH.tmp and renamed onto PATH, so PATH is always a whole checkpoint: every
/// `checkpoint_every` generations, when stopped, and at the end of every call.
class GeneticAlgorithm {
public:
    /// Throws InputError for a bad setting, bounds of different lengths or none, a bound that is
    /// not finite, or lower > upper.
    GeneticAlgorithm(GaSettings settings, std::vector<double> lower, std::vector<double> upper);

    /// A fresh run. `seeds` (optional) holds up to `population` individuals row-major (k ×
    /// dimension); they are clamped into the bounds and take the first rows of the initial
    /// population, the rest is uniform within the bounds. Throws InputError for a seed block of
    /// the wrong size or with NaN.
    GaResult run(const BatchFitness& fitness, std::span<const double> seeds = {}, const GaHooks& hooks = {}) const;

    /// Continues the run saved in `checkpoint` to the same end as an uninterrupted run. Throws
    /// InputError naming the file for a missing, truncated or corrupt file and naming what
    /// differs for another fingerprint field (`fingerprint.NAME`), trajectory setting,
    /// dimension or bounds.
    GaResult resume(const std::filesystem::path& checkpoint, const BatchFitness& fitness,
                    const GaHooks& hooks = {}) const;

    /// Reads `checkpoint` with every check resume makes (file, fingerprint, trajectory settings,
    /// dimension, bounds) without continuing it. resume() refuses a checkpoint that has not started.
    GaCheckpoint read(const std::filesystem::path& checkpoint) const;
    /// Writes a checkpoint to settings().checkpoint_path (atomically, as the run does) holding
    /// `note` and `state`, the result of a call of run or resume (nullptr: before the first
    /// generation, the note alone). Throws InputError for no path or a state of another shape.
    void write(const GaResult* state, const std::string& note) const;

    const GaSettings& settings() const { return settings_; }
    int dimension() const { return static_cast<int>(lower_.size()); }
    const std::vector<double>& lower() const { return lower_; }
    const std::vector<double>& upper() const { return upper_; }

    /// The mutation scale σ_g (in units of upper − lower) used to breed generation g ≥ 1.
    double mutation_scale(int generation) const;

private:
    struct State;  ///< the resumable state: generation, population, fitness, best, history, clocks
    GaResult evolve(State& state, const BatchFitness& fitness, const GaHooks& hooks) const;
    void write_checkpoint(const State& state, const std::string& note) const;
    void write_payload(const std::string& payload) const;
    static void put_state(ByteWriter& w, const State& state);
    State read_checkpoint(const std::filesystem::path& file, std::string& note) const;
    static GaResult result_of(State&& state, GaStatus status);

    GaSettings settings_;
    std::vector<double> lower_, upper_;
};

}  // namespace hev::optim

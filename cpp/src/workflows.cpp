// The benchmark-optimize and calibrate workflows, shared by hevsim and the Python module.
#include "hev/io/vehicle.hpp"
#include "hev/workflows.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <memory>
#include <span>
#include <type_traits>
#include <utility>

#include "hev/errors.hpp"
#include "hev/optim/bytes.hpp"
#include "hev/optim/dp.hpp"

namespace hev {

AnyHybridProblem load_hybrid_problem(const std::filesystem::path& vehicle, const Cycle& cycle,
                                     const HybridOptions& options, const std::string& what) {
    auto car = io::load_vehicle(vehicle);  // the file parsed once, whatever its architecture
    if (auto* parallel = std::get_if<ParallelCar>(&car))
        return AnyHybridProblem(std::in_place_type<ParallelProblem>, std::move(*parallel), cycle, options);
    if (auto* series = std::get_if<SeriesCar>(&car))
        return AnyHybridProblem(std::in_place_type<SeriesProblem>, std::move(*series), cycle, options);
    if (auto* bas = std::get_if<BasCar>(&car))
        return AnyHybridProblem(std::in_place_type<BasProblem>, std::move(*bas), cycle, options);
    throw InputError(vehicle.string(), "architecture", what + " needs a hybrid (parallel, series or bas)");
}

template <class Topology>
std::vector<double> control_genes(const HybridProblem<Topology>& problem, const History& history) {
    return optim::genes_from_steps(problem.genome(), history.*Topology::control_history);
}

optim::GaSettings benchmark_settings(int dimension) {
    optim::GaSettings s;
    s.mutation_rate = std::min(1.0, 2.0 / std::max(dimension, 1));
    s.mutation_scale_start = 0.3;
    s.stall_generations = 0;
    return s;
}

namespace {

bool stopped(const WorkflowHooks& hooks) { return hooks.stop != nullptr && hooks.stop->load(); }

void finish_search(const WorkflowHooks& hooks) {
    if (hooks.search_finished) hooks.search_finished();
}

optim::GaHooks ga_hooks(const WorkflowHooks& hooks) {
    optim::GaHooks h;
    h.stop = hooks.stop;
    h.progress = hooks.progress;
    return h;
}

/// The controls of the default rule-based strategy as genes.
template <class Problem>
std::vector<double> rule_genes(const Problem& problem) {
    History h;
    problem.simulate_rule({}, h);
    return control_genes(problem, h);
}

/// NLopt on the calibration's vector from x0, polling the caller every 2000 runs.
optim::NloptResult nlopt_search(const Calibration& cal, const CalibrationSettings& settings, std::vector<double> x0,
                                const WorkflowHooks& hooks) {
    optim::NloptSettings s = settings.nlopt;
    s.seed = settings.seed;
    if (settings.max_seconds < std::numeric_limits<double>::infinity()) s.max_seconds = settings.max_seconds;
    long count = 0;
    const optim::Fitness fitness = [&](std::span<const double> x) {
        if (++count % 2000 == 0 && hooks.poll) hooks.poll();
        return cal.evaluate(x).objective;
    };
    return optim::nlopt_minimize(fitness, cal.lower_bounds(), cal.upper_bounds(), std::move(x0), s, hooks.stop);
}

optim::GaResult ga_search(const Calibration& cal, const CalibrationSettings& settings, const std::vector<double>& x0,
                          const WorkflowHooks& hooks) {
    optim::GaSettings s;
    s.population = settings.population;
    s.generations = settings.generations;
    s.seed = settings.seed;
    s.threads = settings.threads;
    s.max_seconds = settings.max_seconds;
    s.stall_generations = 0;
    // About two mutated parameters per child, a fifth of the range at first.
    s.mutation_rate = std::min(1.0, 2.0 / cal.dimension());
    s.mutation_scale_start = 0.2;
    const optim::GeneticAlgorithm ga(s, cal.lower_bounds(), cal.upper_bounds());
    return ga.run(optim::objective_of(cal, s.threads), x0, ga_hooks(hooks));
}

}  // namespace

namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// The refinement's view of the problem: J, J less its SOC term, and the final SOC's deviation
/// from the target as the budget.
template <class Topology>
optim::BudgetedFitness budgeted_objective(const HybridProblem<Topology>& problem, int threads) {
    auto scratch = std::make_shared<std::vector<Evaluation>>();
    return [&problem, threads, scratch](std::span<const double> population, std::span<optim::BudgetedValue> out) {
        scratch->resize(out.size());
        problem.evaluate_batch(population, *scratch, threads);
        for (std::size_t i = 0; i < out.size(); ++i) {
            const Evaluation& e = (*scratch)[i];
            out[i] = {e.objective, e.objective - problem.terminal_cost(e.final_soc), e.final_soc - problem.soc_target()};
        }
    };
}

/// Genes of `to` from genes of `from`, two genomes over the same cycle: per step, then each of
/// `to`'s genes the mean of its steps; a gene none of whose steps `from` controls keeps `fallback`'s.
std::vector<double> transfer_genes(const GenomeMap& from, std::span<const double> genes, const GenomeMap& to,
                                   std::span<const double> fallback) {
    auto out = optim::genes_from_steps(to, from.expand(genes));
    for (std::size_t g = 0; g < out.size(); ++g)
        if (!std::isfinite(out[g])) out[g] = fallback[g];
    return out;
}

/// The same car and cycle with other options (the series hybrid keeps its OOP cube).
template <class Topology>
HybridProblem<Topology> variant_of(const HybridProblem<Topology>& problem, const HybridOptions& options) {
    typename Topology::Extra extra{};
    if constexpr (requires { problem.oop_ptr(); }) extra = problem.oop_ptr();
    return HybridProblem<Topology>(problem.car(), problem.cycle(), options, extra);
}

/// The DP seeds' grids: coarse, a few seconds each on NEDC; the refinement does the rest. The
/// series hybrid's cold DP carries one engine state per speed candidate, so it gets fewer.
template <class Topology>
optim::DpColdSettings cold_seed_grid() {
    optim::DpColdSettings s;
    s.soc_points = 101;
    s.temperature_points = 9;
    s.control_points = std::is_same_v<Topology, SeriesTopology> ? 7 : 11;
    return s;
}
template <class Topology>
optim::DpSettings quasi_static_seed_grid() {
    optim::DpSettings s;
    s.soc_points = 401;
    s.control_points = std::is_same_v<Topology, SeriesTopology> ? 21 : 41;
    return s;
}

/// The DP paths as genes of `problem` (see BenchmarkSettings::seed_with_dp), with their origins.
template <class Topology>
void dp_seeds(const HybridProblem<Topology>& problem, int threads, std::span<const double> fallback,
              std::vector<std::pair<std::string, std::vector<double>>>& out) {
    HybridOptions one = problem.options();
    one.hold_steps = 1;
    if (!problem.options().quasi_static) {
        const auto cold = variant_of(problem, one);
        auto grid = cold_seed_grid<Topology>();
        grid.threads = threads;
        const auto r = optim::solve_dp_cold(cold, grid);
        out.emplace_back("dp-cold", transfer_genes(cold.genome(), r.genes, problem.genome(), fallback));
    }
    one.quasi_static = true;
    const auto hot = variant_of(problem, one);
    auto grid = quasi_static_seed_grid<Topology>();
    grid.threads = threads;
    const auto r = optim::solve_dp(hot, grid);
    out.emplace_back("dp-quasi-static", transfer_genes(hot.genome(), r.genes, problem.genome(), fallback));
}

/// Sweeps of each seed's refinement before the leader alone goes on.
constexpr int race_sweeps = 20;

// ---- the workflow's state, as its checkpoint records it ---------------------------------------
//
// The workflow runs in three phases: seeding (the DPs, then each first individual's refinement,
// then the leader's), the GA, and the final refinement of the GA's best. Its checkpoint is the
// GA's (one file): the GA's state once it has started, and the workflow's state below as the
// GA checkpoint's note. Every phase is deterministic given its state, and the state is saved only
// between steps that the uninterrupted run also takes (between seeds, sweeps and generations),
// so a resumed run takes the uninterrupted run's path bit for bit.

enum class Phase : std::uint8_t { seeding = 0, ga = 1, final_refinement = 2 };

const char* phase_name(Phase p) {
    switch (p) {
    case Phase::seeding: return "seeding";
    case Phase::ga: return "ga";
    case Phase::final_refinement: return "final refinement";
    }
    return "?";
}

struct WorkflowState {
    Phase phase = Phase::seeding;
    bool seeds_built = false;  ///< the first individuals (the DPs' paths among them) are known
    std::vector<std::pair<std::string, std::vector<double>>> seeds;  ///< as built, unrefined
    std::uint64_t next_seed = 0;  ///< seeds raced so far (== seeds.size(): the leader's turn)
    bool leader_done = false;
    std::vector<BenchmarkSeed> records;                        ///< BenchmarkResult::seeds
    std::vector<std::pair<double, std::vector<double>>> rows;  ///< (J, genes), raw and refined
    std::uint64_t leader = 0;
    std::vector<double> leader_genes;
    /// A refinement under way (of seed `next_seed`, the leader or the GA's best) and its state.
    bool refining = false;
    optim::RefineResult refinement;
    long long refine_evaluations = 0;
    double seed_seconds = 0;
    optim::GaStatus ga_status = optim::GaStatus::generations;  ///< why the GA ended (final phase)
};

constexpr std::uint32_t kStateTag = 0x31574f42;  // "BOW1"

void put_refinement(optim::ByteWriter& w, const optim::RefineResult& r) {
    w.put(r.best);
    w.put(r.value.objective);
    w.put(r.value.cost);
    w.put(r.value.budget);
    w.put(r.start_objective);
    w.put(static_cast<std::int32_t>(r.sweeps));
    w.put(static_cast<std::int32_t>(r.accepted));
    w.put(static_cast<std::int64_t>(r.evaluations));
    w.put(r.wall_seconds);
    w.put(static_cast<std::uint8_t>(r.stopped));
    w.put(r.step);
}

optim::RefineResult get_refinement(optim::ByteReader& r) {
    optim::RefineResult x;
    x.best = r.vec("refinement.best");
    x.value.objective = r.get<double>();
    x.value.cost = r.get<double>();
    x.value.budget = r.get<double>();
    x.start_objective = r.get<double>();
    x.sweeps = r.get<std::int32_t>();
    x.accepted = r.get<std::int32_t>();
    x.evaluations = r.get<std::int64_t>();
    x.wall_seconds = r.get<double>();
    x.stopped = r.get<std::uint8_t>() != 0;
    x.step = r.get<double>();
    return x;
}

std::string encode(const WorkflowState& s) {
    optim::ByteWriter w;
    w.put(kStateTag);
    w.put(static_cast<std::uint8_t>(s.phase));
    w.put(static_cast<std::uint8_t>(s.seeds_built));
    w.put(static_cast<std::uint64_t>(s.seeds.size()));
    for (const auto& [origin, genes] : s.seeds) {
        w.put(origin);
        w.put(genes);
    }
    w.put(s.next_seed);
    w.put(static_cast<std::uint8_t>(s.leader_done));
    w.put(static_cast<std::uint64_t>(s.records.size()));
    for (const auto& x : s.records) {
        w.put(x.origin);
        w.put(x.objective);
        w.put(x.refined);
        w.put(x.seconds);
    }
    w.put(static_cast<std::uint64_t>(s.rows.size()));
    for (const auto& [objective, genes] : s.rows) {
        w.put(objective);
        w.put(genes);
    }
    w.put(s.leader);
    w.put(s.leader_genes);
    w.put(static_cast<std::uint8_t>(s.refining));
    put_refinement(w, s.refinement);
    w.put(static_cast<std::int64_t>(s.refine_evaluations));
    w.put(s.seed_seconds);
    w.put(static_cast<std::uint8_t>(s.ga_status));
    return w.bytes();
}

/// The state a checkpoint's note holds; InputError naming the file for a note that is not one.
WorkflowState decode(const std::string& note, const std::string& file) {
    const auto corrupt = [&](const char* field) {
        return InputError(file, field, "is not a benchmark optimizer's state (corrupt checkpoint)");
    };
    optim::ByteReader r(file, note.data(), note.size());
    if (note.size() < sizeof(kStateTag) || r.get<std::uint32_t>() != kStateTag)
        throw InputError(file, "note", "holds no benchmark optimizer's state (a GA checkpoint of another run?)");
    WorkflowState s;
    const auto phase = r.get<std::uint8_t>();
    if (phase > static_cast<std::uint8_t>(Phase::final_refinement)) throw corrupt("phase");
    s.phase = static_cast<Phase>(phase);
    s.seeds_built = r.get<std::uint8_t>() != 0;
    const auto n_seeds = r.get<std::uint64_t>();
    if (n_seeds > note.size()) throw corrupt("seeds");
    for (std::uint64_t i = 0; i < n_seeds; ++i) {
        auto origin = r.str("seeds");
        s.seeds.emplace_back(std::move(origin), r.vec("seeds"));
    }
    s.next_seed = r.get<std::uint64_t>();
    if (s.phase == Phase::seeding && s.next_seed > s.seeds.size()) throw corrupt("next_seed");
    s.leader_done = r.get<std::uint8_t>() != 0;
    const auto n_records = r.get<std::uint64_t>();
    if (n_records > note.size()) throw corrupt("records");
    for (std::uint64_t i = 0; i < n_records; ++i) {
        BenchmarkSeed x;
        x.origin = r.str("records");
        x.objective = r.get<double>();
        x.refined = r.get<double>();
        x.seconds = r.get<double>();
        s.records.push_back(std::move(x));
    }
    const auto n_rows = r.get<std::uint64_t>();
    if (n_rows > note.size()) throw corrupt("rows");
    for (std::uint64_t i = 0; i < n_rows; ++i) {
        const double objective = r.get<double>();
        s.rows.emplace_back(objective, r.vec("rows"));
    }
    s.leader = r.get<std::uint64_t>();
    if (!s.records.empty() && s.leader >= s.records.size()) throw corrupt("leader");
    s.leader_genes = r.vec("leader_genes");
    s.refining = r.get<std::uint8_t>() != 0;
    s.refinement = get_refinement(r);
    s.refine_evaluations = r.get<std::int64_t>();
    s.seed_seconds = r.get<double>();
    const auto status = r.get<std::uint8_t>();
    if (status > static_cast<std::uint8_t>(optim::GaStatus::interrupted)) throw corrupt("ga_status");
    s.ga_status = static_cast<optim::GaStatus>(status);
    if (!r.done()) throw corrupt("note");
    return s;
}

/// The fields of the workflow's settings that decide its path, for the checkpoint's fingerprint.
void add_workflow_fields(const BenchmarkSettings& settings, optim::Fingerprint& f) {
    using optim::fingerprint_value;
    const auto& seeds = settings.seeds;
    f.add("workflow.seed_with_rule", fingerprint_value(settings.seed_with_rule));
    f.add("workflow.seeds", optim::digest(std::span<const char>(reinterpret_cast<const char*>(seeds.data()),
                                                                 seeds.size() * sizeof(double))));
    f.add("workflow.seed_with_dp", fingerprint_value(settings.seed_with_dp));
    f.add("workflow.refine", fingerprint_value(settings.refine));
    if (!settings.refine) return;
    const auto& r = settings.refine_settings;
    f.add("workflow.refine.step_start", fingerprint_value(r.step_start));
    f.add("workflow.refine.step_ratio", fingerprint_value(r.step_ratio));
    f.add("workflow.refine.step_end", fingerprint_value(r.step_end));
    f.add("workflow.refine.max_sweeps", std::to_string(r.max_sweeps));
    f.add("workflow.refine.prices", std::to_string(r.prices));
    f.add("workflow.refine.trials", std::to_string(r.trials));
}

/// One call of the workflow: its problem and settings, the caller's hooks, the budget of kernel
/// runs, the state, and the GA that reads and writes the checkpoint.
template <class Topology>
class Workflow {
public:
    Workflow(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings, const WorkflowHooks& hooks,
             optim::GaSettings ga)
        : problem_(problem), settings_(settings), hooks_(hooks), ga_settings_(std::move(ga)),
          store_(ga_settings_, problem.lower_bounds(), problem.upper_bounds()),
          refine_fitness_(counted(budgeted_objective(problem, ga_settings_.threads))) {}

    BenchmarkResult run() {
        const auto t0 = std::chrono::steady_clock::now();
        BenchmarkResult r;
        optim::GaResult saved_ga;  // the GA's state from the checkpoint (final phase)
        bool ga_started = false;
        if (!settings_.resume.empty()) {
            auto c = store_.read(settings_.resume);
            w_ = decode(c.note, settings_.resume.string());
            ga_started = c.started;
            saved_ga = std::move(c.state);
            saved_ga.status = w_.ga_status;
        }
        if (stopped(hooks_)) return r;  // a checkpoint being resumed stays as it was
        r.started = true;
        bool go_on = w_.phase != Phase::seeding || seed(r);
        if (go_on && w_.phase == Phase::final_refinement) {
            r.ga = std::move(saved_ga);  // resumed in the final refinement
        } else if (go_on) {
            go_on = genetic_algorithm(r, ga_started);
        }
        if (go_on) final_refinement(r);
        finish_search(hooks_);
        r.result = problem_.simulate(r.ga.best, r.history, &r.evaluation);
        r.wall_seconds = seconds_since(t0);
        return r;
    }

private:
    /// Whether to stop now: the caller's flag (polled), or the budget of kernel runs spent.
    bool halted() {
        if (hooks_.poll) hooks_.poll();
        const auto limit = ga_settings_.max_evaluations;
        if (stopped(hooks_) || (limit > 0 && *spent_ >= limit)) halt_ = true;
        return halt_.load();
    }

    optim::BudgetedFitness counted(optim::BudgetedFitness f) {
        return [f = std::move(f), spent = spent_](std::span<const double> population, std::span<optim::BudgetedValue> out) {
            f(population, out);
            *spent += static_cast<long long>(out.size());
        };
    }

    double evaluate(const std::vector<double>& genes) {
        ++*spent_;
        return problem_.evaluate(genes).objective;
    }

    /// Writes the checkpoint (if the caller asked for one) with the GA's state `ga` (nullptr:
    /// not started); whether it did.
    bool save(const optim::GaResult* ga) {
        if (ga_settings_.checkpoint_path.empty()) return false;
        store_.write(ga, encode(w_));
        return true;
    }

    bool periodic() const { return ga_settings_.checkpoint_every > 0 && !ga_settings_.checkpoint_path.empty(); }

    /// Stops the workflow in the current phase: the checkpoint written, the best so far kept.
    void stop_here(BenchmarkResult& r, const optim::GaResult* ga) {
        r.stopped_in = phase_name(w_.phase);
        r.checkpoint_written = save(ga);
        r.ga.status = optim::GaStatus::interrupted;
    }

    /// A refinement from `start`, or the one under way continued; checkpoints every
    /// `checkpoint_every` sweeps when asked (with the GA's state `ga`).
    optim::RefineResult refine(const std::vector<double>& start, const optim::RefineSettings& rs,
                               const optim::GaResult* ga) {
        const auto poll = [this] { halted(); };
        const optim::RefineProgress after_sweep = [&](const optim::RefineResult& state) {
            if (!periodic() || state.sweeps % ga_settings_.checkpoint_every != 0) return;
            w_.refining = true;
            w_.refinement = state;
            save(ga);
        };
        const auto& lo = problem_.lower_bounds();
        const auto& hi = problem_.upper_bounds();
        auto out = w_.refining ? optim::resume_refinement(refine_fitness_, lo, hi, w_.refinement, rs, &halt_, poll, after_sweep)
                               : optim::refine_balanced(refine_fitness_, lo, hi, start, rs, &halt_, poll, after_sweep);
        w_.refining = false;
        return out;
    }

    /// A refinement that stopped because the workflow stops: its state kept for the checkpoint.
    bool interrupted_refinement(const optim::RefineResult& refined) {
        if (!halted()) return false;
        w_.refining = true;
        w_.refinement = refined;
        return true;
    }

    /// The first individuals: the rule, the caller's, the DP paths; each refined when asked (a
    /// race: every seed refined for a few sweeps, its raw J says little of the basin it lies in,
    /// then the leader to convergence). False: stopped (state saved).
    bool seed(BenchmarkResult& r) {
        const auto t0 = std::chrono::steady_clock::now();
        const double seconds0 = w_.seed_seconds;
        const auto spent_here = [&] { w_.seed_seconds = seconds0 + seconds_since(t0); };
        const auto stop = [&] {
            spent_here();
            stop_here(r, nullptr);
            best_row_as_result(r);
            return false;
        };
        const auto d = static_cast<std::size_t>(problem_.dimension());
        if (!w_.seeds_built) {
            const auto rule = rule_genes(problem_);
            if (settings_.seed_with_rule) w_.seeds.emplace_back("rule", rule);
            for (std::size_t i = 0; d > 0 && i + d <= settings_.seeds.size(); i += d)
                w_.seeds.emplace_back("given",
                                      std::vector<double>(settings_.seeds.begin() + static_cast<std::ptrdiff_t>(i),
                                                          settings_.seeds.begin() + static_cast<std::ptrdiff_t>(i + d)));
            if (settings_.seed_with_dp && d > 0) dp_seeds(problem_, ga_settings_.threads, rule, w_.seeds);
            w_.seeds_built = true;
            spent_here();
            if (periodic()) save(nullptr);
        }
        optim::RefineSettings heat = settings_.refine_settings;
        heat.max_sweeps = std::min(heat.max_sweeps, race_sweeps);
        while (w_.next_seed < w_.seeds.size()) {
            if (!w_.refining && halted()) return stop();
            const auto ts = std::chrono::steady_clock::now();
            const auto& [origin, genes] = w_.seeds[w_.next_seed];
            BenchmarkSeed seed{origin, evaluate(genes), 0, 0};
            seed.refined = seed.objective;
            if (settings_.refine) {
                auto refined = refine(genes, heat, nullptr);
                if (interrupted_refinement(refined)) return stop();
                w_.refine_evaluations += refined.evaluations;
                seed.refined = refined.value.objective;
                if (w_.records.empty() || seed.refined < w_.records[w_.leader].refined)
                    w_.leader = w_.records.size(), w_.leader_genes = refined.best;
                if (refined.value.objective < seed.objective) w_.rows.emplace_back(seed.refined, std::move(refined.best));
            }
            w_.rows.emplace_back(seed.objective, genes);
            seed.seconds += seconds_since(ts);
            w_.records.push_back(std::move(seed));
            ++w_.next_seed;
            if (periodic()) {
                spent_here();
                save(nullptr);
            }
        }
        if (!w_.leader_done && !w_.leader_genes.empty()) {
            if (!w_.refining && halted()) return stop();
            const auto ts = std::chrono::steady_clock::now();
            auto refined = refine(w_.leader_genes, settings_.refine_settings, nullptr);
            if (interrupted_refinement(refined)) return stop();
            w_.refine_evaluations += refined.evaluations;
            auto& seed = w_.records[w_.leader];
            seed.seconds += seconds_since(ts);
            if (refined.value.objective < seed.refined) {
                seed.refined = refined.value.objective;
                w_.rows.emplace_back(seed.refined, std::move(refined.best));
            }
        }
        w_.leader_done = true;
        spent_here();
        if (halted()) return stop();  // the first individuals known, the GA not started
        return true;
    }

    /// Stopped before the GA: the best first individual so far is the result.
    void best_row_as_result(BenchmarkResult& r) {
        r.seeds = w_.records;
        r.refine_evaluations = w_.refine_evaluations;
        r.seed_seconds = w_.seed_seconds;
        std::vector<double> best;
        double objective = std::numeric_limits<double>::infinity();
        for (const auto& [j, genes] : w_.rows)
            if (best.empty() || j < objective) objective = j, best = genes;
        if (best.empty() && w_.refining && !w_.refinement.best.empty()) best = w_.refinement.best;
        if (best.empty()) best = w_.seeds.empty() ? rule_genes(problem_) : w_.seeds.front().second;
        r.ga.best_fitness = problem_.evaluate(best).objective;
        r.ga.best = std::move(best);
    }

    /// The GA from the first individuals, or continued from the checkpoint. False: stopped.
    bool genetic_algorithm(BenchmarkResult& r, bool resume) {
        r.seeds = w_.records;
        r.refine_evaluations = w_.refine_evaluations;
        r.seed_seconds = w_.seed_seconds;
        if (w_.phase == Phase::seeding) {  // the first individuals, best first, as many as the population holds
            std::stable_sort(w_.rows.begin(), w_.rows.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
            for (std::size_t i = 0; i < w_.rows.size() && i < static_cast<std::size_t>(ga_settings_.population); ++i)
                first_.insert(first_.end(), w_.rows[i].second.begin(), w_.rows[i].second.end());
            // The GA's population holds them from here on: the checkpoint need not.
            w_.phase = Phase::ga;
            w_.seeds.clear();
            w_.rows.clear();
            w_.leader_genes.clear();
        }
        optim::GaSettings s = ga_settings_;
        s.checkpoint_note = encode(w_);
        if (s.max_evaluations > 0) s.max_evaluations = std::max<std::int64_t>(1, s.max_evaluations - *spent_);
        const optim::GeneticAlgorithm ga(s, problem_.lower_bounds(), problem_.upper_bounds());
        const auto objective = optim::objective_of(problem_, s.threads);
        const auto spent = spent_;
        const optim::BatchFitness fitness = [&objective, spent](std::span<const double> pop, std::span<double> f) {
            objective(pop, f);
            *spent += static_cast<long long>(f.size());
        };
        r.ga = resume ? ga.resume(settings_.resume, fitness, ga_hooks(hooks_)) : ga.run(fitness, first_, ga_hooks(hooks_));
        if (r.ga.status == optim::GaStatus::interrupted) {
            r.stopped_in = phase_name(Phase::ga);
            r.checkpoint_written = !s.checkpoint_path.empty();
            r.ga_best_objective = r.ga.best_fitness;
            return false;
        }
        w_.phase = Phase::final_refinement;
        w_.ga_status = r.ga.status;
        return true;
    }

    /// The GA's best refined, unless it is a refined first individual already.
    void final_refinement(BenchmarkResult& r) {
        r.seeds = w_.records;
        r.refine_evaluations = w_.refine_evaluations;
        r.seed_seconds = w_.seed_seconds;
        r.ga_best_objective = r.ga.best_fitness;
        const bool refined_already = std::any_of(w_.records.begin(), w_.records.end(),
                                                 [&](const BenchmarkSeed& x) { return x.refined == r.ga.best_fitness; });
        if (!settings_.refine || refined_already) return;
        const optim::GaResult ga = r.ga;  // the checkpoint keeps the GA's own result
        if (!w_.refining && halted()) return stop_here(r, &ga);
        r.final_refinement = refine(r.ga.best, settings_.refine_settings, &ga);
        r.refine_evaluations += r.final_refinement.evaluations;
        if (r.final_refinement.value.objective < r.ga.best_fitness) {
            r.ga.best = r.final_refinement.best;
            r.ga.best_fitness = r.final_refinement.value.objective;
        }
        // Saved finished too, so that resuming a finished run returns its result unchanged.
        const bool stopped_now = interrupted_refinement(r.final_refinement);
        w_.refining = true;
        w_.refinement = r.final_refinement;
        if (stopped_now) {
            stop_here(r, &ga);
        } else if (!ga_settings_.checkpoint_path.empty()) {
            save(&ga);
        }
    }

    const HybridProblem<Topology>& problem_;
    const BenchmarkSettings& settings_;
    const WorkflowHooks& hooks_;
    const optim::GaSettings ga_settings_;
    const optim::GeneticAlgorithm store_;
    std::shared_ptr<long long> spent_ = std::make_shared<long long>(0);  ///< kernel runs of this call
    optim::BudgetedFitness refine_fitness_;
    std::atomic<bool> halt_{false};
    WorkflowState w_;
    std::vector<double> first_;
};

}  // namespace

template <class Topology>
BenchmarkResult benchmark_optimize(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings,
                                   const WorkflowHooks& hooks) {
    optim::GaSettings s = settings.ga;
    settings.refine_settings.validate();
    // A checkpoint remembers the problem: the caller's own fields, then the problem's, then the
    // workflow's settings.
    if (!s.checkpoint_path.empty() || !settings.resume.empty()) {
        for (auto& field : optim::fingerprint_of(problem, settings.extras).fields)
            s.fingerprint.fields.push_back(std::move(field));
        add_workflow_fields(settings, s.fingerprint);
    }
    Workflow<Topology> workflow(problem, settings, hooks, std::move(s));
    return workflow.run();
}

template <class Topology>
CalibrationResult calibrate(const HybridProblem<Topology>& problem, StrategyKind kind,
                            const CalibrationSettings& settings, const WorkflowHooks& hooks) {
    const auto t0 = std::chrono::steady_clock::now();
    const StrategyParams base = StrategyParams::defaults(kind, problem);
    const auto free = settings.free ? *settings.free : Calibration::default_parameters(kind, problem);
    CalibrationResult r;
    if (stopped(hooks)) return r;
    r.started = true;
    StrategyParams best = base;
    if (kind == StrategyKind::ecms) {  // one parameter, the one that steers the SOC: the shot alone finds it
        r.method = "shooting";
    } else {
        const Calibration cal(problem, base, free, settings.soc_window);
        const auto x0 = cal.vector(base);
        if (settings.method == CalibrationMethod::nlopt) {
            r.method = "nlopt";
            const auto n = nlopt_search(cal, settings, x0, hooks);
            best = cal.params(n.best);
            r.evaluations = n.evaluations;
            r.search_seconds = n.wall_seconds;
            if (n.status == "interrupted") r.status = optim::GaStatus::interrupted;
        } else {
            r.method = "ga";
            auto g = ga_search(cal, settings, x0, hooks);
            best = cal.params(g.best);
            r.evaluations = g.history.empty() ? 0 : g.history.back().evaluations;
            r.search_seconds = g.wall_seconds;
            r.status = g.status;
            r.history = std::move(g.history);
        }
        finish_search(hooks);
    }
    auto shot = steer_soc(problem, std::move(best), free);
    r.params = std::move(shot.params);
    r.evaluation = shot.evaluation;
    r.evaluations += shot.runs;
    r.soc_converged = shot.converged;
    r.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

// The workflows of each topology.
#define HEV_WORKFLOWS_FOR(T)                                                                                      \
    template std::vector<double> control_genes(const HybridProblem<T>&, const History&);                          \
    template BenchmarkResult benchmark_optimize(const HybridProblem<T>&, const BenchmarkSettings&,                \
                                                const WorkflowHooks&);                                             \
    template CalibrationResult calibrate(const HybridProblem<T>&, StrategyKind, const CalibrationSettings&,       \
                                         const WorkflowHooks&);
HEV_WORKFLOWS_FOR(P2Topology)
HEV_WORKFLOWS_FOR(SeriesTopology)
HEV_WORKFLOWS_FOR(BasTopology)
#undef HEV_WORKFLOWS_FOR

}  // namespace hev

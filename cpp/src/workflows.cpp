// The benchmark-optimize and calibrate workflows, shared by hevsim and the Python module.
#include "hev/io/vehicle.hpp"
#include "hev/workflows.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <type_traits>
#include <utility>

#include "hev/errors.hpp"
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

/// The first individuals: the rule, the caller's, the DP paths; each refined when asked. Rows
/// best first, as many as the population holds.
template <class Topology>
std::vector<double> first_individuals(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings,
                                      int threads, const WorkflowHooks& hooks, BenchmarkResult& r) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto d = static_cast<std::size_t>(problem.dimension());
    std::vector<std::pair<std::string, std::vector<double>>> seeds;
    const auto rule = rule_genes(problem);
    if (settings.seed_with_rule) seeds.emplace_back("rule", rule);
    for (std::size_t i = 0; d > 0 && i + d <= settings.seeds.size(); i += d)
        seeds.emplace_back("given", std::vector<double>(settings.seeds.begin() + static_cast<std::ptrdiff_t>(i),
                                                        settings.seeds.begin() + static_cast<std::ptrdiff_t>(i + d)));
    if (settings.seed_with_dp && d > 0 && !stopped(hooks)) dp_seeds(problem, threads, rule, seeds);
    const auto fitness = budgeted_objective(problem, threads);
    // A race: every seed refined for a few sweeps (its raw J says little of the basin it lies
    // in), then the leader to convergence.
    optim::RefineSettings heat = settings.refine_settings;
    heat.max_sweeps = std::min(heat.max_sweeps, race_sweeps);
    std::vector<std::pair<double, std::vector<double>>> rows;  // (J, genes), raw and refined
    std::size_t leader = 0;
    std::vector<double> leader_genes;
    for (auto& [origin, genes] : seeds) {
        const auto ts = std::chrono::steady_clock::now();
        BenchmarkSeed seed{origin, problem.evaluate(genes).objective, 0, 0};
        seed.refined = seed.objective;
        if (settings.refine && !stopped(hooks)) {
            auto refined = optim::refine_balanced(fitness, problem.lower_bounds(), problem.upper_bounds(), genes, heat,
                                                  hooks.stop, hooks.poll);
            r.refine_evaluations += refined.evaluations;
            seed.refined = refined.value.objective;
            if (r.seeds.empty() || seed.refined < r.seeds[leader].refined) leader = r.seeds.size(), leader_genes = refined.best;
            if (refined.value.objective < seed.objective) rows.emplace_back(seed.refined, std::move(refined.best));
        }
        rows.emplace_back(seed.objective, std::move(genes));
        seed.seconds = seconds_since(ts);
        r.seeds.push_back(std::move(seed));
    }
    if (!leader_genes.empty() && !stopped(hooks)) {
        const auto ts = std::chrono::steady_clock::now();
        auto refined = optim::refine_balanced(fitness, problem.lower_bounds(), problem.upper_bounds(), leader_genes,
                                              settings.refine_settings, hooks.stop, hooks.poll);
        r.refine_evaluations += refined.evaluations;
        auto& seed = r.seeds[leader];
        seed.seconds += seconds_since(ts);
        if (refined.value.objective < seed.refined) {
            seed.refined = refined.value.objective;
            rows.emplace_back(seed.refined, std::move(refined.best));
        }
    }
    std::stable_sort(rows.begin(), rows.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
    std::vector<double> out;
    for (std::size_t i = 0; i < rows.size() && i < static_cast<std::size_t>(settings.ga.population); ++i)
        out.insert(out.end(), rows[i].second.begin(), rows[i].second.end());
    r.seed_seconds = seconds_since(t0);
    return out;
}

}  // namespace

template <class Topology>
BenchmarkResult benchmark_optimize(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings,
                                   const WorkflowHooks& hooks) {
    const auto t0 = std::chrono::steady_clock::now();
    optim::GaSettings s = settings.ga;
    settings.refine_settings.validate();
    // A checkpoint remembers the problem: the caller's own fields, then the problem's.
    if (!s.checkpoint_path.empty() || !settings.resume.empty())
        for (auto& field : optim::fingerprint_of(problem, settings.extras).fields)
            s.fingerprint.fields.push_back(std::move(field));
    const optim::GeneticAlgorithm ga(s, problem.lower_bounds(), problem.upper_bounds());
    const auto fitness = optim::objective_of(problem, s.threads);
    BenchmarkResult r;
    if (stopped(hooks)) return r;  // a checkpoint being resumed stays as it was
    r.started = true;
    if (settings.resume.empty()) {
        const auto seeds = first_individuals(problem, settings, s.threads, hooks, r);
        r.ga = ga.run(fitness, seeds, ga_hooks(hooks));
    } else {
        r.ga = ga.resume(settings.resume, fitness, ga_hooks(hooks));
    }
    r.ga_best_objective = r.ga.best_fitness;
    // The GA's best refined, unless it is a refined first individual already or the run was stopped.
    const bool refined_already = std::any_of(r.seeds.begin(), r.seeds.end(),
                                             [&](const BenchmarkSeed& x) { return x.refined == r.ga.best_fitness; });
    if (settings.refine && !refined_already && r.ga.status != optim::GaStatus::interrupted && !stopped(hooks)) {
        r.final_refinement = optim::refine_balanced(budgeted_objective(problem, s.threads), problem.lower_bounds(),
                                                    problem.upper_bounds(), r.ga.best, settings.refine_settings,
                                                    hooks.stop, hooks.poll);
        r.refine_evaluations += r.final_refinement.evaluations;
        if (r.final_refinement.value.objective < r.ga.best_fitness) {
            r.ga.best = r.final_refinement.best;
            r.ga.best_fitness = r.final_refinement.value.objective;
        }
    }
    finish_search(hooks);
    r.result = problem.simulate(r.ga.best, r.history, &r.evaluation);
    r.wall_seconds = seconds_since(t0);
    return r;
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

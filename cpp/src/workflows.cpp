// The benchmark-optimize and calibrate workflows, shared by hevsim and the Python module.
#include "hev/io/vehicle.hpp"
#include "hev/workflows.hpp"

#include <algorithm>
#include <chrono>
#include <utility>

#include "hev/errors.hpp"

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

template <class Topology>
BenchmarkResult benchmark_optimize(const HybridProblem<Topology>& problem, const BenchmarkSettings& settings,
                                   const WorkflowHooks& hooks) {
    optim::GaSettings s = settings.ga;
    // A checkpoint remembers the problem: the caller's own fields, then the problem's.
    if (!s.checkpoint_path.empty() || !settings.resume.empty())
        for (auto& field : optim::fingerprint_of(problem, settings.extras).fields)
            s.fingerprint.fields.push_back(std::move(field));
    const optim::GeneticAlgorithm ga(s, problem.lower_bounds(), problem.upper_bounds());
    std::vector<double> seeds = settings.seed_with_rule ? rule_genes(problem) : std::vector<double>{};
    seeds.insert(seeds.end(), settings.seeds.begin(), settings.seeds.end());
    const auto fitness = optim::objective_of(problem, s.threads);
    BenchmarkResult r;
    if (stopped(hooks)) return r;  // a checkpoint being resumed stays as it was
    r.started = true;
    r.ga = settings.resume.empty() ? ga.run(fitness, seeds, ga_hooks(hooks))
                                   : ga.resume(settings.resume, fitness, ga_hooks(hooks));
    finish_search(hooks);
    r.result = problem.simulate(r.ga.best, r.history, &r.evaluation);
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

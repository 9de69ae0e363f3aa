#pragma once
// The benchmark optimizer (SPEC §6.1, thesis BO): the genetic algorithm over a hybrid
// problem's whole control vector. The GA sees only "evaluate this population"; the problem's
// batch kernel does the physics on all cores.
#include <cstdint>
#include <cstdio>
#include <initializer_list>
#include <memory>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "hev/optim/ga.hpp"
#include "hev/powertrains/hybrid.hpp"

namespace hev::optim {

/// Fitness = the objective J (Eq. 3.16) of each row, evaluated by `problem.evaluate_batch`.
/// The problem must outlive the returned callback.
template <class Problem>
BatchFitness objective_of(const Problem& problem, int threads = 0) {
    auto scratch = std::make_shared<std::vector<Evaluation>>();
    return [&problem, threads, scratch](std::span<const double> population, std::span<double> fitness) {
        scratch->resize(fitness.size());
        problem.evaluate_batch(population, *scratch, threads);
        for (std::size_t i = 0; i < fitness.size(); ++i) fitness[i] = (*scratch)[i].objective;
    };
}

/// Fields only the caller knows, each list placed after its group: the digests of the files a
/// problem was read from ("vehicle.file", "vehicle.engine", ..., "cycle.file": the command line
/// knows them, Python problems are built from loaded objects) and named choices such as "target".
struct FingerprintExtras {
    std::vector<std::pair<std::string, std::string>> vehicle, cycle, options;
};

namespace detail {
inline std::string bits_digest(std::span<const double> v) {
    return digest({reinterpret_cast<const char*>(v.data()), v.size() * sizeof(double)});
}
/// Digest of values rounded to 10 significant digits: a change of the data shows, a last-bit
/// difference of another CPU's libm does not.
inline std::string rounded_digest(std::span<const double> v) {
    std::string text;
    char buf[32];
    for (const double x : v) {
        std::snprintf(buf, sizeof buf, "%.9e;", x);
        text += buf;
    }
    return digest(text);
}
}  // namespace detail

/// Everything that defines a hybrid problem for the GA, as a checkpoint fingerprint: vehicle,
/// cycle (name, step, samples and a digest of its data), the options (start, ambient, model, SOC,
/// hold, objective), the number of genes, and the problem's response: a digest of the
/// evaluations at the lower bounds, the upper bounds and the middle of the box, which changes
/// with any data that changes the physics (a component map, a vehicle field) even where no file
/// digest is known.
template <class Problem>
Fingerprint fingerprint_of(const Problem& problem, const FingerprintExtras& extras = {}) {
    Fingerprint f;
    const auto& car = problem.car();
    if constexpr (requires { car.drivetrain.name; }) f.add("vehicle", car.drivetrain.name);
    else f.add("vehicle", car.name);
    for (const auto& [k, v] : extras.vehicle) f.add(k, v);
    const auto& c = problem.cycle();
    f.add("cycle", c.name);
    for (const auto& [k, v] : extras.cycle) f.add(k, v);
    f.add("cycle.dt", fingerprint_value(c.dt));
    f.add("cycle.samples", std::to_string(c.samples()));
    f.add("cycle.speed", detail::bits_digest(c.speed));
    f.add("cycle.grade", detail::bits_digest(c.grade));
    f.add("cycle.gear", digest({reinterpret_cast<const char*>(c.gear.data()), c.gear.size() * sizeof(int)}));
    const auto& o = problem.options();
    f.add("hot_start", fingerprint_value(o.sim.hot_start));
    f.add("ambient_k", fingerprint_value(o.sim.ambient_k));
    f.add("quasi_static", fingerprint_value(o.quasi_static));
    f.add("soc_start", fingerprint_value(problem.soc_start()));
    f.add("hold_steps", std::to_string(o.hold_steps));
    for (const auto& [k, v] : extras.options) f.add(k, v);
    f.add("objective.fuel_weight", fingerprint_value(o.objective.fuel_weight));
    f.add("objective.nox_weight", fingerprint_value(o.objective.nox_weight));
    f.add("objective.soc_weight", fingerprint_value(o.objective.soc_weight));
    f.add("objective.not_supplied_weight", fingerprint_value(o.objective.not_supplied_weight));
    f.add("objective.soc_target", fingerprint_value(problem.soc_target()));
    f.add("objective.soc_tolerance", fingerprint_value(o.objective.soc_tolerance));
    f.add("genes", std::to_string(problem.dimension()));
    const auto lo = problem.lower_bounds(), hi = problem.upper_bounds();
    std::vector<double> mid(lo.size());
    for (std::size_t j = 0; j < lo.size(); ++j) mid[j] = 0.5 * (lo[j] + hi[j]);
    std::vector<double> response;
    for (const std::vector<double>* x : std::initializer_list<const std::vector<double>*>{&lo, &hi, &mid}) {
        const Evaluation e = problem.evaluate(*x);
        response.insert(response.end(), {e.objective, e.fuel_kg, e.nox_kg, e.final_soc, e.not_supplied_share});
    }
    f.add("response", detail::rounded_digest(response));
    return f;
}

/// Genes that reproduce a per-step control sequence: each gene takes the mean of its steps.
inline std::vector<double> genes_from_steps(const GenomeMap& genome, std::span<const double> per_step) {
    std::vector<double> sum(static_cast<std::size_t>(genome.genes()), 0.0), count(sum.size(), 0.0);
    for (int k = 0; k < genome.steps(); ++k) {
        const int g = genome.gene(k);
        if (g < 0) continue;
        sum[static_cast<std::size_t>(g)] += per_step[static_cast<std::size_t>(k)];
        count[static_cast<std::size_t>(g)] += 1;
    }
    for (std::size_t g = 0; g < sum.size(); ++g) sum[g] /= count[g];
    return sum;
}

}  // namespace hev::optim

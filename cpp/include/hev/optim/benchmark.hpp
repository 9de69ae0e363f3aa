#pragma once
// The benchmark optimizer (SPEC §6.1, thesis BO): the genetic algorithm over a hybrid
// problem's whole control vector. The GA sees only "evaluate this population"; the problem's
// batch kernel does the physics on all cores.
#include <memory>
#include <span>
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

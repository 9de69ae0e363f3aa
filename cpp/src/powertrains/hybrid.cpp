#include "hev/powertrains/hybrid.hpp"

#include <cmath>

#include "hev/errors.hpp"

namespace hev {

GenomeMap GenomeMap::from_active(const std::vector<bool>& active, int hold) {
    if (hold < 1) throw InputError("genome", "hold_steps", "must be >= 1");
    GenomeMap g;
    g.gene_of_step_.assign(active.size(), -1);
    int in_gene = 0;
    for (std::size_t k = 0; k < active.size(); ++k) {
        if (!active[k]) continue;
        if (in_gene == 0) ++g.genes_;
        g.gene_of_step_[k] = g.genes_ - 1;
        in_gene = (in_gene + 1) % hold;
    }
    return g;
}

std::vector<double> GenomeMap::expand(std::span<const double> genes) const {
    if (static_cast<int>(genes.size()) != genes_)
        throw InputError("genes", "length", "expected " + std::to_string(genes_) + " values, got " +
                                                std::to_string(genes.size()));
    std::vector<double> out(gene_of_step_.size(), std::nan(""));
    for (std::size_t k = 0; k < out.size(); ++k)
        if (gene_of_step_[k] >= 0) out[k] = genes[static_cast<std::size_t>(gene_of_step_[k])];
    return out;
}

}  // namespace hev

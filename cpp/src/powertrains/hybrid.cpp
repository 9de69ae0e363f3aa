#include "hev/powertrains/hybrid.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>

#include "hev/errors.hpp"

namespace hev {

namespace {
std::string shown(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return buf;
}
// Weights beyond 1e9 would only overflow J (Eq. 3.16) to infinity: no ranking needs them.
void require_weight(double w, const char* field) {
    if (!(w >= 0 && w <= 1e9))
        throw InputError("options", std::string("objective.") + field, "must be in [0, 1e9] (got " + shown(w) + ")");
}
void require_fraction(double v, const std::string& field, bool nan_allowed) {
    if (nan_allowed && std::isnan(v)) return;
    if (!(v >= 0.0 && v <= 1.0))
        throw InputError("options", field, std::string("must be in [0, 1]") + (nan_allowed ? " or NaN for the default" : "") +
                                               " (got " + shown(v) + ")");
}
}  // namespace

void Objective::validate() const {
    require_weight(fuel_weight, "fuel_weight");
    require_weight(nox_weight, "nox_weight");
    require_weight(soc_weight, "soc_weight");
    require_weight(not_supplied_weight, "not_supplied_weight");
    require_weight(noise_weight, "noise_weight");
    require_fraction(soc_target, "objective.soc_target", true);
    require_fraction(soc_tolerance, "objective.soc_tolerance", false);
}

void HybridOptions::validate() const {
    sim.validate();
    objective.validate();
    require_fraction(soc_start, "soc_start", true);
    if (hold_steps < 1) throw InputError("options", "hold_steps", "must be >= 1 (got " + std::to_string(hold_steps) + ")");
}

GenomeMap GenomeMap::from_active(const std::vector<bool>& active, int hold) {
    if (hold < 1) throw InputError("genome", "hold_steps", "must be >= 1");
    GenomeMap g;
    g.gene_of_step_.assign(active.size(), -1);
    int in_gene = 0;
    for (std::size_t k = 0; k < active.size(); ++k) {
        if (!active[k]) continue;
        if (in_gene == 0) ++g.genes_;
        g.gene_of_step_[k] = g.genes_ - 1;
        if (++in_gene == hold) in_gene = 0;  // not a remainder: a division per step costs more than the rest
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

namespace detail {

namespace {
std::string control_rule(double u) {
    if (!std::isfinite(u)) return "must be finite";
    std::ostringstream s;
    s << "must be within +-1e9 (got " << u << "; the car's limits saturate any control beyond them)";
    return s.str();
}
}  // namespace

void check_controls(std::span<const double> u, int dimension) {
    if (static_cast<int>(u.size()) != dimension)
        throw InputError("controls", "length", "expected " + std::to_string(dimension) + " values (one per gene), got " +
                                                   std::to_string(u.size()));
    for (std::size_t i = 0; i < u.size(); ++i)
        if (!control_in_range(u[i])) throw InputError("controls", "[" + std::to_string(i) + "]", control_rule(u[i]));
}

std::size_t check_population(std::span<const double> population, std::size_t out_size, int dimension) {
    const auto dim = static_cast<std::size_t>(dimension);
    if (dim == 0 ? !population.empty() : population.size() % dim != 0)
        throw InputError("population", "size", "must be a multiple of the dimension " + std::to_string(dim));
    const std::size_t n = dim == 0 ? out_size : population.size() / dim;
    if (out_size != n) throw InputError("population", "output", "needs one result slot per individual");
    return n;
}

void refuse_row(std::span<const double> row, std::size_t index) {
    const auto j = static_cast<std::size_t>(std::find_if(row.begin(), row.end(), [](double v) { return !control_in_range(v); }) - row.begin());
    throw InputError("population", "[" + std::to_string(index) + "][" + std::to_string(j) + "]", control_rule(row[j]));
}

}  // namespace detail

}  // namespace hev

#pragma once
// What every hybrid problem shares: the objective (Eq. 3.16), the result of one evaluation,
// and the genome map that ties optimizer genes to cycle steps.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include "hev/kernel.hpp"

namespace hev {

/// J = w_1·M_fuel + w_2·M_NOx + w_3·ΔSOC + w_4·ΔE_req   (Eq. 3.16)
/// Masses in grams; ΔSOC = max(0, |SOC_end − SOC_target| − soc_tolerance); ΔE_req the share
/// (0..1) of the required traction energy not supplied. J is in gram-equivalents of fuel.
struct Objective {
    double fuel_weight = 1.0;            ///< w_1 [1/g]
    double nox_weight = 0.0;             ///< w_2 [1/g]
    double soc_weight = 5000.0;          ///< w_3 [g-equivalent per unit SOC]
    double not_supplied_weight = 1.0e4;  ///< w_4 [g-equivalent per unit share]
    /// w_5 [g-equivalent per second at the reference noise]: prices the combustion-noise dose
    /// Σ 10^(0.1·ΔCN)·dt where the engine fires (BAS mild hybrid only; 0: no noise term)
    double noise_weight = 0.0;
    double soc_target = std::numeric_limits<double>::quiet_NaN();  ///< NaN: the vehicle's default
    double soc_tolerance = 0.0;

    /// Throws InputError `options: objective.FIELD: RULE`: weights finite and >= 0, the target
    /// NaN or in [0, 1], the tolerance in [0, 1].
    void validate() const;

    /// J from its parts (masses in kg); `soc_term` is w_3·ΔSOC (soc_term()), 0 for one stage;
    /// `noise_dose_s` the combustion-noise dose [s] (0 for cars without one).
    double value(double fuel_kg, double nox_kg, double not_supplied_share, double soc_term = 0.0,
                 double noise_dose_s = 0.0) const {
        return fuel_weight * fuel_kg * 1e3 + nox_weight * nox_kg * 1e3 + soc_term + not_supplied_weight * not_supplied_share +
               noise_weight * noise_dose_s;
    }
    /// w_3·ΔSOC for a run ending at `soc`; a plug-in car ending at or above its target (the
    /// depletion floor) pays nothing.
    double soc_term(double soc, double target, bool plug_in) const {
        if (plug_in && soc >= target) return 0.0;
        return soc_weight * std::max(0.0, std::abs(soc - target) - soc_tolerance);
    }
};

struct HybridOptions {
    SimOptions sim;
    Objective objective;
    double soc_start = std::numeric_limits<double>::quiet_NaN();   ///< NaN: the vehicle's default
    int hold_steps = 1;                  ///< each gene holds the control over this many active steps
    /// Hot engine and gearbox held at θ_warm and θ_2, battery at ambient with its RC pair at rest,
    /// no engine inertia: SOC is the only state, the model dynamic programming solves.
    bool quasi_static = false;

    /// Throws InputError `options: FIELD: RULE` for sim, objective, soc_start (NaN or in [0, 1];
    /// the problem checks it against the battery's window) and hold_steps (>= 1).
    void validate() const;
};

/// The result of one evaluation of a control vector.
struct Evaluation {
    double objective = 0;                ///< J (Eq. 3.16)
    double fuel_kg = 0, nox_kg = 0;
    double final_soc = 0;
    double not_supplied_share = 0;       ///< ΔE_req, 0..1
    double saturated_j = 0;              ///< |requested − applied| control energy where limits cut in
};

/// Which steps carry a gene and how genes expand to steps: gene_of_step[k] = g ≥ 0, or −1
/// where the control cannot matter (standstill, braking) and the step follows a fixed rule.
class GenomeMap {
public:
    GenomeMap() = default;
    /// One gene per `hold` consecutive active steps.
    static GenomeMap from_active(const std::vector<bool>& active, int hold);
    int genes() const { return genes_; }
    int steps() const { return static_cast<int>(gene_of_step_.size()); }
    int gene(int step) const { return gene_of_step_[static_cast<std::size_t>(step)]; }
    const std::vector<int>& gene_of_step() const { return gene_of_step_; }
    /// Per-step controls from genes; NaN where a step has no gene.
    std::vector<double> expand(std::span<const double> genes) const;

private:
    std::vector<int> gene_of_step_;
    int genes_ = 0;
};

/// The largest control magnitude a problem accepts (W for the parallel hybrid's P_EM, rad/s for
/// the series hybrid's engine speed): far beyond any car's limits, which saturate a control, yet
/// small enough that the saturated energy Σ|requested − applied|·dt stays finite.
inline constexpr double max_control_magnitude = 1e9;

namespace detail {
/// Whether a control value is finite and within ±max_control_magnitude (NaN is not).
inline bool control_in_range(double u) { return std::abs(u) <= max_control_magnitude; }
/// Throws InputError unless `controls` holds `dimension` values that pass control_in_range.
void check_controls(std::span<const double> controls, int dimension);
/// Throws InputError unless `population` is rows × dimension values with one slot per row in
/// `out`; returns the number of rows.
std::size_t check_population(std::span<const double> population, std::size_t out_size, int dimension);
/// Throws InputError naming population[row][column], its first value out of control_in_range.
[[noreturn]] void refuse_row(std::span<const double> row, std::size_t index);
/// out[i] = evaluate(row i) for every row, OpenMP over rows (each row alone: the result does not
/// depend on the thread count or the schedule). A row with a NaN or infinite value is refused
/// with InputError once all rows are done; each row is checked as its thread reads it, so the
/// check runs in parallel too.
template <class Evaluate>
void evaluate_rows(std::span<const double> population, std::span<Evaluation> out, int dimension, int threads,
                   const Evaluate& evaluate);
/// The same with the caller's own check of each value (`valid(v)`; `refuse(row, index)` throws
/// for the first row that fails it): a calibration's parameters are no controls.
template <class Evaluate, class Valid, class Refuse>
void evaluate_rows(std::span<const double> population, std::span<Evaluation> out, int dimension, int threads,
                   const Evaluate& evaluate, const Valid& valid, const Refuse& refuse);
}  // namespace detail

}  // namespace hev

#include <omp.h>

template <class Evaluate>
void hev::detail::evaluate_rows(std::span<const double> population, std::span<Evaluation> out, int dimension,
                                int threads, const Evaluate& evaluate) {
    evaluate_rows(population, out, dimension, threads, evaluate, [](double u) { return control_in_range(u); },
                  [](std::span<const double> row, std::size_t index) { refuse_row(row, index); });
}

template <class Evaluate, class Valid, class Refuse>
void hev::detail::evaluate_rows(std::span<const double> population, std::span<Evaluation> out, int dimension,
                                int threads, const Evaluate& evaluate, const Valid& valid, const Refuse& refuse) {
    const auto rows = static_cast<long long>(check_population(population, out.size(), dimension));
    const auto dim = static_cast<std::size_t>(dimension);
    const int nt = thread_count(threads);
    long long first_bad = rows;
    // Rows are independent, so any schedule gives the same results; small dynamic chunks keep
    // both cores busy when one of them is slowed by other work.
#pragma omp parallel for schedule(dynamic, 8) num_threads(nt) reduction(min : first_bad)
    for (long long i = 0; i < rows; ++i) {
        const double* row = population.data() + static_cast<std::size_t>(i) * dim;
        bool finite = true;
        for (std::size_t j = 0; j < dim; ++j) finite &= valid(row[j]);
        if (!finite) {
            first_bad = std::min(first_bad, i);
            continue;
        }
        out[static_cast<std::size_t>(i)] = evaluate(row);
    }
    if (first_bad < rows)
        refuse(population.subspan(static_cast<std::size_t>(first_bad) * dim, dim), static_cast<std::size_t>(first_bad));
}

#pragma once
// Dynamic programming (SPEC §6.6): the global optimum of a hybrid's control problem on a SOC
// grid, with the quasi-static model (HybridOptions::quasi_static) so that SOC is the only state
// and DP, the kernel and the benchmark optimizer solve the same problem. The problem's own
// `stage` (its kernel over one step) and `terminal_cost` define the recursion:
//
//   J_N(s) = terminal SOC cost (Eq. 3.16, w_3 term)
//   J_k(s) = min_u [ stage_k(s, u) + J_{k+1}(s'(s, u)) ],  s' from the kernel's own step
//
// Controls, `control_points` candidates per step:
//   parallel hybrid  P_EM spread evenly over each traction step's bounds; steps without a gene
//                    (standstill, braking) follow their fixed rule (one candidate);
//   series hybrid    ω_ICE at every step (each step carries a gene): engine off (0) and
//                    control_points − 1 speeds spread evenly over [idle speed,
//                    max_engine_speed()], both ends included (control_points ≥ 3). The
//                    engine speed is not a state: in the quasi-static model the OOP is read
//                    at dω/dt = 0 and a step does not depend on the previous speed.
// Cost-to-go between grid nodes is interpolated linearly. A SOC beyond the grid is held at the
// grid's edge and charged `infeasible_penalty` per unit of SOC beyond it (the penalty treatment
// of infeasible states). The forward pass re-optimizes each step at the actual SOC against the
// stored cost-to-go, so the path is the kernel's own: evaluate(genes) retraces it exactly.
#include <vector>

#include "hev/powertrains/bas.hpp"
#include "hev/powertrains/parallel.hpp"
#include "hev/powertrains/series.hpp"

namespace hev::optim {

struct DpSettings {
    int soc_points = 1001;              ///< SOC grid nodes over the battery's window, ≥ 2
    int control_points = 101;           ///< control candidates per step, ≥ 2 (series: ≥ 3)
    double infeasible_penalty = 1.0e5;  ///< J per unit SOC beyond the grid
    int threads = 0;                    ///< OpenMP threads over the SOC grid (≤ 0: default)
};

struct DpResult {
    std::vector<double> genes;          ///< the optimal control vector, ready for evaluate()
    std::vector<double> soc;            ///< SOC at each step start of the optimal path (steps + 1)
    double value = 0;                   ///< J_0(SOC_start), DP's optimal objective
    double wall_seconds = 0;
    long long stage_evaluations = 0;
};

/// Needs options.quasi_static and hold_steps = 1; throws InputError otherwise. Instantiated
/// for each topology in dp.cpp, beside its control candidates.
template <class Topology>
DpResult solve_dp(const HybridProblem<Topology>& problem, const DpSettings& settings = {});

/// The cold DP's grid (solve_dp_cold).
struct DpColdSettings {
    int soc_points = 61;                ///< SOC grid nodes over the battery's window, ≥ 2
    int temperature_points = 16;        ///< θ_ICE grid nodes from the ambient to θ_warm, ≥ 2
    int control_points = 11;            ///< control candidates per step, ≥ 2 (series: ≥ 3)
    int passes = 1;                     ///< solves, each taking the slow states from the last path, 1–5
    double infeasible_penalty = 1.0e5;  ///< J per unit SOC beyond the grid
    int threads = 0;                    ///< OpenMP threads over the grid (≤ 0: default)
};

struct DpColdResult {
    std::vector<double> genes;          ///< the control vector of the forward path, ready for evaluate()
    std::vector<double> soc;            ///< SOC at each step start of the path (steps + 1)
    std::vector<double> engine_temperature;  ///< θ_ICE at each step start of the path (steps + 1) [K]
    double value = 0;                   ///< J_0 at the start state: DP's own estimate of the optimum
    double path_objective = 0;          ///< J of the forward path, its stages summed plus the terminal cost
    double kernel_objective = 0;        ///< evaluate(genes).objective: the full kernel's J of the path
    int modes = 0;                      ///< discrete engine states per (SOC, θ) node
    double wall_seconds = 0;
    long long stage_evaluations = 0;
};

/// Dynamic programming in the full model (cold or hot start, options.quasi_static false): the
/// state is (SOC, θ_ICE, the engine's discrete state), θ_ICE on a grid from the ambient to
/// θ_warm; the other states follow a reference path (docs/models.md, "Dynamic programming and
/// the quasi-static model"). Needs hold_steps = 1; throws InputError otherwise.
template <class Topology>
DpColdResult solve_dp_cold(const HybridProblem<Topology>& problem, const DpColdSettings& settings = {});

}  // namespace hev::optim

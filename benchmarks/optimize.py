"""Optimizer quality and speed on NEDC, parallel-ci, fuel target, hot engine, not plug-in.
Prints one JSON object.

    python benchmarks/optimize.py [--population N] [--generations N] [--bo-seconds S]

DP (1001 SOC × 101 controls) gives the optimum of the quasi-static problem; the benchmark
optimizer (GA, seeded with the rule-based strategy) runs on the same problem; `bo_gap_pct` is
its fuel over DP's at (nearly) the same final SOC. `ga_evals_per_s` and `ga_operator_share`
come from the BO run (2 threads on this machine).
"""
from __future__ import annotations

import argparse
import json
import os

import hevcpp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--population", type=int, default=400)
    parser.add_argument("--generations", type=int, default=100000)
    parser.add_argument("--bo-seconds", type=float, default=120.0)
    parser.add_argument("--soc-points", type=int, default=1001)
    parser.add_argument("--control-points", type=int, default=101)
    args = parser.parse_args()

    problem = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, quasi_static=True)
    settings = hevcpp.DpSettings()
    settings.soc_points, settings.control_points = args.soc_points, args.control_points
    dp = hevcpp.solve_dp(problem, settings)
    dp_eval = problem.evaluate(dp.genes)

    ga = hevcpp.benchmark_settings(problem.dimension)
    ga.population, ga.generations, ga.max_seconds = args.population, args.generations, args.bo_seconds
    bo = hevcpp.benchmark_optimize(problem, settings=ga, progress=False)
    rule = problem.evaluate_rule()
    out = {
        "case": "parallel-ci/nedc, fuel, hot, not plug-in, quasi-static",
        "cpus": os.cpu_count(),
        "dp_fuel_g": dp_eval.fuel_kg * 1e3,
        "dp_final_soc": dp_eval.final_soc,
        "dp_value": dp.value,
        "dp_kernel_objective": dp_eval.objective,
        "dp_interpolation_error_pct": 100.0 * (dp.value / dp_eval.objective - 1.0),
        "dp_wall_s": dp.wall_seconds,
        "dp_grid": [args.soc_points, args.control_points],
        "bo_fuel_g": bo.evaluation.fuel_kg * 1e3,
        "bo_final_soc": bo.evaluation.final_soc,
        "bo_objective": bo.objective,
        "bo_gap_pct": 100.0 * (bo.evaluation.fuel_kg / dp_eval.fuel_kg - 1.0),
        "bo_objective_gap_pct": 100.0 * (bo.objective / dp_eval.objective - 1.0),
        "bo_wall_s": bo.ga.wall_seconds,
        "bo_generations": bo.ga.generations,
        "bo_population": args.population,
        "ga_evals_per_s": bo.ga.evaluations / bo.ga.wall_seconds,
        "ga_operator_share": bo.ga.operator_share,
        "rule_fuel_g": rule.fuel_kg * 1e3,
        "rule_gap_pct": 100.0 * (rule.fuel_kg / dp_eval.fuel_kg - 1.0),
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

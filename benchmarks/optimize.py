"""Optimizer quality and speed on NEDC, parallel-ci, fuel target, hot engine, not plug-in.
Prints one JSON object.

    python benchmarks/optimize.py [--population N] [--generations N] [--bo-seconds S] [--bo-seed rule|ecms]
                                  [--no-dp-seed] [--no-refine]

DP (1001 SOC × 101 controls) gives the optimum of the quasi-static problem. The real-time
strategies are calibrated on the same problem (TLM and TLST: the GA over their parameters, then
the SOC shot; ECMS: the shot alone; A-ECMS: its fixed defaults, no calibration) and each
`*_gap_pct` is its fuel over DP's at (nearly) the same final SOC. The benchmark optimizer (the
GA over the whole control vector) is seeded with the rule-based strategy, and with
`--bo-seed ecms` (the default) also with the calibrated ECMS's controls; `--bo-seed rule` gives
it no strategy seed. Its defaults add the quasi-static DP's path on a coarse grid (401 x 41) as a
seed and the balanced coordinate search (`--no-dp-seed`, `--no-refine` leave them out);
`bo_gap_pct` is its fuel over DP's, `bo_objective_gap_pct` its J over DP's, `bo_wall_s` the
whole workflow's time (seeds, refinement, GA). `ga_evals_per_s` and `ga_operator_share` come
from the GA phase.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics

import hevcpp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--population", type=int, default=400)
    parser.add_argument("--generations", type=int, default=100000)
    parser.add_argument("--bo-seconds", type=float, default=120.0)
    parser.add_argument("--bo-seed", choices=("rule", "ecms"), default="ecms")
    parser.add_argument("--soc-points", type=int, default=1001)
    parser.add_argument("--control-points", type=int, default=101)
    parser.add_argument("--no-dp-seed", dest="dp_seed", action="store_false")
    parser.add_argument("--no-refine", dest="refine", action="store_false")
    args = parser.parse_args()

    problem = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, quasi_static=True)
    settings = hevcpp.DpSettings()
    settings.soc_points, settings.control_points = args.soc_points, args.control_points
    dp = hevcpp.solve_dp(problem, settings)
    dp_eval = problem.evaluate(dp.genes)
    dp_fuel = dp_eval.fuel_kg

    def gap(evaluation) -> float:
        return 100.0 * (evaluation.fuel_kg / dp_fuel - 1.0)

    out = {
        "case": "parallel-ci/nedc, fuel, hot, not plug-in, quasi-static",
        "cpus": os.cpu_count(),
        "dp_fuel_g": dp_fuel * 1e3,
        "dp_final_soc": dp_eval.final_soc,
        "dp_value": dp.value,
        "dp_kernel_objective": dp_eval.objective,
        "dp_interpolation_error_pct": 100.0 * (dp.value / dp_eval.objective - 1.0),
        "dp_wall_s": dp.wall_seconds,
        "dp_grid": [args.soc_points, args.control_points],
    }
    calibrated = {}
    for name in hevcpp.STRATEGIES:
        key = name.replace("-", "_")
        if name == "aecms":
            params = hevcpp.strategy_params(problem, name)
            evaluation = hevcpp.run_strategy(problem, params)[2]
        else:
            r = hevcpp.calibrate(problem, name, progress=False)
            params, evaluation = r.params, r.evaluation
            out[f"{key}_calibration_s"] = r.wall_seconds
        calibrated[name] = params
        out[f"{key}_fuel_g"] = evaluation.fuel_kg * 1e3
        out[f"{key}_final_soc"] = evaluation.final_soc
        out[f"{key}_gap_pct"] = gap(evaluation)
    out["tlm_calibration_s"] = out["tlm_tot_calibration_s"]
    out["tlm_run_ms"] = statistics.median(hevcpp._core.time_strategy(problem, calibrated["tlm-tot"], 50)) / 1e6
    out["tlm_candidates"] = calibrated["tlm-tot"].candidates

    ga = hevcpp.benchmark_settings(problem.dimension)
    ga.population, ga.generations, ga.max_seconds = args.population, args.generations, args.bo_seconds
    seeds = hevcpp.strategy_genes(problem, calibrated["ecms"]) if args.bo_seed == "ecms" else None
    bo = hevcpp.benchmark_optimize(problem, settings=ga, seeds=seeds, seed_with_dp=args.dp_seed, refine=args.refine,
                                   progress=False)
    rule = problem.evaluate_rule()
    out.update({
        "bo_seeds": {x.origin: {"objective": x.objective, "refined": x.refined} for x in bo.run.seeds},
        "bo_fuel_g": bo.evaluation.fuel_kg * 1e3,
        "bo_final_soc": bo.evaluation.final_soc,
        "bo_objective": bo.objective,
        "bo_gap_pct": gap(bo.evaluation),
        "bo_objective_gap_pct": 100.0 * (bo.objective / dp_eval.objective - 1.0),
        "bo_wall_s": bo.run.wall_seconds,
        "bo_ga_wall_s": bo.ga.wall_seconds,
        "bo_ga_best_objective": bo.run.ga_best_objective,
        "bo_generations": bo.ga.generations,
        "bo_population": args.population,
        "ga_evals_per_s": bo.ga.evaluations / bo.ga.wall_seconds if bo.ga.wall_seconds > 0 else None,
        "ga_operator_share": bo.ga.operator_share,
        "rule_fuel_g": rule.fuel_kg * 1e3,
        "rule_gap_pct": gap(rule),
    })
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

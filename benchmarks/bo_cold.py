"""The benchmark optimizer in the full (cold, thermal) model against the calibrated real-time
strategies and the cold DP: the thesis' Tab. 5.1 cases on NEDC from a cold start. Prints one
JSON object.

    python benchmarks/bo_cold.py [--cases parallel-ci:fuel,series-ci:nox,...] [--population N]
                                 [--generations N] [--bo-seconds S] [--fine-grid SxTxC]
                                 [--series-fine-grid SxTxC] [--no-dp]

Cases are VEHICLE:TARGET (fuel: J = fuel [g]; nox: J = NOx [g]); the default is all twelve: the
eight hybrids on the fuel target and the four CI hybrids on the NOx target. Per case:
`bo_j` is the benchmark optimizer with its defaults (rule and DP seeds, the balanced coordinate
search, the GA), `bo_wall_s` its wall time; `strategies` the calibrated TLM TOT, TLM REC, TLST and
ECMS (hevcpp.calibrate's defaults) and `best_strategy_j` the least of them; `dp_kernel_j` the full
kernel's J of the cold DP's own path on the fine grid and `dp_value` that DP's own J_0;
`bo_gap_to_dp_pct` = bo_j over dp_kernel_j, `bo_gap_to_dp_value_pct` over dp_value, and
`bo_gap_to_best_strategy_pct` over best_strategy_j (negative: the BO is better).
"""
from __future__ import annotations

import argparse
import json
import os
import time

import hevcpp
from hevcpp import _core

CASES = ("parallel-ci:fuel,series-ci:fuel,parallel-si:fuel,series-si:fuel,"
         "parallel-ci-plugin:fuel,series-ci-plugin:fuel,parallel-si-plugin:fuel,series-si-plugin:fuel,"
         "parallel-ci:nox,series-ci:nox,parallel-ci-plugin:nox,series-ci-plugin:nox")
STRATEGIES = ("tlm-tot", "tlm-rec", "tlst", "ecms")


def grid(text: str) -> tuple[int, int, int]:
    s, t, c = (int(x) for x in text.split("x"))
    return s, t, c


def case_problem(vehicle: str, target: str, cycle: str):
    objective = _core.Objective()
    if target == "nox":
        objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    make = hevcpp.series_problem if vehicle.startswith("series") else hevcpp.parallel_problem
    return make(vehicle, cycle, objective=objective)  # cold start, full model


def pct(a: float, b: float) -> float | None:
    return 100.0 * (a / b - 1.0) if b > 0 else None


def one(vehicle: str, target: str, a) -> dict:
    problem = case_problem(vehicle, target, a.cycle)
    out: dict = {}
    strategies = {}
    for name in STRATEGIES:
        t0 = time.perf_counter()
        r = hevcpp.calibrate(problem, name, progress=False)
        strategies[name] = {"j": r.evaluation.objective, "final_soc": r.evaluation.final_soc,
                            "wall_s": time.perf_counter() - t0}
    best_name = min(strategies, key=lambda k: strategies[k]["j"])
    out["strategies"] = strategies
    out["best_strategy"], out["best_strategy_j"] = best_name, strategies[best_name]["j"]

    s = hevcpp.benchmark_settings(problem.dimension)
    s.population, s.generations, s.seed = a.population, a.generations, 0
    if a.bo_seconds:
        s.max_seconds = a.bo_seconds
    t0 = time.perf_counter()
    bo = hevcpp.benchmark_optimize(problem, settings=s, progress=False)
    out.update(bo_j=bo.objective, bo_wall_s=time.perf_counter() - t0, bo_final_soc=bo.evaluation.final_soc,
               bo_fuel_g=bo.evaluation.fuel_kg * 1e3, bo_nox_mg=bo.evaluation.nox_kg * 1e6,
               bo_ga_best_j=bo.run.ga_best_objective, bo_seed_s=bo.run.seed_seconds,
               bo_seeds={x.origin: {"j": x.objective, "refined_j": x.refined, "s": x.seconds} for x in bo.run.seeds},
               bo_kernel_runs=bo.ga.evaluations + bo.run.refine_evaluations)
    out["bo_gap_to_best_strategy_pct"] = pct(bo.objective, out["best_strategy_j"])
    out["bo_beats_every_strategy"] = all(bo.objective < v["j"] or (bo.objective == 0 and v["j"] == 0)
                                         for v in strategies.values())
    if a.dp:
        fine = a.series_fine_grid if vehicle.startswith("series") else a.fine_grid
        ds = _core.DpColdSettings()
        ds.soc_points, ds.temperature_points, ds.control_points = fine
        t0 = time.perf_counter()
        dp = _core.solve_dp_cold(problem, ds)
        out.update(dp_grid="x".join(map(str, fine)), dp_wall_s=time.perf_counter() - t0,
                   dp_kernel_j=dp.kernel_objective, dp_value=dp.value,
                   bo_gap_to_dp_pct=pct(bo.objective, dp.kernel_objective),
                   bo_gap_to_dp_value_pct=pct(bo.objective, dp.value))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cases", default=CASES)
    parser.add_argument("--cycle", default="nedc")
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--generations", type=int, default=50)
    parser.add_argument("--bo-seconds", type=float, default=0.0, help="the GA phase's wall limit (0: none)")
    parser.add_argument("--fine-grid", type=grid, default=grid("801x9x21"))
    parser.add_argument("--series-fine-grid", type=grid, default=grid("401x9x7"))
    parser.add_argument("--no-dp", dest="dp", action="store_false")
    a = parser.parse_args()
    result: dict = {"cycle": a.cycle, "start": "cold", "cpus": os.cpu_count(),
                    "load_average_at_start": os.getloadavg()[0], "cases": {}}
    for case in a.cases.split(","):
        vehicle, target = case.split(":")
        result["cases"][case] = one(vehicle, target, a)
        print(json.dumps({case: result["cases"][case]}), flush=True, file=__import__("sys").stderr)
    rows = result["cases"].values()
    result["bo_beats_every_strategy_in"] = sum(r["bo_beats_every_strategy"] for r in rows)
    result["bo_max_wall_s"] = max(r["bo_wall_s"] for r in rows)
    gaps = [r["bo_gap_to_dp_pct"] for r in rows if r.get("bo_gap_to_dp_pct") is not None]
    if gaps:
        result["bo_max_gap_to_dp_pct"] = max(gaps)
    result["load_average_at_end"] = os.getloadavg()[0]
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

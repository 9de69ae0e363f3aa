"""The cold DP (SOC × θ_ICE × the engine's discrete state, full model) on NEDC from a cold start,
for parallel-ci and series-ci. Prints one JSON object.

    python benchmarks/dp_cold.py [--vehicles parallel-ci,series-ci] [--cycle nedc]
                                 [--grid SxTxC] [--fine-grid SxTxC] [--series-grid ...] [--series-fine-grid ...]

Per vehicle: `value` is DP's own J_0 at the start state, `kernel_j` the full kernel's J of the
DP's forward path (evaluate(genes)), `gap_pct` = value over kernel_j (the model and interpolation
error of the backward pass); `fine_kernel_j` the same on the finer grid and `grid_error_pct` =
kernel_j over fine_kernel_j (how much the coarse grid's path loses); `qs_dp_kernel_j` the
quasi-static DP's path (SOC grid and controls as the fine grid) evaluated in the same cold model,
and `warmup_gain_pct` what knowing the warm-up is worth over it; `rule_j` the default rule.
Grids are SOC points × temperature points × control points.
"""
from __future__ import annotations

import argparse
import json
import time

import hevcpp
from hevcpp import _core


def grid(text: str) -> tuple[int, int, int]:
    s, t, c = (int(x) for x in text.split("x"))
    return s, t, c


def cold_settings(g: tuple[int, int, int]) -> _core.DpColdSettings:
    s = _core.DpColdSettings()
    s.soc_points, s.temperature_points, s.control_points = g
    return s


def one(vehicle: str, cycle: str, coarse: tuple[int, int, int], fine: tuple[int, int, int]) -> dict:
    make = hevcpp.parallel_problem if vehicle.startswith("parallel") else hevcpp.series_problem
    problem = make(vehicle, cycle)  # cold start, full model
    out: dict = {"grid": "x".join(map(str, coarse)), "fine_grid": "x".join(map(str, fine))}
    t0 = time.perf_counter()
    r = _core.solve_dp_cold(problem, cold_settings(coarse))
    out["wall_s"] = time.perf_counter() - t0
    ev = problem.evaluate(r.genes)
    out.update(value=r.value, kernel_j=ev.objective, gap_pct=100.0 * (r.value / ev.objective - 1.0),
               fuel_g=ev.fuel_kg * 1e3, nox_mg=ev.nox_kg * 1e6, final_soc=ev.final_soc,
               final_engine_temperature_k=float(r.engine_temperature[-1]))
    t0 = time.perf_counter()
    rf = _core.solve_dp_cold(problem, cold_settings(fine))
    out["fine_wall_s"] = time.perf_counter() - t0
    out.update(fine_value=rf.value, fine_kernel_j=rf.kernel_objective,
               fine_gap_pct=100.0 * (rf.value / rf.kernel_objective - 1.0),
               grid_error_pct=100.0 * (ev.objective / rf.kernel_objective - 1.0))
    qs = make(vehicle, cycle, quasi_static=True)
    ds = _core.DpSettings()
    ds.soc_points, ds.control_points = fine[0], fine[2]
    q = _core.solve_dp(qs, ds)
    qj = problem.evaluate(q.genes).objective
    best = min(ev.objective, rf.kernel_objective)
    out.update(qs_dp_value=q.value, qs_dp_kernel_j=qj, warmup_gain_pct=100.0 * (1.0 - best / qj),
               rule_j=problem.evaluate_rule().objective)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--vehicles", default="parallel-ci,series-ci")
    parser.add_argument("--cycle", default="nedc")
    parser.add_argument("--grid", type=grid, default=grid("401x9x11"))
    parser.add_argument("--fine-grid", type=grid, default=grid("801x17x11"))
    parser.add_argument("--series-grid", type=grid, default=grid("201x9x7"))
    parser.add_argument("--series-fine-grid", type=grid, default=grid("401x13x7"))
    a = parser.parse_args()
    result = {"cycle": a.cycle, "start": "cold"}
    for v in a.vehicles.split(","):
        series = v.startswith("series")
        result[v] = one(v, a.cycle, a.series_grid if series else a.grid, a.series_fine_grid if series else a.fine_grid)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()

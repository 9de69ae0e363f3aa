"""Studies users rerun: tables computed from many simulations, written as CSV and Markdown."""
from __future__ import annotations

import csv
import time
from pathlib import Path

from . import _core
from .simulation import load_cycle, load_vehicle, parallel_problem, series_problem

VARIANT_LABELS = {
    _core.OopVariant.engine_hot_stationary: "1. engine only, hot, stationary: OOP(ω)",
    _core.OopVariant.engine_stationary: "2. engine only, stationary: OOP(ω, θ)",
    _core.OopVariant.system_hot_stationary: "3. engine+generator, hot, stationary: OOP(ω)",
    _core.OopVariant.system_stationary: "4. engine+generator, stationary: OOP(ω, θ)",
    _core.OopVariant.system_transient: "5. engine+generator, transient: OOP(ω, dω/dt, θ)",
}


def oop_variant_study(vehicle: str = "series-ci", cycle: str = "nedc", *, hot_start: bool = False,
                      out: str | Path | None = None) -> list[dict]:
    """Thesis Tab. 4.2: fuel of a series hybrid with each of the five OOP map variants.

    Every variant drives the same default rule-based strategy; fuel is relative to variant 5
    (the full system, transient, warm-up map). With ``out``, writes ``out``.csv and ``out``.md.
    """
    car = load_vehicle(vehicle)
    if not isinstance(car, _core.SeriesCar):
        raise ValueError(f"{vehicle}: architecture: the OOP study needs a series hybrid")
    cyc = load_cycle(cycle)
    options = _core.HybridOptions()
    options.sim = _core.SimOptions(hot_start=hot_start)
    rows = []
    for variant, label in VARIANT_LABELS.items():
        cube = _core.OopCube.generate(car.engine, car.generator,
                                      _core.oop_variant(variant, car.oop_options(_core.OopTarget.fuel)))
        ev = _core.SeriesProblem(car, cyc, options, cube).evaluate_rule()
        rows.append({"variant": label, "fuel_g": ev.fuel_kg * 1e3, "final_soc": ev.final_soc})
    reference = rows[-1]["fuel_g"]
    for r in rows:
        r["fuel_pct_vs_5"] = 100.0 * (r["fuel_g"] / reference - 1.0)
    if out is not None:
        _write_table(rows, Path(out), [("variant", "OOP map", ""), ("fuel_g", "fuel [g]", ".1f"),
                                       ("fuel_pct_vs_5", "vs 5 [%]", "+.2f"), ("final_soc", "final SOC", ".3f")])
    return rows


COMPARISON_VEHICLES = ("parallel-ci", "parallel-si", "series-ci", "series-si")
COMPARISON_CYCLES = ("nedc", "artemis-urban", "artemis-road", "artemis-motorway-130")


def _write_table(rows: list[dict], out: Path, columns: list[tuple[str, str, str]]) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.with_suffix(".csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| " + " | ".join(h for _, h, _ in columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        lines.append("| " + " | ".join(format(r[k], f) if isinstance(r[k], float) else str(r[k])
                                       for k, _, f in columns) + " |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")


def strategy_comparison(out: str | Path | None = None, *, vehicles=COMPARISON_VEHICLES, cycles=COMPARISON_CYCLES,
                        bo_seconds: float = 60.0, bo_population: int = 400, dp_soc_points: int = 1001,
                        dp_control_points: int = 101, calibration_generations: int = 60,
                        progress: bool = True) -> list[dict]:
    """Thesis Tab. 5.2 with DP and ECMS added: for each vehicle on each cycle (fuel target; on
    NEDC also the NOx target for the CI cars), fuel, NOx, final SOC and the gap to the DP optimum
    in the target quantity, for BO, TLM TOT, TLM REC, TLST, ECMS and A-ECMS.

    Every method solves the same problem, DP's quasi-static hot model, not plug-in. TLM and
    TLST are calibrated with the GA (then the SOC shot), ECMS by the shot, A-ECMS runs its fixed
    defaults; BO is the GA over the whole control vector for ``bo_seconds``, seeded with the rule
    and the calibrated ECMS. With ``out``, writes ``out``.csv and ``out``.md.
    """
    from .optimize import benchmark_optimize, benchmark_settings
    from .strategies import STRATEGIES, calibrate, run_strategy, strategy_genes, strategy_params

    cases = [(v, c, "fuel") for v in vehicles for c in cycles]
    cases += [(v, "nedc", "nox") for v in vehicles if v.endswith("-ci") and "nedc" in cycles]
    rows = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(cases), desc="Tab. 5.2", unit="case")
    for vehicle, cycle, target in cases:
        objective = _core.Objective()
        if target == "nox":
            objective.fuel_weight, objective.nox_weight = 0.0, 1.0
        make = series_problem if isinstance(load_vehicle(vehicle), _core.SeriesCar) else parallel_problem
        problem = make(vehicle, cycle, hot_start=True, quasi_static=True, objective=objective)
        quantity = "nox_kg" if target == "nox" else "fuel_kg"
        dps = _core.DpSettings()
        dps.soc_points, dps.control_points = dp_soc_points, dp_control_points
        t0 = time.perf_counter()
        dp = _core.solve_dp(problem, dps)
        optimum = problem.evaluate(dp.genes)

        def row(method, evaluation, seconds):
            return {"vehicle": vehicle, "cycle": cycle, "target": target, "method": method,
                    "fuel_g": evaluation.fuel_kg * 1e3, "nox_mg": evaluation.nox_kg * 1e6,
                    "final_soc": evaluation.final_soc,
                    "gap_pct": 100.0 * (getattr(evaluation, quantity) / getattr(optimum, quantity) - 1.0),
                    "wall_s": seconds}

        rows.append(row("DP", optimum, time.perf_counter() - t0))
        ecms = None
        for name in STRATEGIES:
            t0 = time.perf_counter()
            if name == "aecms":
                evaluation = run_strategy(problem, strategy_params(problem, name))[2]
            else:
                r = calibrate(problem, name, generations=calibration_generations, progress=False)
                evaluation = r.evaluation
                ecms = r.params if name == "ecms" else ecms
            rows.append(row(name.upper().replace("-", " "), evaluation, time.perf_counter() - t0))
        s = benchmark_settings(problem.dimension)
        s.population, s.generations, s.max_seconds = bo_population, 10**9, bo_seconds
        bo = benchmark_optimize(problem, settings=s, seeds=strategy_genes(problem, ecms), progress=False)
        rows.insert(len(rows) - len(STRATEGIES), row("BO", bo.evaluation, bo.ga.wall_seconds))
        if bar is not None:
            bar.update()
    if bar is not None:
        bar.close()
    if out is not None:
        _write_table(rows, Path(out), [("vehicle", "vehicle", ""), ("cycle", "cycle", ""), ("target", "target", ""),
                                       ("method", "method", ""), ("fuel_g", "fuel [g]", ".1f"),
                                       ("nox_mg", "NOx [mg]", ".0f"), ("final_soc", "final SOC", ".4f"),
                                       ("gap_pct", "gap to DP [%]", "+.2f"), ("wall_s", "time [s]", ".1f")])
    return rows


def recalibration_study(vehicle: str = "parallel-ci", cycle: str = "nedc", *, strategies=("tlm-tot", "tlst", "ecms"),
                        seeds=(1, 2, 3, 4, 5), hot_start: bool = True, out: str | Path | None = None) -> list[dict]:
    """SPEC §6.5: each strategy calibrated on the reference ``cycle``, then driven over achieved
    cycles (:func:`hevcpp.achieved_cycle`, one per seed) with and without the on-road
    recalibration of its SOC-steering coefficient every 10 s. With ``out``, writes ``out``.csv
    and ``out``.md."""
    from .strategies import calibrate, recalibrate_on_road

    reference = parallel_problem(vehicle, cycle, hot_start=hot_start)
    rows = []
    for name in strategies:
        params = calibrate(reference, name, progress=False).params
        for seed in seeds:
            achieved = _core.ParallelProblem(reference.car, _core.achieved_cycle(reference.cycle, seed=seed),
                                             reference.options)
            r = recalibrate_on_road(reference, achieved, params)
            w, wo = r.with_recalibration, r.without_recalibration
            rows.append({"strategy": name, "seed": seed, "fuel_g_without": wo.fuel_kg * 1e3,
                         "soc_without": wo.final_soc, "fuel_g_with": w.fuel_kg * 1e3, "soc_with": w.final_soc,
                         "searches": len(r.time_s), "wall_s": r.wall_seconds})
    if out is not None:
        _write_table(rows, Path(out), [("strategy", "strategy", ""), ("seed", "seed", ""),
                                       ("fuel_g_without", "fuel without [g]", ".1f"),
                                       ("soc_without", "SOC without", ".4f"), ("fuel_g_with", "fuel with [g]", ".1f"),
                                       ("soc_with", "SOC with", ".4f"), ("wall_s", "time [s]", ".2f")])
    return rows

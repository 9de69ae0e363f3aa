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

# Thesis Tab. 4.2: series CI, not plug-in, NEDC, CO2 reduction [%] against the conventional car
# without Stop&Start (139.7 g/km), by the OOP cube the benchmark optimizer drove.
THESIS_TAB42_PCT = {
    _core.OopVariant.engine_hot_stationary: -7.7,
    _core.OopVariant.engine_stationary: -10.5,
    _core.OopVariant.system_hot_stationary: -9.4,
    _core.OopVariant.system_stationary: -13.8,
    _core.OopVariant.system_transient: -14.4,
}

# A row is charge-balanced when its final SOC lies this close to the problem's SOC target.
CHARGE_BALANCE_TOLERANCE = 1e-3


def oop_variant_study(vehicle: str = "series-ci", cycle: str = "nedc", *, baseline: str = "conventional-ci",
                      hot_start: bool = False, seconds: float = 20.0, population: int = 200, seed: int = 0,
                      max_evaluations: int | None = None, out: str | Path | None = None) -> list[dict]:
    """Thesis Tab. 4.2: a series hybrid's well-to-wheel CO2 with each of the five OOP cube variants,
    against ``baseline`` (the conventional car without Stop&Start) over ``cycle``.

    As in the thesis, the cube is the series problem's map from the controlled engine speed (with
    dω/dt and θ_ICE) to the engine–generator operating point, and each variant is optimized in the
    full model (cold start unless ``hot_start``) by the benchmark optimizer: the problem whose cube
    is the variant, seeded with the cold and the quasi-static DP's paths and refined to the SOC
    target (:func:`hevcpp.benchmark_optimize`), the GA given ``seconds`` (``population``, ``seed``;
    ``max_evaluations`` stops it at a clock-free point). The same optimizer drives every variant, so
    the differences are the cubes'. Each row gives CO2 [g/km], its reduction against the baseline
    and the thesis' value beside it, the final SOC and whether it is within
    ``CHARGE_BALANCE_TOLERANCE`` of the target. With ``out``, writes ``out``.csv and ``out``.md.
    """
    from .optimize import benchmark_optimize
    from .simulation import simulate

    car = load_vehicle(vehicle)
    if not isinstance(car, _core.SeriesCar):
        raise _core.InputError(f"{vehicle}: architecture: the OOP-cube study needs a series hybrid "
                               f"(got {type(car).__name__})")
    cyc = load_cycle(cycle)
    co2_base = simulate(baseline, cyc, hot_start=hot_start, history=False).totals.co2_wtw_g_per_km
    rows = []
    for variant, label in VARIANT_LABELS.items():
        cube = _core.OopCube.generate(car.engine, car.generator,
                                      _core.oop_variant(variant, car.oop_options(_core.OopTarget.fuel)))
        problem = series_problem(car, cyc, hot_start=hot_start, oop=cube)
        t0 = time.perf_counter()
        bo = benchmark_optimize(problem, population=population, seed=seed, max_seconds=seconds,
                                max_evaluations=max_evaluations, progress=False)
        rows.append(_oop_row(label, bo, co2_base, problem.soc_target, THESIS_TAB42_PCT[variant],
                             time.perf_counter() - t0))
    if out is not None:
        start = "hot" if hot_start else "cold"
        note = (f"Thesis Tab. 4.2: {vehicle}, {cyc.name}, {start} start, fuel target; CO2 well-to-wheel, reductions "
                f"against {baseline} ({co2_base:.1f} g/km; thesis 139.7). Each OOP cube variant drives the series "
                f"problem optimized by the benchmark optimizer (cold and quasi-static DP seeds, SOC-balanced "
                f"refinement, GA {seconds:g} s, population {population}, seed {seed}); charge-balanced: final SOC "
                f"within {CHARGE_BALANCE_TOLERANCE:g} of the target {problem.soc_target:g}.")
        _write_table(rows, Path(out), [("variant", "OOP cube", ""), ("co2_g_per_km", "CO2 [g/km]", ".1f"),
                                       ("reduction_pct", "reduction [%]", "+.2f"),
                                       ("thesis_pct", "thesis [%]", "+.1f"), ("diff_pts", "diff [pts]", "+.2f"),
                                       ("fuel_g", "fuel [g]", ".1f"), ("final_soc", "final SOC", ".4f"),
                                       ("charge_balanced", "charge-balanced", ""), ("note", "note", "")])
        note += " " + _oop_floors(rows)
        md = Path(out).with_suffix(".md")
        md.write_text(md.read_text() + "\n" + note + "\n\nRegenerate: `hevsim table oop --out docs/tab42` "
                      "(options --seconds, --population, --seed, --hot-start, --vehicle, --cycle).\n")
    return rows


def _oop_row(label: str, bo, co2_base: float, soc_target: float, thesis_pct: float, seconds: float) -> dict:
    """One Tab. 4.2 row from the benchmark optimizer's result on a variant's problem."""
    totals = bo.result.totals
    reduction = 100.0 * (totals.co2_wtw_g_per_km / co2_base - 1.0)
    balanced = abs(bo.evaluation.final_soc - soc_target) <= CHARGE_BALANCE_TOLERANCE
    return {"variant": label, "co2_g_per_km": totals.co2_wtw_g_per_km, "reduction_pct": reduction,
            "thesis_pct": thesis_pct, "diff_pts": reduction - thesis_pct, "fuel_g": bo.evaluation.fuel_kg * 1e3,
            "final_soc": bo.evaluation.final_soc,
            "charge_balanced": "yes" if balanced else f"no (target {soc_target:g})",
            "not_supplied_share": bo.evaluation.not_supplied_share, "note": _oop_note(bo.evaluation),
            "wall_s": seconds}


def _oop_note(evaluation) -> str:
    """Says when the data could not drive the case: demand the powertrain left unsupplied."""
    share = evaluation.not_supplied_share
    return f"energy not supplied {100.0 * share:.3g} %" if share > 0 else ""


def _oop_floors(rows: list[dict]) -> str:
    """What the table reaches of the thesis' shape: the variants ranked by their reduction as the
    thesis ranks them, and the spread between the best and the worst variant."""
    def ranking(key):
        return [r["variant"].split(".")[0] for r in sorted(rows, key=lambda r: -r[key])]

    ours, thesis = ranking("reduction_pct"), ranking("thesis_pct")
    spread = max(r["reduction_pct"] for r in rows) - min(r["reduction_pct"] for r in rows)
    thesis_spread = max(r["thesis_pct"] for r in rows) - min(r["thesis_pct"] for r in rows)
    same = "the thesis' order" if ours == thesis else f"not the thesis' order ({' < '.join(thesis)})"
    return (f"Variants from the smallest to the largest reduction: {' < '.join(ours)}, {same}; spread "
            f"{spread:.2f} points (thesis {thesis_spread:.1f}).")


def oop_table_main(argv: list[str] | None = None) -> int:
    """``hevsim table oop``: thesis Tab. 4.2 (:func:`oop_variant_study`) printed as Markdown, and
    written as CSV and Markdown with ``--out``."""
    import argparse

    p = argparse.ArgumentParser(prog="hevsim table oop",
                                description="Thesis Tab. 4.2: series-ci's CO2 by OOP-cube variant, each optimized "
                                            "by the benchmark optimizer, NEDC cold, against conventional-ci.")
    p.add_argument("--out", default=None, help="writes OUT.csv and OUT.md (e.g. docs/tab42)")
    p.add_argument("--vehicle", default="series-ci", help="a series hybrid (default series-ci)")
    p.add_argument("--cycle", default="nedc", help="cycle (default nedc)")
    p.add_argument("--hot-start", action="store_true", help="start warm (default: cold, as the thesis)")
    p.add_argument("--seconds", type=float, default=20.0, help="GA time per variant after the seeds (default 20)")
    p.add_argument("--population", type=int, default=200, help="GA population (default 200)")
    p.add_argument("--seed", type=int, default=0, help="GA seed (default 0)")
    args = p.parse_args(argv)
    rows = oop_variant_study(args.vehicle, args.cycle, hot_start=args.hot_start, seconds=args.seconds,
                             population=args.population, seed=args.seed, out=args.out)
    _print_rows(args.out, rows, lambda r: f"{r['variant']:52s} CO2 {r['co2_g_per_km']:6.1f} g/km  "
                f"{r['reduction_pct']:+6.2f} % (thesis {r['thesis_pct']:+.1f} %)  SOC {r['final_soc']:.4f}")
    return 0


def _print_rows(out, rows: list[dict], line) -> None:
    """A table command's output: the Markdown it wrote to ``out``, else one ``line(row)`` per row."""
    if out is not None:
        print(Path(out).with_suffix(".md").read_text(), end="")
    else:
        for r in rows:
            print(line(r))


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


# ---- BAS combustion noise (thesis §4.3.3, Tab. 4.3, Fig. 4.45) --------------------------------

NOISE_CASES = ((3.0, 50.0), (1.0, 50.0), (3.0, 70.0))  # (a, v_limit [km/h]) of Eq. 4.11, Tab. 4.3's rows
FIRST_ECE_S = 195.0  # the NEDC's first urban cycle (ECE-15) ends at 195 s: Fig. 4.45's window
# Thesis Tab. 4.3 (NEDC): fuel and NOx reduction [%] against the conventional car without
# Stop&Start, and the first ECE's ΔCN peak that remains [dB] (shared/THESIS_TABLES.md).
THESIS_TAB43 = {
    "a=3, v_limit=50": (5.17, 14.48, 4.2),
    "a=1, v_limit=50": (4.93, 16.4, 4.7),
    "a=3, v_limit=70": (5.07, 17.37, 4.2),
    "Stop&Start": (2.77, 2.31, 7.6),
    "baseline": (None, None, 7.6),
}
# c6 values of the Fig. 4.46 sweep (0 first: the fuel and NOx calibration itself).
NOISE_C6_GRID = (0.0, *(10.0 ** (k / 8.0) for k in range(-8, 29)))
# The noise stage's scan for the target (8 per decade, 0.1 to 3162 with b = 1 kW: from a term too
# weak to move a choice to one whose threshold c6/b lies above the baseline's loudest step), then
# bisection between the last value that misses the target and the first that meets it. The peak
# falls with c6 in steps of the candidates' grid and rises again as the threshold lifts (docs/models.md):
# a coarser scan steps over the narrow c6 ranges where it dips below the target.
NOISE_C6_SCAN = NOISE_C6_GRID[1:]
NOISE_C6_BISECTIONS = 6  # the bracket's ratio 10^(1/8) shrinks to 10^(1/512), about 0.5 %


def first_ece_noise_peak(history, window_s: float = FIRST_ECE_S, max_gear: int | None = None) -> float:
    """The highest ΔCN [dB] of a run's history within its first ``window_s`` seconds (NEDC: the
    first ECE, Fig. 4.45's window); with ``max_gear``, only over the steps driven in gears 1 to
    ``max_gear`` (the thesis optimizes the peaks at low speed, "1st and 2nd gear"). 0 when no
    step qualifies (ΔCN is 0 where the engine does not fire)."""
    import numpy as np

    t = np.asarray(history.time_s)
    dcn = np.asarray(history.combustion_noise_delta_db)
    keep = t < window_s
    if max_gear is not None:
        gear = np.asarray(history.gear)
        keep &= (gear >= 1) & (gear <= max_gear)
    return float(dcn[keep].max()) if keep.any() else 0.0


def local_noise_dose(history, a: float, v_limit_kmh: float, target_db: float, dt: float = 1.0) -> float:
    """The cycle integral of the TLM noise term's shape (Eq. 4.10–4.11 without b and c6) [s]:
    Σ (1 − v/v_limit)^a · 10^(0.1·(ΔCN − ΔCN_target))·dt over the steps where the engine fires
    below v_limit. It is the noise as the thesis prices it, locally: loud steps at low speed."""
    import numpy as np

    v = np.asarray(history.speed_m_s) * 3.6
    fires = np.asarray(history.fuel_rate_kg_s) > 0
    dcn = np.asarray(history.combustion_noise_delta_db)
    low = fires & (v < v_limit_kmh)
    weight = (1.0 - v[low] / v_limit_kmh) ** a
    return float(np.sum(weight * 10.0 ** (0.1 * (dcn[low] - target_db))) * dt)


def _copy_params(calibration, params):
    """A copy of ``params`` (StrategyParams does not pickle): the calibration's base with its free values."""
    return calibration.params(calibration.vector(params))


def _fuel_nox_calibration(problem, population: int, generations: int, seed: int):
    """TLM TOT on the BAS problem, its free parameters (c1, c4, c2 cold, the SOC knots) plus c5
    and Q_NOx, by the GA under the problem's fuel + NOx objective, then the SOC shot. The GA
    starts from both single-target defaults (fuel: c5 = 0; NOx: c5 = 1 and Q_NOx the engine's
    best P/ṁ_NOx, about 17 times the fuel default), and Q_NOx ranges over both."""
    import numpy as np

    from .simulation import hybrid_problem

    base = _core.StrategyParams.defaults(_core.StrategyKind.tlm_tot, problem)
    nox_only = _core.Objective()
    nox_only.fuel_weight, nox_only.nox_weight = 0.0, 1.0
    nox_base = _core.StrategyParams.defaults(_core.StrategyKind.tlm_tot,
                                             hybrid_problem(problem.car, problem.cycle, objective=nox_only))
    default = _core.Calibration(problem, base)
    free = [(n, float(lo), float(hi)) for n, lo, hi in zip(default.names, *default.bounds()) if n != "c6"]
    free = [("c1", 0.0, hi) if n == "c1" else (n, lo, hi) for n, lo, hi in free]  # NOx: the fuel loss may vanish
    free += [("c5", 0.0, 5.0), ("q_nox", 0.3 * base["q_nox"], 1.5 * nox_base["q_nox"])]
    calibration = _core.Calibration(problem, base, free)
    s = _core.GaSettings()
    s.population, s.generations, s.seed, s.stall_generations = population, generations, seed, 0
    s.mutation_rate, s.mutation_scale_start = min(1.0, 2.0 / calibration.dimension), 0.2  # as hevcpp.calibrate
    starts = np.array([calibration.vector(base), calibration.vector(nox_base)])
    ga = _core.run_ga(calibration, s, seeds=starts)
    return calibration, _core.steer_soc(problem, calibration.params(ga.best), calibration).params


def _noise_run(problem, calibration, fuel_nox, a, v_limit, cn_target_db, cn_b_w, c6):
    """The fuel + NOx calibration ``fuel_nox`` with the noise term (c6, a, v_limit, target, b),
    re-shot for the final SOC, and its run: (c6, params, History, Evaluation)."""
    params = _copy_params(calibration, fuel_nox)
    for name, value in (("c6", c6), ("cn_a", a), ("cn_v_limit_kmh", v_limit), ("cn_target_db", cn_target_db),
                        ("cn_b_w", cn_b_w)):
        params[name] = value
    params = _core.steer_soc(problem, params, calibration).params
    _, history, evaluation = _core.simulate_strategy(problem, params)
    return c6, params, history, evaluation


def _noise_runs(problem, calibration, fuel_nox, a, v_limit, cn_target_db, cn_b_w, c6_grid):
    """:func:`_noise_run` for each c6 of ``c6_grid``."""
    for c6 in c6_grid:
        yield _noise_run(problem, calibration, fuel_nox, a, v_limit, cn_target_db, cn_b_w, c6)


def calibrate_noise_weight(run, target_db: float, scan=NOISE_C6_SCAN, bisections: int = NOISE_C6_BISECTIONS):
    """The smallest noise weight c6 whose run's ΔCN peak (``run(c6)`` returns (peak [dB], result))
    is at or below ``target_db``: c6 = 0 when the run without the term already is; else the first
    of ``scan`` (increasing) that meets the target, then ``bisections`` geometric bisections
    between it and the value before it (the lower end of the scan, or 0 when ``scan[0]`` meets it,
    bisected from ``scan[0]/10``). The least c6 is the least fuel and NOx given up, since the
    term only moves choices away from what the fuel + NOx calibration prefers.

    Returns a dict: ``c6``, ``peak_db``, ``result`` (of the chosen run), ``reached`` (False: no
    value met the target, and the run of the lowest peak is kept, the smaller c6 on a tie),
    ``monotone`` (the peak does not rise with c6 over the scan up to the chosen bracket, so that
    the bisection finds the least c6) and ``tried``: every (c6, peak) run, in order."""
    tried = []

    def probe(c6):
        peak, result = run(c6)
        tried.append((c6, peak))
        return peak, result

    peak0, result0 = probe(0.0)
    if peak0 <= target_db:
        return {"c6": 0.0, "peak_db": peak0, "result": result0, "reached": True, "monotone": True, "tried": tried}
    below, hit = 0.0, None
    for c6 in scan:
        peak, result = probe(c6)
        if peak <= target_db:
            hit = (c6, peak, result)
            break
        below = c6
    scanned = [p for _, p in tried]
    monotone = all(later <= earlier + 1e-9 for earlier, later in zip(scanned, scanned[1:]))
    if hit is None:  # not reachable: the quietest run seen
        c6, peak = min(tried, key=lambda cp: (cp[1], cp[0]))
        _, result = run(c6)
        return {"c6": c6, "peak_db": peak, "result": result, "reached": False, "monotone": monotone, "tried": tried}
    lo = below if below > 0 else hit[0] / 10.0
    for _ in range(bisections):
        mid = (lo * hit[0]) ** 0.5
        peak, result = probe(mid)
        if peak <= target_db:
            hit = (mid, peak, result)
        else:
            lo = mid
    c6, peak, result = hit
    return {"c6": c6, "peak_db": peak, "result": result, "reached": True, "monotone": monotone, "tried": tried}


def _noise_problem(vehicle, baseline, cyc, nox_weight):
    """The baseline's run and the BAS problem under fuel + NOx, 1 % of the baseline's NOx costing
    ``nox_weight`` times 1 % of its fuel."""
    from .simulation import hybrid_problem, simulate

    reference = simulate(baseline, cyc)
    objective = _core.Objective()
    objective.fuel_weight = 1.0
    objective.nox_weight = nox_weight * reference.totals.fuel_g / reference.totals.nox_mg * 1e3  # [1/g]
    return reference, hybrid_problem(vehicle, cyc, objective=objective)


def noise_study(out: str | Path | None = None, *, vehicle: str = "bas-ci", baseline: str = "conventional-ci",
                stop_start: str = "conventional-ci-ss", cycle: str = "nedc", cases=NOISE_CASES,
                nox_weight: float = 3.0, cn_target_db: float = 4.0, cn_b_w: float = 1000.0, population: int = 40,
                generations: int = 60, seed: int = 1, c6_scan=NOISE_C6_SCAN,
                c6_bisections: int = NOISE_C6_BISECTIONS) -> list[dict]:
    """Thesis Tab. 4.3: TLM TOT with the combustion-noise term on the BAS car over ``cycle``
    (cold start) for each (a, v_limit) of ``cases``, beside the conventional car with Stop&Start
    and without (the baseline): fuel and NOx reduction [%] against the baseline and the first
    ECE's ΔCN peak [dB], with the thesis' values and our difference to them.

    Calibration in two stages: c1…c5, Q_NOx and the SOC knots by the GA (``population`` ×
    ``generations``) under fuel + NOx, 1 % of the baseline's fuel costing 1 and 1 % of its NOx
    ``nox_weight`` (c6 = 0; one calibration for all cases, since the noise term is off); then,
    per case, c6 as the thesis defines the term (a noise "as close as possible to the target"):
    the smallest c6 whose ΔCN peak (first ECE, gears 1–2) is at or below ΔCN_target
    (``cn_target_db``, also the term's own target), by :func:`calibrate_noise_weight` over
    ``c6_scan`` and ``c6_bisections``, each value re-shot for the final SOC (steer_soc). Where no
    c6 reaches the target the quietest run is kept and the row's ``note`` says so. The study's
    inputs a, v_limit, b (``cn_b_w``) and ΔCN_target stay fixed.

    Each row also carries its run's ``history`` (for :func:`hevcpp.plots.combustion_noise_history`,
    Fig. 4.45); the CSV and Markdown written with ``out`` leave it out.
    """
    from .simulation import simulate

    cyc = load_cycle(cycle)
    reference, problem = _noise_problem(vehicle, baseline, cyc, nox_weight)
    fuel0, nox0 = reference.totals.fuel_g, reference.totals.nox_mg
    calibration, fuel_nox = _fuel_nox_calibration(problem, population, generations, seed)

    def row(case, totals_or_eval, history, **extra):
        fuel_g = getattr(totals_or_eval, "fuel_g", None) or totals_or_eval.fuel_kg * 1e3
        nox_mg = getattr(totals_or_eval, "nox_mg", None) or totals_or_eval.nox_kg * 1e6
        fuel_pct, nox_pct, peak_thesis = THESIS_TAB43.get(case, (None, None, None))
        r = {"case": case, "fuel_g": fuel_g, "nox_mg": nox_mg,
             "fuel_reduction_pct": 100.0 * (1.0 - fuel_g / fuel0), "nox_reduction_pct": 100.0 * (1.0 - nox_mg / nox0),
             "dcn_peak_db": first_ece_noise_peak(history, max_gear=2), "dcn_max_db": first_ece_noise_peak(history),
             "thesis_fuel_reduction_pct": fuel_pct, "thesis_nox_reduction_pct": nox_pct, "thesis_dcn_peak_db": peak_thesis}
        r["fuel_diff_pts"] = None if fuel_pct is None else r["fuel_reduction_pct"] - fuel_pct
        r["nox_diff_pts"] = None if nox_pct is None else r["nox_reduction_pct"] - nox_pct
        r["dcn_peak_diff_db"] = r["dcn_peak_db"] - peak_thesis
        r.update({"final_soc": None, "c6": None, "note": None}, **extra)
        r["history"] = history
        return r

    rows = []
    for a, v_limit in cases:
        def run(c6):
            _, _, history, evaluation = _noise_run(problem, calibration, fuel_nox, a, v_limit, cn_target_db, cn_b_w, c6)
            return first_ece_noise_peak(history, max_gear=2), (history, evaluation)

        chosen = calibrate_noise_weight(run, cn_target_db, c6_scan, c6_bisections)
        history, evaluation = chosen["result"]
        note = "target met" if chosen["reached"] else f"target not reached (quietest run of {len(chosen['tried'])})"
        if not chosen["monotone"]:
            note += "; the peak is not monotone in c6 over the scan"
        rows.append(row(f"a={a:g}, v_limit={v_limit:g}", evaluation, history, final_soc=evaluation.final_soc,
                        c6=chosen["c6"], note=note, c6_runs=chosen["tried"]))
    ss = simulate(stop_start, cyc)
    rows.append(row("Stop&Start", ss.totals, ss.history))
    rows.append(row("baseline", reference.totals, reference.history))
    if out is not None:
        table = [{k: "–" if v is None else v for k, v in r.items() if k not in ("history", "c6_runs")} for r in rows]
        _write_table(table, Path(out),
                     [("case", "case", ""), ("fuel_reduction_pct", "fuel red. [%]", ".2f"),
                      ("thesis_fuel_reduction_pct", "thesis [%]", ".2f"), ("fuel_diff_pts", "diff [pts]", "+.2f"),
                      ("nox_reduction_pct", "NOx red. [%]", ".2f"), ("thesis_nox_reduction_pct", "thesis [%]", ".2f"),
                      ("nox_diff_pts", "diff [pts]", "+.2f"), ("dcn_peak_db", "ΔCN peak, 1st ECE, gears 1-2 [dB]", ".2f"),
                      ("thesis_dcn_peak_db", "thesis [dB]", ".1f"), ("dcn_peak_diff_db", "diff [dB]", "+.2f"),
                      ("dcn_max_db", "ΔCN max, 1st ECE [dB]", ".2f"),
                      ("c6", "c6", ".4g"), ("final_soc", "final SOC", ".4f"), ("note", "c6 calibration", "")])
        note = (f"\nThesis Tab. 4.3: {vehicle}, TLM TOT with the combustion-noise term, {cyc.name}, cold start; "
                f"reductions against {baseline} (the conventional car without Stop&Start), Stop&Start is "
                f"{stop_start}. ΔCN peak: the highest ΔCN [dB above the noise map's reference] in the first "
                f"{FIRST_ECE_S:g} s (the first ECE) in gears 1-2, where the thesis optimizes it; ΔCN max: over "
                f"the whole first ECE. ΔCN_target {cn_target_db:g} dB, b {cn_b_w:g} W. c1-c5, Q_NOx and the SOC "
                f"knots by the GA ({population} x {generations}, seed {seed}) under fuel + NOx (1 % of the "
                f"baseline's fuel costs 1, 1 % of its NOx {nox_weight:g}); then per case the smallest c6 whose "
                f"ΔCN peak is at or below ΔCN_target: a scan of {len(c6_scan)} values "
                f"({c6_scan[0]:g} to {c6_scan[-1]:g}) and {c6_bisections} bisections, each run re-shot for the "
                f"final SOC (hevcpp.studies.noise_study).\n\n"
                f"Regenerate: `hevsim table noise --out {Path(out).with_suffix('')}` "
                f"(options --nox-weight, --cn-target-db, --population, --generations, --seed; "
                f"--plot FILE draws Fig. 4.45).\n")
        md = Path(out).with_suffix(".md")
        md.write_text(md.read_text() + note)
    return rows


def noise_table_main(argv: list[str] | None = None) -> int:
    """``hevsim table noise``: thesis Tab. 4.3 (:func:`noise_study`) printed as Markdown, written
    as CSV and Markdown with ``--out``, and Fig. 4.45 drawn with ``--plot``."""
    import argparse

    p = argparse.ArgumentParser(prog="hevsim table noise",
                                description="Thesis Tab. 4.3: the BAS car's TLM with the combustion-noise term, "
                                            "NEDC cold, against the conventional car with and without Stop&Start.")
    p.add_argument("--out", default=None, help="writes OUT.csv and OUT.md (e.g. docs/tab43)")
    p.add_argument("--plot", default=None, help="writes Fig. 4.45 (ΔCN over the first ECE) to this image file")
    p.add_argument("--population", type=int, default=40, help="GA population of the fuel + NOx stage (default 40)")
    p.add_argument("--generations", type=int, default=60, help="GA generations of that stage (default 60)")
    p.add_argument("--seed", type=int, default=1, help="GA seed (default 1)")
    p.add_argument("--nox-weight", type=float, default=3.0,
                   help="what 1 %% of the baseline's NOx costs, in %% of its fuel (default 3)")
    p.add_argument("--cn-target-db", type=float, default=4.0,
                   help="ΔCN_target of Eq. 4.10 [dB], and the peak c6 is calibrated to reach (default 4)")
    args = p.parse_args(argv)
    rows = noise_study(args.out, nox_weight=args.nox_weight,
                       cn_target_db=args.cn_target_db, population=args.population, generations=args.generations,
                       seed=args.seed)
    _print_rows(args.out, rows, lambda r: f"{r['case']:18s} fuel {r['fuel_reduction_pct']:6.2f} %  "
                f"NOx {r['nox_reduction_pct']:6.2f} %  ΔCN peak {r['dcn_peak_db']:5.2f} dB")
    if args.plot is not None:
        from .plots import combustion_noise_history

        combustion_noise_history(rows).savefig(args.plot, dpi=120)
    return 0


def noise_sweep(out: str | Path | None = None, *, vehicle: str = "bas-ci", baseline: str = "conventional-ci",
                cycle: str = "nedc", cases=NOISE_CASES, nox_weight: float = 3.0, cn_target_db: float = 4.0,
                cn_b_w: float = 1000.0, population: int = 40, generations: int = 60, seed: int = 1,
                c6_grid=NOISE_C6_GRID) -> list[dict]:
    """Thesis Fig. 4.46, the combined calibration: from the fuel + NOx calibration of
    :func:`noise_study` (same weights and budget), the noise term's weight c6 swept over
    ``c6_grid`` for each (a, v_limit) of ``cases``, each value re-shot for the final SOC: fuel
    and NOx reduction [%] against ``baseline`` and the first ECE's ΔCN peak in gears 1–2 [dB]
    per c6. Plot with :func:`hevcpp.plots.noise_calibration_sweep`. With ``out``, writes
    ``out``.csv and ``out``.md."""
    cyc = load_cycle(cycle)
    reference, problem = _noise_problem(vehicle, baseline, cyc, nox_weight)
    fuel0, nox0 = reference.totals.fuel_g, reference.totals.nox_mg
    calibration, fuel_nox = _fuel_nox_calibration(problem, population, generations, seed)
    rows = []
    for a, v_limit in cases:
        for c6, _, history, ev in _noise_runs(problem, calibration, fuel_nox, a, v_limit, cn_target_db, cn_b_w, c6_grid):
            rows.append({"case": f"a={a:g}, v_limit={v_limit:g}", "c6": c6,
                         "fuel_reduction_pct": 100.0 * (1.0 - ev.fuel_kg * 1e3 / fuel0),
                         "nox_reduction_pct": 100.0 * (1.0 - ev.nox_kg * 1e6 / nox0),
                         "dcn_peak_db": first_ece_noise_peak(history, max_gear=2), "final_soc": ev.final_soc})
    if out is not None:
        _write_table(rows, Path(out), [("case", "case", ""), ("c6", "c6", ".3g"),
                                       ("fuel_reduction_pct", "fuel red. [%]", ".2f"),
                                       ("nox_reduction_pct", "NOx red. [%]", ".2f"),
                                       ("dcn_peak_db", "ΔCN peak, 1st ECE, gears 1-2 [dB]", ".2f"),
                                       ("final_soc", "final SOC", ".4f")])
    return rows


BAS_FUEL_CYCLES = ("nedc", "artemis-urban", "artemis-road", "artemis-motorway-130")


def bas_fuel_study(out: str | Path | None = None, *, vehicle: str = "bas-ci", baseline: str = "conventional-ci",
                   cycles=BAS_FUEL_CYCLES, bo_seconds: float = 20.0, bo_population: int = 100,
                   bo_dp_seeds: bool = True, bo_refine: bool = True, calibration_generations: int = 30,
                   seed: int = 1) -> list[dict]:
    """Thesis Fig. 4.42: the BAS car's fuel reduction [%] against ``baseline`` (the conventional
    car without Stop&Start) under the fuel target, cold start, on each cycle, for the benchmark
    optimizer (BO, :func:`hevcpp.benchmark_optimize`: ``bo_seconds`` of GA, with DP's paths as
    first individuals and the refinement unless ``bo_dp_seeds`` / ``bo_refine`` are off),
    TLM TOT and TLM REC (calibrated, :func:`hevcpp.calibrate`, ``calibration_generations``).
    Plot with :func:`hevcpp.plots.fuel_reduction_bars`. With ``out``, writes ``out``.csv and ``out``.md."""
    from .optimize import benchmark_optimize
    from .simulation import hybrid_problem, simulate
    from .strategies import calibrate

    rows = []
    for cycle in cycles:
        cyc = load_cycle(cycle)
        fuel0 = simulate(baseline, cyc, history=False).totals.fuel_g
        problem = hybrid_problem(vehicle, cyc)

        def row(method, evaluation, seconds):
            return {"cycle": cycle, "method": method, "fuel_g": evaluation.fuel_kg * 1e3,
                    "fuel_reduction_pct": 100.0 * (1.0 - evaluation.fuel_kg * 1e3 / fuel0),
                    "final_soc": evaluation.final_soc, "wall_s": seconds}

        t0 = time.perf_counter()
        bo = benchmark_optimize(problem, population=bo_population, generations=10**9, seed=seed,
                                max_seconds=bo_seconds, seed_with_dp=bo_dp_seeds, refine=bo_refine, progress=False)
        rows.append(row("BO", bo.evaluation, time.perf_counter() - t0))
        for name in ("tlm-tot", "tlm-rec"):
            t0 = time.perf_counter()
            r = calibrate(problem, name, generations=calibration_generations, seed=seed, progress=False)
            rows.append(row(name.upper().replace("-", " "), r.evaluation, time.perf_counter() - t0))
    if out is not None:
        _write_table(rows, Path(out), [("cycle", "cycle", ""), ("method", "method", ""), ("fuel_g", "fuel [g]", ".1f"),
                                       ("fuel_reduction_pct", "fuel red. [%]", ".2f"),
                                       ("final_soc", "final SOC", ".4f"), ("wall_s", "time [s]", ".1f")])
    return rows

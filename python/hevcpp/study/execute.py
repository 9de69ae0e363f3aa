"""Runs one case of a study: the function every executor (in-process, process pool, Dask) calls.

It takes and returns plain data (dicts, numpy arrays), so that it pickles to any worker and
back; it imports the compiled core only when called, so that a spawned worker may set its thread
count first. A Python exception inside a case is returned as the case's error: the study goes on.
"""
from __future__ import annotations

import os
import socket
import time
import traceback

HISTORY_FIELDS = ("time_s", "speed_m_s", "wheel_power_w", "brake_power_w", "engine_speed_rad_s",
                  "engine_torque_nm", "fuel_rate_kg_s", "nox_rate_kg_s", "engine_temperature_k",
                  "gearbox_temperature_k", "gearbox_efficiency", "gear", "engine_mode", "machine_power_w",
                  "machine_electric_power_w", "battery_power_w", "soc", "battery_temperature_k")
CONVERGENCE_FIELDS = ("generation", "evaluations", "best", "best_so_far", "mean", "worst", "seconds")
_HOST = socket.gethostname()


def execute(task: dict) -> dict:
    """The outcome of one case: status ``ok`` with totals, audit, evaluation, method details, the
    time history and (GA methods: BO, a GA-calibrated strategy) the GA's convergence, or status
    ``failed`` with the error. KeyboardInterrupt is not caught."""
    started = time.time()
    t0 = time.perf_counter()
    outcome = {"id": task["id"], "worker": f"{_HOST}:{os.getpid()}", "started_at": started}
    try:
        outcome.update(_run(task))
        outcome["status"], outcome["error"] = "ok", None
    except Exception as e:  # noqa: BLE001 - a failing case is recorded, the study goes on
        outcome.update(status="failed", error=f"{type(e).__name__}: {e}", traceback=traceback.format_exc())
    outcome["wall_s"] = time.perf_counter() - t0
    outcome["finished_at"] = time.time()
    return outcome


def _history(h) -> dict:
    """The history packed as the store keeps it: one float64 row a field (gear and mode are exact
    in float64), the field names and their own dtypes; one array pickles and writes fast."""
    import numpy as np

    arrays = [getattr(h, name) for name in HISTORY_FIELDS]
    return {"fields": np.array(HISTORY_FIELDS), "dtypes": np.array([a.dtype.str for a in arrays]),
            "values": np.stack(arrays).astype(np.float64, copy=False)}


def _convergence(history) -> dict | None:
    """A GA's history (structured array, one record a generation) as {field: array}: the best,
    the worst and the mean of each generation, the best so far, evaluations and seconds."""
    if history is None or len(history) == 0:
        return None
    import numpy as np

    return {name: np.ascontiguousarray(history[name]) for name in CONVERGENCE_FIELDS}


def _objective(target: str | None):
    from .. import _core

    objective = _core.Objective()
    if target == "nox":
        objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    return objective


def _problem(car, cycle, d: dict, quasi_static: bool):
    from .. import _core
    from ..simulation import parallel_problem, series_problem

    make = series_problem if isinstance(car, _core.SeriesCar) else parallel_problem
    return make(car, cycle, hot_start=d["start"] == "hot", hold_steps=d["hold_steps"],
                objective=_objective(d["target"]), quasi_static=quasi_static)


def _interrupted_if(status) -> None:
    """An optimizer stopped by Ctrl-C returns its best so far: that is no result to record."""
    from .. import _core

    if status == _core.GaStatus.interrupted:
        raise KeyboardInterrupt


_LOADED: dict[tuple, object] = {}  # (kind, path, digest) -> car or cycle, for the cases of this process
_LOADED_MAX = 64
_DIGESTS: dict[tuple, str] = {}  # (path, mtime, size) -> SHA-256 of the bytes


def _input(kind: str, path: str, digest: str):
    """The car or cycle of a file, loaded once per process and content: its bytes must still be
    those the case's id was made from (else the case would run on other data than it names)."""
    import hashlib

    from .. import _core
    from ..simulation import load_cycle, load_vehicle

    try:
        stat = os.stat(path)
        seen = (path, stat.st_mtime_ns, stat.st_size)
        now = _DIGESTS.get(seen)
        if now is None:  # hashed once while the file's time stamp and size stay the same
            if len(_DIGESTS) > 4096:
                _DIGESTS.clear()
            with open(path, "rb") as f:
                now = _DIGESTS[seen] = hashlib.sha256(f.read()).hexdigest()
    except OSError as e:
        raise _core.InputError(f"{path}: cannot read the {kind} file ({e})") from None
    if now != digest:
        raise _core.InputError(f"{path}: the {kind} file changed after the study was read "
                               f"(run the study again to plan its cases anew)")
    key = (kind, path, digest)
    if key not in _LOADED:
        if len(_LOADED) >= _LOADED_MAX:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = load_vehicle(path) if kind == "vehicle" else load_cycle(path)
    return _LOADED[key]


def _run(task: dict) -> dict:
    from .. import _core
    from ..simulation import simulate

    d = task["definition"]
    car = _input("vehicle", task["vehicle_file"], d["vehicle_sha256"])
    cycle = _input("cycle", task["cycle_file"], d["cycle_sha256"])
    method, s = d["method"], d["settings"]
    info: dict = {}
    convergence = None
    t0 = time.perf_counter()
    if method == "rule" and d["model"] == "full" and d["hold_steps"] == 1:
        # The car's own default strategy: the one-shot path, one simulation.
        run = simulate(car, cycle, hot_start=d["start"] == "hot")
        result_totals, audit, history, evaluation = run.totals, run.audit, run.history, None
    else:
        problem = _problem(car, cycle, d, d["model"] == "quasi-static")
        genes = None
        if method == "rule":
            genes = problem.rule_genes()
        elif method == "bo":
            genes, info, convergence = _bo(problem, d, s)
        elif method == "dp":
            genes, info = _dp(car, cycle, d, s, problem)
        if genes is not None:
            result, h, evaluation = problem.simulate(genes)
            # the genome's resolution: a study over hold_steps reads the time-step independence
            info.update(genes=problem.dimension, control_step_s=d["hold_steps"] * cycle.dt)
        else:
            result, h, evaluation, info, convergence = _strategy(problem, d, s)
        result_totals, audit, history = result.totals, result.audit, h
    compute_s = time.perf_counter() - t0
    return {"totals": result_totals.to_dict(), "audit": audit.to_dict(),
            "evaluation": None if evaluation is None else evaluation.to_dict(),
            "method_info": info, "history": _history(history) if task.get("history", True) else None,
            "convergence": convergence,
            "compute_s": compute_s,
            "version": _core.__version__}


def _bo(problem, d: dict, s: dict):
    from ..optimize import benchmark_optimize, benchmark_settings

    settings = benchmark_settings(problem.dimension)
    settings.population, settings.generations, settings.seed = s["population"], s["generations"], d["seed"]
    if "max_seconds" in s:
        settings.max_seconds = s["max_seconds"]
    r = benchmark_optimize(problem, settings=settings, seed_with_rule=s["seed_with_rule"],
                           seed_with_dp=s["seed_with_dp"], refine=s["refine"], progress=False)
    _interrupted_if(r.ga.status)
    info = {"objective": r.objective, "generations": r.ga.generations, "evaluations": r.ga.evaluations,
            "status": r.ga.status.name, "optimizer_s": r.ga.wall_seconds}
    if r.run is not None:  # where the first individuals came from, and the refinement's cost
        info.update(first_individuals=[seed.origin for seed in r.run.seeds],
                    refine_evaluations=r.run.refine_evaluations, wall_s=r.run.wall_seconds)
    return r.controls, info, _convergence(r.convergence)


def _dp(car, cycle, d: dict, s: dict, problem):
    """DP in the case's own model: over SOC in the quasi-static model, over SOC × engine
    temperature (the cold DP) in the full model."""
    from .. import _core

    if d["model"] == "quasi-static":
        settings = _core.DpSettings()
        settings.soc_points, settings.control_points = s["soc_points"], s["control_points"]
        dp = _core.solve_dp(problem, settings)
        return dp.genes, {"value": dp.value, "optimizer_s": dp.wall_seconds,
                          "stage_evaluations": dp.stage_evaluations, "solved_model": "quasi-static"}
    settings = _core.DpColdSettings()
    settings.soc_points, settings.temperature_points, settings.control_points = (
        s["cold_soc_points"], s["cold_temperature_points"], s["cold_control_points"])
    dp = _core.solve_dp_cold(problem, settings)
    return dp.genes, {"value": dp.value, "optimizer_s": dp.wall_seconds,
                      "stage_evaluations": dp.stage_evaluations, "solved_model": "full (cold DP)"}


def _strategy(problem, d: dict, s: dict):
    from ..strategies import calibrate, run_strategy, strategy_params

    method = d["method"]
    info: dict = {"calibration": s["calibration"]}
    convergence = None
    if s["calibration"] == "none":
        params = strategy_params(problem, method)
    else:
        r = calibrate(problem, method, method=s["calibration"], population=s["population"],
                      generations=s["generations"], seed=d.get("seed", 0), max_seconds=s.get("max_seconds"),
                      max_evaluations=s["max_evaluations"], soc_window=s["soc_window"], progress=False)
        params = r.params
        info.update(evaluations=r.evaluations, optimizer_s=r.wall_seconds, soc_converged=r.soc_converged)
        convergence = _convergence(r.history)
    info["params"] = params.to_dict()
    result, history, evaluation = run_strategy(problem, params)
    return result, history, evaluation, info, convergence


def worker_init() -> None:
    """A pool worker: one OpenMP thread (the pool's processes are the parallelism) and no
    KeyboardInterrupt of its own (the parent stops the study on Ctrl-C and ends the workers)."""
    import signal

    os.environ["OMP_NUM_THREADS"] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)

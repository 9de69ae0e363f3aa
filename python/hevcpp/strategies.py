"""Real-time strategies (SPEC §6.2–6.5) from Python: defaults, runs, calibration per mission
with the GA or NLopt (progress bar), and on-road recalibration by golden-section search.
Every function takes a ParallelProblem or a SeriesProblem (on-road recalibration: parallel only)."""
from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from . import _core

STRATEGIES = ("tlm-tot", "tlm-rec", "tlst", "ecms", "aecms")


def strategy_params(problem, strategy: str | _core.StrategyKind) -> _core.StrategyParams:
    """The default parameters of ``strategy`` on ``problem`` (SOC knots around its target)."""
    kind = _core.strategy_kind(strategy) if isinstance(strategy, str) else strategy
    return _core.StrategyParams.defaults(kind, problem)


def _params(problem, strategy) -> _core.StrategyParams:
    if isinstance(strategy, _core.StrategyParams):
        return strategy
    if isinstance(strategy, (str, PathLike)) and str(strategy).endswith(".json"):
        return _core.StrategyParams.load(str(strategy))
    return strategy_params(problem, strategy)


def run_strategy(problem, strategy) -> tuple[_core.Result, _core.History, _core.Evaluation]:
    """Runs a strategy (a name, a parameter file, or StrategyParams) over the problem's cycle:
    (Result, History, Evaluation)."""
    return _core.simulate_strategy(problem, _params(problem, strategy))


def strategy_genes(problem, strategy) -> np.ndarray:
    """The controls a strategy applies, as the problem's genes (each gene the mean of its steps):
    a seed for the benchmark optimizer."""
    _, history, _ = run_strategy(problem, strategy)
    return _core.control_genes(problem, history)


@dataclass(frozen=True)
class CalibrationResult:
    """The calibrated parameters, their run, and how the search went."""

    params: _core.StrategyParams
    evaluation: _core.Evaluation
    method: str
    evaluations: int
    wall_seconds: float
    soc_converged: bool
    history: np.ndarray | None = None   # GA: structured array per generation

    def save(self, path: str | PathLike) -> None:
        """Writes the parameter file (`hevcpp-strategy`)."""
        self.params.save(str(path))


def calibrate(problem, strategy: str, *, method: str = "ga", population: int = 40, generations: int = 60,
              seed: int = 0, max_seconds: float | None = None, algorithm: str = "LN_BOBYQA",
              max_evaluations: int = 600, free=None, soc_window: float = 0.005, threads: int = 0,
              progress: bool = True) -> CalibrationResult:
    """Calibrates ``strategy`` on ``problem`` (its vehicle, cycle and objective).

    ``method="ga"`` runs the genetic algorithm over the strategy's free parameters (``free``:
    (name, lower, upper) tuples; default per strategy, see hev/strategies/calibration.hpp),
    seeded with the defaults; ``method="nlopt"`` runs ``algorithm`` from the defaults. Then the
    parameter that steers the final SOC is shot (TLM: then the SOC band's edges, see steer_soc)
    so that, not plug-in, the final SOC meets the
    target (within 0.001; the search itself keeps it within ``soc_window``). ECMS has only that
    parameter: it is shot directly. A-ECMS needs no calibration; it is calibrated like the
    others when asked."""
    kind = _core.strategy_kind(strategy) if isinstance(strategy, str) else strategy
    if method not in ("ga", "nlopt"):
        raise ValueError(f"calibrate: method: must be 'ga' or 'nlopt' (got {method!r})")
    nlopt = _core.NloptSettings()
    nlopt.algorithm, nlopt.max_evaluations, nlopt.max_seconds = algorithm, max_evaluations, 60.0
    bar = None
    if progress and method == "ga" and kind != _core.StrategyKind.ecms:
        from tqdm.auto import tqdm

        name = strategy if isinstance(strategy, str) else _core.StrategyParams.defaults(kind, problem).name
        bar = tqdm(total=generations + 1, desc=f"calibrating {name}", unit="gen")

    def report(generation, best, mean):
        if bar is not None:
            bar.n = generation + 1
            bar.set_postfix(best=f"{best:.2f}", refresh=False)
            bar.refresh()

    try:
        run = _core.calibrate(problem, kind, method, population, generations, seed, threads, max_seconds, nlopt,
                              free, soc_window, report)
    finally:
        if bar is not None:
            bar.close()
    return CalibrationResult(run.params, run.evaluation, run.method, run.evaluations, run.wall_seconds,
                             run.soc_converged, run.history)


def recalibrate_on_road(reference, achieved, params, *, interval_s: float = 10.0, lower: float | None = None,
                        upper: float | None = None, tolerance: float = 1e-3,
                        max_iterations: int = 20) -> _core.RecalibrationResult:
    """SPEC §6.5: drives ``achieved`` (a problem on the driven cycle, e.g. from
    :func:`hevcpp.achieved_cycle`) with ``params`` calibrated on ``reference``, recalibrating the
    SOC-steering coefficient every ``interval_s`` by golden-section search over the rest of the
    reference cycle. Bounds default to the calibration's. Returns both runs (with and without)."""
    s = _core.RecalibrationSettings()
    s.interval_s, s.tolerance, s.max_iterations = interval_s, tolerance, max_iterations
    name = _core.soc_parameter(params.kind)
    cal = _core.Calibration(reference, params)
    bounds = dict(zip(cal.names, zip(*cal.bounds())))
    lo, hi = bounds.get(name, (0.1, 3.0))
    s.lower = lo if lower is None else lower
    s.upper = hi if upper is None else upper
    return _core.recalibrate_on_road(reference, achieved, params, s)


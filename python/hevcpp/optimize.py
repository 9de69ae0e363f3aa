"""The benchmark optimizer (SPEC §6.1) from Python: the GA over a hybrid problem's controls,
with a progress bar, checkpoints, and Ctrl-C returning the best so far."""
from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from . import _core


@dataclass(frozen=True)
class BenchmarkResult:
    """Best controls, GA history (per generation), and the best controls simulated."""

    controls: np.ndarray
    objective: float
    evaluation: _core.Evaluation
    result: _core.Result
    history: _core.History
    ga: _core.GaResult
    run: _core.BenchmarkRun | None = None  #: the workflow's own record: seeds, refinements, seconds

    @property
    def convergence(self) -> np.ndarray:
        """Structured array per generation: generation, evaluations, best, best_so_far, mean, worst, seconds."""
        return self.ga.history


def benchmark_settings(dimension: int) -> _core.GaSettings:
    """GA settings that suit a whole-cycle control vector: about two mutated genes per child with
    a wide initial step (0.3 of the gene's range, shrinking geometrically to 0.001), so that
    children explore single time steps rather than blur the whole sequence (the settings
    ``hevsim optimize bo`` uses)."""
    return _core.benchmark_settings(dimension)


def benchmark_optimize(problem, *, population: int = 200, generations: int = 500, seed: int = 0,
                       seed_with_rule: bool = True, seeds: np.ndarray | None = None,
                       seed_with_dp: bool = True, refine: bool = True,
                       checkpoint: str | PathLike | None = None,
                       checkpoint_every: int = 25, resume: bool = False, max_seconds: float | None = None,
                       max_evaluations: int | None = None, progress: bool = True,
                       settings: _core.GaSettings | None = None) -> BenchmarkResult:
    """Minimizes J (Eq. 3.16) over the whole control vector of ``problem`` with the GA.

    ``seed_with_rule`` adds the default rule-based strategy as one individual of the first
    generation; ``seeds`` (rows of genes, e.g. :func:`hevcpp.strategy_genes` of a calibrated
    real-time strategy) adds more. ``seed_with_dp`` adds dynamic programming's paths on coarse
    grids (in the full model the cold DP's and the quasi-static DP's, each a different basin; in
    the quasi-static model the latter), and ``refine`` runs the balanced coordinate search
    (hev/optim/refine.hpp: moves that trade fuel against the final SOC at the price that meets its
    target) on every first individual before the GA and on the GA's best after it; both are on by
    default, as in ``hevsim optimize bo``. ``result.ga.best`` is the refined best,
    ``result.run.ga_best_objective`` the GA's own, ``result.run.seeds`` what each first individual
    gave. With ``checkpoint`` the state is written every ``checkpoint_every`` generations or
    refinement sweeps (atomically) and ``resume`` continues from it. The checkpoint records the problem (vehicle,
    cycle, options, objective, and a digest of the problem's response that shows changed vehicle
    data) and the GA settings; resuming another one raises :class:`InputError` naming the first
    field that differs (the workflow's own settings among them). The checkpoint records the
    phase the workflow is in, with what it needs: the first individuals (the DPs' paths) and each
    refinement's state while seeding, the GA's generation, the final refinement's sweep; a resumed
    run (the same settings, ``seeds`` included) continues there and ends with the uninterrupted
    run's result bit for bit. Ctrl-C stops at the end of a generation or a
    refinement's sweep (in the DPs: once they are solved) and returns the best individual so far
    (``result.ga.status`` is ``GaStatus.interrupted``, ``result.run.stopped_in`` the phase),
    leaving a valid checkpoint if ``checkpoint`` was given (``result.run.checkpoint_written``).
    ``max_evaluations`` stops the same way once the call has spent that many kernel runs: an
    interruption at a point that does not depend on the clock.
    """
    s = settings or benchmark_settings(problem.dimension)
    if settings is None:
        s.population, s.generations, s.seed = population, generations, seed
    if max_seconds is not None:
        s.max_seconds = max_seconds
    if max_evaluations is not None:
        s.max_evaluations = max_evaluations
    if checkpoint is not None:
        s.checkpoint_path = str(checkpoint)
        s.checkpoint_every = checkpoint_every
    if seeds is not None:
        seeds = np.atleast_2d(np.asarray(seeds, dtype=float))
        if seeds.ndim != 2 or seeds.shape[1] != problem.dimension:
            raise _core.InputError(f"seeds: shape: must be (k, {problem.dimension}) (got {np.shape(seeds)})")
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=s.generations + 1, desc="benchmark optimizer", unit="gen")

    def report(generation, best, mean):
        if bar is not None:
            bar.n = generation + 1
            bar.set_postfix(best=f"{best:.2f}", mean=f"{mean:.2f}", refresh=False)
            bar.refresh()

    try:
        run = _core.benchmark_optimize(problem, s, seeds, seed_with_rule, str(checkpoint) if resume else None, report,
                                       seed_with_dp, refine)
    finally:
        if bar is not None:
            bar.close()
    return BenchmarkResult(run.ga.best, run.ga.best_fitness, run.evaluation, run.result, run.history, run.ga, run)


def nlopt_optimize(problem, start=None, *, algorithm: str = "LN_BOBYQA", max_evaluations: int = 20000,
                   max_seconds: float = 60.0, population: int = 0, seed: int = 0):
    """An NLopt algorithm on the same genome as the benchmark optimizer: a local refinement
    (``LN_BOBYQA``, ``LN_COBYLA``) from ``start`` (e.g. the GA's best; default: the rule-based
    strategy) or a global method (``GN_CRS2_LM``, ``GN_ESCH``). Returns (controls, evaluation,
    NloptResult)."""
    s = _core.NloptSettings()
    s.algorithm, s.max_evaluations, s.max_seconds = algorithm, max_evaluations, max_seconds
    s.population, s.seed = population, seed
    x0 = problem.rule_genes() if start is None else np.asarray(start, dtype=float)
    r = _core.run_nlopt(problem, s, x0)
    return r.best, problem.evaluate(r.best), r


def time_independence(vehicle, cycle,  holds=(1, 2, 4, 8, 16), *, seconds_each: float = 30.0,
                      population: int = 200, seed: int = 0, hot_start: bool = True) -> list[dict]:
    """Results against the number of genes (thesis Fig. 3.17): the benchmark optimizer with each
    gene holding the control over ``hold`` traction steps, each run given the same wall time."""
    from .simulation import hybrid_problem, load_cycle, load_vehicle

    car = vehicle if isinstance(vehicle, (_core.ParallelCar, _core.SeriesCar, _core.BasCar)) else load_vehicle(vehicle)
    cyc = load_cycle(cycle)
    rows = []
    for hold in holds:
        problem = hybrid_problem(car, cyc, hot_start=hot_start, hold_steps=hold)
        s = benchmark_settings(problem.dimension)
        s.population, s.generations, s.seed, s.max_seconds = population, 10**7, seed, seconds_each
        r = benchmark_optimize(problem, settings=s, progress=False)
        rows.append({"hold": hold, "genes": problem.dimension, "objective": r.objective,
                     "fuel_g": r.evaluation.fuel_kg * 1e3, "final_soc": r.evaluation.final_soc,
                     "generations": r.ga.generations})
    return rows

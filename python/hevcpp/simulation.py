"""Loading vehicles and cycles by preset name or path, running them, and building hybrid problems."""
from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from . import _core


def load_vehicle(name_or_path: str | PathLike):
    """A vehicle preset (see :func:`hevcpp.vehicle_presets`) or a vehicle JSON file, as the
    object of its architecture (:class:`ConventionalCar`, :class:`ParallelCar` or :class:`SeriesCar`)."""
    return _core.load_vehicle(_core.vehicle_path(str(name_or_path)))


def load_cycle(name_or_path: str | PathLike | np.ndarray, dt: float = 1.0) -> _core.Cycle:
    """A cycle preset, a cycle CSV file, or an array of speeds in km/h sampled every ``dt`` s."""
    if isinstance(name_or_path, np.ndarray):
        speeds = np.asarray(name_or_path, dtype=float) / 3.6
        return _core.Cycle.from_speeds("array", dt, speeds.tolist())
    if isinstance(name_or_path, _core.Cycle):
        return name_or_path
    return _core.Cycle.load(_core.cycle_path(str(name_or_path)))


@dataclass(frozen=True)
class Run:
    """One simulation: totals, energy audit and (optionally) the time history as numpy arrays."""

    vehicle: str
    architecture: _core.Architecture
    cycle: _core.Cycle
    totals: _core.Totals
    audit: _core.EnergyAudit
    history: _core.History | None
    car: object

    def summary(self) -> dict[str, float]:
        t = self.totals
        return {
            "fuel_g": t.fuel_g,
            "fuel_l_per_100km": t.fuel_l_per_100km,
            "nox_mg_per_km": t.nox_mg_per_km,
            "co2_wtw_g_per_km": t.co2_wtw_g_per_km,
            "distance_km": t.distance_km,
            "final_soc": t.final_soc,
            "energy_not_supplied_pct": t.energy_not_supplied_pct,
            "closure_rel": self.audit.closure_rel,
        }


_CARS = (_core.ConventionalCar, _core.ParallelCar, _core.SeriesCar)


def simulate(vehicle, cycle, *, hot_start: bool = False, ambient_k: float = 298.15, history: bool = True) -> Run:
    """Simulates ``vehicle`` (preset, path, or a loaded :class:`ConventionalCar`, :class:`ParallelCar`
    or :class:`SeriesCar`) over ``cycle`` (preset, path, array or :class:`Cycle`) with its default
    strategy: a conventional car's driving rules, or a hybrid's rule-based strategy. A preset or
    path is loaded once; ``Run.car`` is the car that ran."""
    car = vehicle if isinstance(vehicle, _CARS) else load_vehicle(vehicle)
    cyc = load_cycle(cycle)
    run = _core.simulate_default(car, cyc, _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k), history)
    result = run.result
    return Run(run.vehicle, run.architecture, cyc, result.totals, result.audit, run.history if history else None, car)


def _hybrid_options(hot_start, hold_steps, objective, soc_start, quasi_static=False) -> _core.HybridOptions:
    options = _core.HybridOptions()
    options.quasi_static = quasi_static
    options.sim = _core.SimOptions(hot_start=hot_start)
    options.hold_steps = hold_steps
    if objective is not None:
        options.objective = objective
    if soc_start is not None:
        options.soc_start = soc_start
    return options


def parallel_problem(vehicle, cycle, *, hot_start: bool = False, hold_steps: int = 1,
                     objective: _core.Objective | None = None, soc_start: float | None = None,
                     quasi_static: bool = False) -> _core.ParallelProblem:
    """The optimization problem of a parallel hybrid: evaluate vectors of P_EM [W] per gene.
    ``quasi_static`` holds the thermal and RC states (SOC the only state): the model
    :func:`hevcpp.solve_dp` solves, so that DP and the benchmark optimizer are comparable."""
    car = vehicle if isinstance(vehicle, _core.ParallelCar) else load_vehicle(vehicle)
    if not isinstance(car, _core.ParallelCar):
        raise ValueError(f"{vehicle}: architecture: a parallel hybrid is needed here")
    options = _hybrid_options(hot_start, hold_steps, objective, soc_start, quasi_static)
    return _core.ParallelProblem(car, load_cycle(cycle), options)


def series_problem(vehicle, cycle, *, hot_start: bool = False, hold_steps: int = 1,
                   objective: _core.Objective | None = None, soc_start: float | None = None,
                   oop: _core.OopCube | None = None, quasi_static: bool = False) -> _core.SeriesProblem:
    """The optimization problem of a series hybrid: evaluate vectors of engine speeds ω_ICE [rad/s]
    per gene (below idle: engine off). ``oop`` reuses an OOP cube instead of generating one.
    ``quasi_static``: hot engine, battery RC and temperature held, no shaft inertia (DP's model)."""
    car = vehicle if isinstance(vehicle, _core.SeriesCar) else load_vehicle(vehicle)
    if not isinstance(car, _core.SeriesCar):
        raise ValueError(f"{vehicle}: architecture: a series hybrid is needed here")
    options = _hybrid_options(hot_start, hold_steps, objective, soc_start, quasi_static)
    return _core.SeriesProblem(car, load_cycle(cycle), options, oop)


def simulate_forward(vehicle, cycle, *, hot_start: bool = False, ambient_k: float = 298.15) -> _core.ForwardResult:
    """The reference forward mode of a conventional car: the PI virtual driver (Eq. 3.11) follows
    the trace and CVODE integrates the continuous states. Compare with :func:`simulate`."""
    car = vehicle if isinstance(vehicle, _core.ConventionalCar) else load_vehicle(vehicle)
    if not isinstance(car, _core.ConventionalCar):
        raise ValueError(f"{vehicle}: architecture: the forward mode in Python takes a conventional car")
    problem = _core.ConventionalProblem(car, load_cycle(cycle), _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k))
    return _core.simulate_forward(problem)

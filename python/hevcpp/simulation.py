"""Loading vehicles and cycles by preset name or path, running them, and building hybrid problems."""
from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from . import _core


def load_vehicle(name_or_path: str | PathLike):
    """A vehicle preset (see :func:`hevcpp.vehicle_presets`) or a vehicle JSON file, as the
    object of its architecture (:class:`ConventionalCar`, :class:`ParallelCar`, :class:`SeriesCar` or
    :class:`BasCar`)."""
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

    def to_dict(self) -> dict:
        """Plain data (JSON-ready but for NaN): vehicle, architecture, cycle, every total and every
        term of the energy audit. The time history is left out (see ``history``)."""
        return {"vehicle": self.vehicle, "architecture": self.architecture.name, "cycle": self.cycle.name,
                "totals": self.totals.to_dict(), "audit": self.audit.to_dict(), "history": self.history is not None}

    def __repr__(self) -> str:
        t = self.totals
        return (f"Run({self.vehicle!r}, {self.architecture.name}, {self.cycle.name!r}: fuel {t.fuel_g:.1f} g, "
                f"NOx {t.nox_mg:.0f} mg, final SOC {t.final_soc:.4f}, {t.distance_km:.2f} km, "
                f"CO2 {t.co2_wtw_g_per_km:.1f} g/km)")


_CARS = (_core.ConventionalCar, _core.ParallelCar, _core.SeriesCar, _core.BasCar)


def simulate(vehicle, cycle, *, hot_start: bool = False, ambient_k: float = 298.15, history: bool = True) -> Run:
    """Simulates ``vehicle`` (preset, path, or a loaded :class:`ConventionalCar`, :class:`ParallelCar`,
    :class:`SeriesCar` or :class:`BasCar`) over ``cycle`` (preset, path, array or :class:`Cycle`) with its default
    strategy: a conventional car's driving rules, or a hybrid's rule-based strategy. A preset or
    path is loaded once; ``Run.car`` is the car that ran."""
    car = vehicle if isinstance(vehicle, _CARS) else load_vehicle(vehicle)
    cyc = load_cycle(cycle)
    run = _core.simulate_default(car, cyc, _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k), history)
    result = run.result
    return Run(run.vehicle, run.architecture, cyc, result.totals, result.audit, run.history if history else None, car)


def _hybrid_options(hot_start, hold_steps, objective, soc_start, quasi_static=False,
                    ambient_k: float = 298.15) -> _core.HybridOptions:
    options = _core.HybridOptions()
    options.quasi_static = quasi_static
    options.sim = _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k)
    options.hold_steps = hold_steps
    if objective is not None:
        options.objective = objective
    if soc_start is not None:
        options.soc_start = soc_start
    return options


# The one place in Python that maps a car to its problem class.
_HYBRID_PROBLEMS = {_core.ParallelCar: _core.ParallelProblem, _core.SeriesCar: _core.SeriesProblem,
                    _core.BasCar: _core.BasProblem}
_ARCHITECTURES = {_core.ParallelProblem: _core.Architecture.parallel, _core.SeriesProblem: _core.Architecture.series,
                  _core.BasProblem: _core.Architecture.bas}


def hybrid_problem(vehicle, cycle, *, hot_start: bool = False, hold_steps: int = 1,
                   objective: _core.Objective | None = None, soc_start: float | None = None,
                   quasi_static: bool = False, ambient_k: float = 298.15, oop: _core.OopCube | None = None):
    """The optimization problem of any hybrid (a preset, a path or a loaded car), by its
    architecture: a :class:`ParallelProblem` (controls P_EM [W] per gene), a
    :class:`SeriesProblem` (engine speeds ω_ICE [rad/s] per gene; ``oop`` reuses an OOP cube) or a
    :class:`BasProblem` (the belt machine's P_EM [W] per gene).
    ``quasi_static`` holds the thermal and RC states (SOC the only state): the model
    :func:`hevcpp.solve_dp` solves, so that DP and the benchmark optimizer are comparable."""
    car = vehicle if isinstance(vehicle, _CARS) else load_vehicle(vehicle)
    problem_class = _HYBRID_PROBLEMS.get(type(car))
    if problem_class is None:
        raise _core.InputError(f"{vehicle}: architecture: a hybrid (parallel, series or bas) is needed here")
    if oop is not None and problem_class is not _core.SeriesProblem:
        raise _core.InputError(f"{vehicle}: oop: an OOP cube is for series hybrids only")
    options = _hybrid_options(hot_start, hold_steps, objective, soc_start, quasi_static, ambient_k)
    return problem_class(car, load_cycle(cycle), options, *(() if oop is None else (oop,)))


def _hybrid_of(kind, vehicle):
    car = vehicle if isinstance(vehicle, _CARS) else load_vehicle(vehicle)
    if not isinstance(car, kind):
        name = "parallel" if kind is _core.ParallelCar else "series"
        raise _core.InputError(f"{vehicle}: architecture: a {name} hybrid is needed here")
    return car


def parallel_problem(vehicle, cycle, *, hot_start: bool = False, hold_steps: int = 1,
                     objective: _core.Objective | None = None, soc_start: float | None = None,
                     quasi_static: bool = False) -> _core.ParallelProblem:
    """:func:`hybrid_problem` of a parallel hybrid (anything else is refused)."""
    return hybrid_problem(_hybrid_of(_core.ParallelCar, vehicle), cycle, hot_start=hot_start, hold_steps=hold_steps,
                          objective=objective, soc_start=soc_start, quasi_static=quasi_static)


def series_problem(vehicle, cycle, *, hot_start: bool = False, hold_steps: int = 1,
                   objective: _core.Objective | None = None, soc_start: float | None = None,
                   oop: _core.OopCube | None = None, quasi_static: bool = False) -> _core.SeriesProblem:
    """:func:`hybrid_problem` of a series hybrid (anything else is refused)."""
    return hybrid_problem(_hybrid_of(_core.SeriesCar, vehicle), cycle, hot_start=hot_start, hold_steps=hold_steps,
                          objective=objective, soc_start=soc_start, quasi_static=quasi_static, oop=oop)


@dataclass(frozen=True)
class ForwardRun:
    """A reference forward run (virtual driver, CVODE) beside the fast kernel's run of the same
    car, cycle and controls. ``result`` is the forward run (totals, tracking errors, energies, the
    history as numpy arrays; its attributes are also this object's), ``detail`` the battery and
    machines of a hybrid (None for a conventional car), ``controls`` the genes both ran (None for
    a conventional car), ``kernel`` the kernel's Result (totals and energy audit)."""

    vehicle: str
    architecture: _core.Architecture
    cycle: _core.Cycle
    result: _core.ForwardResult
    detail: _core.HybridForwardDetail | None
    controls: np.ndarray | None
    kernel: _core.Result

    def __getattr__(self, name):
        # Only for names the dataclass lacks: totals, history, max_speed_error_m_s, ...
        if name.startswith("__") or name == "result":  # copy/pickle probes; `result` not yet set
            raise AttributeError(name)
        return getattr(self.result, name)

    def comparison(self) -> dict[str, float]:
        """Forward against kernel: fuel and NOx (relative difference, NaN where the kernel has
        none), final SOC (difference, NaN without a battery), distance [km] and tracking [km/h]."""
        f, k = self.result.totals, self.kernel.totals

        def rel(a, b):
            return a / b - 1.0 if b > 0 else float("nan")

        return {
            "fuel_rel": rel(f.fuel_kg, k.fuel_kg),
            "nox_rel": rel(f.nox_kg, k.nox_kg),
            "final_soc_diff": f.final_soc - k.final_soc,
            "distance_km": f.distance_km,
            "kernel_distance_km": k.distance_km,
            "max_speed_error_kmh": 3.6 * self.result.max_speed_error_m_s,
            "rms_speed_error_kmh": 3.6 * self.result.rms_speed_error_m_s,
        }


_PROBLEMS = (_core.ConventionalProblem, _core.ParallelProblem, _core.SeriesProblem, _core.BasProblem)


def _forward_problem(vehicle, cycle, hot_start: bool, ambient_k: float):
    """The problem of ``vehicle`` (a preset, a path, a loaded car or already a problem)."""
    if isinstance(vehicle, _PROBLEMS):
        if cycle is not None:
            raise _core.InputError("simulate_forward: cycle: a problem brings its own cycle; pass cycle=None")
        return vehicle
    if cycle is None:
        raise _core.InputError("simulate_forward: cycle: is needed with a vehicle")
    car = vehicle if isinstance(vehicle, _CARS) else load_vehicle(vehicle)
    if isinstance(car, _core.ConventionalCar):
        return _core.ConventionalProblem(car, load_cycle(cycle), _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k))
    return hybrid_problem(car, cycle, hot_start=hot_start, ambient_k=ambient_k)


def _forward_controls(problem, controls, strategy):
    """The genes a hybrid's forward run takes: given, a strategy's, or its default rule's."""
    if controls is not None and strategy is not None:
        raise _core.InputError("simulate_forward: controls: give controls or a strategy, not both")
    if controls is not None:
        return controls
    if strategy is not None:
        from .strategies import strategy_genes

        return strategy_genes(problem, strategy)
    return problem.rule_genes()


def simulate_forward(vehicle, cycle=None, *, hot_start: bool = False, ambient_k: float = 298.15, controls=None,
                     strategy=None) -> ForwardRun:
    """The reference forward mode: the PI virtual driver (Eq. 3.11) follows the trace and CVODE
    integrates the continuous states, beside the fast kernel for the same controls.

    ``vehicle``: a preset, a vehicle file, a loaded car, or a problem (then ``cycle=None``; its
    options and genes apply). A hybrid runs the controls the fast kernel would take: by default
    those its rule-based strategy applies, or ``controls`` (a gene vector as ``problem.evaluate``
    takes; InputError for a wrong length or a non-finite value), or those of ``strategy`` (a
    real-time strategy's name, parameter file or StrategyParams). A conventional car follows its
    driving rules and takes neither."""
    problem = _forward_problem(vehicle, cycle, hot_start, ambient_k)
    if isinstance(problem, _core.ConventionalProblem):
        if controls is not None or strategy is not None:
            raise _core.InputError(f"{problem.car.name}: controls: a conventional car takes no controls or strategy")
        c = _core.compare_forward(problem)
        detail, genes, arch, name = None, None, _core.Architecture.conventional, problem.car.name
    else:
        c = _core.compare_forward(problem, _forward_controls(problem, controls, strategy))
        detail, genes = c.detail, c.controls
        arch = _ARCHITECTURES[type(problem)]
        name = problem.car.name
    return ForwardRun(name, arch, problem.cycle, c.forward, detail, genes, c.kernel)

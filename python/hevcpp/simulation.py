"""Loading vehicles and cycles by preset name or path, and running them."""
from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

import numpy as np

from . import _core


def load_vehicle(name_or_path: str | PathLike) -> _core.ConventionalCar:
    """A vehicle preset (see :func:`hevcpp.vehicle_presets`) or a vehicle JSON file."""
    return _core.ConventionalCar.load(_core.vehicle_path(str(name_or_path)))


def load_cycle(name_or_path: str | PathLike | np.ndarray, dt: float = 1.0) -> _core.Cycle:
    """A cycle preset, a cycle CSV file, or an array of speeds in km/h sampled every ``dt`` s."""
    if isinstance(name_or_path, np.ndarray):
        speeds = np.asarray(name_or_path, dtype=float) / 3.6
        return _core.Cycle.from_speeds("array", dt, speeds.tolist())
    return _core.Cycle.load(_core.cycle_path(str(name_or_path)))


@dataclass(frozen=True)
class Run:
    """One simulation: totals, energy audit and (optionally) the time history as numpy arrays."""

    problem: _core.ConventionalProblem
    totals: _core.Totals
    audit: _core.EnergyAudit
    history: _core.History | None

    @property
    def car(self) -> _core.ConventionalCar:
        return self.problem.car

    @property
    def cycle(self) -> _core.Cycle:
        return self.problem.cycle

    def summary(self) -> dict[str, float]:
        t = self.totals
        return {
            "fuel_g": t.fuel_g,
            "fuel_l_per_100km": t.fuel_l_per_100km,
            "nox_mg_per_km": t.nox_mg_per_km,
            "co2_wtw_g_per_km": t.co2_wtw_g_per_km,
            "distance_km": t.distance_km,
            "energy_not_supplied_pct": t.energy_not_supplied_pct,
            "closure_rel": self.audit.closure_rel,
        }


def simulate(vehicle, cycle, *, hot_start: bool = False, ambient_k: float = 298.15, history: bool = True) -> Run:
    """Simulates ``vehicle`` (preset, path or loaded car) over ``cycle`` (preset, path, array or Cycle)."""
    car = vehicle if isinstance(vehicle, _core.ConventionalCar) else load_vehicle(vehicle)
    cyc = cycle if isinstance(cycle, _core.Cycle) else load_cycle(cycle)
    problem = _core.ConventionalProblem(car, cyc, _core.SimOptions(hot_start=hot_start, ambient_k=ambient_k))
    if history:
        result, hist = problem.simulate()
    else:
        result, hist = problem.evaluate(), None
    return Run(problem, result.totals, result.audit, hist)

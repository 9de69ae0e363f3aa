"""hevcpp: fast simulation and operating-strategy optimization of hybrid electric cars.

>>> import hevcpp
>>> run = hevcpp.simulate("conventional-ci", "nedc")
>>> round(run.totals.distance_km, 2)
11.01
"""
from __future__ import annotations

from pathlib import Path

from . import _core
from ._core import (
    ConventionalCar,
    ConventionalProblem,
    Cycle,
    EnergyAudit,
    Engine,
    History,
    InputError,
    Result,
    SimOptions,
    Totals,
    __version__,
    cycle_path,
    cycle_presets,
    data_root,
    vehicle_path,
    vehicle_presets,
)
from .simulation import Run, load_cycle, load_vehicle, simulate

_packaged = Path(__file__).resolve().parent / "data"
if (_packaged / "maps" / "vehicles").is_dir():
    _core.set_data_root(str(_packaged))

__all__ = [
    "ConventionalCar",
    "ConventionalProblem",
    "Cycle",
    "EnergyAudit",
    "Engine",
    "History",
    "InputError",
    "Result",
    "Run",
    "SimOptions",
    "Totals",
    "__version__",
    "cycle_path",
    "cycle_presets",
    "data_root",
    "load_cycle",
    "load_vehicle",
    "simulate",
    "vehicle_path",
    "vehicle_presets",
]

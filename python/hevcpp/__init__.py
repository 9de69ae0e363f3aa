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
    Architecture,
    ConventionalCar,
    ConventionalProblem,
    Cycle,
    EnergyAudit,
    Engine,
    Evaluation,
    GaResult,
    GaSettings,
    History,
    HybridOptions,
    InputError,
    Objective,
    ParallelCar,
    ParallelProblem,
    ParallelRule,
    OopCube,
    OopOptions,
    OopTarget,
    OopVariant,
    Result,
    SeriesCar,
    SeriesProblem,
    SeriesRule,
    SimOptions,
    Totals,
    __version__,
    DpResult,
    DpSettings,
    cycle_path,
    solve_dp,
    cycle_presets,
    data_root,
    vehicle_path,
    vehicle_presets,
)
from .simulation import (
    Run,
    load_cycle,
    load_vehicle,
    parallel_problem,
    series_problem,
    simulate,
    simulate_forward,
)
from .optimize import BenchmarkResult, benchmark_optimize, benchmark_settings, nlopt_optimize, time_independence
from .studies import oop_variant_study

_packaged = Path(__file__).resolve().parent / "data"
if (_packaged / "maps" / "vehicles").is_dir():
    _core.set_data_root(str(_packaged))

__all__ = [
    "Architecture",
    "BenchmarkResult",
    "ConventionalCar",
    "ConventionalProblem",
    "Cycle",
    "EnergyAudit",
    "Engine",
    "Evaluation",
    "GaResult",
    "GaSettings",
    "History",
    "HybridOptions",
    "InputError",
    "Objective",
    "ParallelCar",
    "ParallelProblem",
    "ParallelRule",
    "OopCube",
    "OopOptions",
    "OopTarget",
    "OopVariant",
    "SeriesCar",
    "SeriesProblem",
    "SeriesRule",
    "Result",
    "Run",
    "SimOptions",
    "Totals",
    "__version__",
    "benchmark_optimize",
    "benchmark_settings",
    "DpResult",
    "DpSettings",
    "cycle_path",
    "solve_dp",
    "cycle_presets",
    "data_root",
    "load_cycle",
    "load_vehicle",
    "nlopt_optimize",
    "oop_variant_study",
    "parallel_problem",
    "series_problem",
    "simulate",
    "simulate_forward",
    "time_independence",
    "vehicle_path",
    "vehicle_presets",
]

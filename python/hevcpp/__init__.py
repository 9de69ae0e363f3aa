"""hevcpp: fast simulation and operating-strategy optimization of hybrid electric cars.

>>> import hevcpp
>>> run = hevcpp.simulate("conventional-ci", "nedc")
>>> round(run.totals.distance_km, 2)
11.01

The package loads its compiled core, numpy and the Python helpers on first use of a name
(PEP 562), so that ``import hevcpp`` and the ``hevsim`` launcher cost almost nothing.
"""
from __future__ import annotations

# Names re-exported from the compiled core.
_CORE_NAMES = (
    "Architecture", "BasCar", "BasProblem", "BasRule", "ConventionalCar", "ConventionalProblem", "Cycle", "EnergyAudit", "Engine", "Evaluation",
    "GaResult", "GaSettings", "GoldenResult", "History", "HybridOptions", "InputError", "Objective", "ParallelCar",
    "ParallelProblem", "ParallelRule", "OopCube", "OopOptions", "OopTarget", "OopVariant", "Result", "SeriesCar",
    "SeriesProblem", "SeriesRule", "SimOptions", "Calibration", "RecalibrationResult", "RecalibrationSettings",
    "StrategyKind", "StrategyParams", "Totals", "__version__", "DpColdResult", "DpColdSettings", "DpResult",
    "DpSettings", "achieved_cycle", "cycle_path", "solve_dp", "solve_dp_cold", "cycle_presets", "data_root",
    "golden_section", "vehicle_path", "vehicle_presets",
)
# Names re-exported from the Python modules, by module.
_MODULE_NAMES = {
    "simulation": ("ForwardRun", "Run", "hybrid_problem", "load_cycle", "load_vehicle", "parallel_problem", "series_problem",
                   "simulate", "simulate_forward"),
    "optimize": ("BenchmarkResult", "benchmark_optimize", "benchmark_settings", "nlopt_optimize", "time_independence"),
    "strategies": ("STRATEGIES", "CalibrationResult", "calibrate", "recalibrate_on_road", "run_strategy",
                   "strategy_genes", "strategy_params"),
    "studies": ("bas_fuel_study", "noise_study", "noise_sweep", "oop_variant_study", "recalibration_study",
                "strategy_comparison"),
}
_HOME = {name: module for module, names in _MODULE_NAMES.items() for name in names}

__all__ = sorted([*_CORE_NAMES, *_HOME])


def _load_core():
    """The compiled core, imported on first use. On import it finds the packaged data beside it
    and installs its fork handler (a forked child runs every loop on one thread), whichever way
    it is imported."""
    import importlib

    return importlib.import_module(__name__ + "._core")


def __getattr__(name: str):
    if name == "_core":
        return _load_core()
    if name in _CORE_NAMES:
        value = getattr(_load_core(), name)
    elif name in _HOME:
        import importlib

        _load_core()
        value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__():
    return sorted({*globals(), *__all__})

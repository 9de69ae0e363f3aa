"""One-shot speed: what a single simulation costs beside the kernel it runs.

    python benchmarks/oneshot.py [--repeats N] [--cycle udds] [--vehicles conventional-si,parallel-si,series-si] (any preset: bas-ci too)

Prints one JSON object keyed `vehicle/cycle`, every figure the fastest of `--repeats` runs in
five blocks spread in time (a shared machine slows whole stretches of time; the minimum is the
figure least disturbed):

- `load_ms`: `hevcpp.load_vehicle(preset)` (path resolution, file and component files read);
- `cycle_load_ms`: `hevcpp.load_cycle(preset)`;
- `build_ms`: the problem from a loaded car and cycle (per-cycle demand; a series car's OOP cube
  as its constructor gets it); `first_build_ms`: the first such build in this process;
- `kernel_us`: the problem's evaluation of its default strategy without history (a conventional
  car's driving rules, a hybrid's rule-based strategy); `kernel_controls_us` (hybrids): one
  evaluation of the same run's controls as genes, timed in C++;
- `simulate_ms`: `hevcpp.simulate(car, cycle)` from a loaded car and cycle, history on;
  `simulate_no_history_ms` the same without history;
- `simulate_preset_ms`: `hevcpp.simulate(preset, cycle_preset)`, history on;
- series: `series_second_build_ms`, a second problem over the same car in one process (as the
  constructor gets its cube); `build_with_cached_cube_ms`, one over `OopCube.cached`'s cube.

`ratios` relates them to the floors of the one-shot path: simulate_ms / kernel evaluation ≤ 3,
simulate_preset_ms ≤ 1.5 ms (conventional, parallel), load_ms ≤ 1 ms, series second build ≤ 2 ms.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import time

import hevcpp
from hevcpp import _core


ROUNDS = 5  # blocks per figure, spread in time: other work on a shared machine slows whole stretches


def best_ms(f, repeats: int) -> float:
    """The fastest of `repeats` calls of f [ms], in ROUNDS blocks a short pause apart."""
    best = float("inf")
    for r in range(ROUNDS):
        if r:
            time.sleep(0.05)
        for _ in range(max(1, repeats // ROUNDS)):
            t = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t)
    return best * 1e3


def make_problem(car, cycle):
    if isinstance(car, _core.ConventionalCar):
        return _core.ConventionalProblem(car, cycle, _core.SimOptions())
    if isinstance(car, _core.ParallelCar):
        return _core.ParallelProblem(car, cycle, _core.HybridOptions())
    if isinstance(car, _core.BasCar):
        return _core.BasProblem(car, cycle, _core.HybridOptions())
    return _core.SeriesProblem(car, cycle, _core.HybridOptions())


def kernel_figures(problem, repeats: int) -> dict:
    """The default strategy's evaluation without history [µs]."""
    if isinstance(problem, _core.ConventionalProblem):
        ns = problem.time_evaluations(max(repeats, 100))
        return {"kernel_us": min(ns) / 1e3}
    out = {"kernel_us": best_ms(problem.evaluate_rule, repeats) * 1e3}
    genes = problem.rule_genes()
    out["kernel_controls_us"] = min(problem.time_evaluations(genes, max(repeats, 100))) / 1e3
    return out


def simulate_loaded(car, cycle, history: bool):
    """hevcpp.simulate over a loaded car; None where this version refuses one."""
    try:
        hevcpp.simulate(car, cycle, history=history)
    except (TypeError, ValueError):
        return None
    return lambda: hevcpp.simulate(car, cycle, history=history)


def case(vehicle: str, cycle_name: str, repeats: int) -> dict:
    out: dict = {}
    out["load_ms"] = best_ms(lambda: hevcpp.load_vehicle(vehicle), repeats)
    out["cycle_load_ms"] = best_ms(lambda: hevcpp.load_cycle(cycle_name), repeats)
    car, cycle = hevcpp.load_vehicle(vehicle), hevcpp.load_cycle(cycle_name)
    t = time.perf_counter()
    problem = make_problem(car, cycle)
    out["first_build_ms"] = (time.perf_counter() - t) * 1e3
    out["steps"] = problem.steps
    slow = isinstance(car, _core.SeriesCar) and out["first_build_ms"] > 20  # the cube is not reused
    build_repeats = ROUNDS if slow else repeats
    out["build_ms"] = best_ms(lambda: make_problem(car, cycle), build_repeats)
    if isinstance(car, _core.SeriesCar):
        out["series_second_build_ms"] = out["build_ms"]
    if isinstance(car, _core.SeriesCar) and hasattr(_core.OopCube, "cached"):
        # The cube from OopCube.cached (the lookup included), handed to the constructor.
        options = _core.HybridOptions()
        shared = lambda: _core.SeriesProblem(car, cycle, options, _core.OopCube.cached(
            car.engine, car.generator, car.oop_options(_core.OopTarget.fuel)))
        shared()
        out["build_with_cached_cube_ms"] = best_ms(shared, repeats)
    out.update(kernel_figures(problem, repeats))
    for key, history in (("simulate_ms", True), ("simulate_no_history_ms", False)):
        f = simulate_loaded(car, cycle, history)
        out[key] = best_ms(f, build_repeats) if f else None
    out["simulate_preset_ms"] = best_ms(lambda: hevcpp.simulate(vehicle, cycle_name), build_repeats)
    kernel_ms = out["kernel_us"] / 1e3
    out["ratios"] = {
        "build_ns_per_step": out["build_ms"] * 1e6 / out["steps"],
        "build_over_kernel": out["build_ms"] / kernel_ms,
        "simulate_over_kernel": out["simulate_ms"] / kernel_ms if out["simulate_ms"] else None,
        "simulate_preset_over_kernel": out["simulate_preset_ms"] / kernel_ms,
    }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=200, help="runs per figure; the fastest is kept")
    parser.add_argument("--cycle", default="udds")
    parser.add_argument("--vehicles", default="conventional-si,parallel-si,series-si")
    args = parser.parse_args()
    out: dict = {"_machine": {"cpus": os.cpu_count(), "processor": platform.processor() or platform.machine(),
                              "python": platform.python_version(), "repeats": args.repeats}}
    for vehicle in args.vehicles.split(","):
        out[f"{vehicle}/{args.cycle}"] = case(vehicle, args.cycle, args.repeats)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

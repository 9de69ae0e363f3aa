"""Fast-kernel speed: ns per time step (median of many single evaluations) and batch throughput.

    python benchmarks/kernel.py [--repeats N] [--population N] [--batch-repeats N] [--cycles nedc,wltc-3b]

Prints one JSON object keyed `vehicle/cycle`. Single evaluations are timed in C++ (no Python per
evaluation) on one core; setup (loading files, precomputing the per-cycle demand) is timed
separately as `setup_ms`. Hybrids add `evals_per_s_1thread` and `evals_per_s_2threads` for
`evaluate_batch` on a seeded population of random feasible control vectors (the fastest of
`--batch-repeats` runs per thread count).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

import hevcpp


def single(problem, repeats: int, *controls) -> dict:
    problem.time_evaluations(*controls, max(10, repeats // 10))  # warm caches
    ns = problem.time_evaluations(*controls, repeats)
    median = statistics.median(ns)
    return {
        "steps": problem.steps,
        "ns_per_step": median / problem.steps,
        "ns_per_step_min": min(ns) / problem.steps,
        "us_per_evaluation": median / 1e3,
        "evaluations": repeats,
    }


def conventional(vehicle: str, cycle: str, repeats: int) -> dict:
    t0 = time.perf_counter()
    problem = hevcpp.ConventionalProblem(hevcpp.load_vehicle(vehicle), hevcpp.load_cycle(cycle), hevcpp.SimOptions())
    setup_ms = (time.perf_counter() - t0) * 1e3
    return {**single(problem, repeats), "setup_ms": setup_ms}


def hybrid(vehicle: str, cycle: str, repeats: int, population: int, batch_repeats: int) -> dict:
    t0 = time.perf_counter()
    make = hevcpp.series_problem if vehicle.startswith("series") else hevcpp.parallel_problem
    problem = make(vehicle, cycle)
    setup_ms = (time.perf_counter() - t0) * 1e3
    lo, hi = problem.bounds()
    rng = np.random.default_rng(2026)
    pop = lo + (hi - lo) * rng.random((population, problem.dimension))
    out = single(problem, repeats, pop[0])
    for threads in (1, 2):
        problem.evaluate_batch(pop[:200], threads)  # warm up the thread pool
        seconds = []
        for _ in range(batch_repeats):
            t = time.perf_counter()
            problem.evaluate_batch(pop, threads)
            seconds.append(time.perf_counter() - t)
        # the fastest run: the one least disturbed by other work on a shared machine
        out[f"evals_per_s_{threads}thread{'s' if threads > 1 else ''}"] = population / min(seconds)
    out["speedup_2threads"] = out["evals_per_s_2threads"] / out["evals_per_s_1thread"]
    out["genes"] = problem.dimension
    out["population"] = population
    out["batch_repeats"] = batch_repeats
    out["setup_ms"] = setup_ms
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3000)
    parser.add_argument("--population", type=int, default=10000)
    parser.add_argument("--batch-repeats", type=int, default=3, help="timed evaluate_batch runs per thread count (the fastest counts)")
    parser.add_argument("--cycles", default="nedc,wltc-3b,artemis-urban")
    args = parser.parse_args()
    out = {"_machine": {"cpus": os.cpu_count()}}
    for cycle in args.cycles.split(","):
        for vehicle in ("conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss"):
            out[f"{vehicle}/{cycle}"] = conventional(vehicle, cycle, args.repeats)
        for vehicle in ("parallel-ci", "parallel-si", "series-ci", "series-si"):
            out[f"{vehicle}/{cycle}"] = hybrid(vehicle, cycle, args.repeats, args.population, args.batch_repeats)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

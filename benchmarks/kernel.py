"""Fast-kernel speed: ns per time step of single evaluations, and batch throughput.

    python benchmarks/kernel.py [--repeats N] [--population N] [--rounds N] [--cycles nedc,wltc-3b]

Prints one JSON object keyed `vehicle/cycle`. Single evaluations are timed in C++ (no Python per
evaluation) on one core. Hybrids add `evals_per_s_1thread` and `evals_per_s_2threads` for
`evaluate_batch` on a seeded population of random feasible control vectors. Setup (loading
files, precomputing the per-cycle demand) is timed separately as `setup_ms`.

On a shared machine other work slows whole stretches of time, so every figure is measured in
`--rounds` rounds spread over seconds: a block of single evaluations, then (hybrids) one batch
on 1 thread and one on 2. `ns_per_step` is the fastest block's median and the batch figures the
fastest run of each; `ns_per_step_median_all` is the median over every evaluation.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np

import hevcpp


class Single:
    """Blocks of single evaluations of one control vector, timed in C++."""

    def __init__(self, problem, controls, repeats: int, rounds: int):
        self.problem, self.controls = problem, controls
        self.block = max(1, repeats // rounds)
        self.medians: list[float] = []
        self.every: list[float] = []
        problem.time_evaluations(*controls, max(10, repeats // 10))  # warm caches

    def run_block(self) -> None:
        ns = self.problem.time_evaluations(*self.controls, self.block)
        self.medians.append(statistics.median(ns))
        self.every.extend(ns)

    def figures(self) -> dict:
        steps = self.problem.steps
        best = min(self.medians)
        return {
            "steps": steps,
            "ns_per_step": best / steps,
            "ns_per_step_median_all": statistics.median(self.every) / steps,
            "ns_per_step_min": min(self.every) / steps,
            "us_per_evaluation": best / 1e3,
            "evaluations": len(self.every),
        }


def conventional(vehicle: str, cycle: str, repeats: int, rounds: int) -> dict:
    t0 = time.perf_counter()
    problem = hevcpp.ConventionalProblem(hevcpp.load_vehicle(vehicle), hevcpp.load_cycle(cycle), hevcpp.SimOptions())
    setup_ms = (time.perf_counter() - t0) * 1e3
    single = Single(problem, (), repeats, rounds)
    for _ in range(rounds):
        single.run_block()
        time.sleep(0.2)  # spread the blocks in time
    return {**single.figures(), "setup_ms": setup_ms}


def fastsim_fusion() -> str:
    """FASTSim's 2012 Ford Fusion imported (hevcpp.io.from_fastsim): the efficiency-curve engine on
    a gearless gearbox, against the map engines of the presets."""
    import pathlib
    import tempfile

    import hevcpp.io

    yaml = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data" / "fastsim" / "2012_Ford_Fusion.yaml"
    return str(hevcpp.io.from_fastsim(yaml, tempfile.mkdtemp(prefix="kernel-fusion-")))


def hybrid(vehicle: str, cycle: str, repeats: int, population: int, rounds: int) -> dict:
    t0 = time.perf_counter()
    problem = hevcpp.hybrid_problem(vehicle, cycle)
    setup_ms = (time.perf_counter() - t0) * 1e3
    lo, hi = problem.bounds()
    rng = np.random.default_rng(2026)
    pop = lo + (hi - lo) * rng.random((population, problem.dimension))
    single = Single(problem, (pop[0],), repeats, rounds)
    for threads in (1, 2):
        problem.evaluate_batch(pop[:200], threads)  # warm up the thread pool
    seconds = {1: [], 2: []}
    for _ in range(rounds):
        time.sleep(0.2)  # a pause after the batches: both cores busy lower the clock for a while
        single.run_block()
        for threads in (1, 2):
            t = time.perf_counter()
            problem.evaluate_batch(pop, threads)
            seconds[threads].append(time.perf_counter() - t)
    out = single.figures()
    out["evals_per_s_1thread"] = population / min(seconds[1])
    out["evals_per_s_2threads"] = population / min(seconds[2])
    out["speedup_2threads"] = out["evals_per_s_2threads"] / out["evals_per_s_1thread"]
    out["genes"] = problem.dimension
    out["population"] = population
    out["rounds"] = rounds
    out["setup_ms"] = setup_ms
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3000, help="single evaluations per case, over all rounds")
    parser.add_argument("--population", type=int, default=10000)
    parser.add_argument("--rounds", type=int, default=5, help="rounds of measurement per case, spread in time")
    parser.add_argument("--cycles", default="nedc,wltc-3b,artemis-urban")
    args = parser.parse_args()
    out = {"_machine": {"cpus": os.cpu_count()}}
    for cycle in args.cycles.split(","):
        for vehicle in ("conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss"):
            out[f"{vehicle}/{cycle}"] = conventional(vehicle, cycle, args.repeats, args.rounds)
        out[f"fastsim-fusion/{cycle}"] = conventional(fastsim_fusion(), cycle, args.repeats, args.rounds)
        for vehicle in ("parallel-ci", "parallel-si", "series-ci", "series-si", "bas-ci"):
            out[f"{vehicle}/{cycle}"] = hybrid(vehicle, cycle, args.repeats, args.population, args.rounds)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

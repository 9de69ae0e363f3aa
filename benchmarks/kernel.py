"""Fast-kernel speed: ns per time step, median of many single evaluations. Prints one JSON object.

    python benchmarks/kernel.py [--repeats N] [--cycles nedc,wltc-3b]

Each key is `vehicle/cycle`; the timing loop runs in C++ (no Python per evaluation), on one core.
Setup (loading files, precomputing the per-cycle demand) is timed separately as `setup_ms`.
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import hevcpp


def bench(vehicle: str, cycle: str, repeats: int) -> dict:
    t0 = time.perf_counter()
    problem = hevcpp.ConventionalProblem(hevcpp.load_vehicle(vehicle), hevcpp.load_cycle(cycle), hevcpp.SimOptions())
    setup_ms = (time.perf_counter() - t0) * 1e3
    problem.time_evaluations(max(10, repeats // 10))  # warm caches
    ns = problem.time_evaluations(repeats)
    median = statistics.median(ns)
    return {
        "steps": problem.steps,
        "ns_per_step": median / problem.steps,
        "ns_per_step_min": min(ns) / problem.steps,
        "us_per_evaluation": median / 1e3,
        "evaluations": repeats,
        "setup_ms": setup_ms,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=3000)
    parser.add_argument("--cycles", default="nedc,wltc-3b,artemis-urban")
    args = parser.parse_args()
    out = {}
    for vehicle in ("conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss"):
        for cycle in args.cycles.split(","):
            out[f"{vehicle}/{cycle}"] = bench(vehicle, cycle, args.repeats)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

"""Fast-kernel speed: ns per time step of single evaluations, and batch throughput.

    python benchmarks/kernel.py [--repeats N] [--population N] [--rounds N] [--cycles nedc,wltc-3b] [--vehicles a,b]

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
import pathlib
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
    import tempfile

    import hevcpp.io

    yaml = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data" / "fastsim" / "2012_Ford_Fusion.yaml"
    return str(hevcpp.io.from_fastsim(yaml, tempfile.mkdtemp(prefix="kernel-fusion-")))


def fastsim_fusion_map(torque_points: int = 53) -> str:
    """The same Fusion (body, gearless gearbox) with its engine as a speed × torque map of the shipped
    maps' size: the curve engine's speed rows by a uniform torque axis of `torque_points` points (the
    shipped 1.8 l SI map has 53) from the motoring to the highest full-load torque, fuel
    P/η(P/P_rated) at every node from the file's curve, zero at and below zero torque (the curve's
    idle fuel power is zero), full load P_rated/ω. The map engine's kernel cost on the curve's car."""
    folder = pathlib.Path(fastsim_fusion()).parent
    curve = json.loads((folder / "engine.json").read_text())
    rated = curve["rated_power_kw"] * 1e3
    w = np.asarray(hevcpp.Engine.load(str(folder / "engine.json")).speed_axis)
    t_mot = min(curve["motoring_torque_nm"])
    t_max = rated / w
    torque = np.linspace(t_mot, t_max.max(), torque_points)
    p = np.outer(w, np.maximum(torque, 0.0))
    eta = np.interp(p / rated, curve["power_fraction"], curve["efficiency"])
    fuel_g_per_s = np.where(p > 0, p / eta, 0.0) / (curve["fuel_lhv_mj_per_kg"] * 1e6) * 1e3
    keep = ("format", "format_version", "name", "fuel_type", "fuel_lhv_mj_per_kg", "fuel_density_kg_per_l",
            "idle_speed_rpm", "inertia_kg_m2")
    engine = {k: curve[k] for k in keep} | {
        "form": "map", "displacement_l": 2.5, "speed_rpm": (w * 30 / np.pi).tolist(), "torque_nm": torque.tolist(),
        "fuel_g_per_s": fuel_g_per_s.tolist(), "full_load_torque_nm": t_max.tolist(),
        "motoring_torque_nm": [t_mot] * len(w),
        "warmup": curve["warmup"] | {"cold_friction_torque_nm": [0.0] * len(w)}}
    (folder / "engine.json").write_text(json.dumps(engine))
    return str(folder / "vehicle.json")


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
    parser.add_argument("--vehicles", default="", help="comma-separated entries to run (default: all), "
                        "e.g. conventional-si,fastsim-fusion,fastsim-fusion-map")
    args = parser.parse_args()
    chosen = {v for v in args.vehicles.split(",") if v}

    def wanted(vehicle: str) -> bool:
        return not chosen or vehicle in chosen

    out = {"_machine": {"cpus": os.cpu_count()}}
    for cycle in args.cycles.split(","):
        for vehicle in ("conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss"):
            if wanted(vehicle):
                out[f"{vehicle}/{cycle}"] = conventional(vehicle, cycle, args.repeats, args.rounds)
        # The curve engine and its map twin on the same car, one after the other.
        if wanted("fastsim-fusion"):
            out[f"fastsim-fusion/{cycle}"] = conventional(fastsim_fusion(), cycle, args.repeats, args.rounds)
        if wanted("fastsim-fusion-map"):
            out[f"fastsim-fusion-map/{cycle}"] = conventional(fastsim_fusion_map(), cycle, args.repeats, args.rounds)
        for vehicle in ("parallel-ci", "parallel-si", "series-ci", "series-si", "bas-ci"):
            if wanted(vehicle):
                out[f"{vehicle}/{cycle}"] = hybrid(vehicle, cycle, args.repeats, args.population, args.rounds)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()

"""Every calibrated real-time strategy against its SOC target, NEDC from a cold start: TLM TOT,
TLM REC, TLST and ECMS on the charge-sustaining hybrids, on the fuel target and, where the car has
a CI engine, on the NOx target. Prints one JSON object (and writes it with --out).

    python benchmarks/soc_targets.py [--vehicles parallel-ci,series-ci,...] [--targets fuel,nox]
                                     [--strategies tlm-tot,tlst,...] [--population N]
                                     [--generations N] [--cycle nedc] [--hot] [--out FILE]

Per case: `final_soc`, `soc_error` (final SOC − target), `soc_converged` (the calibration's own
verdict: |error| ≤ 0.001), `fuel_g`, `nox_g`, and on the NOx target `nox_vs_conventional_pct`
against the conventional CI car without Stop&Start on the same cycle and start. The summary counts
the cases within 0.001 of the target and lists those that missed.
"""
from __future__ import annotations

import argparse
import json
import time

import hevcpp

VEHICLES = "parallel-ci,parallel-si,series-ci,series-si,bas-ci"
STRATEGIES = "tlm-tot,tlm-rec,tlst,ecms"


def objective(target: str) -> hevcpp.Objective:
    o = hevcpp.Objective()
    if target == "nox":
        o.fuel_weight, o.nox_weight = 0.0, 1.0
    return o


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicles", default=VEHICLES)
    ap.add_argument("--targets", default="fuel,nox")
    ap.add_argument("--strategies", default=STRATEGIES)
    ap.add_argument("--population", type=int, default=40)
    ap.add_argument("--generations", type=int, default=60)
    ap.add_argument("--cycle", default="nedc")
    ap.add_argument("--hot", action="store_true", help="hot start (default: cold)")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()

    conventional_nox = hevcpp.simulate("conventional-ci", a.cycle, history=False,
                                       hot_start=a.hot).totals.nox_kg
    cases = []
    for vehicle in a.vehicles.split(","):
        for target in a.targets.split(","):
            if target == "nox" and "-ci" not in vehicle:
                continue  # the SI engine has no NOx map
            problem = hevcpp.hybrid_problem(vehicle, a.cycle, objective=objective(target), hot_start=a.hot)
            for strategy in a.strategies.split(","):
                t0 = time.perf_counter()
                r = hevcpp.calibrate(problem, strategy, population=a.population, generations=a.generations,
                                     progress=False)
                e = r.evaluation
                row = {"vehicle": vehicle, "target": target, "strategy": strategy,
                       "final_soc": e.final_soc, "soc_error": e.final_soc - problem.soc_target,
                       "soc_converged": bool(r.soc_converged), "fuel_g": 1e3 * e.fuel_kg, "nox_g": 1e3 * e.nox_kg,
                       "wall_s": round(time.perf_counter() - t0, 2)}
                if target == "nox":
                    row["nox_vs_conventional_pct"] = 100.0 * (e.nox_kg / conventional_nox - 1.0)
                cases.append(row)
    met = [c for c in cases if abs(c["soc_error"]) <= 1e-3]
    out = {"cycle": a.cycle, "start": "hot" if a.hot else "cold", "population": a.population,
           "generations": a.generations, "conventional_nox_g": 1e3 * conventional_nox,
           "cases": cases, "met": len(met), "total": len(cases),
           "missed": [f"{c['vehicle']}:{c['target']}:{c['strategy']}" for c in cases if c not in met],
           "flagged_consistently": all(c["soc_converged"] == (abs(c["soc_error"]) <= 1e-3) for c in cases)}
    text = json.dumps(out, indent=1)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()

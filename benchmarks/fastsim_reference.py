"""FASTSim's own fuel figures for the vehicles that tests/test_fastsim.py imports.

    /tmp/fsvenv/bin/python benchmarks/fastsim_reference.py [--out tests/data/fastsim/reference.json]

Runs where the `fastsim` package is installed (`pip install hevcpp[fastsim]`, FASTSim 3.1.0); hevcpp
itself is not needed. For each vehicle fixture in tests/data/fastsim/ it writes FASTSim's fuel on
UDDS and HWFET (FASTSim's own cycle files, `SimDrive(veh, cyc).walk()`), the distance and, for
hybrids, the battery's SOC at both ends. Fuel mass is FASTSim's fuel energy over the fuel storage's
specific energy where the file gives it (hevcpp's import assumes 43.2 MJ/kg where it does not,
so the tests compare fuel energy). The vehicles are read from the fixtures, so that the figures belong to the files
the tests import.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys

import fastsim

HERE = pathlib.Path(__file__).resolve().parent.parent / "tests" / "data" / "fastsim"
VEHICLES = ["2012_Ford_Fusion.yaml", "2016_TOYOTA_Prius_Two.yaml"]
CYCLES = ["udds.csv", "hwfet.csv"]


def powertrain(d: dict) -> tuple[str, dict]:
    (kind, body), = d["veh"]["pt_type"].items()
    return kind, body


def run(vehicle: pathlib.Path, cycle: str) -> dict:
    veh = fastsim.Vehicle.from_file(str(vehicle))
    veh.set_save_interval(1)
    sd = fastsim.SimDrive(veh, fastsim.Cycle.from_resource(cycle))
    sd.walk()  # FASTSim 3.1.0 deprecates walk for run; both run the same simulation
    d = sd.to_dict()
    kind, pt = powertrain(d)
    fuel_j = pt["fc"]["state"]["energy_fuel_joules"]
    out = {
        "fuel_j": fuel_j,
        "distance_m": d["veh"]["state"]["dist_meters"],
        "cycle_met": bool(all(d["veh"]["history"]["cyc_met"])),
    }
    lhv = pt["fs"].get("specific_energy_joules_per_kilogram")
    if lhv:
        out["fuel_kg"] = fuel_j / lhv
    if kind == "HEV":
        soc = pt["res"]["history"]["soc"]
        out |= {"soc_start": soc[0], "soc_end": soc[-1]}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=pathlib.Path, default=HERE / "reference.json")
    a = ap.parse_args(argv)
    figures = {v: {c.removesuffix(".csv"): run(HERE / v, c) for c in CYCLES} for v in VEHICLES}
    doc = {
        "fastsim_version": fastsim.__version__,
        "command": "python benchmarks/fastsim_reference.py",
        "method": "fastsim.SimDrive(fastsim.Vehicle.from_file(FIXTURE), fastsim.Cycle.from_resource(CYCLE)).walk(); "
                  "fuel_j = fc.state.energy_fuel_joules",
        "air_density_kg_per_m3": fastsim.Air.get_density(),
        "vehicles": figures,
    }
    a.out.write_text(json.dumps(doc, indent=2) + "\n")
    json.dump(doc, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

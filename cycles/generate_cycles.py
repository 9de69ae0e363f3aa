#!/usr/bin/env python3
"""Build cycles/nedc.csv and copy the other shipped cycles from the shared data folder.

Usage (from the repository root):
    python cycles/generate_cycles.py [--shared PATH]

NEDC is built here from the regulation's operation table; every other cycle is a byte-for-byte
copy of a file in PATH (default <repo>/../shared/data/cycles) under our preset name. Sources,
licences and transformations: cycles/README.md and PATH/PROVENANCE.md.
"""
import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
DEFAULT_SHARED = HERE.parent.parent / "shared" / "data" / "cycles"

# ECE-15 elementary urban cycle, (t s, v km/h) end points of each operation; speed is linear in
# between. The 35 -> 32 km/h gear change at 176-178 s passes 33.5 km/h (the wltp variant chosen in
# PROVENANCE.md), so the following 32 -> 10 km/h deceleration starts at 178 s.
ECE15 = [(0, 0), (11, 0), (15, 15), (23, 15), (25, 10), (28, 0), (49, 0), (54, 15), (56, 15),
         (61, 32), (85, 32), (93, 10), (96, 0), (117, 0), (122, 15), (124, 15), (133, 35),
         (135, 35), (143, 50), (155, 50), (163, 35), (176, 35), (178, 32), (185, 10), (188, 0),
         (195, 0)]
# Extra-urban driving cycle, same convention, times relative to its own start.
EUDC = [(0, 0), (20, 0), (25, 15), (27, 15), (36, 35), (38, 35), (46, 50), (48, 50), (61, 70),
        (111, 70), (119, 50), (188, 50), (201, 70), (251, 70), (286, 100), (316, 100),
        (336, 120), (346, 120), (362, 80), (370, 50), (380, 0), (400, 0)]
ECE_REPEATS = 4
DECIMALS = 4  # 1e-4 km/h: the resolution of the reference trace and of the EPA copies

# shared file name -> preset name shipped in cycles/
COPIES = {
    "artemis_urban.csv": "artemis-urban.csv",
    "artemis_road.csv": "artemis-road.csv",
    "artemis_motorway_150.csv": "artemis-motorway-150.csv",
    "artemis_motorway_130.csv": "artemis-motorway-130.csv",
    "wltc_class3b.csv": "wltc-3b.csv",
    "udds.csv": "udds.csv",
    "hwfet.csv": "hwfet.csv",
    "us06.csv": "us06.csv",
}
HEADER = "time_s,speed_kmh"


def nedc_breakpoints():
    """(t, v) breakpoints of the whole NEDC; each phase's first point repeats the previous
    phase's last one, so it is dropped to keep t strictly increasing."""
    phases = [ECE15] * ECE_REPEATS + [EUDC]
    pts, t0 = [(0, 0)], 0
    for phase in phases:
        pts += [(t0 + t, v) for t, v in phase[1:]]
        t0 += phase[-1][0]
    return np.array(pts, dtype=float).T


def build_nedc():
    """1 Hz NEDC: t = 0..1180 s, speed in km/h rounded to DECIMALS."""
    bt, bv = nedc_breakpoints()
    t = np.arange(0, int(bt[-1]) + 1)
    return t, np.round(np.interp(t, bt, bv), DECIMALS)


def fmt(x):
    # Shortest form of the rounded value: 15, 33.5, 28.8571 (the C++ loader reads plain numbers).
    return f"{x:.{DECIMALS}f}".rstrip("0").rstrip(".")


def nedc_csv_text():
    t, v = build_nedc()
    return "".join([HEADER + "\n"] + [f"{int(ti)},{fmt(vi)}\n" for ti, vi in zip(t, v)])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--shared", type=Path, default=DEFAULT_SHARED,
                    help=f"folder with the shared cycle files (default {DEFAULT_SHARED})")
    args = ap.parse_args(argv)

    (HERE / "nedc.csv").write_text(nedc_csv_text(), newline="\n")
    print(f"wrote {HERE / 'nedc.csv'}")

    if not args.shared.is_dir():
        print(f"{args.shared}: not found; only nedc.csv was regenerated, the copies were left as they are")
        return 0
    missing = [src for src in COPIES if not (args.shared / src).is_file()]
    if missing:
        sys.exit(f"{args.shared}: missing {', '.join(missing)}")
    for src, dst in COPIES.items():
        # The loader reads exactly this header; refuse a source that would not load.
        with open(args.shared / src, newline="") as f:
            if f.readline() != HEADER + "\n":
                sys.exit(f"{args.shared / src}: line 1: header must be '{HEADER}'")
        shutil.copyfile(args.shared / src, HERE / dst)  # values unchanged, byte for byte
        print(f"copied {args.shared / src} -> {HERE / dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

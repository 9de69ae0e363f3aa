"""The thesis' published results, as numbers to print beside ours.

Source: the thesis "A comprehensive methodology for the optimization of the operating strategy of
hybrid electric vehicles", Tab. 5.1 (benchmark optimizer, NEDC) and Tab. 5.2 (not plug-in
hybrids, NEDC, by strategy). Its models and data are not ours: compare reductions and rankings,
not grams. Every reduction is against the conventional car with the same engine *without*
Stop&Start, on the NEDC from a cold start; CO2 is well-to-wheel [g/km], NOx tailpipe [mg/km].
"""
from __future__ import annotations

# The conventional baselines: (vehicle, quantity) -> value.
BASELINES = {
    ("conventional-ci", "co2_wtw_g_per_km"): 139.7,
    ("conventional-ci", "nox_mg_per_km"): 260.0,
    ("conventional-si", "co2_wtw_g_per_km"): 174.9,
}

# Tab. 5.1, benchmark optimizer: (vehicle, target) -> (value, reduction %); the value is CO2 [g/km]
# under the fuel target and NOx [mg/km] under the NOx target.
TAB_5_1 = {
    ("parallel-ci", "fuel"): (120.4, -13.8), ("parallel-ci", "nox"): (108.5, -58.3),
    ("parallel-ci-plugin", "fuel"): (79.4, -43.2), ("parallel-ci-plugin", "nox"): (13.6, -94.8),
    ("series-ci", "fuel"): (119.6, -14.4), ("series-ci", "nox"): (131.7, -49.3),
    ("series-ci-plugin", "fuel"): (55.3, -60.4), ("series-ci-plugin", "nox"): (0.0, -100.0),
    ("parallel-si", "fuel"): (142.7, -18.4), ("parallel-si-plugin", "fuel"): (76.8, -56.1),
    ("series-si", "fuel"): (126.8, -27.5), ("series-si-plugin", "fuel"): (54.2, -69.0),
}

# Tab. 5.2, not plug-in hybrids: (vehicle, target) -> {method: reduction % of the target's quantity}.
TAB_5_2 = {
    ("parallel-ci", "fuel"): {"bo": -13.8, "tlm-tot": -13.7, "tlm-rec": -13.2, "tlst": -12.4},
    ("series-ci", "fuel"): {"bo": -14.4, "tlm-tot": -11.8, "tlm-rec": -11.0, "tlst": -7.5},
    ("parallel-si", "fuel"): {"bo": -18.4, "tlm-tot": -18.2, "tlm-rec": -16.4, "tlst": -15.4},
    ("series-si", "fuel"): {"bo": -27.5, "tlm-tot": -22.4, "tlm-rec": -26.4, "tlst": -11.2},
    ("parallel-ci", "nox"): {"bo": -58.3, "tlm-tot": -57.5, "tlm-rec": -42.6, "tlst": -2.6},
    ("series-ci", "nox"): {"bo": -49.3, "tlm-tot": -43.6, "tlm-rec": -44.3, "tlst": -36.7},
}

# The thesis' baseline of each hybrid (the conventional car with its engine, no Stop&Start).
BASELINE_OF = {v: "conventional-ci" if "-ci" in v else "conventional-si" for v, _ in TAB_5_1}


def reduction(vehicle: str, target: str, method: str, cycle: str, start: str, baseline_vehicle: str):
    """The thesis' reduction [%] for this case against this baseline, or None where the thesis
    has none (another cycle, start, baseline or method)."""
    if cycle != "nedc" or start != "cold" or BASELINE_OF.get(vehicle) != baseline_vehicle:
        return None
    if (vehicle, target) in TAB_5_2 and method in TAB_5_2[(vehicle, target)]:
        return TAB_5_2[(vehicle, target)][method]
    if method == "bo" and (vehicle, target) in TAB_5_1:
        return TAB_5_1[(vehicle, target)][1]
    return None

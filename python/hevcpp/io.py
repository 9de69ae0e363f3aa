"""FASTSim 3 vehicles as hevcpp files (docs/fastsim.md has the field-by-field mapping).

>>> import hevcpp.io
>>> vehicle = hevcpp.io.from_fastsim("2012_Ford_Fusion.yaml", "fusion/")   # doctest: +SKIP
>>> hevcpp.simulate(str(vehicle), "udds", hot_start=True)                  # doctest: +SKIP

A conventional FASTSim vehicle becomes a conventional hevcpp car, a hybrid (FASTSim's HEV) a
parallel P2 hybrid. FASTSim's components describe efficiency over output power, without shaft
speeds, so the import uses the forms made for them: an `efficiency_curve` engine, a `gearless`
gearbox whose input shaft turns at ENGINE_SPEED_RPM, and a machine whose map at that speed is
FASTSim's curve, exactly. Road-load conventions are kept by vehicle parameters (FASTSim's g and air
density), not by changing the data. A FASTSim feature without a counterpart is an error naming it.

The FASTSim package is never needed: the YAML file is read with PyYAML.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import tempfile
from typing import Any

# FASTSim 3.1.0's constants for the road load: uc::ACC_GRAV and Air::get_density(None, None), the
# density of air at FASTSim's standard temperature and elevation (fastsim.Air.get_density()).
FASTSIM_GRAVITY_M_PER_S2 = 9.8
FASTSIM_AIR_DENSITY_KG_PER_M3 = 1.1728476932776806
# FASTSim's components have no shaft speed; the imported powertrain turns at this one speed (any
# speed gives the same fuel: the engine and machine depend on power alone).
ENGINE_SPEED_RPM = 2000.0
# Where the fuel storage gives no specific energy (FASTSim's HEV files): gasoline, as its
# conventional car's file states it.
DEFAULT_LHV_MJ_PER_KG = 43.2
# Only litres per 100 km and CO2 use the density; FASTSim files carry none.
FUEL_DENSITY_KG_PER_L = {"gasoline": 0.749, "diesel": 0.832}
# The battery: cells of this voltage in series to this pack voltage; the cell resistance gives
# FASTSim's constant efficiency at BATTERY_REFERENCE_SHARE of the machine's rated power.
CELL_VOLTAGE_V = 3.6
CELLS_IN_SERIES = 60
BATTERY_REFERENCE_SHARE = 0.2


def _error(path: pathlib.Path | str, field: str, rule: str) -> Exception:
    from . import InputError

    return InputError(f"{path}: {field}: {rule}")


class _Yaml:
    """The FASTSim document with the keys it reads, so that an unexpected shape names its field."""

    def __init__(self, path: pathlib.Path, doc: Any, prefix: str = ""):
        self.path, self.doc, self.prefix = path, doc, prefix

    def field(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def has(self, key: str) -> bool:
        return isinstance(self.doc, dict) and self.doc.get(key) is not None

    def get(self, key: str, default: Any = None) -> Any:
        return self.doc.get(key, default) if isinstance(self.doc, dict) else default

    def sub(self, key: str) -> "_Yaml":
        value = self.get(key)
        if not isinstance(value, dict):
            raise _error(self.path, self.field(key), "must be a mapping")
        return _Yaml(self.path, value, self.field(key))

    def number(self, key: str, lo: float | None = None, hi: float | None = None) -> float:
        value = self.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _error(self.path, self.field(key), f"must be a number (got {value!r})")
        value = float(value)
        if (lo is not None and value < lo) or (hi is not None and value > hi) or value != value:
            raise _error(self.path, self.field(key), f"must lie in [{lo}, {hi}] (got {value})")
        return value

    def fail(self, key: str, rule: str) -> Exception:
        return _error(self.path, self.field(key), rule)


def read_fastsim(path: str | pathlib.Path) -> dict:
    """The FASTSim vehicle file as a dict (PyYAML; FASTSim writes plain YAML)."""
    import yaml

    p = pathlib.Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise _error(p, "file", f"cannot be read ({e})") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise _error(p, "file", f"is not YAML ({e})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("pt_type"), dict):
        raise _error(p, "pt_type", "must be a FASTSim 3 vehicle file (a mapping with pt_type)")
    return doc


# ------------------------------------------------------------------------ features without a counterpart

def _unsupported(v: _Yaml) -> list[str]:
    """Every FASTSim feature in the file that hevcpp cannot represent, as `field (what)`."""
    out = []
    pt_kind, = v.get("pt_type").keys()
    pt = v.sub("pt_type").sub(pt_kind)
    if pt_kind not in ("Conv", "HEV"):
        out.append(f"pt_type.{pt_kind} (only Conv and HEV vehicles are imported)")
        return out
    for key, what in (("cabin", "cabin thermal model"), ("hvac", "HVAC system")):
        if v.get(key) not in (None, "None"):
            out.append(f"{key} ({what})")
    for comp, what in (("fc", "engine thermal model"), ("res", "battery thermal model")):
        c = pt.get(comp)
        if isinstance(c, dict) and c.get("thrml") not in (None, "None"):
            out.append(f"{pt.field(comp)}.thrml ({what})")
    fc = pt.get("fc", {})
    interp = fc.get("eff_interp_from_pwr_out", {})
    if not (isinstance(interp, dict) and interp.get("strategy") == "Linear" and "data" in interp):
        out.append(f"{pt.field('fc')}.eff_interp_from_pwr_out (only a linear 1-D curve over power)")
    tx = pt.get("transmission", {}).get("eff_interp")
    if not _constant(tx):
        out.append(f"{pt.field('transmission')}.eff_interp (only a constant efficiency)")
    if pt_kind == "Conv":
        if pt.get("pt_cntrl") != "Normal":
            out.append(f"{pt.field('pt_cntrl')} (only the Normal controller: engine always on)")
        if (pt.get("dfco_cntrl") or {}).get("dfco_enabled"):
            out.append(f"{pt.field('dfco_cntrl')}.dfco_enabled (FASTSim's deceleration fuel cut-off)")
    else:
        if not _constant(pt.get("res", {}).get("eff_interp")):
            out.append(f"{pt.field('res')}.eff_interp (only a constant battery efficiency)")
        em = pt.get("em", {}).get("eff_interp_achieved", {})
        if not (isinstance(em, dict) and em.get("strategy") == "Linear" and "data" in em):
            out.append(f"{pt.field('em')}.eff_interp_achieved (only a linear 1-D curve over power)")
        if pt.get("aux_cntrl") != "AuxOnResPriority":
            out.append(f"{pt.field('aux_cntrl')} (auxiliaries are drawn from the battery only)")
    return out


def _constant(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) or (
        isinstance(x, dict) and set(x) == {"Constant"} and isinstance(x["Constant"], (int, float)))


def _constant_value(x: Any) -> float:
    return float(x["Constant"] if isinstance(x, dict) else x)


# ------------------------------------------------------------------------------------ components

def _curve(v: _Yaml, key: str) -> tuple[list[float], list[float]]:
    data = v.sub(key).sub("data")
    grid, values = data.get("grid"), data.get("values")
    if not (isinstance(grid, list) and len(grid) == 1 and isinstance(values, list) and len(grid[0]) == len(values) >= 2):
        raise data.fail("grid", "must be one axis with one value per point")
    x, y = [float(g) for g in grid[0]], [float(e) for e in values]
    if x[0] != 0.0 or x[-1] != 1.0:
        raise data.fail("grid", f"must run from 0 to 1 (output power over rated power; got {x[0]} to {x[-1]})")
    if min(y) < 0.01 or max(y) > 1:
        raise data.fail("values", "efficiencies must lie in [0.01, 1]")
    return x, y


def _fuel(pt: _Yaml) -> tuple[str, float]:
    fs = pt.sub("fs")
    kind = str(fs.get("fuel_type") or "gasoline").lower()
    if kind not in FUEL_DENSITY_KG_PER_L:
        raise fs.fail("fuel_type", f"must be gasoline or diesel (got {kind})")
    lhv = fs.number("specific_energy_joules_per_kilogram", 1e7, 1.5e8) / 1e6 if fs.has(
        "specific_energy_joules_per_kilogram") else DEFAULT_LHV_MJ_PER_KG
    return kind, lhv


def _engine(pt: _Yaml, name: str) -> dict:
    fc = pt.sub("fc")
    x, eta = _curve(fc, "eff_interp_from_pwr_out")
    p_rated = fc.number("pwr_out_max_watts", 1.0, 5e6)
    w = ENGINE_SPEED_RPM
    speeds = [0.9 * w, w, 1.1 * w]  # the map's speed range; the engine runs at w
    t_rated = p_rated / (w * 3.141592653589793 / 30)
    fuel, lhv = _fuel(pt)
    return {
        "format": "hevcpp-engine", "format_version": 1, "form": "efficiency_curve",
        "name": f"{name} engine",
        "provenance": "imported from FASTSim 3 (pt_type.*.fc) by hevcpp.io.from_fastsim",
        "fuel_type": fuel, "fuel_lhv_mj_per_kg": lhv, "fuel_density_kg_per_l": FUEL_DENSITY_KG_PER_L[fuel],
        "idle_speed_rpm": w, "inertia_kg_m2": 0.0,
        "speed_rpm": speeds,
        "rated_power_kw": p_rated / 1e3,
        "power_fraction": x, "efficiency": eta,
        "idle_fuel_power_kw": fc.number("pwr_idle_fuel_watts", 0.0, 1e6) / 1e3 if fc.has("pwr_idle_fuel_watts") else 0.0,
        # FASTSim has no engine braking: the drag only bounds the map and is never reached.
        "motoring_torque_nm": [-0.02 * t_rated] * len(speeds),
        # FASTSim's engine without a thermal model is always hot: no cold friction.
        "warmup": {"thermal_capacity_j_per_k": 1e5, "heat_fraction": 0.3, "heat_loss_w_per_k": 10.0,
                   "warm_temperature_k": 363.15, "cold_temperature_k": 298.15,
                   "cold_friction_torque_nm": [0.0] * len(speeds), "cold_friction_exponent": 1.0},
        "notes": {"fastsim_pwr_out_max_init_watts": fc.get("pwr_out_max_init_watts"),
                  "fastsim_pwr_ramp_lag_seconds": fc.get("pwr_ramp_lag_seconds"),
                  "not_modelled": "FASTSim's transient power ramp (full power is available at once)"},
    }


def _gearbox(pt: _Yaml, name: str) -> dict:
    tx = pt.sub("transmission")
    return {
        "format": "hevcpp-gearbox", "format_version": 1, "form": "gearless", "name": f"{name} transmission",
        "provenance": "imported from FASTSim 3 (pt_type.*.transmission) by hevcpp.io.from_fastsim",
        "fixed_input_speed_rpm": ENGINE_SPEED_RPM,
        "efficiency": _constant_value(tx.get("eff_interp")),
        "input_inertia_kg_m2": 0.0, "output_inertia_kg_m2": 0.0,
    }


def _wheel(ch: _Yaml) -> dict:
    return {
        "format": "hevcpp-wheel", "format_version": 1,
        "tyre": str(ch.get("tire_code") or "FASTSim chassis"),
        "dynamic_radius_m": ch.number("wheel_radius_meters", 0.1, 1.5),
        "inertia_kg_m2": ch.number("wheel_inertia_kilogram_square_meters", 0.0, 50.0),
    }


def _machine(pt: _Yaml, name: str) -> dict:
    """FASTSim's η(P/P_rated) on the gearbox input shaft at ENGINE_SPEED_RPM: torque nodes at the
    curve's points there, so the map is FASTSim's curve exactly at that speed (η linear in power)."""
    em = pt.sub("em")
    x, eta = _curve(em, "eff_interp_achieved")
    p_max = em.number("pwr_out_max_watts", 1.0, 5e6)
    w = ENGINE_SPEED_RPM * 3.141592653589793 / 30
    t_max = p_max / w
    torque = sorted({-f * t_max for f in x} | {f * t_max for f in x})
    speeds_rad = [0.0, w, 2 * w]

    def eff(speed: float, t: float) -> float:
        frac = min(abs(t) * speed / p_max, 1.0)
        for i in range(1, len(x)):
            if frac <= x[i]:
                return eta[i - 1] + (eta[i] - eta[i - 1]) * (frac - x[i - 1]) / (x[i] - x[i - 1])
        return eta[-1]

    return {
        "format": "hevcpp-machine", "format_version": 1, "name": f"{name} machine",
        "provenance": "imported from FASTSim 3 (pt_type.HEV.em) by hevcpp.io.from_fastsim",
        "inertia_kg_m2": 0.0,
        "speed_rpm": [s * 30 / 3.141592653589793 for s in speeds_rad],
        "torque_nm": torque,
        "efficiency": [[eff(s, t) for t in torque] for s in speeds_rad],
        # Rated torque up to the shaft's speed, rated power above.
        "max_motoring_torque_nm": [t_max, t_max, t_max / 2],
        "max_generating_torque_nm": [t_max, t_max, t_max / 2],
    }


def _battery(pt: _Yaml) -> tuple[dict, dict, float]:
    res = pt.sub("res")
    energy_j = res.number("energy_capacity_joules", 3.6e3, 3.6e9)
    eta = _constant_value(res.get("eff_interp"))
    p_max = res.number("pwr_out_max_watts", 1.0, 1e8)
    ns = CELLS_IN_SERIES
    capacity_ah = energy_j / (ns * CELL_VOLTAGE_V * 3600)
    # One-way efficiency η = V/V_oc ≈ 1 − R·P/V_oc² at the reference power.
    p_ref = BATTERY_REFERENCE_SHARE * pt.sub("em").number("pwr_out_max_watts", 1.0, 5e6) / ns
    r_cell = max(1e-6, (1 - eta) * CELL_VOLTAGE_V ** 2 / p_ref)
    soc, temps = [0.0, 1.0], [250.0, 350.0]

    def grid(value: float) -> list[list[float]]:  # [temperature][soc], constant
        return [[value] * len(soc) for _ in temps]

    cell = {
        "format": "hevcpp-cell", "format_version": 1, "name": "FASTSim battery cell",
        "provenance": "imported from FASTSim 3 (pt_type.HEV.res) by hevcpp.io.from_fastsim: constant open-circuit "
                      "voltage; the resistance gives FASTSim's constant efficiency at the reference power",
        "capacity_ah": capacity_ah, "nominal_voltage_v": CELL_VOLTAGE_V, "mass_kg": 1.0,
        "specific_heat_j_per_kg_k": 1000.0,
        "max_discharge_power_w": min(p_max / ns, 1e5), "max_charge_power_w": min(p_max / ns, 1e5),
        "soc": soc, "temperature_k": temps,
        "ocv_v": grid(CELL_VOLTAGE_V), "r_ohm_ohm": grid(r_cell), "r_ct_ohm": grid(1e-6), "c_dl_f": grid(1.0),
    }
    soc_min, soc_max = res.number("min_soc", 0.0, 1.0), res.number("max_soc", 0.0, 1.0)
    pack = {
        "cell": "cell.json", "cells_in_series": ns, "strings_in_parallel": 1,
        "soc_min": soc_min, "soc_max": soc_max, "soc_derating_band": 0.0,
        "temperature_max_k": 400.0, "temperature_derating_band_k": 0.0,
        "fan_on_temperature_k": 400.0, "fan_conductance_w_per_k": 0.0, "passive_conductance_w_per_k": 10.0,
    }
    state = res.get("state") or {}
    soc_start = float(state.get("soc", (soc_min + soc_max) / 2))
    return cell, pack, min(max(soc_start, soc_min), soc_max)


def fastsim_documents(path: str | pathlib.Path) -> dict[str, dict]:
    """The hevcpp files (name → JSON document) that describe the FASTSim vehicle in `path`."""
    p = pathlib.Path(path)
    v = _Yaml(p, read_fastsim(p))
    missing = _unsupported(v)
    if missing:
        raise _error(p, ", ".join(m.split(" (")[0] for m in missing),
                     "FASTSim features without a counterpart in hevcpp: " + "; ".join(missing))
    pt_kind, = v.get("pt_type").keys()
    pt = v.sub("pt_type").sub(pt_kind)
    ch = v.sub("chassis")
    name = str(v.get("name") or p.stem)
    vehicle: dict[str, Any] = {
        "format": "hevcpp-vehicle", "format_version": 1, "name": name,
        "provenance": f"imported from FASTSim 3 ({p.name}) by hevcpp.io.from_fastsim; docs/fastsim.md",
        "architecture": "conventional" if pt_kind == "Conv" else "parallel",
        "mass_kg": v.number("mass_kilograms", 50, 1e5),
        "cw_a_m2": ch.number("drag_coef", 0, 5) * ch.number("frontal_area_square_meters", 0, 20),
        "rolling_resistance": ch.number("wheel_rr_coef", 0, 0.1),
        "air_density_kg_per_m3": FASTSIM_AIR_DENSITY_KG_PER_M3,
        "gravity_m_per_s2": FASTSIM_GRAVITY_M_PER_S2,
        "engine": "engine.json", "gearbox": "gearbox.json", "wheel": "wheel.json",
        "wheel_count": int(ch.number("num_wheels", 1, 64)),
        "final_drive_ratio": 1.0, "final_drive_efficiency": 1.0,
        "auxiliary_power_w": v.number("pwr_aux_base_watts", 0, 50000),
        "fuel_cutoff": False,
    }
    docs = {"engine.json": _engine(pt, name), "gearbox.json": _gearbox(pt, name), "wheel.json": _wheel(ch)}
    notes = {"not_modelled": ["FASTSim's transient engine power ramp (pwr_out_max_init, pwr_ramp_lag)",
                              "FASTSim's tyre-grip traction limit (wheel_fric_coef, cg_height, drive axle)"]}
    if pt_kind == "Conv":
        vehicle |= {"auxiliary_load": "electrical", "alternator_efficiency": pt.number("alt_eff", 0.01, 1.0)}
    else:
        cell, pack, soc_start = _battery(pt)
        docs |= {"machine.json": _machine(pt, name), "cell.json": cell}
        vehicle |= {"machine": "machine.json", "battery": pack, "plug_in": False, "soc_start": soc_start,
                    "regenerative_braking_share": 1.0}
        notes["not_modelled"].append("FASTSim's hybrid controller (pt_cntrl; hevcpp's strategies drive the car)")
        notes["fastsim_pt_cntrl"] = pt.get("pt_cntrl")
    vehicle["notes"] = notes
    return {"vehicle.json": vehicle, **docs}


def from_fastsim(path: str | pathlib.Path, out: str | pathlib.Path | None = None) -> pathlib.Path:
    """Writes the hevcpp files of the FASTSim 3 vehicle in `path` into folder `out` (created; a new
    temporary folder when None) and returns the vehicle file's path, which load_vehicle and
    simulate read. Raises InputError naming every FASTSim feature that hevcpp cannot represent."""
    docs = fastsim_documents(path)
    folder = pathlib.Path(out) if out is not None else pathlib.Path(tempfile.mkdtemp(prefix="fastsim-"))
    folder.mkdir(parents=True, exist_ok=True)
    for name, doc in docs.items():
        (folder / name).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return folder / "vehicle.json"


def main(argv: list[str] | None = None) -> int:
    """`hevsim import fastsim VEHICLE.yaml --out DIR`."""
    ap = argparse.ArgumentParser(prog="hevsim import fastsim",
                                 description="Write the hevcpp files of a FASTSim 3 vehicle file into DIR.")
    ap.add_argument("vehicle", help="FASTSim 3 vehicle file (YAML)")
    ap.add_argument("--out", required=True, help="folder for vehicle.json and its component files")
    a = ap.parse_args(argv)
    try:
        path = from_fastsim(a.vehicle, a.out)
    except ValueError as e:
        print(f"hevsim: {e}", file=sys.stderr)
        return 1
    print(path)
    return 0

"""Default component data in maps/: reproducibility, file format, physics, public maps.

These tests read the JSON files only (no compiled package): the generator must reproduce
them byte for byte, they must follow docs/file-formats.md, their physics must match the
calibration figures of SPEC §8, and they must stay near public measured maps (skipped when
the shared data folder is absent).
"""
from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MAPS = ROOT / "maps"
PUBLIC = Path(__file__).resolve().parents[2] / "shared" / "data" / "maps"

SHIPPED = ["engine_si_1p8l.json", "engine_ci_1p7l.json", "engine_ci_1p4l.json", "machine_pm_15kw.json", "machine_pm_30kw.json",
           "machine_pm_90kw.json", "machine_pm_100kw.json", "cell_liion_4p5ah.json",
           "gearbox_6mt.json", "wheel_205_55r16.json"]
RPM = math.pi / 30.0


def _module(name):
    spec = importlib.util.spec_from_file_location(f"maps_{name}", MAPS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


kf = _module("key_figures")


def load(name):
    return json.loads((MAPS / name).read_text(encoding="utf-8"))


def arr(d, key):
    return np.asarray(d[key], dtype=float)


def bmep_torque(bar, vd):
    return bar * 1e5 * vd * 1e-3 / (4 * math.pi)


def engine_eta(e, rpm, bar):
    tq = bmep_torque(bar, e["displacement_l"])
    fuel = kf.bilinear(e["speed_rpm"], e["torque_nm"], e["fuel_g_per_s"], rpm, tq)
    return tq * rpm * RPM / (fuel * e["fuel_lhv_mj_per_kg"] * 1e3)


# ---------------------------------------------------------------------------------------
# (a) reproducibility
# ---------------------------------------------------------------------------------------

def test_generator_reproduces_shipped_files(tmp_path):
    shutil.copy(MAPS / "generate_maps.py", tmp_path / "generate_maps.py")
    subprocess.run([sys.executable, str(tmp_path / "generate_maps.py")], cwd=ROOT, check=True,
                   capture_output=True)
    made = sorted(p.name for p in tmp_path.glob("*.json"))
    assert made == sorted(SHIPPED)
    for name in SHIPPED:
        assert (tmp_path / name).read_bytes() == (MAPS / name).read_bytes(), name


# ---------------------------------------------------------------------------------------
# File format (docs/file-formats.md)
# ---------------------------------------------------------------------------------------

FREE = {"name", "description", "provenance", "notes", "format", "format_version"}
KEYS = {
    "hevcpp-engine": {"fuel_type", "fuel_lhv_mj_per_kg", "fuel_density_kg_per_l",
                      "displacement_l", "idle_speed_rpm", "inertia_kg_m2", "speed_rpm",
                      "torque_nm", "fuel_g_per_s", "full_load_torque_nm",
                      "motoring_torque_nm", "warmup"},
    "hevcpp-machine": {"inertia_kg_m2", "speed_rpm", "torque_nm", "efficiency",
                       "max_motoring_torque_nm", "max_generating_torque_nm"},
    "hevcpp-cell": {"capacity_ah", "nominal_voltage_v", "mass_kg", "specific_heat_j_per_kg_k",
                    "max_discharge_power_w", "max_charge_power_w", "soc", "temperature_k",
                    "ocv_v", "r_ohm_ohm", "r_ct_ohm", "c_dl_f"},
    "hevcpp-gearbox": {"ratios", "input_inertia_kg_m2", "output_inertia_kg_m2",
                       "efficiency_temperatures_k", "input_speed_rpm", "input_torque_nm",
                       "efficiency", "thermal"},
    "hevcpp-wheel": {"tyre", "dynamic_radius_m", "inertia_kg_m2"},
}
OPTIONAL = {"hevcpp-engine": {"nox_mg_per_s", "combustion_noise_db"}}
AXES = {"hevcpp-engine": ["speed_rpm", "torque_nm"], "hevcpp-machine": ["speed_rpm", "torque_nm"],
        "hevcpp-cell": ["soc", "temperature_k"],
        "hevcpp-gearbox": ["input_speed_rpm", "input_torque_nm"]}
WARMUP = {"thermal_capacity_j_per_k", "heat_fraction", "heat_loss_w_per_k", "warm_temperature_k",
          "cold_temperature_k", "cold_friction_torque_nm", "cold_friction_exponent"}
THERMAL = {"thermal_capacity_j_per_k", "engine_conductance_w_per_k", "body_conductance_w_per_k",
           "air_conductance_w_per_k", "air_conductance_per_speed_w_s_per_m_k"}


@pytest.mark.parametrize("name", SHIPPED)
def test_format_keys_and_axes(name):
    d = load(name)
    kind = d["format"]
    assert d["format_version"] == 1
    assert KEYS[kind] <= set(d), KEYS[kind] - set(d)
    assert set(d) <= KEYS[kind] | OPTIONAL.get(kind, set()) | FREE, set(d) - KEYS[kind] - FREE
    assert "generate_maps.py" in d["provenance"] and isinstance(d["notes"], dict)
    for key in AXES.get(kind, []):
        a = arr(d, key)
        assert a.ndim == 1 and len(a) >= 2 and np.all(np.isfinite(a))
        assert np.all(np.diff(a) > 0), key
        # Uniform axes: the C++ lookup is O(1) on them (same tolerance as cpp/src/table.cpp).
        uniform = a[0] + (a[-1] - a[0]) / (len(a) - 1) * np.arange(len(a))
        assert np.all(np.abs(a - uniform) <= 1e-9 * np.maximum(1.0, np.abs(a))), key


@pytest.mark.parametrize("name", [n for n in SHIPPED if n.startswith("engine")])
def test_engine_format_rules(name):
    e = load(name)
    n, t = arr(e, "speed_rpm"), arr(e, "torque_nm")
    fuel, fl, mot = arr(e, "fuel_g_per_s"), arr(e, "full_load_torque_nm"), arr(e, "motoring_torque_nm")
    assert fuel.shape == (len(n), len(t)) and np.all(np.isfinite(fuel)) and np.all(fuel >= 0)
    assert fl.shape == mot.shape == n.shape and np.all(fl > 0) and np.all(mot < 0)
    assert t[0] <= mot.min() and t[-1] >= fl.max()
    assert n[0] <= e["idle_speed_rpm"] <= n[-1] and e["idle_speed_rpm"] in n
    assert 0.0 in t
    assert set(e["warmup"]) == WARMUP
    w = e["warmup"]
    assert w["cold_temperature_k"] < w["warm_temperature_k"] and 0 < w["heat_fraction"] <= 1
    cold = np.asarray(w["cold_friction_torque_nm"])
    assert cold.shape == n.shape and np.all(cold >= 0)
    # A cold engine at full load must stay inside the grid: fuel_hot(T + dT_fr).
    assert t[-1] >= (fl + cold).max()
    if "nox_mg_per_s" in e:
        nox = arr(e, "nox_mg_per_s")
        assert nox.shape == fuel.shape and np.all(np.isfinite(nox)) and np.all(nox >= 0)
    if "combustion_noise_db" in e:
        cn = arr(e, "combustion_noise_db")
        assert cn.shape == fuel.shape and np.all(np.isfinite(cn)) and np.all((cn >= 40) & (cn <= 120))


# ---------------------------------------------------------------------------------------
# (b) physics
# ---------------------------------------------------------------------------------------

def test_ci_efficiency_at_1500_rpm_matches_thesis():
    e = load("engine_ci_1p7l.json")
    assert engine_eta(e, 1500, 12) == pytest.approx(0.378, abs=0.005)
    assert engine_eta(e, 1500, 8) == pytest.approx(0.357, abs=0.005)
    assert engine_eta(e, 1500, 16) == pytest.approx(0.376, abs=0.005)
    fig = kf.engine_figures(kf.engine_view(e), e["idle_speed_rpm"])
    assert 11.0 <= fig["best_bmep_1500rpm"] <= 13.0


def test_ci_best_efficiency_near_2500_rpm():
    e = load("engine_ci_1p7l.json")
    fig = kf.engine_figures(kf.engine_view(e), e["idle_speed_rpm"])
    bsfc, rpm, bar = fig["min_bsfc"]
    assert 2000 <= rpm <= 3000 and 10 <= bar <= 17
    assert fig["peak_efficiency"] == pytest.approx(0.385, abs=0.006)


def test_si_is_about_20_percent_worse_than_ci():
    si, ci = load("engine_si_1p8l.json"), load("engine_ci_1p7l.json")
    f_si = kf.engine_figures(kf.engine_view(si), si["idle_speed_rpm"])
    f_ci = kf.engine_figures(kf.engine_view(ci), ci["idle_speed_rpm"])
    assert 1.15 <= f_si["min_bsfc"][0] / f_ci["min_bsfc"][0] <= 1.30
    assert 255 <= f_si["min_bsfc"][0] <= 275 and 0.30 <= f_si["peak_efficiency"] <= 0.33
    # SI sweet spot at mid speed and part load, below the enrichment region.
    assert 1500 <= f_si["min_bsfc"][1] <= 4000 and 6 <= f_si["min_bsfc"][2] <= 10


@pytest.mark.parametrize("name,kw,plateau", [("engine_si_1p8l.json", 92.6, (3500, 4500, 165, 175)),
                                             ("engine_ci_1p7l.json", 95.5, (1750, 2750, 240, 260)),
                                             ("engine_ci_1p4l.json", 85.0, (2000, 2750, 215, 226))])
def test_engine_full_load(name, kw, plateau):
    e = load(name)
    n, fl = arr(e, "speed_rpm"), arr(e, "full_load_torque_nm")
    assert (fl * n * RPM).max() / 1e3 == pytest.approx(kw, rel=0.005)
    lo, hi, tmin, tmax = plateau
    band = fl[(n >= lo) & (n <= hi)]
    assert band.min() >= tmin and band.max() <= tmax


@pytest.mark.parametrize("name", ["engine_si_1p8l.json", "engine_ci_1p7l.json", "engine_ci_1p4l.json"])
def test_fuel_map_shape(name):
    e = load(name)
    t, fuel, mot = arr(e, "torque_nm"), arr(e, "fuel_g_per_s"), arr(e, "motoring_torque_nm")
    assert np.all(np.diff(fuel, axis=1) >= 0), "fuel must not fall with torque"
    j0 = int(np.where(t == 0)[0][0])
    for i in range(len(mot)):
        below = t <= mot[i]
        assert np.all(fuel[i, below] == 0)
        assert np.all(np.diff(fuel[i, j0:]) > 0), "fuel must rise with positive torque"
        mid = (t > mot[i]) & (t < 0)
        expected = fuel[i, j0] * (t[mid] - mot[i]) / -mot[i]
        # T_mot is stored to 0.01 N*m and fuel to 1e-5 g/s: allow for both roundings.
        tol = fuel[i, j0] * 0.006 / -mot[i] + 1e-5
        assert fuel[i, mid] == pytest.approx(expected, abs=tol)
    # Fuel rises with speed at fixed positive torque (friction grows with speed).
    assert np.all(np.diff(fuel[:, j0 + 1:], axis=0) > 0)


def test_downsized_ci_is_the_same_family():
    big, small = load("engine_ci_1p7l.json"), load("engine_ci_1p4l.json")
    assert small["displacement_l"] == pytest.approx(0.8 * big["displacement_l"])
    # Same MEP model, plus the per-engine friction and the larger surface/volume of a small
    # cylinder: at the same BMEP a little less efficient, at the same torque (the same car)
    # more efficient, since it runs at a higher BMEP.
    for bar in (4, 8, 12):
        assert 0.003 < engine_eta(big, 1500, bar) - engine_eta(small, 1500, bar) < 0.015
    for torque in (30, 60, 100):
        bar_big = torque * 4 * math.pi / (1e5 * big["displacement_l"] * 1e-3)
        assert engine_eta(small, 1500, bar_big / 0.8) > engine_eta(big, 1500, bar_big)

    def bmep(e, rpm):
        tq = np.interp(rpm, e["speed_rpm"], e["full_load_torque_nm"])
        return tq * 4 * math.pi / (1e5 * e["displacement_l"] * 1e-3)
    # Higher-boost plateau, but the boost builds later: less BMEP at low speed (the torque lag).
    assert bmep(small, 2250) > 1.05 * bmep(big, 2250)
    for rpm in (1000, 1250):
        assert bmep(small, rpm) < bmep(big, rpm)


def test_ci_combustion_noise_shape():
    e = load("engine_ci_1p7l.json")
    n, t, cn = e["speed_rpm"], e["torque_nm"], arr(e, "combustion_noise_db")

    def noise(rpm, bar):
        return kf.bilinear(n, t, cn, rpm, bmep_torque(bar, e["displacement_l"]))
    assert noise(1250, 6) > noise(1250, 14) + 3 and noise(1250, 6) > noise(1250, 1) + 3
    assert noise(1500, 6) > noise(3000, 6) > noise(4000, 6)
    # Below the motoring torque the engine is motored: the model's L_0.
    assert np.all(cn[:, 0] == 70.0)


def test_ci_bsnox_minimum_near_4_bar_at_1500_rpm():
    e = load("engine_ci_1p7l.json")
    fig = kf.engine_figures(kf.engine_view(e), e["idle_speed_rpm"])
    bar, value = fig["min_bsnox_1500rpm"]
    assert 3.0 <= bar <= 5.0
    # BSNOx rises steeply towards high load, much more than BSFC does (thesis Eq. 4.1).
    vd = e["displacement_l"]
    def bsnox(b):
        tq = bmep_torque(b, vd)
        return kf.bilinear(e["speed_rpm"], e["torque_nm"], e["nox_mg_per_s"], 1500, tq) / (tq * 1500 * RPM) * 3.6e3
    assert bsnox(12) > 3 * value and bsnox(1) > 1.3 * value
    assert 0.5 <= fig["bsnox_range_above_25pct"][0] and fig["bsnox_range_above_25pct"][1] <= 15


MACHINES = [("machine_pm_30kw.json", 30.0, 124.1), ("machine_pm_90kw.json", 90.0, 528.0),
            ("machine_pm_100kw.json", 100.0, 333.1)]


@pytest.mark.parametrize("name,kw,tmax", MACHINES)
def test_machine_limits_and_efficiency(name, kw, tmax):
    m = load(name)
    n, t, eff = arr(m, "speed_rpm"), arr(m, "torque_nm"), arr(m, "efficiency")
    mot, gen = arr(m, "max_motoring_torque_nm"), arr(m, "max_generating_torque_nm")
    assert n[0] == 0 and t[0] == pytest.approx(-tmax) and t[-1] == pytest.approx(tmax) and 0.0 in t
    assert eff.shape == (len(n), len(t)) and np.all(eff > 0) and np.all(eff <= 1)
    assert np.all(mot > 0) and np.all(gen > 0) and mot[0] == pytest.approx(tmax)
    assert (mot * n * RPM).max() <= 1.01 * kw * 1e3 and (gen * n * RPM).max() <= 1.01 * kw * 1e3
    assert (mot * n * RPM).max() >= 0.99 * kw * 1e3
    assert np.all(np.diff(mot) <= 1e-9), "constant torque, then constant power"
    fig = kf.machine_figures(kf.machine_view(m))
    if name != "machine_pm_100kw.json":
        assert 0.93 <= fig["peak_motoring"] <= 0.96 and 0.93 <= fig["peak_generating"] <= 0.96


def test_generator_efficiency_flat_80_to_92_percent():
    fig = kf.machine_figures(kf.machine_view(load("machine_pm_100kw.json")),
                             main_from_rpm=1200.0, main_torque_share=0.25)
    lo, hi = fig["generating_main_range"]
    assert lo >= 0.80 and hi <= 0.92


def test_cell_and_pack():
    c = load("cell_liion_4p5ah.json")
    assert c["mass_kg"] == pytest.approx(4.5 * 3.6 / 75, rel=1e-3)
    assert 110 * c["max_discharge_power_w"] == pytest.approx(55.2e3, rel=0.02)
    assert 110 * c["capacity_ah"] * c["nominal_voltage_v"] == pytest.approx(1.8e3, rel=0.02)
    assert 497 <= c["max_discharge_power_w"] <= 502
    s, T = arr(c, "soc"), arr(c, "temperature_k")
    for key in ("ocv_v", "r_ohm_ohm", "r_ct_ohm", "c_dl_f"):
        tab = arr(c, key)
        assert tab.shape == (len(T), len(s)) and np.all(np.isfinite(tab)) and np.all(tab > 0), key
    assert np.all(np.diff(arr(c, "ocv_v"), axis=1) > 0)
    assert np.all(np.diff(arr(c, "r_ohm_ohm"), axis=0) < 0) and np.all(np.diff(arr(c, "r_ct_ohm"), axis=0) < 0)
    f = kf.cell_figures(c)
    assert f["ocv_50"] == pytest.approx(3.6, abs=0.01)
    assert 2.0 <= f["r_ohm_mohm"] <= 3.0
    assert f["r_ratio_soc20_soc50"] > 1.0
    assert 0.93 <= f["round_trip_10kw"] <= 0.96      # battery alone ~94-95 % (SPEC §8)


def test_gearbox():
    g = load("gearbox_6mt.json")
    r = np.asarray(g["ratios"])
    assert len(r) == 6 and np.all(np.diff(r) < 0)
    n, t, eff = arr(g, "input_speed_rpm"), arr(g, "input_torque_nm"), arr(g, "efficiency")
    assert eff.shape == (6, 2, len(n), len(t)) and np.all(eff > 0) and np.all(eff <= 1)
    assert t[0] >= 0 and set(g["thermal"]) == THERMAL
    assert g["efficiency_temperatures_k"] == [313.15, 353.15]
    real = eff[:, 0] > g["notes"].get("efficiency_floor", 0.3) + 1e-9
    assert np.all(eff[:, 1][real] > eff[:, 0][real]), "thinner oil at 353 K: less spin loss"
    assert np.all(np.diff(eff[:, :, :, 1:], axis=3) >= 0), "efficiency rises with torque"
    j100, j20, i2k = list(t).index(100.0), list(t).index(20.0), list(n).index(2000.0)
    assert np.all((eff[:, :, i2k, j100] > 0.94) & (eff[:, :, i2k, j100] < 0.985))
    assert np.all(eff[:, :, i2k, j20] < eff[:, :, i2k, j100] - 0.03)


def test_wheel():
    w = load("wheel_205_55r16.json")
    r = 0.55 * 0.205 + 16 * 0.0254 / 2
    assert w["dynamic_radius_m"] == pytest.approx(r * 3.05 / 3.14, abs=1e-5)
    assert 0.6 <= w["inertia_kg_m2"] <= 1.3


# ---------------------------------------------------------------------------------------
# (c) beside public measured maps and along driving cycles
# ---------------------------------------------------------------------------------------

def public(name):
    if not PUBLIC.is_dir():
        pytest.skip(f"public maps not found at {PUBLIC}")
    return json.loads((PUBLIC / name).read_text(encoding="utf-8"))


@pytest.mark.parametrize("ours,theirs,idle", [
    ("engine_ci_1p7l.json", "engine_ci_vw_1p9l_tdi_ornl_emis.json", 900),
    ("engine_si_1p8l.json", "engine_si_saturn_1p9l_95kw.json", 800)])
def test_min_bsfc_near_measured_map(ours, theirs, idle):
    p = kf.engine_figures(kf.engine_view(public(theirs), True), idle)
    e = load(ours)
    o = kf.engine_figures(kf.engine_view(e), e["idle_speed_rpm"])
    assert o["min_bsfc"][0] == pytest.approx(p["min_bsfc"][0], rel=0.15)
    assert o["eta_2000rpm_2bar"] == pytest.approx(p["eta_2000rpm_2bar"], abs=0.03)


def test_ci_bsnox_in_measured_range():
    p = kf.engine_figures(kf.engine_view(public("engine_ci_vw_1p9l_tdi_ornl_emis.json"), True), 900)
    e = load("engine_ci_1p7l.json")
    o = kf.engine_figures(kf.engine_view(e), e["idle_speed_rpm"])
    lo, hi = o["bsnox_range_above_25pct"]
    plo, phi = p["bsnox_range_above_25pct"]
    assert plo / 3 <= lo <= plo * 2 and phi / 3 <= hi <= phi * 2


@pytest.mark.parametrize("ours,theirs", [("machine_pm_30kw.json", "motor_pm_honda_49kw.json"),
                                         ("machine_pm_90kw.json", "motor_pm_uqm_powerphase_100kw.json"),
                                         ("machine_pm_100kw.json", "generator_pm_mannesmann_sachs_63kw.json")])
def test_machine_peak_efficiency_near_measured(ours, theirs):
    p = kf.machine_figures(kf.machine_view(public(theirs), True))
    o = kf.machine_figures(kf.machine_view(load(ours)))
    key = "peak_generating" if p["peak_motoring"] is None else "peak_motoring"
    assert o[key] == pytest.approx(p[key], abs=0.05)


def test_cell_ocv_near_measured():
    rint = public("battery_liion_saft_6ah_rint.json")
    p = kf.saft_figures(rint, public("battery_liion_saft_rc_model.json"))
    o = kf.cell_figures(load("cell_liion_4p5ah.json"))
    assert o["ocv_50"] == pytest.approx(p["ocv_50"], abs=0.1)
    for a, b in zip(o["ocv_20_80"], p["ocv_20_80"]):
        assert a == pytest.approx(b, abs=0.1)
    assert 1.5 <= o["r_ratio_0c_25c"] <= 4.0 and 1.5 <= p["r_ratio_0c_25c"] <= 4.0


@pytest.mark.parametrize("cycle", ["nedc", "artemis_urban", "artemis_road", "artemis_motorway_150"])
def test_gearbox_average_efficiency_along_cycles(cycle):
    path = kf.cycle_file(cycle)        # <repo>/cycles, else the shared data folder
    if path is None:
        pytest.skip(f"cycle {cycle} not found")
    g = load("gearbox_6mt.json")
    radius = load("wheel_205_55r16.json")["dynamic_radius_m"]
    for theta in (313.15, 353.15):
        for time_mean in (False, True):
            avg = kf.cycle_efficiency(g, path, radius, theta, time_mean)
            assert 0.80 <= avg <= 0.96, (theta, time_mean, avg)

"""`hevsim fit engine` and `hevsim fit gearbox-thermal`: a map rebuilt from noisy points sampled off a
shipped map, thermal coefficients recovered from the kernel's own history, and errors on bad data."""
import csv
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

HEVSIM = shutil.which("hevsim")
pytestmark = pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
MAPS = Path(__file__).resolve().parents[1] / "maps"
ENGINE = MAPS / "engine_ci_1p7l.json"
GEARBOX = MAPS / "gearbox_6mt.json"


def hevsim(*args):
    return subprocess.run([HEVSIM, *map(str, args)], capture_output=True, text=True, timeout=120)


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def engine_inputs(tmp_path, count=300, noise=0.01, seed=11):
    """Bench points off the shipped CI map (1 % multiplicative noise) and its torque curves."""
    e = json.loads(ENGINE.read_text())
    speed, torque = np.array(e["speed_rpm"]), np.array(e["torque_nm"])
    fuel = RegularGridInterpolator((speed, torque), np.array(e["fuel_g_per_s"]))
    nox = RegularGridInterpolator((speed, torque), np.array(e["nox_mg_per_s"]))
    full = np.array(e["full_load_torque_nm"])
    rng = np.random.default_rng(seed)
    w = rng.uniform(speed[0], speed[-1], count)
    t = rng.uniform(0, 1, count) * np.interp(w, speed, full)
    f = fuel(np.c_[w, t]) * (1 + noise * rng.standard_normal(count))
    n = nox(np.c_[w, t]) * (1 + noise * rng.standard_normal(count))
    points = write_csv(tmp_path / "points.csv", ["speed_rpm", "torque_nm", "fuel_g_per_s", "nox_mg_per_s"],
                       zip(w, t, f, n))
    curves = write_csv(tmp_path / "curves.csv", ["speed_rpm", "full_load_torque_nm", "motoring_torque_nm"],
                       zip(speed, full, e["motoring_torque_nm"]))
    return points, curves


def nedc_fuel_g(vehicle):
    out = hevsim("run", "--vehicle", vehicle, "--cycle", "nedc", "--json")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)["fuel_g"]


def test_fitted_engine_gives_the_shipped_maps_nedc_fuel_within_1_percent(tmp_path):
    points, curves = engine_inputs(tmp_path)
    out = tmp_path / "fitted.json"
    r = hevsim("fit", "engine", points, "--full-load", curves, "--template", ENGINE, "--out", out,
               "--name", "fitted CI", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["points"] == 300 and report["speed_nodes"] == 41
    assert 0 < report["fuel_g_per_s"]["cv_rms"] < 0.05  # relative: about the 1 % noise, not a misfit
    assert "nox_mg_per_s" in report
    fitted = json.loads(out.read_text())
    assert fitted["name"] == "fitted CI" and fitted["warmup"]["heat_fraction"] == 0.3

    vehicle = json.loads((MAPS / "vehicles" / "conventional-ci.json").read_text())
    for key in ("engine", "gearbox", "wheel"):
        vehicle[key] = str((MAPS / "vehicles" / vehicle[key]).resolve())
    vehicle["engine"] = str(out)
    car = tmp_path / "car.json"
    car.write_text(json.dumps(vehicle))
    reference, rebuilt = nedc_fuel_g("conventional-ci"), nedc_fuel_g(car)
    assert abs(rebuilt / reference - 1) < 0.01, (reference, rebuilt)


def test_fit_engine_text_report(tmp_path):
    points, curves = engine_inputs(tmp_path, count=60)
    r = hevsim("fit", "engine", points, "--full-load", curves, "--template", ENGINE, "--out", tmp_path / "e.json",
               "--speed-nodes", 21, "--torque-nodes", 21)
    assert r.returncode == 0, r.stderr
    assert "cross-validated RMS" in r.stdout and "on 21 x 21 nodes" in r.stdout


@pytest.mark.parametrize("edit, message", [
    (lambda rows: [r[:2] for r in rows], "points.csv: line 1: missing column fuel_g_per_s"),
    (lambda rows: [["1000", "inf", "1", "1"]] + rows, "points.csv: line 2, torque_nm: must be finite"),
    (lambda rows: rows[:10], "points.csv: rows: needs at least 20 points"),
    (lambda rows: rows + [["2000", "400", "5", "1"]], "points.csv: point 301, torque_nm: lies above the full-load torque"),
    (lambda rows: rows + [["9000", "10", "1", "1"]], "points.csv: point 301, speed_rpm: must lie in the full-load"),
])
def test_fit_engine_bad_points(tmp_path, edit, message):
    points, curves = engine_inputs(tmp_path)
    with open(points, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    edited = edit([header] + body) if "missing" in message else [header] + edit(body)
    write_csv(points, edited[0], edited[1:])
    r = hevsim("fit", "engine", points, "--full-load", curves, "--template", ENGINE, "--out", tmp_path / "e.json")
    assert r.returncode == 1 and message in r.stderr, r.stderr
    assert not (tmp_path / "e.json").exists()


def kernel_trace(tmp_path, noise_k=0.05, seed=5):
    """The conventional CI car's WLTC history as a measured trace: its gearbox losses from the
    wheel power through the final drive and the gearbox efficiency, temperatures with noise."""
    history = tmp_path / "history.csv"
    r = hevsim("run", "--vehicle", "conventional-ci", "--cycle", "wltc-3b", "--history", history)
    assert r.returncode == 0, r.stderr
    with open(history, newline="") as f:
        rows = list(csv.DictReader(f))
    h = {k: np.array([float(row[k]) for row in rows]) for k in rows[0]}
    eps_fd = 0.98
    p_wd = (h["wheel_power_kw"] + h["brake_power_kw"]) * 1e3
    p_gear = np.where(p_wd >= 0, p_wd / eps_fd, p_wd * eps_fd)
    eps = h["gearbox_efficiency"]
    p_mesh = np.where(p_gear >= 0, p_gear / eps, p_gear * eps)
    running = h["engine_mode"] >= 2  # drive or slip: the gearbox carries power
    loss = np.where(running, np.abs(p_mesh - p_gear), 0.0)
    rng = np.random.default_rng(seed)
    gearbox = h["gearbox_temperature_k"] + noise_k * rng.standard_normal(len(loss))
    return write_csv(tmp_path / "trace.csv",
                     ["time_s", "speed_kmh", "gearbox_loss_w", "engine_temperature_k", "gearbox_temperature_k",
                      "ambient_temperature_k"],
                     zip(h["time_s"], h["speed_kmh"], loss, h["engine_temperature_k"], gearbox, [298.15] * len(loss)))


def test_fit_gearbox_thermal_recovers_the_shipped_coefficients_within_5_percent(tmp_path):
    trace = kernel_trace(tmp_path)
    out = tmp_path / "gearbox.json"
    r = hevsim("fit", "gearbox-thermal", trace, "--gearbox", GEARBOX, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    f = json.loads(r.stdout)
    known = json.loads(GEARBOX.read_text())["thermal"]
    assert f["capacity_fitted"] is False
    assert f["engine_conductance_w_per_k"] == pytest.approx(known["engine_conductance_w_per_k"], rel=0.05)
    still = known["body_conductance_w_per_k"] + known["air_conductance_w_per_k"]
    assert f["body_and_still_air_conductance_w_per_k"] == pytest.approx(still, rel=0.05)
    assert f["air_conductance_per_speed_w_s_per_m_k"] == pytest.approx(
        known["air_conductance_per_speed_w_s_per_m_k"], rel=0.05)
    assert f["rms_k"] < 0.08
    written = json.loads(out.read_text())["thermal"]
    # k3 + k4 split in the file's own ratio 2 : 3
    assert written["body_conductance_w_per_k"] / written["air_conductance_w_per_k"] == pytest.approx(2 / 3)

    free = hevsim("fit", "gearbox-thermal", trace)
    assert free.returncode == 0, free.stderr
    assert "C_gb" in free.stdout and "held" not in free.stdout and "residual: RMS" in free.stdout


@pytest.mark.parametrize("args, code, message", [
    (["--out", "x.json"], 2, "--out needs --gearbox"),
])
def test_fit_gearbox_usage(tmp_path, args, code, message):
    r = hevsim("fit", "gearbox-thermal", tmp_path / "t.csv", *args)
    assert r.returncode == code and message in r.stderr


def test_fit_gearbox_bad_trace(tmp_path):
    header = ["time_s", "speed_kmh", "gearbox_loss_w", "engine_temperature_k", "gearbox_temperature_k",
              "ambient_temperature_k"]
    rows = [[i, 50, 300, 350, 300 + 0.1 * i, 298] for i in range(40)]
    celsius = write_csv(tmp_path / "celsius.csv", header, rows[:5] + [[5, 50, 300, 80, 301, 298]] + rows[6:])
    r = hevsim("fit", "gearbox-thermal", celsius)
    assert r.returncode == 1 and "celsius.csv: line 7, engine_temperature_k: must be in [200, 450] K" in r.stderr
    missing = write_csv(tmp_path / "missing.csv", header[:-1], [row[:-1] for row in rows])
    r = hevsim("fit", "gearbox-thermal", missing)
    assert r.returncode == 1 and "missing.csv: line 1: missing column ambient_temperature_k" in r.stderr

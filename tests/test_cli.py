"""The hevsim command line: JSON keys, help, listing, and errors on stderr with a non-zero code."""
import json
import shutil
import subprocess

import pytest

HEVSIM = shutil.which("hevsim")
pytestmark = pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")


def hevsim(*args):
    return subprocess.run([HEVSIM, *args], capture_output=True, text=True, timeout=120)


def test_run_json_has_the_documented_keys():
    out = hevsim("run", "--vehicle", "conventional-ci", "--cycle", "nedc", "--json")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    for key in ("fuel_g", "fuel_l_per_100km", "nox_mg_per_km", "co2_wtw_g_per_km", "distance_km",
                "energy_not_supplied_pct"):
        assert isinstance(j[key], float)
    assert j["energy_audit"]["closure_rel"] < 1e-9
    assert j["distance_km"] == pytest.approx(11.013, abs=0.002)


def test_cli_matches_python():
    import hevcpp

    out = json.loads(hevsim("run", "--vehicle", "conventional-si", "--cycle", "udds", "--hot-start", "--json").stdout)
    run = hevcpp.simulate("conventional-si", "udds", hot_start=True, history=False)
    assert out["fuel_g"] == pytest.approx(run.totals.fuel_g, rel=1e-12)


def test_history_csv(tmp_path):
    path = tmp_path / "h.csv"
    out = hevsim("run", "--vehicle", "conventional-ci", "--cycle", "hwfet", "--history", str(path))
    assert out.returncode == 0, out.stderr
    lines = path.read_text().splitlines()
    assert lines[0].startswith("time_s,speed_kmh,")
    assert len(lines) == 1 + 765


def test_list_and_help():
    listing = hevsim("list")
    assert "conventional-ci-ss" in listing.stdout and "artemis-motorway-130" in listing.stdout
    for cmd in ([], ["run"], ["table"], ["list"], ["optimize"]):
        out = hevsim(*cmd, "--help")
        assert out.returncode == 0 and "usage: hevsim" in out.stdout


@pytest.mark.parametrize(
    "args, message",
    [
        (["run", "--vehicle", "tractor", "--cycle", "nedc"], "unknown preset"),
        (["run", "--vehicle", "conventional-ci", "--cycle", "/nonexistent/c.csv"], "/nonexistent/c.csv"),
        (["run", "--vehicle", "conventional-ci"], "run needs exactly one --cycle"),
        (["fly"], "unknown command"),
        (["run", "--frobnicate"], "unknown option"),
    ],
)
def test_errors_go_to_stderr_with_nonzero_exit(args, message):
    out = hevsim(*args)
    assert out.returncode != 0
    assert message in out.stderr
    assert out.stdout == ""


def test_bad_cycle_file_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_kmh\n0,0\n1,5\n2,-1\n")
    out = hevsim("run", "--vehicle", "conventional-ci", "--cycle", str(bad))
    assert out.returncode == 1
    assert f"{bad}: line 4, speed_kmh: must be >= 0" in out.stderr


def test_optimize_bo_json_and_controls(tmp_path):
    controls = tmp_path / "u.csv"
    out = hevsim("optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start", "--population", "20",
                 "--generations", "5", "--hold", "4", "--json", "--controls", str(controls))
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert j["status"] == "generations" and j["generations"] == 5
    assert j["evaluations"] == 20 + 5 * 18  # elites are not evaluated again
    assert abs(j["final_soc"] - j["soc_start"]) < 0.05
    assert controls.read_text().splitlines()[0] == "time_s,machine_power_w,engine_speed_rpm,soc"
    assert "generation" in out.stderr  # the progress line


@pytest.mark.parametrize(
    "args, message",
    [
        (["optimize", "bo", "--vehicle", "conventional-ci", "--cycle", "nedc"], "needs a hybrid"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--resume"], "--resume needs --checkpoint"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--population", "x"], "whole number"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--population", "1"], "population"),
        (["optimize", "sa", "--vehicle", "parallel-ci", "--cycle", "nedc"], "unknown optimizer"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--target", "co"], "--target"),
    ],
)
def test_optimize_errors(args, message):
    out = hevsim(*args)
    assert out.returncode != 0
    assert message in out.stderr


def test_optimize_dp_json():
    out = hevsim("optimize", "dp", "--vehicle", "parallel-ci", "--cycle", "artemis-urban", "--hot-start",
                 "--soc-points", "201", "--control-points", "21", "--json")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert j["grid"] == [201, 21]
    assert abs(j["final_soc"] - j["soc_start"]) < 0.005
    assert j["objective"] <= j["value"]
    bo = json.loads(hevsim("optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "artemis-urban", "--hot-start",
                           "--quasi-static", "--population", "20", "--generations", "5", "--json").stdout)
    assert j["objective"] < bo["objective"]
    series = json.loads(hevsim("optimize", "dp", "--vehicle", "series-ci", "--cycle", "nedc", "--soc-points", "201",
                               "--control-points", "31", "--json").stdout)
    assert abs(series["final_soc"] - series["soc_start"]) < 0.01
    conv = hevsim("optimize", "dp", "--vehicle", "conventional-ci", "--cycle", "nedc")
    assert conv.returncode == 1 and "needs a hybrid" in conv.stderr

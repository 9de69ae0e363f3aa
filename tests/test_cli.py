"""The hevsim command line: JSON keys, help, listing, and errors on stderr with a non-zero code."""
import json
import shutil
import subprocess

import pytest

import hevcpp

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
    for cmd in ([], ["run"], ["table"], ["list"], ["optimize"], ["calibrate"]):
        out = hevsim(*cmd, "--help")
        assert out.returncode == 0 and "usage: hevsim" in out.stdout


@pytest.mark.parametrize(
    "command, flags",
    [
        ("run", ["--vehicle", "--cycle", "--hot-start", "--json", "--history", "--strategy", "--params", "--target"]),
        ("table", ["--cycle", "--hot-start"]),
        ("optimize", ["--population", "--generations", "--hold", "--seed", "--checkpoint", "--resume", "--controls",
                      "--quasi-static", "--soc-points", "--control-points", "Ctrl-C"]),
        ("calibrate", ["--out", "--population", "--generations", "--seed", "--quasi-static", "--json"]),
    ],
)
def test_help_of_each_command_lists_its_flags(command, flags):
    out = hevsim(command, "--help")
    assert out.stdout.startswith(f"usage: hevsim {command}")
    for flag in flags:
        assert flag in out.stdout, flag


def test_help_shows_each_commands_own_defaults():
    assert "--population N=200" in hevsim("optimize", "--help").stdout
    assert "--population N=40" in hevsim("calibrate", "--help").stdout


def test_version():
    out = hevsim("--version")
    assert out.returncode == 0 and out.stdout.startswith("hevsim ")


@pytest.mark.parametrize(
    "args, message",
    [
        ([], "a command is required"),
        (["fly"], "unknown command 'fly'"),
        (["run", "--vehicle", "conventional-ci", "--cycle", "nedc", "--frobnicate"],
         "unknown option '--frobnicate' for `hevsim run`"),
        (["table", "--vehicle", "conventional-ci"], "unknown option '--vehicle' for `hevsim table`"),
        (["list", "extra"], "unexpected argument 'extra' for `hevsim list`"),
        (["run", "--vehicle"], "--vehicle"),
        (["run", "--vehicle", "conventional-ci", "--cycle", "nedc", "--target", "co2"], "--target"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--seed", "-1"], "whole number >= 0"),
        (["optimize", "bo", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hold", "2.5"], "whole number"),
        (["optimize", "--vehicle", "parallel-ci", "--cycle", "nedc"], "optimize needs a method"),
        (["optimize", "bo", "--cycle", "nedc"], "optimize needs --vehicle"),
        (["calibrate", "--vehicle", "parallel-ci", "--cycle", "nedc", "--out", "x.json"], "calibrate needs a strategy"),
        (["calibrate", "tlst", "--vehicle", "parallel-ci", "--cycle", "nedc"], "calibrate needs --out"),
        (["calibrate", "tlst", "--vehicle", "parallel-ci", "--cycle", "nedc", "--cycle", "udds", "--out", "x.json"],
         "calibrate needs exactly one --cycle"),
    ],
)
def test_usage_errors_exit_2_and_say_what_is_wrong(args, message):
    out = hevsim(*args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr
    assert out.stdout == ""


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
    # the benchmark optimizer seeds a finer quasi-static DP's path and refines it: it ends at or
    # below this coarser DP's own path (within the SOC penalty's rounding)
    assert bo["objective"] <= j["objective"] * 1.001
    series = json.loads(hevsim("optimize", "dp", "--vehicle", "series-ci", "--cycle", "nedc", "--soc-points", "201",
                               "--control-points", "31", "--json").stdout)
    assert abs(series["final_soc"] - series["soc_start"]) < 0.01
    conv = hevsim("optimize", "dp", "--vehicle", "conventional-ci", "--cycle", "nedc")
    assert conv.returncode == 1 and "needs a hybrid" in conv.stderr


def test_optimize_dp_cold_json_solves_the_full_model():
    args = ("optimize", "dp", "--vehicle", "parallel-ci", "--cycle", "nedc", "--soc-points", "101",
            "--temperature-points", "6", "--control-points", "7", "--json")
    out = hevsim(*args, "--cold")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert j["model"] == "cold" and j["grid"] == [101, 6, 7]
    assert abs(j["final_soc"] - j["soc_start"]) < 0.01
    # the path is the kernel's, in the cold model: its engine warms up from the ambient
    assert 298.15 < j["final_engine_temperature_k"] < 400
    # the quasi-static optimum driven in the cold model, which it does not know, costs more
    qs = hevcpp.parallel_problem("parallel-ci", "nedc", quasi_static=True)
    cold = hevcpp.parallel_problem("parallel-ci", "nedc")
    settings = hevcpp.DpSettings()
    settings.soc_points, settings.control_points = 101, 7
    assert j["objective"] < cold.evaluate(hevcpp.solve_dp(qs, settings).genes).objective
    wrong = hevsim(*args)  # --temperature-points without --cold
    assert wrong.returncode != 0 and "--temperature-points: is for --cold only" in wrong.stderr


@pytest.fixture(scope="module")
def table():
    out = hevsim("table", "--cycle", "artemis-urban", "--cycle", "nedc")
    assert out.returncode == 0, out.stderr
    rows = {}
    for line in out.stdout.splitlines()[1:]:
        cells = line.split()
        if len(cells) >= 9 and cells[1] in ("artemis-urban", "nedc"):
            rows[cells[0], cells[1]] = line
    return out.stdout, rows


def test_table_labels_and_never_prints_nan(table):
    text, rows = table
    header = text.splitlines()[0]
    assert "CO2 WTW g/km" in header and "CO2 g/km" not in header
    assert "well-to-wheel" in text
    assert "nan" not in text.lower() and "inf" not in text.lower()
    # Every listed vehicle preset, on both cycles.
    listing = hevsim("list").stdout.split("cycles:")[0].split()[1:]
    assert len(listing) >= 12 and len(rows) == 2 * len(listing)


def test_table_says_no_map_for_engines_without_a_nox_table(table):
    _, rows = table
    for (vehicle, _cycle), line in rows.items():
        if vehicle.split("-")[1] == "si":  # the SI engine file has no NOx map
            assert "no map" in line, line
        else:
            assert "no map" not in line, line
    # A CI engine that never ran has a real zero.
    assert "no map" not in rows["series-ci-plugin", "artemis-urban"]


def test_table_marks_cold_penalties_on_tiny_or_no_fuel(table):
    text, rows = table
    # No fuel burnt from a hot start: no ratio at all.
    assert rows["series-si-plugin", "artemis-urban"].split()[-1] == "-"
    # 6.6 g against a conventional car's 570 g: the +51 % is flagged and explained.
    tiny = rows["series-si-plugin", "nedc"].split()
    assert float(tiny[2]) < 10 and tiny[-1].endswith("*")
    assert "*: fuel under 5 % of a conventional car's on the cycle" in text
    for key in (("conventional-ci", "nedc"), ("parallel-si", "nedc"), ("series-ci", "artemis-urban")):
        assert not rows[key].rstrip().endswith(("*", "-")), rows[key]


def test_calibrate_json_has_the_documented_keys(tmp_path):
    out = hevsim("calibrate", "tlst", "--vehicle", "series-ci", "--cycle", "nedc", "--hot-start", "--population", "6",
                 "--generations", "2", "--seed", "1", "--out", str(tmp_path / "p.json"), "--json")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert set(j) == {"status", "strategy", "vehicle", "cycle", "target", "parameters", "objective", "fuel_g",
                      "nox_mg", "soc_start", "final_soc", "soc_converged", "runs", "ga_seconds", "out"}
    assert j["status"] == "generations" and j["strategy"] == "tlst" and j["vehicle"] == "series-ci"
    assert json.loads((tmp_path / "p.json").read_text())["strategy"] == "tlst"


def test_cli_and_python_run_the_same_benchmark_workflow():
    import hevcpp

    args = ["--vehicle", "series-ci", "--cycle", "nedc", "--hot-start", "--hold", "8", "--population", "10",
            "--generations", "3", "--seed", "4"]
    out = hevsim("optimize", "bo", *args, "--json")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    problem = hevcpp.series_problem("series-ci", "nedc", hot_start=True, hold_steps=8)
    r = hevcpp.benchmark_optimize(problem, population=10, generations=3, seed=4, progress=False)
    assert j["objective"] == r.objective  # bit for bit: one workflow, the same settings
    assert j["evaluations"] == r.ga.evaluations


def test_cli_and_python_run_the_same_calibration(tmp_path):
    import hevcpp

    out = hevsim("calibrate", "tlm-tot", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start",
                 "--population", "6", "--generations", "2", "--seed", "3", "--out", str(tmp_path / "p.json"), "--json")
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    problem = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True)
    c = hevcpp.calibrate(problem, "tlm-tot", population=6, generations=2, seed=3, progress=False)
    assert j["parameters"] == {n: c.params[n] for n in c.params.names()}
    assert j["objective"] == c.evaluation.objective and j["runs"] == c.evaluations

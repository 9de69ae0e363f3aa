"""Real-time strategies from Python: runs, calibration (GA and NLopt), parameter files, the CLI,
on-road recalibration and bad input."""
import json
import shutil
import subprocess

import numpy as np
import pytest

import hevcpp

HEVSIM = shutil.which("hevsim")
needs_cli = pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")


def hevsim(*args):
    return subprocess.run([HEVSIM, *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def problem():
    return hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, quasi_static=True)


@pytest.mark.parametrize("name", hevcpp.STRATEGIES)
def test_every_strategy_runs_with_numpy_history(problem, name):
    result, history, evaluation = hevcpp.run_strategy(problem, name)
    soc = np.asarray(history.soc)
    assert soc.shape == (problem.steps,)
    assert evaluation.fuel_kg > 0
    assert result.audit.closure_rel < 1e-9
    assert 0.2 <= evaluation.final_soc <= 0.8  # uncalibrated: within the window


def test_ga_calibration_meets_the_soc_window_and_beats_the_defaults(problem, tmp_path):
    default = hevcpp.run_strategy(problem, "tlm-tot")[2]
    r = hevcpp.calibrate(problem, "tlm-tot", population=16, generations=8, progress=False)
    assert abs(r.evaluation.final_soc - problem.soc_target) <= 0.005
    assert r.evaluation.objective < default.objective
    assert r.history is not None and len(r.history) == 9
    r.save(tmp_path / "tlm.json")
    again = hevcpp.run_strategy(problem, str(tmp_path / "tlm.json"))[2]
    assert again.fuel_kg == r.evaluation.fuel_kg


def test_nlopt_calibration_and_ecms_shooting(problem):
    r = hevcpp.calibrate(problem, "tlst", method="nlopt", max_evaluations=60, progress=False)
    assert r.method == "nlopt"
    assert abs(r.evaluation.final_soc - problem.soc_target) <= 0.005
    e = hevcpp.calibrate(problem, "ecms", progress=False)
    assert e.soc_converged and abs(e.evaluation.final_soc - problem.soc_target) <= 1e-3
    with pytest.raises(ValueError, match="method"):
        hevcpp.calibrate(problem, "tlst", method="simplex", progress=False)


@pytest.mark.parametrize("vehicle", ["parallel-ci", "parallel-si", "series-ci", "series-si", "bas-ci"])
def test_ecms_shot_meets_the_soc_target_with_a_cold_engine(vehicle):
    # Cold NEDC: with s held constant the final SOC jumps over the target (an engine decision
    # flipping over many steps through the engine's temperature); ECMS's SOC feedback on s makes
    # it move in small steps, so the shot meets the target.
    problem = hevcpp.hybrid_problem(vehicle, "nedc")
    e = hevcpp.calibrate(problem, "ecms", progress=False)
    assert e.soc_converged and abs(e.evaluation.final_soc - problem.soc_target) <= 1e-3


def test_parameters_are_named_and_checked(problem):
    p = hevcpp.strategy_params(problem, "tlm-rec")
    assert "soc_low" in p.names() and p["c1"] == 1.0
    p["c1"] = 0.8
    assert p.to_dict()["c1"] == 0.8
    with pytest.raises(hevcpp.InputError, match="s"):
        p["s"] = 2.0
    with pytest.raises(hevcpp.InputError, match="strategy"):
        hevcpp.strategy_params(problem, "mpc")
    with pytest.raises(hevcpp.InputError, match="c1"):
        hevcpp.Calibration(problem, p, [("c1", 3.0, 1.0)])


def test_recalibration_on_an_achieved_cycle(problem):
    params = hevcpp.calibrate(problem, "ecms", progress=False).params
    achieved = hevcpp.ParallelProblem(problem.car, hevcpp.achieved_cycle(problem.cycle, seed=1), problem.options)
    r = hevcpp.recalibrate_on_road(problem, achieved, params)
    assert len(r.coefficient) == len(r.time_s) > 100
    assert abs(r.with_recalibration.final_soc - 0.6) < abs(r.without_recalibration.final_soc - 0.6)


@needs_cli
def test_cli_calibrate_then_run(tmp_path):
    out = tmp_path / "ecms.json"
    j = json.loads(hevsim("calibrate", "ecms", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start",
                          "--out", str(out), "--json").stdout)
    assert abs(j["final_soc"] - j["soc_start"]) <= 0.005
    assert json.loads(out.read_text())["strategy"] == "ecms"
    run = json.loads(hevsim("run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--hot-start", "--params", str(out),
                            "--json").stdout)
    assert run["fuel_g"] == pytest.approx(j["fuel_g"], rel=1e-12)
    tlm = hevsim("calibrate", "tlm-tot", "--vehicle", "parallel-ci", "--cycle", "artemis-urban", "--hot-start",
                 "--population", "8", "--generations", "3", "--out", str(tmp_path / "t.json"))
    assert tlm.returncode == 0, tlm.stderr
    assert "generation 3/3" in tlm.stderr


@needs_cli
def test_cli_bad_strategy_input(tmp_path):
    bad = hevsim("run", "--vehicle", "series-ci", "--cycle", "nedc", "--strategy", "mpc")
    assert bad.returncode != 0
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"format": "hevcpp-strategy", "format_version": 1, "strategy": "ecms",
                             "architecture": "parallel", "parameters": {"s": 2.5, "typo": 1}}))
    r = hevsim("run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--params", str(f))
    assert r.returncode == 1 and "typo" in r.stderr
    r = hevsim("run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--params", str(f), "--strategy", "tlst")
    assert r.returncode == 1
    assert hevsim("calibrate", "tlm-tot", "--vehicle", "parallel-ci", "--cycle", "nedc").returncode == 2  # no --out
    series = tmp_path / "s.json"
    ok = hevsim("calibrate", "tlst", "--vehicle", "series-ci", "--cycle", "artemis-urban", "--hot-start",
                "--population", "8", "--generations", "2", "--out", str(series))
    assert ok.returncode == 0, ok.stderr
    wrong = hevsim("run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--params", str(series))
    assert wrong.returncode == 1 and "architecture" in wrong.stderr
    conv = hevsim("run", "--vehicle", "conventional-ci", "--cycle", "nedc", "--strategy", "ecms")
    assert conv.returncode == 1 and "needs a hybrid" in conv.stderr


def test_strategy_comparison_writes_tab52(tmp_path):
    rows = hevcpp.strategy_comparison(tmp_path / "t52", vehicles=("parallel-ci",), cycles=("artemis-urban",),
                                      bo_seconds=1.0, bo_population=40, dp_soc_points=201, dp_control_points=31,
                                      calibration_generations=4, progress=False)
    methods = [r["method"] for r in rows]
    assert methods == ["DP", "BO", "TLM TOT", "TLM REC", "TLST", "ECMS", "AECMS"]
    assert rows[0]["gap_pct"] == 0.0
    for r in rows:
        assert abs(r["final_soc"] - 0.6) < 0.02, r
        if abs(r["final_soc"] - 0.6) <= 0.002:  # at DP's final SOC nothing beats it beyond its grid error
            assert r["gap_pct"] > -1.0, r
    assert (tmp_path / "t52.csv").read_text().count("\n") == len(rows) + 1
    assert "| parallel-ci | artemis-urban | fuel | ECMS |" in (tmp_path / "t52.md").read_text()


def test_benchmark_optimizer_keeps_a_strategy_seed(problem):
    seed = hevcpp.strategy_genes(problem, hevcpp.calibrate(problem, "ecms", progress=False).params)
    assert seed.shape == (problem.dimension,)
    start = problem.evaluate(seed).objective
    bo = hevcpp.benchmark_optimize(problem, population=20, generations=3, seeds=seed, progress=False)
    assert bo.objective <= start  # elitism keeps the seed or something better


def test_recalibration_study_table(tmp_path):
    rows = hevcpp.recalibration_study("parallel-ci", "artemis-urban", strategies=("ecms",), seeds=(1,),
                                      out=tmp_path / "recal")
    assert len(rows) == 1 and rows[0]["searches"] > 50
    assert "| ecms | 1 |" in (tmp_path / "recal.md").read_text()


@pytest.mark.parametrize("vehicle", ["parallel-ci", "series-ci"])
def test_tlm_tot_calibrated_for_nox_cuts_nox_against_the_conventional_car(vehicle):
    # Q_NOx is a calibrated parameter of TLM-TOT's NOx loss (Eq. 3.22a/3.25a): it prices the
    # battery's energy in NOx. With it fixed at the best point's P/ṁ_NOx the charge-sustaining runs
    # emitted 1.5-2.4x the conventional car's NOx on cold NEDC.
    objective = hevcpp.Objective()
    objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    problem = hevcpp.hybrid_problem(vehicle, "nedc", objective=objective)
    run = hevcpp.calibrate(problem, "tlm-tot", progress=False)
    assert "q_nox" in hevcpp.Calibration(problem, run.params).names
    conventional = hevcpp.simulate("conventional-ci", "nedc", history=False).totals.nox_kg
    assert abs(run.evaluation.final_soc - problem.soc_target) <= 0.001
    assert run.evaluation.nox_kg < 0.95 * conventional


def test_calibration_values_are_parameters_not_controls(problem):
    # a free Q_NOx in J/kg lies far beyond any control magnitude; only non-finite values are refused
    base = hevcpp.strategy_params(problem, "tlm-tot")
    cal = hevcpp.Calibration(problem, base, free=[("q_nox", 1e9, 5e9)])
    assert cal.params([3e9])["q_nox"] == 3e9
    with pytest.raises(hevcpp.InputError, match=r"calibration: x\[0\]: must be finite"):
        cal.params([float("nan")])


@pytest.mark.parametrize("vehicle", ["parallel-ci", "bas-ci"])
@pytest.mark.parametrize("name", ["tlm-rec", "tlst"])
def test_rec_and_tlst_calibrated_for_nox_cut_nox_and_end_on_the_target(vehicle, name):
    # TLM-REC's Q_NOx is calibrated (3.22b's ε_NOx,max·Q_NOx); TLST's candidates are each shot
    # to the SOC target, so that the search ranks them by their NOx (J's SOC term outweighs it).
    objective = hevcpp.Objective()
    objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    problem = hevcpp.hybrid_problem(vehicle, "nedc", objective=objective)
    budget = {} if name.startswith("tlm") else {"population": 12, "generations": 6}  # TLM: the default GA
    run = hevcpp.calibrate(problem, name, progress=False, **budget)
    conventional = hevcpp.simulate("conventional-ci", "nedc", history=False).totals.nox_kg
    assert run.soc_converged and abs(run.evaluation.final_soc - problem.soc_target) <= 1e-3
    assert run.evaluation.nox_kg < 0.95 * conventional

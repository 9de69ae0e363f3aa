"""Real-time strategies on the series hybrid from Python: the same names, runs and calibration
as on the parallel hybrid, parameter files that remember their architecture."""
import numpy as np
import pytest

import hevcpp


@pytest.fixture(scope="module")
def problem():
    return hevcpp.series_problem("series-ci", "nedc", hot_start=True, quasi_static=True)


@pytest.mark.parametrize("name", hevcpp.STRATEGIES)
def test_every_strategy_runs_with_arrays_of_the_cycle_length(problem, name):
    result, history, evaluation = hevcpp.run_strategy(problem, name)
    for field in ("soc", "engine_speed_rad_s", "fuel_rate_kg_s", "battery_power_w"):
        assert np.asarray(getattr(history, field)).shape == (problem.steps,)
    assert evaluation.fuel_kg > 0
    assert result.audit.closure_rel < 1e-9
    assert 0.2 <= evaluation.final_soc <= 0.8


@pytest.mark.parametrize("name", hevcpp.STRATEGIES)
def test_ga_calibration_meets_the_target(problem, name):
    r = hevcpp.calibrate(problem, name, population=20, generations=15, progress=False)
    assert abs(r.evaluation.final_soc - problem.soc_target) <= 0.005
    assert r.params.architecture == hevcpp.Architecture.series
    assert r.evaluation.not_supplied_share < 1e-6


def test_parameter_files_keep_the_architecture(problem, tmp_path):
    params = hevcpp.strategy_params(problem, "tlst")
    assert params.architecture == hevcpp.Architecture.series
    params["c1"] = 12000.0
    params.save(str(tmp_path / "tlst.json"))
    back = hevcpp.StrategyParams.load(str(tmp_path / "tlst.json"))
    assert back.architecture == hevcpp.Architecture.series and back["c1"] == 12000.0
    assert hevcpp.run_strategy(problem, str(tmp_path / "tlst.json"))[2].fuel_kg > 0
    parallel = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, quasi_static=True)
    with pytest.raises(hevcpp.InputError, match="steer a series hybrid, the vehicle is parallel"):
        hevcpp.run_strategy(parallel, back)
    with pytest.raises(hevcpp.InputError, match="architecture"):
        hevcpp.Calibration(problem, hevcpp.strategy_params(parallel, "tlst"))


def test_strategy_genes_are_engine_speeds(problem):
    genes = hevcpp.strategies.strategy_genes(problem, "ecms")
    assert genes.shape == (problem.dimension,)
    lo, hi = problem.bounds()
    assert np.all(genes >= lo) and np.all(genes <= hi)
    # the speeds the law applied replay its run exactly
    assert problem.evaluate(genes).fuel_kg == hevcpp.run_strategy(problem, "ecms")[2].fuel_kg


def nox_problem(vehicle):
    objective = hevcpp.Objective()
    objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    return hevcpp.hybrid_problem(vehicle, "nedc", objective=objective)


@pytest.mark.parametrize("name", ["tlm-rec", "tlst", "ecms"])
def test_nox_target_strategies_cut_nox_on_series_ci_and_end_on_the_target(name):
    # Cold NEDC against the conventional CI car. TLM-REC: Q_NOx calibrated in its price
    # ε_NOx&EM2,max·Q_NOx (3.25b; fixed, it emitted twice the conventional car's NOx). TLST: each
    # candidate shot to the SOC target and the generator free to run through braking (+14 % before).
    # ECMS: s up to 8·s0 (the target lies near 3.3·s0; it ended at SOC 0.45).
    problem = nox_problem("series-ci")
    # the default GA budget (TLM some 3 s, TLST 1.5 s): a tiny one leaves them above the conventional car
    run = hevcpp.calibrate(problem, name, progress=False)
    conventional = hevcpp.simulate("conventional-ci", "nedc", history=False).totals.nox_kg
    assert run.soc_converged and abs(run.evaluation.final_soc - problem.soc_target) <= 1e-3
    assert run.evaluation.nox_kg < conventional
    if name == "tlm-rec":
        assert "q_nox" in hevcpp.Calibration(problem, run.params).names


def test_a_shot_that_cannot_meet_the_target_says_so():
    # bounds that leave the target out of reach: the nearest run comes back, flagged
    problem = nox_problem("series-ci")
    params = hevcpp.strategy_params(problem, "ecms")
    s0 = params["s"]
    shot = hevcpp._core.shoot_soc(problem, params, 0.2 * s0, 0.5 * s0)
    assert not shot.converged
    assert abs(shot.evaluation.final_soc - problem.soc_target) > 1e-3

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

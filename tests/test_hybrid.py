"""Hybrid problems from Python: numpy in, numpy out, the batch kernel, and bad controls."""
import json
import shutil
import subprocess

import numpy as np
import pytest

import hevcpp


@pytest.fixture(scope="module")
def problem():
    return hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True)


def random_population(problem, n, seed=1):
    lo, hi = problem.bounds()
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, problem.dimension))


def test_bounds_and_genome(problem):
    lo, hi = problem.bounds()
    assert lo.shape == hi.shape == (problem.dimension,)
    assert np.all(lo <= hi)
    genes = np.asarray(problem.gene_of_step)
    assert genes.shape == (problem.steps,)
    assert genes.max() == problem.dimension - 1


def test_batch_equals_single_and_is_thread_independent(problem):
    pop = random_population(problem, 64)
    one = problem.evaluate_batch(pop, threads=1)
    two = problem.evaluate_batch(pop, threads=2)
    assert one.dtype.names[:4] == ("objective", "fuel_kg", "nox_kg", "final_soc")
    np.testing.assert_array_equal(one["objective"], two["objective"])
    for i in (0, 17, 63):
        assert problem.evaluate(pop[i]).objective == one["objective"][i]


def test_batch_converts_other_layouts_and_checks_the_shape(problem):
    pop = random_population(problem, 4)
    # Fortran order is copied to C order first (documented), with the same results.
    np.testing.assert_array_equal(problem.evaluate_batch(np.asfortranarray(pop))["objective"],
                                  problem.evaluate_batch(pop)["objective"])
    with pytest.raises(ValueError, match="population: shape"):
        problem.evaluate_batch(np.zeros((3, problem.dimension + 1)))


def test_bad_controls_are_value_errors(problem):
    with pytest.raises(ValueError, match="expected"):
        problem.evaluate(np.zeros(5))
    u = np.zeros(problem.dimension)
    u[3] = np.nan
    with pytest.raises(ValueError, match=r"controls: \[3\]: must be finite"):
        problem.evaluate(u)


def test_simulate_gives_the_soc_history_and_closes_the_audit(problem):
    result, history, evaluation = problem.simulate(np.zeros(problem.dimension))
    assert history.soc.shape == (problem.steps,)
    assert history.soc[-1] == pytest.approx(evaluation.final_soc)
    assert result.audit.closure_rel < 1e-9
    assert result.audit.battery_chemical != 0


def test_default_strategy_from_simulate():
    run = hevcpp.simulate("parallel-si", "nedc")
    assert run.architecture == hevcpp.Architecture.parallel
    assert abs(run.totals.final_soc - 0.6) < 0.01
    assert run.audit.closure_rel < 1e-9
    conventional = hevcpp.simulate("conventional-si", "nedc", history=False)
    assert run.totals.fuel_kg < 0.95 * conventional.totals.fuel_kg


@pytest.mark.skipif(shutil.which("hevsim") is None, reason="hevsim is not on PATH")
def test_cli_runs_hybrids():
    out = subprocess.run(["hevsim", "run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert j["architecture"] == "parallel"
    assert 0.55 < j["final_soc"] < 0.65
    assert j["energy_audit"]["closure_rel"] < 1e-9


def test_series_problem_batch_and_rule():
    problem = hevcpp.series_problem("series-ci", "nedc", hot_start=True)
    lo, hi = problem.bounds()
    assert np.all(lo == 0) and np.all(hi > 300)  # engine speeds, 0 = off
    pop = lo + (hi - lo) * np.random.default_rng(2).random((8, problem.dimension))
    one, two = problem.evaluate_batch(pop, threads=1), problem.evaluate_batch(pop, threads=2)
    np.testing.assert_array_equal(one["objective"], two["objective"])
    rule = problem.evaluate_rule()
    assert abs(rule.final_soc - problem.soc_start) < 0.02
    # All engine off: the battery alone drives, no fuel.
    off = problem.evaluate(np.zeros(problem.dimension))
    assert off.fuel_kg == 0 and off.final_soc < problem.soc_start


def test_oop_cube_line_and_best_point():
    car = hevcpp.load_vehicle("series-ci")
    cube = hevcpp.OopCube.generate(car.engine, car.generator, car.oop_options(hevcpp.OopTarget.fuel))
    line = cube.line
    assert line["speed_rad_s"].shape == line["engine_power_w"].shape
    assert np.all(line["electric_power_w"] <= line["engine_power_w"])
    best = cube.best_point
    assert 0.30 < best["system_efficiency"] < 0.40


def test_hybrid_problem_picks_the_problem_of_the_cars_architecture():
    par = hevcpp.hybrid_problem("parallel-ci", "nedc")
    ser = hevcpp.hybrid_problem(hevcpp.load_vehicle("series-ci"), "nedc", quasi_static=True)
    assert isinstance(par, hevcpp.ParallelProblem) and isinstance(ser, hevcpp.SeriesProblem)
    assert ser.options.quasi_static
    # the same problem as the architecture's own constructor, evaluated alike
    x = par.rule_genes()
    assert par.evaluate(x).objective == hevcpp.parallel_problem("parallel-ci", "nedc").evaluate(x).objective
    with pytest.raises(hevcpp.InputError, match="architecture: a hybrid"):
        hevcpp.hybrid_problem("conventional-ci", "nedc")
    with pytest.raises(hevcpp.InputError, match="oop: an OOP cube is for series hybrids only"):
        car = hevcpp.load_vehicle("series-ci")
        hevcpp.hybrid_problem("parallel-ci", "nedc",
                              oop=hevcpp.OopCube.cached(car.engine, car.generator, car.oop_options(hevcpp.OopTarget.fuel)))
    with pytest.raises(ValueError, match="architecture: a parallel hybrid is needed"):
        hevcpp.parallel_problem("series-ci", "nedc")

"""Inputs that pass validation give a correct result; options outside their documented ranges
give hevcpp.InputError (docs/file-formats.md, "Options"). Each case was once a crash or a
silently wrong number."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import hevcpp

VEHICLES = Path(__file__).resolve().parent.parent / "maps" / "vehicles"
HYBRIDS = ["parallel-ci", "series-ci", "parallel-si-plugin", "series-si-plugin"]


def vehicle_file(tmp_path: Path, preset: str, **changes) -> Path:
    """A copy of a shipped vehicle with component paths made absolute and `changes` applied
    (a key `battery.soc_min` reaches into the battery block)."""
    data = json.loads((VEHICLES / f"{preset}.json").read_text())
    for key, value in list(data.items()):
        if isinstance(value, str) and value.endswith(".json"):
            data[key] = str((VEHICLES / value).resolve())
    if "cell" in data.get("battery", {}):
        data["battery"]["cell"] = str((VEHICLES / data["battery"]["cell"]).resolve())
    for key, value in changes.items():
        block, _, field = key.rpartition(".")
        (data[block] if block else data)[field] = value
    path = tmp_path / f"{preset}.json"
    path.write_text(json.dumps(data))
    return path


def window(preset: str) -> tuple[float, float]:
    battery = json.loads((VEHICLES / f"{preset}.json").read_text())["battery"]
    return battery["soc_min"], battery["soc_max"]


def assert_soc_within(run, lo: float, hi: float):
    soc = np.asarray(run.history.soc)
    assert np.all(np.isfinite(soc))
    assert soc.min() >= lo and soc.max() <= hi, (soc.min(), soc.max(), lo, hi)
    assert lo <= run.totals.final_soc <= hi


def assert_sane(run):
    t = run.totals
    assert np.isfinite(t.fuel_g) and t.fuel_g >= 0
    assert 0.0 <= t.energy_not_supplied_pct <= 100.0
    assert t.not_supplied_j <= t.required_energy_j * (1 + 1e-12)
    assert run.audit.closure_rel < 1e-9


# --- options ------------------------------------------------------------------------------------

@pytest.mark.parametrize("ambient_k", [float("nan"), float("inf"), -float("inf"), -20.0, 0.0, 5000.0])
def test_ambient_out_of_range_is_an_input_error(ambient_k):
    with pytest.raises(hevcpp.InputError, match=r"options: ambient_k: must be in \[223.15, 333.15\] K"):
        hevcpp.simulate("conventional-ci", "nedc", ambient_k=ambient_k)


def test_ambient_in_celsius_gets_a_hint():
    with pytest.raises(hevcpp.InputError, match="a temperature in °C"):
        hevcpp.simulate("conventional-ci", "nedc", ambient_k=-20.0)


@pytest.mark.parametrize("preset", ["parallel-ci", "series-ci"])
def test_hybrid_ambient_out_of_range_is_an_input_error(preset):
    with pytest.raises(hevcpp.InputError, match="options: ambient_k"):
        hevcpp.simulate(preset, "nedc", ambient_k=float("nan"))


def test_range_ends_are_accepted():
    cold = hevcpp.simulate("conventional-ci", "nedc", ambient_k=223.15, history=False)
    hot = hevcpp.simulate("conventional-ci", "nedc", ambient_k=333.15, history=False)
    assert cold.totals.fuel_g > hot.totals.fuel_g > 0


@pytest.mark.parametrize("field, value", [("fuel_weight", float("nan")), ("nox_weight", -1.0),
                                          ("soc_weight", float("inf")), ("fuel_weight", 1e308),
                                          ("not_supplied_weight", 2e9), ("soc_target", 1.5),
                                          ("soc_tolerance", -0.1)])
def test_objective_out_of_range_is_an_input_error(field, value):
    objective = hevcpp.Objective()
    setattr(objective, field, value)
    with pytest.raises(hevcpp.InputError, match=f"options: objective.{field}"):
        hevcpp.parallel_problem("parallel-ci", "nedc", objective=objective)


@pytest.mark.parametrize("make", [hevcpp.parallel_problem, hevcpp.series_problem])
def test_huge_controls_are_refused_and_limits_saturate_the_rest(make):
    problem = make(make.__name__.split("_")[0] + "-ci", "nedc", hot_start=True)
    lo, hi = problem.bounds()
    with pytest.raises(hevcpp.InputError, match=r"controls: \[0\]: must be within \+-1e9"):
        problem.evaluate(np.full(problem.dimension, 1e308))
    with pytest.raises(hevcpp.InputError, match=r"population: \[1\]\[0\]: must be within \+-1e9"):
        problem.evaluate_batch(np.vstack([lo, np.full(problem.dimension, -1e10)]))
    # The largest accepted controls are saturated by the car's limits: every output stays finite.
    e = problem.evaluate(np.full(problem.dimension, 1e9))
    assert np.isfinite([e.objective, e.fuel_kg, e.saturated_j]).all() and e.saturated_j > 0


@pytest.mark.parametrize("soc_start", [float("inf"), -0.5, 2.0])
def test_soc_start_out_of_range_is_an_input_error(soc_start):
    with pytest.raises(hevcpp.InputError, match="options: soc_start"):
        hevcpp.series_problem("series-ci", "nedc", soc_start=soc_start)


def test_hold_steps_below_one_is_an_input_error():
    with pytest.raises(hevcpp.InputError, match="options: hold_steps: must be >= 1"):
        hevcpp.parallel_problem("parallel-ci", "nedc", hold_steps=0)


# --- thread counts ------------------------------------------------------------------------------

def population(problem, rows=16, seed=3):
    rng = np.random.default_rng(seed)
    lo, hi = (np.asarray(b) for b in problem.bounds())
    return np.ascontiguousarray(lo + (hi - lo) * rng.random((rows, problem.dimension)))


@pytest.mark.parametrize("threads", [100000, -1, 1025])
def test_thread_count_out_of_range_is_an_input_error(threads):
    problem = hevcpp.parallel_problem("parallel-ci", "nedc")
    with pytest.raises(hevcpp.InputError, match=r"options: threads: must be in \[1, 1024\]"):
        problem.evaluate_batch(population(problem), threads=threads)


@pytest.mark.parametrize("make", [hevcpp.parallel_problem, hevcpp.series_problem])
def test_results_do_not_depend_on_the_thread_count(make):
    problem = make("parallel-ci" if make is hevcpp.parallel_problem else "series-ci", "nedc")
    pop = population(problem)
    one = problem.evaluate_batch(pop, threads=1)
    # 0 is the OpenMP runtime's default team; 1024 the documented maximum.
    for threads in (0, 2, 7, 1024):
        assert np.array_equal(problem.evaluate_batch(pop, threads=threads)["objective"], one["objective"])


def test_dp_thread_count_out_of_range_is_an_input_error():
    problem = hevcpp.parallel_problem("parallel-ci", "nedc", quasi_static=True)
    settings = hevcpp.DpSettings()
    settings.threads = 100000
    with pytest.raises(hevcpp.InputError, match="options: threads"):
        hevcpp.solve_dp(problem, settings)


# --- the SOC window -----------------------------------------------------------------------------

@pytest.mark.parametrize("preset", HYBRIDS)
def test_start_at_soc_floor_stays_in_window(tmp_path, preset):
    lo, hi = window(preset)
    run = hevcpp.simulate(vehicle_file(tmp_path, preset, soc_start=lo), "nedc")
    assert_soc_within(run, lo, hi)
    assert_sane(run)


@pytest.mark.parametrize("preset", HYBRIDS)
def test_start_at_soc_ceiling_stays_in_window(tmp_path, preset):
    lo, hi = window(preset)
    run = hevcpp.simulate(vehicle_file(tmp_path, preset, soc_start=hi), "nedc")
    assert_soc_within(run, lo, hi)
    assert_sane(run)


@pytest.mark.parametrize("preset", ["parallel-ci", "series-ci"])
def test_wide_window_started_near_empty_stays_in_window(tmp_path, preset):
    path = vehicle_file(tmp_path, preset, soc_start=0.01, **{"battery.soc_min": 1e-6, "battery.soc_max": 1.0})
    run = hevcpp.simulate(path, "wltc-3b")
    assert_soc_within(run, 1e-6, 1.0)
    assert_sane(run)


@pytest.mark.parametrize("preset", ["parallel-ci", "series-ci"])
@pytest.mark.parametrize("dt", [10.0])  # the longest step a cycle may have; the kernel's own test goes to 1e6 s
def test_huge_time_step_stays_in_window(preset, dt):
    lo, hi = window(preset)
    speeds = np.array([0.0, 30.0, 60.0, 20.0, 0.0])  # km/h
    run = hevcpp.simulate(preset, hevcpp.load_cycle(speeds, dt=dt))
    assert_soc_within(run, lo, hi)
    assert_sane(run)


@pytest.mark.parametrize("preset", ["parallel-ci", "series-ci"])
def test_huge_auxiliary_load_stays_in_window(tmp_path, preset):
    lo, hi = window(preset)
    run = hevcpp.simulate(vehicle_file(tmp_path, preset, auxiliary_power_w=50000.0), "nedc")
    assert_soc_within(run, lo, hi)
    assert_sane(run)
    if preset.startswith("parallel"):  # a standing parallel hybrid has only the battery for them
        assert run.audit.not_supplied > 0  # the accessories went short, and the balance says so


@pytest.mark.parametrize("preset", ["series-ci", "series-si-plugin", "parallel-ci-plugin"])
def test_energy_not_supplied_at_most_the_required_energy(tmp_path, preset):
    lo, _ = window(preset)
    for cycle in ("nedc", "wltc-3b", "artemis-urban"):
        run = hevcpp.simulate(vehicle_file(tmp_path, preset, soc_start=lo), cycle, history=False)
        assert_sane(run)


def test_soc_floor_is_reached_not_crossed_by_a_depleting_plugin():
    lo, _ = window("series-si-plugin")
    run = hevcpp.simulate("series-si-plugin", "wltc-3b")
    soc = np.asarray(run.history.soc)
    assert soc.min() >= lo
    assert soc.min() < lo + 0.02  # it does deplete to the floor: the test checks the bound where it acts


# --- history off --------------------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["conventional-ci", "parallel-ci", "series-ci", "series-si-plugin"])
def test_results_without_history_equal_results_with_it(preset):
    with_h = hevcpp.simulate(preset, "wltc-3b", history=True)
    without = hevcpp.simulate(preset, "wltc-3b", history=False)
    assert without.history is None
    for field in ("fuel_kg", "nox_kg", "not_supplied_j", "final_engine_temperature_k"):
        assert getattr(without.totals, field) == getattr(with_h.totals, field)
    assert np.array_equal(np.array([without.totals.final_soc]), np.array([with_h.totals.final_soc]), equal_nan=True)
    assert without.audit.residual == with_h.audit.residual

"""The one-shot path: simulate from loaded cars and cycles, the component cache, the OOP cube cache."""
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import hevcpp
from hevcpp import _core

VEHICLES = ["conventional-si", "parallel-si", "series-si"]
TOTALS = ["fuel_kg", "nox_kg", "final_soc", "distance_m", "required_energy_j", "not_supplied_j",
          "final_engine_temperature_k"]


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_simulate_a_loaded_car_and_cycle_equals_the_presets(vehicle):
    car, cycle = hevcpp.load_vehicle(vehicle), hevcpp.load_cycle("udds")
    loaded = hevcpp.simulate(car, cycle)
    preset = hevcpp.simulate(vehicle, "udds")
    for key in TOTALS:  # NaN where a figure has no meaning (a conventional car's SOC) equals NaN
        np.testing.assert_array_equal(getattr(loaded.totals, key), getattr(preset.totals, key), err_msg=key)
    assert loaded.audit.closure_rel == preset.audit.closure_rel
    np.testing.assert_array_equal(loaded.history.fuel_rate_kg_s, preset.history.fuel_rate_kg_s)
    assert loaded.car is car and loaded.cycle is cycle
    assert type(preset.car) is type(car) and preset.car.name == car.name == loaded.vehicle
    assert loaded.architecture == preset.architecture


def test_simulate_a_loaded_car_without_history_has_the_same_totals():
    car = hevcpp.load_vehicle("parallel-si")
    with_history = hevcpp.simulate(car, "udds", hot_start=True)
    without = hevcpp.simulate(car, "udds", hot_start=True, history=False)
    assert without.history is None
    assert without.totals.fuel_kg == with_history.totals.fuel_kg
    assert without.totals.final_soc == with_history.totals.final_soc


def test_simulate_default_takes_a_car_or_a_vehicle_file():
    cycle = hevcpp.load_cycle("nedc")
    options = _core.SimOptions()
    path = _core.vehicle_path("conventional-si")
    from_file = _core.simulate_default(path, cycle, options, False)
    from_car = _core.simulate_default(hevcpp.load_vehicle(path), cycle, options, False)
    assert from_file.result.totals.fuel_kg == from_car.result.totals.fuel_kg
    assert from_file.vehicle == from_car.vehicle == "conventional-si"


def _vehicle_with_own_engine(tmp_path):
    """conventional-si with its component paths absolute, except the engine: a copy in tmp_path."""
    src = Path(_core.vehicle_path("conventional-si"))
    data = json.loads(src.read_text())
    for key in ("gearbox", "wheel"):
        data[key] = os.path.normpath(src.parent / data[key])
    engine = tmp_path / "engine.json"
    shutil.copy(os.path.normpath(src.parent / data["engine"]), engine)
    data["engine"] = "engine.json"
    vehicle = tmp_path / "car.json"
    vehicle.write_text(json.dumps(data))
    return vehicle, engine


def test_a_rewritten_component_file_is_read_again_even_with_its_size_and_time(tmp_path):
    vehicle, engine = _vehicle_with_own_engine(tmp_path)
    first = hevcpp.load_vehicle(vehicle)
    text = engine.read_text()
    idle = json.loads(text)["idle_speed_rpm"]
    stamp = os.stat(engine)
    # Same number of bytes and the old modification time: only the content tells.
    changed = text.replace(f'"idle_speed_rpm": {idle}', f'"idle_speed_rpm": {idle + 10}', 1)
    assert changed != text and len(changed) == len(text)
    engine.write_text(changed)
    os.utime(engine, ns=(stamp.st_atime_ns, stamp.st_mtime_ns))
    assert os.stat(engine).st_size == stamp.st_size
    second = hevcpp.load_vehicle(vehicle)
    assert second.engine.idle_speed == pytest.approx(first.engine.idle_speed + 10 * 2 * np.pi / 60)
    engine.write_text(text)
    assert hevcpp.load_vehicle(vehicle).engine.idle_speed == first.engine.idle_speed


def test_a_broken_component_file_keeps_its_error_after_a_good_load(tmp_path):
    vehicle, engine = _vehicle_with_own_engine(tmp_path)
    hevcpp.load_vehicle(vehicle)
    data = json.loads(engine.read_text())
    data["idle_speed_rpm"] = -5
    engine.write_text(json.dumps(data))
    for _ in range(2):  # a failed load is never cached
        with pytest.raises(hevcpp.InputError, match=r"engine\.json: idle_speed_rpm: "):
            hevcpp.load_vehicle(vehicle)


def test_the_oop_cache_shares_a_cube_by_content_not_by_object():
    a, b = hevcpp.load_vehicle("series-si"), hevcpp.load_vehicle("series-si")
    options = a.oop_options(_core.OopTarget.fuel)
    cube = _core.OopCube.cached(a.engine, a.generator, options)
    assert _core.OopCube.cached(b.engine, b.generator, options) is cube
    generated = _core.OopCube.generate(a.engine, a.generator, options)
    np.testing.assert_array_equal(cube.line["engine_power_w"], generated.line["engine_power_w"])
    other_engine = hevcpp.load_vehicle("series-ci").engine
    other = _core.OopCube.cached(other_engine, a.generator, a.oop_options(_core.OopTarget.fuel))
    assert other is not cube
    assert not np.array_equal(other.line["engine_power_w"], cube.line["engine_power_w"])
    stationary = _core.oop_variant(_core.OopVariant.system_stationary, options)
    assert _core.OopCube.cached(a.engine, a.generator, stationary) is not cube


def test_a_series_problem_over_a_cached_cube_runs_as_over_its_own():
    car, cycle = hevcpp.load_vehicle("series-si"), hevcpp.load_cycle("nedc")
    cube = _core.OopCube.cached(car.engine, car.generator, car.oop_options(_core.OopTarget.fuel))
    own = hevcpp.series_problem(car, cycle)
    shared = hevcpp.series_problem(car, cycle, oop=cube)
    assert shared.evaluate_rule().objective == own.evaluate_rule().objective

"""The Python API: presets, results as numpy arrays, errors as Python exceptions."""
import json
from pathlib import Path

import numpy as np
import pytest

import hevcpp


def test_presets_are_listed():
    assert {"conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss"} <= set(
        hevcpp.vehicle_presets()
    )
    assert {"nedc", "artemis-urban", "artemis-road", "artemis-motorway-150", "artemis-motorway-130", "wltc-3b",
            "udds", "hwfet", "us06"} <= set(hevcpp.cycle_presets())


def test_result_totals_and_history_arrays():
    run = hevcpp.simulate("conventional-ci", "nedc")
    h = run.history
    assert isinstance(h.fuel_rate_kg_s, np.ndarray) and h.fuel_rate_kg_s.dtype == np.float64
    assert h.speed_m_s.shape == (run.cycle.steps,)
    # The history integrates to the totals.
    assert h.fuel_rate_kg_s.sum() * run.cycle.dt == pytest.approx(run.totals.fuel_kg, rel=1e-12)
    assert h.nox_rate_kg_s.sum() * run.cycle.dt == pytest.approx(run.totals.nox_kg, rel=1e-12)
    assert run.totals.distance_km == pytest.approx(11.013, abs=0.002)
    assert run.audit.closure_rel < 1e-9
    # Arrays are views kept alive by the history object.
    speeds = run.history.speed_m_s
    del h
    assert speeds.max() == pytest.approx(120 / 3.6, rel=0.02)


def test_path_and_array_inputs_match_presets(tmp_path):
    by_name = hevcpp.simulate("conventional-si", "nedc", history=False)
    path = hevcpp.vehicle_path("conventional-si")
    by_path = hevcpp.simulate(path, hevcpp.cycle_path("nedc"), history=False)
    assert by_path.totals.fuel_kg == by_name.totals.fuel_kg
    speeds = np.loadtxt(hevcpp.cycle_path("nedc"), delimiter=",", skiprows=1)[:, 1]
    by_array = hevcpp.simulate("conventional-si", speeds, history=False)
    assert by_array.totals.fuel_kg == pytest.approx(by_name.totals.fuel_kg, rel=1e-9)


def test_hot_start_burns_less():
    cold = hevcpp.simulate("conventional-ci", "nedc", history=False)
    hot = hevcpp.simulate("conventional-ci", "nedc", hot_start=True, history=False)
    assert hot.totals.fuel_kg < cold.totals.fuel_kg


def test_bad_vehicle_file_is_a_value_error_naming_file_and_field(tmp_path):
    preset = Path(hevcpp.vehicle_path("conventional-ci"))
    src = json.loads(preset.read_text())
    for key in ("engine", "gearbox", "wheel"):  # keep the components reachable from tmp_path
        src[key] = str((preset.parent / src[key]).resolve())
    src["mass_kg"] = -5
    bad = tmp_path / "car.json"
    bad.write_text(json.dumps(src))
    with pytest.raises(ValueError, match=r"car\.json: mass_kg: must be >= 50"):
        hevcpp.simulate(bad, "nedc")
    with pytest.raises(hevcpp.InputError):
        hevcpp.simulate(bad, "nedc")


def test_unknown_preset_lists_the_valid_ones():
    with pytest.raises(ValueError, match="valid: .*conventional-ci"):
        hevcpp.simulate("tractor", "nedc")
    with pytest.raises(ValueError, match="nedc"):
        hevcpp.simulate("conventional-ci", "ftp99")


def test_bad_cycle_array_is_rejected():
    with pytest.raises(ValueError, match="must be finite and >= 0"):
        hevcpp.simulate("conventional-ci", np.array([0.0, 10.0, -3.0]))

"""Combustion-noise map of the CI engines (docs/models.md, "Combustion noise"): the Python
bindings, the shape of the shipped maps and the loader's errors for a bad table."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

import hevcpp

MAPS = Path(hevcpp.vehicle_path("conventional-ci")).resolve().parent.parent
RPM = math.pi / 30.0


def engine(name):
    return hevcpp.Engine.load(str(MAPS / f"{name}.json"))


def bmep_torque(e, bar):
    return bar * 1e5 * e.displacement_m3 / (4.0 * math.pi)


def edited(tmp_path, edit):
    src = json.loads((MAPS / "engine_ci_1p7l.json").read_text())
    edit(src)
    out = tmp_path / "engine_ci_1p7l.json"
    out.write_text(json.dumps(src))
    return out


@pytest.mark.parametrize("name", ["engine_ci_1p7l", "engine_ci_1p4l"])
def test_ci_engines_carry_a_noise_map_with_the_documented_shape(name):
    e = engine(name)
    assert e.has_combustion_noise()
    low = 1250 * RPM
    mid, high = e.combustion_noise_db(low, bmep_torque(e, 6)), e.combustion_noise_db(low, bmep_torque(e, 14))
    assert mid > high + 3.0
    for bar in (0, 3, 6, 9):
        levels = [e.combustion_noise_db(rpm * RPM, bmep_torque(e, bar)) for rpm in (850, 1250, 2000, 3000, 4000)]
        assert np.all(np.diff(levels) < 0), (bar, levels)
    assert e.combustion_noise_map_db.shape == e.fuel_map_kg_s.shape


def test_delta_cn_reference_is_idle_at_zero_torque():
    e = engine("engine_ci_1p7l")
    ref = e.combustion_noise_reference_db()
    assert ref == pytest.approx(e.combustion_noise_db(e.idle_speed, 0.0))
    assert 75.0 < ref < 90.0
    # Moving off in first gear (about 1250 rpm, 6 bar) is several dB above idling.
    assert 5.0 < e.combustion_noise_db(1250 * RPM, bmep_torque(e, 6)) - ref < 10.0


def test_lookup_is_clamped_to_the_grid():
    e = engine("engine_ci_1p7l")
    cn = e.combustion_noise_map_db
    assert e.combustion_noise_db(-1.0, 1e9) == pytest.approx(cn[0, -1])
    assert e.combustion_noise_db(1e9, -1e9) == pytest.approx(cn[-1, 0])


def test_engine_without_noise_map():
    e = engine("engine_si_1p8l")
    assert not e.has_combustion_noise()
    assert e.combustion_noise_map_db is None
    with pytest.raises(RuntimeError, match="no combustion_noise_db map"):
        e.combustion_noise_db(200.0, 50.0)


@pytest.mark.parametrize("edit,rule", [
    (lambda j: j["combustion_noise_db"].pop(), "combustion_noise_db: must have 85 rows (got 84)"),
    (lambda j: j["combustion_noise_db"][4].pop(), "combustion_noise_db[4]: must be a row of 65 numbers"),
    (lambda j: j["combustion_noise_db"][3].__setitem__(7, 1e308),
     "combustion_noise_db[3][7]: must be <= 120 (range [40, 120]"),
    (lambda j: j["combustion_noise_db"][2].__setitem__(1, 0.8), "combustion_noise_db[2][1]: must be >= 40"),
    (lambda j: j["combustion_noise_db"][0].__setitem__(0, None), "combustion_noise_db[0][0]"),
    (lambda j: j.__setitem__("combustion_noise_db", 85.0), "combustion_noise_db"),
], ids=["rows", "ragged", "huge", "unit", "null", "scalar"])
def test_bad_noise_table_is_an_input_error(tmp_path, edit, rule):
    path = edited(tmp_path, edit)
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.Engine.load(str(path))
    assert f"{path}: {rule}" in str(e.value)

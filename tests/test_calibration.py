"""The shipped defaults reproduce the thesis' conventional cars (SPEC §8), cold-start NEDC."""
import pytest

import hevcpp


def nedc(vehicle, hot=False):
    return hevcpp.simulate(vehicle, "nedc", hot_start=hot, history=False).totals


def test_ci_car_co2_and_nox():
    t = nedc("conventional-ci")
    assert t.co2_wtw_g_per_km == pytest.approx(139.7, rel=0.05)
    assert t.nox_mg_per_km == pytest.approx(260.0, rel=0.10)


def test_si_car_co2():
    assert nedc("conventional-si").co2_wtw_g_per_km == pytest.approx(174.9, rel=0.05)


@pytest.mark.parametrize("vehicle", ["conventional-ci", "conventional-si"])
def test_cold_start_costs_8_to_10_percent(vehicle):
    penalty = nedc(vehicle).fuel_kg / nedc(vehicle, hot=True).fuel_kg - 1
    assert 0.08 <= penalty <= 0.10


def test_stop_start_saves_fuel():
    for engine in ("ci", "si"):
        assert nedc(f"conventional-{engine}-ss").fuel_kg < 0.97 * nedc(f"conventional-{engine}").fuel_kg

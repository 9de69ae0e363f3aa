"""On-road recalibration from Python (SPEC §6.5): golden-section search and the achieved cycle."""
import math

import numpy as np
import pytest

import hevcpp


def test_golden_section_finds_a_known_minimum():
    r = hevcpp.golden_section(lambda x: (x - 1.234) ** 2, 0.0, 5.0)
    assert isinstance(r, hevcpp.GoldenResult)
    assert r.converged
    assert abs(r.x - 1.234) <= 1e-4
    assert r.evaluations == r.iterations + 4
    assert hevcpp.golden_section(math.cos, 2.0, 4.0, tolerance=1e-6).x == pytest.approx(math.pi, abs=1e-6)
    capped = hevcpp.golden_section(math.cos, 2.0, 4.0, max_iterations=3)
    assert (capped.iterations, capped.converged) == (3, False)


def test_an_exception_inside_the_callable_propagates_unchanged():
    class Boom(ValueError):
        pass

    def f(x):
        raise Boom(f"no cost at {x}")

    with pytest.raises(Boom, match="no cost at"):
        hevcpp.golden_section(f, 0.0, 1.0)
    with pytest.raises(TypeError):
        hevcpp.golden_section(lambda x: "cheap", 0.0, 1.0)


def test_bad_bounds_and_settings_raise_input_error():
    with pytest.raises(hevcpp.InputError, match="golden_section: lower: must be <= upper"):
        hevcpp.golden_section(abs, 1.0, 0.0)
    with pytest.raises(ValueError, match="upper: must be finite"):
        hevcpp.golden_section(abs, 0.0, math.inf)
    with pytest.raises(hevcpp.InputError, match="tolerance: must be > 0"):
        hevcpp.golden_section(abs, 0.0, 1.0, tolerance=0.0)


@pytest.fixture(scope="module")
def nedc():
    return hevcpp.load_cycle("nedc")


def test_achieved_cycle_is_reproducible_and_close_to_its_reference(nedc):
    a = hevcpp.achieved_cycle(nedc, seed=3)
    assert a.name == "nedc-achieved-3"
    np.testing.assert_array_equal(a.speed_m_s, hevcpp.achieved_cycle(nedc, seed=3).speed_m_s)
    b = hevcpp.achieved_cycle(nedc, seed=4)
    assert a.samples != b.samples or not np.array_equal(a.speed_m_s, b.speed_m_s)
    assert a.distance_m == pytest.approx(nedc.distance_m, rel=0.15)
    assert a.speed_m_s[0] == 0 and a.speed_m_s[-1] == 0
    assert np.abs(np.diff(a.speed_m_s)).max() / a.dt <= 10.0
    calm = hevcpp.achieved_cycle(nedc, time_warp=0.0, speed_noise_kmh=0.0)
    np.testing.assert_array_equal(calm.speed_m_s, nedc.speed_m_s)
    with pytest.raises(hevcpp.InputError, match="time_warp: must be within"):
        hevcpp.achieved_cycle(nedc, time_warp=0.5)

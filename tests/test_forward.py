"""The reference forward mode agrees with the fast kernel (SPEC §4)."""
import numpy as np
import pytest

import hevcpp


@pytest.mark.parametrize("vehicle", ["conventional-ci", "conventional-si"])
def test_forward_follows_the_trace_and_matches_the_kernel(vehicle):
    forward = hevcpp.simulate_forward(vehicle, "nedc")
    kernel = hevcpp.simulate(vehicle, "nedc", history=False)
    assert forward.max_speed_error_m_s * 3.6 < 2.0
    assert forward.totals.fuel_kg == pytest.approx(kernel.totals.fuel_kg, rel=0.01)
    h = forward.history
    assert np.max(np.abs(h.speed_m_s - h.target_speed_m_s)) == pytest.approx(forward.max_speed_error_m_s)

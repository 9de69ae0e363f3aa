"""The cold DP from Python: its path is the kernel's, it beats the quasi-static optimum run cold,
and bad settings are an InputError."""
import pytest

import hevcpp
from hevcpp import _core


def _ece(vehicle, **kw):
    nedc = hevcpp.load_cycle("nedc")
    cycle = _core.Cycle.from_speeds("ece", nedc.dt, list(nedc.speed_m_s)[:196])
    make = hevcpp.parallel_problem if vehicle.startswith("parallel") else hevcpp.series_problem
    return make(vehicle, cycle, **kw)


def test_cold_dp_path_is_the_kernels_and_beats_the_quasi_static_path():
    p = _ece("parallel-ci")
    s = hevcpp.DpColdSettings()
    s.soc_points, s.temperature_points, s.control_points = 201, 9, 11
    r = hevcpp.solve_dp_cold(p, s)
    assert len(r.genes) == p.dimension and len(r.engine_temperature) == p.steps + 1
    assert r.kernel_objective == pytest.approx(p.evaluate(r.genes).objective, rel=1e-12)
    assert r.path_objective == pytest.approx(r.kernel_objective, rel=1e-9)
    d = hevcpp.DpSettings()
    d.soc_points, d.control_points = 201, 11
    qs = hevcpp.solve_dp(_ece("parallel-ci", quasi_static=True), d)
    assert r.kernel_objective <= p.evaluate(qs.genes).objective


def test_cold_dp_refuses_the_quasi_static_model_and_bad_grids():
    with pytest.raises(hevcpp.InputError, match="quasi_static"):
        hevcpp.solve_dp_cold(_ece("parallel-ci", quasi_static=True))
    s = hevcpp.DpColdSettings()
    s.temperature_points = 1
    with pytest.raises(hevcpp.InputError, match="temperature_points"):
        hevcpp.solve_dp_cold(_ece("parallel-ci"), s)


def test_cold_dp_drives_a_plug_in_electrically_where_the_rule_does():
    # The top control candidate is the bound itself: where that bound is the demand, a cold
    # gearbox that asks a little more still reads it as electric-only, as the kernel does.
    p = _ece("parallel-ci-plugin")
    s = hevcpp.DpColdSettings()
    s.soc_points, s.temperature_points, s.control_points = 61, 5, 11
    r = hevcpp.solve_dp_cold(p, s)
    rule = p.evaluate_rule()
    assert rule.fuel_kg == 0.0  # a charged plug-in drives ECE-15 on the battery
    assert r.kernel_objective <= rule.objective + 1e-9

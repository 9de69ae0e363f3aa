"""The reference forward mode agrees with the fast kernel (SPEC §4), for every architecture, from
Python and from `hevsim run --forward`."""
import json
import shutil
import subprocess

import numpy as np
import pytest

import hevcpp

# The tolerances of cpp/tests/test_forward.cpp and test_forward_hybrid.cpp: fuel within 1 %, NOx
# within 2 %, final SOC within 0.005, the driver within 2 km/h of the trace.
FUEL_REL, NOX_REL, SOC_ABS, SPEED_KMH = 0.01, 0.02, 0.005, 2.0


@pytest.mark.parametrize("vehicle", ["conventional-ci", "conventional-si"])
def test_forward_follows_the_trace_and_matches_the_kernel(vehicle):
    forward = hevcpp.simulate_forward(vehicle, "nedc")
    kernel = hevcpp.simulate(vehicle, "nedc", history=False)
    assert forward.max_speed_error_m_s * 3.6 < SPEED_KMH
    assert forward.totals.fuel_kg == pytest.approx(kernel.totals.fuel_kg, rel=FUEL_REL)
    h = forward.history
    assert np.max(np.abs(h.speed_m_s - h.target_speed_m_s)) == pytest.approx(forward.max_speed_error_m_s)


@pytest.fixture(scope="module", params=["parallel-ci", "series-si", "conventional-si"])
def nedc_run(request):
    return request.param, hevcpp.simulate_forward(request.param, "nedc")


def test_forward_and_kernel_agree_on_nedc(nedc_run):
    vehicle, run = nedc_run
    f, k = run.totals, run.kernel.totals
    assert k.fuel_kg > 0
    assert f.fuel_kg == pytest.approx(k.fuel_kg, rel=FUEL_REL)
    if k.nox_kg > 0:
        assert f.nox_kg == pytest.approx(k.nox_kg, rel=NOX_REL)
    assert run.max_speed_error_m_s * 3.6 <= SPEED_KMH
    c = run.comparison()
    assert abs(c["fuel_rel"]) <= FUEL_REL
    if vehicle == "conventional-si":
        assert run.architecture == hevcpp.Architecture.conventional
        assert run.controls is None and run.detail is None and np.isnan(c["final_soc_diff"])
    else:
        assert abs(f.final_soc - k.final_soc) <= SOC_ABS
        assert abs(c["final_soc_diff"]) <= SOC_ABS
        # The default controls are those the hybrid's rule applies, and the kernel ran exactly them.
        problem = (hevcpp.parallel_problem if vehicle.startswith("parallel") else hevcpp.series_problem)(vehicle, "nedc")
        assert np.array_equal(run.controls, problem.rule_genes())
        assert run.kernel.totals.fuel_kg == pytest.approx(problem.evaluate_rule().fuel_kg, rel=1e-12)


def test_forward_energy_and_distance_are_sane(nedc_run):
    vehicle, run = nedc_run
    cycle = hevcpp.load_cycle("nedc")
    t = run.totals
    assert t.distance_m == pytest.approx(cycle.distance_m, rel=1e-3)
    assert t.duration_s == pytest.approx(cycle.duration_s)
    assert run.fuel_chemical_j > run.engine_work_j > 0   # an engine converts less than it burns
    assert run.brake_energy_j >= 0 and run.gearbox_loss_j >= 0
    h = run.history
    assert len(h.time_s) == cycle.samples
    assert np.all(np.diff(h.fuel_kg) >= 0) and h.fuel_kg[-1] == pytest.approx(t.fuel_kg)
    assert np.all((h.accelerator >= 0) & (h.accelerator <= 1) & (h.brake >= 0) & (h.brake <= 1))
    if run.detail is not None:
        d = run.detail
        assert d.history.soc[0] == pytest.approx(run.kernel.totals.final_soc, abs=0.05)
        assert d.history.soc[-1] == t.final_soc
        assert d.battery_loss_j > 0   # the pack's resistance always heats
        assert np.all(np.isfinite(d.history.battery_current_a))


def test_explicit_controls_and_strategies_run_what_the_kernel_runs():
    problem = hevcpp.parallel_problem("parallel-ci", "nedc")
    assist = np.full(problem.dimension, 1000.0)   # the machine assists with 1 kW wherever the engine runs
    run = hevcpp.simulate_forward(problem, controls=assist)
    kernel = problem.evaluate(assist)
    assert np.array_equal(run.controls, assist)
    assert run.kernel.totals.fuel_kg == pytest.approx(kernel.fuel_kg, rel=1e-12)
    assert run.totals.fuel_kg == pytest.approx(kernel.fuel_kg, rel=FUEL_REL)
    ecms = hevcpp.simulate_forward("parallel-ci", "nedc", strategy="ecms")
    assert np.array_equal(ecms.controls, hevcpp.strategy_genes(problem, "ecms"))
    assert ecms.totals.fuel_kg == pytest.approx(ecms.kernel.totals.fuel_kg, rel=FUEL_REL)


def test_a_loaded_car_runs_as_its_preset():
    car = hevcpp.load_vehicle("series-si")
    by_name = hevcpp.simulate_forward("series-si", "nedc", hot_start=True)
    by_car = hevcpp.simulate_forward(car, hevcpp.load_cycle("nedc"), hot_start=True)
    assert by_car.totals.fuel_kg == by_name.totals.fuel_kg
    assert by_car.vehicle == car.name


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"controls": np.zeros(3)}, "controls"),                         # the wrong length
        ({"controls": "fast"}, "controls"),                              # not numbers
        ({"controls": np.zeros((2, 2))}, "controls"),                    # not a vector
        ({"controls": np.zeros(1181), "strategy": "ecms"}, "not both"),
        ({"strategy": "no-such-strategy"}, "strategy"),
    ],
)
def test_bad_controls_are_input_errors(kwargs, message):
    with pytest.raises(hevcpp.InputError, match=message):
        hevcpp.simulate_forward("parallel-ci", "nedc", **kwargs)


def test_non_finite_controls_are_input_errors():
    problem = hevcpp.series_problem("series-ci", "nedc")
    for bad in (np.nan, np.inf):
        u = problem.rule_genes()
        u[7] = bad
        with pytest.raises(hevcpp.InputError, match="controls"):
            hevcpp.simulate_forward(problem, controls=u)


def test_a_conventional_car_takes_no_controls():
    with pytest.raises(hevcpp.InputError, match="conventional"):
        hevcpp.simulate_forward("conventional-ci", "nedc", controls=np.zeros(4))
    with pytest.raises(hevcpp.InputError, match="cycle"):
        hevcpp.simulate_forward("conventional-ci")


HEVSIM = shutil.which("hevsim")


@pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
def test_hevsim_run_forward_json_matches_python():
    out = subprocess.run([HEVSIM, "run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--forward", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    plain = json.loads(subprocess.run([HEVSIM, "run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--json"],
                                      capture_output=True, text=True, timeout=120).stdout)
    # The keys of `hevsim run --json`, but the energy audit (the forward mode has none of its own).
    assert set(plain) - {"energy_audit"} <= set(j)
    assert j["mode"] == "forward" and j["controls"] == "rule"
    run = hevcpp.simulate_forward("parallel-ci", "nedc")
    assert j["fuel_g"] == pytest.approx(run.totals.fuel_g, rel=1e-9)
    assert j["kernel"]["fuel_g"] == pytest.approx(plain["fuel_g"], rel=1e-12)
    assert abs(j["fuel_vs_kernel_pct"]) <= 100 * FUEL_REL
    assert j["final_soc"] == pytest.approx(j["kernel"]["final_soc"], abs=SOC_ABS)
    assert 0 <= j["tracking"]["max_speed_error_kmh"] <= SPEED_KMH
    assert j["kernel"]["energy_audit"]["closure_rel"] < 1e-9


@pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
@pytest.mark.parametrize("vehicle", ["conventional-si", "series-si"])
def test_hevsim_run_forward_text_for_every_architecture(vehicle, tmp_path):
    history = tmp_path / "forward.csv"
    out = subprocess.run([HEVSIM, "run", "--vehicle", vehicle, "--cycle", "nedc", "--forward", "--history",
                          str(history)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "forward" in out.stdout and "kernel" in out.stdout
    lines = history.read_text().splitlines()
    assert lines[0].startswith("time_s,target_speed_kmh,speed_kmh,")
    assert len(lines) == 1 + hevcpp.load_cycle("nedc").samples


@pytest.mark.skipif(HEVSIM is None, reason="hevsim is not on PATH (pip install . puts it there)")
def test_hevsim_run_forward_with_a_strategy_and_its_errors():
    out = subprocess.run([HEVSIM, "run", "--vehicle", "parallel-ci", "--cycle", "nedc", "--forward", "--strategy",
                          "ecms", "--json"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    j = json.loads(out.stdout)
    assert j["controls"] == "ecms"
    assert abs(j["fuel_vs_kernel_pct"]) <= 100 * FUEL_REL
    bad = subprocess.run([HEVSIM, "run", "--vehicle", "conventional-ci", "--cycle", "nedc", "--forward", "--strategy",
                          "ecms"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1
    assert "architecture: --strategy needs a hybrid" in bad.stderr

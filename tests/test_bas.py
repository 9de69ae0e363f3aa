"""The BAS mild hybrid from Python: presets, the problem class through the single switch, the noise
history and objective term, the forward mode against the kernel, DP, the strategies, the CLI, and
bad input as FILE: FIELD: RULE errors."""
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import hevcpp

PRESET = Path(hevcpp.vehicle_path("bas-ci"))


def test_presets_simulate_and_sustain_their_charge():
    for name in ("bas-ci", "bas-ci-downsized"):
        run = hevcpp.simulate(name, "nedc")
        assert run.architecture == hevcpp.Architecture.bas
        assert isinstance(run.car, hevcpp.BasCar)
        assert run.totals.final_soc == pytest.approx(0.6, abs=0.005)
        assert run.audit.closure_rel < 1e-9
    # The machine turns with the engine: every moving step has the engine turning.
    h = hevcpp.simulate("bas-ci", "nedc").history
    assert np.all((h.engine_speed_rad_s > 0) == (h.speed_m_s > 0))


def test_cheaper_than_the_conventional_car_and_its_stop_start_variant():
    bas = hevcpp.simulate("bas-ci", "nedc", history=False).totals.fuel_kg
    assert bas < hevcpp.simulate("conventional-ci", "nedc", history=False).totals.fuel_kg
    assert bas < hevcpp.simulate("conventional-ci-ss", "nedc", history=False).totals.fuel_kg
    downsized = hevcpp.simulate("conventional-ci-downsized-ss", "nedc", history=False)
    assert downsized.car.name == "conventional-ci-downsized-ss"


def test_hybrid_problem_is_a_bas_problem_and_its_noise_term_prices_the_dose():
    p = hevcpp.hybrid_problem("bas-ci", "nedc", hot_start=True)
    assert isinstance(p, hevcpp.BasProblem)
    genes = p.rule_genes()
    result, h, ev = p.simulate(genes)
    firing = h.fuel_rate_kg_s > 0
    assert np.all(h.combustion_noise_delta_db[~firing] == 0)
    assert h.combustion_noise_delta_db[firing].max() > 3.0
    dose = np.sum(10 ** (0.1 * h.combustion_noise_delta_db[firing]))
    objective = hevcpp.Objective()
    objective.noise_weight = 0.01
    noisy = hevcpp.hybrid_problem("bas-ci", "nedc", hot_start=True, objective=objective)
    assert noisy.evaluate(genes).objective - p.evaluate(genes).objective == pytest.approx(0.01 * dose, rel=1e-9)


def test_forward_mode_agrees_with_the_kernel_within_half_a_percent_of_fuel():
    for hot in (False, True):
        c = hevcpp.simulate_forward("bas-ci", "nedc", hot_start=hot).comparison()
        assert abs(c["fuel_rel"]) < 0.005
        assert abs(c["final_soc_diff"]) < 0.005
        assert c["max_speed_error_kmh"] < 0.5


def short_cycle():
    nedc = hevcpp.load_cycle("nedc")
    return hevcpp.Cycle.from_speeds("ece", nedc.dt, list(np.asarray(nedc.speed_m_s)[:196]))


def test_dp_beats_the_rule_in_its_own_model_and_the_cold_dp_runs():
    p = hevcpp.hybrid_problem("bas-ci", short_cycle(), quasi_static=True)
    settings = hevcpp.DpSettings()
    settings.soc_points = 301  # a step of 0.002 in SOC: the terminal constraint's rounding stays small
    settings.control_points = 21
    dp = hevcpp.solve_dp(p, settings)
    best, rule = p.evaluate(dp.genes), p.evaluate(p.rule_genes())
    # The optimum burns less than the rule and ends at the target within the SOC grid's step.
    assert best.fuel_kg < rule.fuel_kg
    assert best.final_soc == pytest.approx(p.soc_target, abs=0.002)
    cold = hevcpp.hybrid_problem("bas-ci", short_cycle())
    cs = hevcpp.DpColdSettings()
    cs.soc_points = 21
    cs.temperature_points = 5
    cs.control_points = 5
    r = hevcpp.solve_dp_cold(cold, cs)
    assert np.isfinite(r.kernel_objective)


@pytest.mark.parametrize("strategy", hevcpp.STRATEGIES)
def test_strategies_run_on_the_bas(strategy):
    p = hevcpp.hybrid_problem("bas-ci", "nedc", hot_start=True)
    result, history, ev = hevcpp.run_strategy(p, strategy)
    assert ev.not_supplied_share == 0
    assert 0.2 < ev.final_soc < 0.8
    assert result.audit.closure_rel < 1e-9


def hevsim(*args):
    exe = Path(hevcpp.__file__).parent / "bin" / "hevsim"
    return subprocess.run([str(exe), *args], capture_output=True, text=True, check=True).stdout


def test_cli_runs_the_bas_kernel_and_forward():
    out = json.loads(hevsim("run", "--vehicle", "bas-ci", "--cycle", "nedc", "--json"))
    assert out["architecture"] == "bas"
    assert "bas-ci" in hevsim("list")
    assert "forward" in hevsim("run", "--vehicle", "bas-ci", "--cycle", "nedc", "--forward")


def mutated(tmp_path, name, edit, engine_edit=None):
    d = json.loads(PRESET.read_text())
    for key in ("engine", "gearbox", "wheel", "machine"):
        d[key] = str((PRESET.parent / d[key]).resolve())
    d["battery"]["cell"] = str((PRESET.parent / d["battery"]["cell"]).resolve())
    if engine_edit:
        e = json.loads(Path(d["engine"]).read_text())
        engine_edit(e)
        engine = tmp_path / f"engine_{name}"
        engine.write_text(json.dumps(e))
        d["engine"] = str(engine)
    edit(d)
    path = tmp_path / name
    path.write_text(json.dumps(d))
    return path


@pytest.mark.parametrize("name,edit,field,rule", [
    ("ratio.json", lambda d: d["belt"].update(ratio=0), "belt.ratio", "must be > 0"),
    ("eff.json", lambda d: d["belt"].update(efficiency=1.2), "belt.efficiency", "must be <= 1"),
    ("gears.json", lambda d: d["regenerative_braking"]["release_limit"]["torque_nm"].pop(),
     "regenerative_braking.release_limit.torque_nm", "one row per gear"),
])
def test_bad_bas_files_name_the_file_field_and_rule(tmp_path, name, edit, field, rule):
    path = mutated(tmp_path, name, edit)
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.load_vehicle(str(path))
    assert isinstance(e.value, ValueError)
    assert str(e.value).startswith(f"{path}: {field}: ")
    assert rule in str(e.value)


def test_a_noise_map_of_the_wrong_shape_names_the_engine_file(tmp_path):
    path = mutated(tmp_path, "noise.json", lambda d: None, lambda e: e["combustion_noise_db"].pop())
    with pytest.raises(hevcpp.InputError, match=r"engine_noise\.json: combustion_noise_db: must have"):
        hevcpp.load_vehicle(str(path))


def test_tlm_rec_is_steered_onto_its_soc_target_on_the_nedc():
    # The BAS's engine turns anyway and its recoverable loss is nearly flat in its load, so TLM-REC
    # steers its SOC only through the SOC cost; the last braking from 120 km/h returns about 0.1 of
    # the small pack's SOC, more than the band's edges may move: the knots are shot together.
    problem = hevcpp.hybrid_problem("bas-ci", "nedc")
    params = hevcpp.StrategyParams.defaults(hevcpp.StrategyKind.tlm_rec, problem)
    calibration = hevcpp.Calibration(problem, params)
    assert abs(hevcpp._core.evaluate_strategy(problem, params).final_soc - 0.6) > 0.1  # the defaults end far above
    shot = hevcpp._core.steer_soc(problem, params, calibration)
    assert shot.converged and abs(shot.evaluation.final_soc - 0.6) <= 1e-3
    bounds = dict(zip(calibration.names, zip(*calibration.bounds())))
    assert shot.params["soc_high"] < bounds["soc_high"][0]  # below what its own shot may reach
    knots = [shot.params[k] for k in ("soc_bottom", "soc_low", "soc_high", "soc_top")]
    assert knots == sorted(knots) and knots[3] - knots[0] == pytest.approx(params["soc_top"] - params["soc_bottom"])

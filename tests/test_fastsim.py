"""FASTSim import (hevcpp.io.from_fastsim, `hevsim import fastsim`): FASTSim 3.1.0's own vehicle files
against FASTSim's own fuel figures (tests/data/fastsim/reference.json, benchmarks/fastsim_reference.py).

The fixture-based tests always run; the ones that run FASTSim itself skip without the package
(`pip install hevcpp[fastsim]`)."""
import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import hevcpp
import hevcpp.io

DATA = pathlib.Path(__file__).parent / "data" / "fastsim"
REFERENCE = json.loads((DATA / "reference.json").read_text())
FUSION = DATA / "2012_Ford_Fusion.yaml"
PRIUS = DATA / "2016_TOYOTA_Prius_Two.yaml"
SONATA = DATA / "2021_Hyundai_Sonata_Hybrid_Blue_thrml.yaml"


def fuel_j(run, car) -> float:
    return run.totals.fuel_kg * car.engine.lhv_j_per_kg if hasattr(car, "engine") else run.totals.fuel_kg * 43.2e6


@pytest.fixture(scope="module")
def fusion(tmp_path_factory):
    return hevcpp.load_vehicle(str(hevcpp.io.from_fastsim(FUSION, tmp_path_factory.mktemp("fusion"))))


@pytest.mark.parametrize("cycle", ["udds", "hwfet"])
def test_fusion_fuel_within_one_percent_of_fastsim(fusion, cycle):
    run = hevcpp.simulate(fusion, cycle, hot_start=True)
    ref = REFERENCE["vehicles"][FUSION.name][cycle]
    assert REFERENCE["fastsim_version"] == "3.1.0" and ref["cycle_met"]
    assert run.totals.energy_not_supplied_pct == 0.0
    assert run.totals.fuel_kg * 43.2e6 == pytest.approx(ref["fuel_j"], rel=0.01)
    assert run.totals.distance_m == pytest.approx(ref["distance_m"], rel=1e-4)


def test_fusion_is_hot_and_cold_alike(fusion):
    # FASTSim's engine without a thermal model is always warm: the import adds no cold friction.
    hot = hevcpp.simulate(fusion, "udds", hot_start=True, history=False)
    cold = hevcpp.simulate(fusion, "udds", hot_start=False, history=False)
    assert cold.totals.fuel_kg == pytest.approx(hot.totals.fuel_kg, rel=1e-12)


def test_fusion_files_keep_fastsims_road_load_by_parameters():
    docs = hevcpp.io.fastsim_documents(FUSION)
    v, e, g = docs["vehicle.json"], docs["engine.json"], docs["gearbox.json"]
    assert v["gravity_m_per_s2"] == 9.8
    assert v["air_density_kg_per_m3"] == pytest.approx(REFERENCE["air_density_kg_per_m3"], rel=1e-12)
    assert v["cw_a_m2"] == pytest.approx(0.393 * 2.12)
    assert v["mass_kg"] == pytest.approx(1644.2724500334996)
    assert (v["auxiliary_power_w"], v["auxiliary_load"], v["alternator_efficiency"]) == (700.0, "electrical", 1.0)
    assert v["fuel_cutoff"] is False and "launch" not in v and "shift_schedule" not in v
    assert e["form"] == "efficiency_curve" and e["rated_power_kw"] == 130.5 and e["efficiency"][7] == 0.36
    assert g["form"] == "gearless" and g["efficiency"] == 0.875


def test_prius_loads_as_parallel_p2_and_runs(tmp_path):
    car = hevcpp.load_vehicle(str(hevcpp.io.from_fastsim(PRIUS, tmp_path)))
    assert isinstance(car, hevcpp.ParallelCar)
    for cycle in ("udds", "hwfet"):
        run = hevcpp.simulate(car, cycle, hot_start=True, history=False)
        ref = REFERENCE["vehicles"][PRIUS.name][cycle]
        assert run.totals.energy_not_supplied_pct == pytest.approx(0.0, abs=1e-6)
        assert 0.25 <= run.totals.final_soc <= 0.95
        # No floor: hevcpp's rule is not FASTSim's controller; the figure is reported beside FASTSim's.
        assert 0.5 < run.totals.fuel_kg * 43.2e6 / ref["fuel_j"] < 1.5


def test_features_without_counterpart_are_named_all_at_once():
    with pytest.raises(hevcpp.InputError) as e:
        hevcpp.io.fastsim_documents(SONATA)
    msg = str(e.value)
    assert msg.startswith(f"{SONATA}: ")
    for feature in ("cabin", "hvac", "pt_type.HEV.fc.thrml", "pt_type.HEV.res.thrml", "pt_type.HEV.res.eff_interp"):
        assert feature in msg


@pytest.mark.parametrize("edit, field", [
    (lambda d: d["pt_type"]["Conv"]["dfco_cntrl"].update(dfco_enabled=True), "dfco_cntrl.dfco_enabled"),
    (lambda d: d["pt_type"]["Conv"].update(pt_cntrl="StartStop"), "pt_cntrl"),
    (lambda d: d["pt_type"]["Conv"]["transmission"].update(eff_interp={"Interp1D": {}}), "transmission.eff_interp"),
    (lambda d: d["chassis"].update(wheel_radius_meters=None), "chassis.wheel_radius_meters"),
    (lambda d: d["pt_type"]["Conv"]["fc"]["eff_interp_from_pwr_out"]["data"]["grid"][0].__setitem__(-1, 0.9),
     "eff_interp_from_pwr_out.data.grid"),
])
def test_bad_fastsim_fields_are_named(tmp_path, edit, field):
    import yaml

    doc = yaml.safe_load(FUSION.read_text())
    edit(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(hevcpp.InputError, match=field.replace(".", r"\.")):
        hevcpp.io.fastsim_documents(path)


def test_not_a_fastsim_file(tmp_path):
    path = tmp_path / "x.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(hevcpp.InputError, match="x.yaml: file: is not YAML"):
        hevcpp.io.fastsim_documents(path)
    path.write_text("a: 1\n")
    with pytest.raises(hevcpp.InputError, match="pt_type"):
        hevcpp.io.fastsim_documents(path)


def test_cli_import_writes_the_files(tmp_path):
    out = tmp_path / "fusion"
    code = "import sys; from hevcpp._cli import main; sys.argv = ['hevsim', *sys.argv[1:]]; main()"
    r = subprocess.run([sys.executable, "-c", code, "import", "fastsim", str(FUSION), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["engine.json", "gearbox.json", "vehicle.json", "wheel.json"]
    assert r.stdout.strip() == str(out / "vehicle.json")
    bad = subprocess.run([sys.executable, "-c", code, "import", "fastsim", str(SONATA), "--out", str(tmp_path / "s")],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and "hvac" in bad.stderr


def test_reference_figures_are_fastsims_own():
    fastsim = pytest.importorskip("fastsim")
    assert fastsim.__version__ == REFERENCE["fastsim_version"]
    veh = fastsim.Vehicle.from_file(str(FUSION))
    sd = fastsim.SimDrive(veh, fastsim.Cycle.from_resource("udds.csv"))
    sd.walk()
    fuel = sd.to_dict()["veh"]["pt_type"]["Conv"]["fc"]["state"]["energy_fuel_joules"]
    assert fuel == pytest.approx(REFERENCE["vehicles"][FUSION.name]["udds"]["fuel_j"], rel=1e-9)


def curve_fuel_kg_s(curve: dict, p_w):
    """The file's curve by hand: fuel power max(P/η(P/P_rated), P_idle), η linear between its points."""
    rated = curve["rated_power_kw"] * 1e3
    eta = np.interp(np.asarray(p_w) / rated, curve["power_fraction"], curve["efficiency"])
    return np.maximum(p_w / eta, curve.get("idle_fuel_power_kw", 0.0) * 1e3) / (curve["fuel_lhv_mj_per_kg"] * 1e6)


@pytest.mark.parametrize("speeds_rpm", [None, [1000.0, 2000.0, 3000.0]], ids=["fusion", "wide-speed-range"])
def test_curve_map_holds_the_documented_bound_at_random_points(tmp_path, speeds_rpm):
    # docs/file-formats.md: along every row of the generated map within 1 % of the curve from 0.5 % of
    # rated power up; between rows (speeds at most 3 % apart) the bilinear map adds up to 0.3 % at the
    # curve's kinks.
    curve = hevcpp.io.fastsim_documents(FUSION)["engine.json"]
    if speeds_rpm:
        n = len(speeds_rpm)
        curve = curve | {"speed_rpm": speeds_rpm, "motoring_torque_nm": [-12.0] * n,
                         "warmup": curve["warmup"] | {"cold_friction_torque_nm": [0.0] * n}}
    path = tmp_path / "engine.json"
    path.write_text(json.dumps(curve))
    engine = hevcpp.Engine.load(str(path))
    assert engine.torque_axis.size < 4096  # sized by the curve, not the largest allowed
    warm = curve["warmup"]["warm_temperature_k"]
    rated = curve["rated_power_kw"] * 1e3
    rng = np.random.default_rng(14)
    for on_rows, bound in ((True, 0.01), (False, 0.013)):
        worst = 0.0
        for _ in range(4000):
            w = rng.choice(engine.speed_axis) if on_rows else rng.uniform(engine.speed_axis[0], engine.speed_axis[-1])
            p = np.exp(rng.uniform(np.log(0.005 * rated), np.log(engine.max_torque(w) * w)))
            worst = max(worst, abs(engine.fuel_rate(w, p / w, warm) / curve_fuel_kg_s(curve, p) - 1))
        assert worst <= bound, (on_rows, worst)
    # The node values are the curve's exactly.
    node = (len(engine.speed_axis) // 2, int(np.searchsorted(engine.torque_axis, 50.0)))
    w, t = engine.speed_axis[node[0]], engine.torque_axis[node[1]]
    assert engine.fuel_map_kg_s[node] == pytest.approx(curve_fuel_kg_s(curve, w * t), rel=1e-12)

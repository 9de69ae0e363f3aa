"""The hybrids' default rules (docs/models.md): every charge-sustaining preset ends every shipped
cycle within ±0.005 of its start SOC, and a plug-in depletes its battery towards its SOC floor
before it sustains there."""
import subprocess

import pytest

import hevcpp

CYCLES = hevcpp.cycle_presets()
HYBRIDS = [v for v in hevcpp.vehicle_presets() if v.startswith(("parallel", "series", "bas"))]
SUSTAINING = [v for v in HYBRIDS if not v.endswith("-plugin")]
PLUG_INS = [v for v in HYBRIDS if v.endswith("-plugin")]
SOC_TOLERANCE = 0.005
# A plug-in sustains a little above its floor (the parallel rule 0.01, the series rule at the top
# of the lower derating band, 0.05), so that the battery keeps some power.
FLOOR_MARGIN = 0.06


@pytest.mark.parametrize("vehicle", SUSTAINING)
@pytest.mark.parametrize("cycle", CYCLES)
def test_charge_sustaining_rule_ends_at_its_start_soc(vehicle, cycle):
    run = hevcpp.simulate(vehicle, cycle, history=False)
    assert run.totals.final_soc == pytest.approx(run.car.soc_start, abs=SOC_TOLERANCE)


@pytest.mark.parametrize("vehicle", PLUG_INS)
def test_plug_in_rule_depletes_to_its_floor_on_wltc(vehicle):
    run = hevcpp.simulate(vehicle, "wltc-3b", history=False)
    floor = hevcpp.load_vehicle(vehicle)  # the window's floor is the default target
    problem_cls = hevcpp.ParallelProblem if vehicle.startswith("parallel") else hevcpp.SeriesProblem
    target = problem_cls(floor, hevcpp.load_cycle("wltc-3b")).soc_target
    assert target < run.totals.final_soc < target + FLOOR_MARGIN


@pytest.mark.parametrize("vehicle", [v for v in PLUG_INS if v.startswith("parallel")])
def test_parallel_plug_in_drives_electrically_first_on_nedc(vehicle):
    # NEDC needs less than the battery's window: the engine runs only where the 30 kW machine
    # cannot carry the demand, so the car burns a small share of the charge-sustaining car's fuel.
    plug_in = hevcpp.simulate(vehicle, "nedc", history=False).totals
    sustaining = hevcpp.simulate(vehicle.removesuffix("-plugin"), "nedc", history=False).totals
    assert plug_in.fuel_kg < 0.1 * sustaining.fuel_kg
    assert plug_in.final_soc < 0.45  # the old rule stopped depleting at 0.486


def test_table_marks_runs_that_miss_their_soc_target():
    hevsim = hevcpp.__file__.rsplit("/", 1)[0] + "/bin/hevsim"
    out = subprocess.run([hevsim, "table", "--cycle", "nedc"], capture_output=True, text=True, check=True).stdout
    rows = {line.split()[0]: line for line in out.splitlines() if line.split() and line.split()[0] in HYBRIDS}
    for v in SUSTAINING:
        assert "+" not in rows[v].split()[7], rows[v]  # SOC end column, charge-balanced
    # NEDC does not use up a plug-in's battery: the table says so.
    assert all("~" in rows[v] for v in PLUG_INS)
    assert "~: a plug-in ending" in out

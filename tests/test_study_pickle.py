"""Cars, cycles, options and problems pickle: a round trip, in this process or through a spawned
worker, gives bit-identical evaluations; no member of a car is left out of its state; a bad
state is an InputError naming the field."""
import multiprocessing as mp
import pickle
import struct
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import hevcpp
from hevcpp import _core

def _bits(value):
    """A result as the bytes of its doubles: NaN equals NaN, and -0.0 differs from 0.0."""
    if hasattr(value, "to_dict"):
        value = value.to_dict()
    if isinstance(value, dict):
        return {k: _bits(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return tuple(_bits(v) for v in value)
    return struct.pack("<d", value)


def _presets():
    """Every shipped vehicle."""
    return hevcpp.vehicle_presets()


def test_every_member_of_every_car_and_component_is_in_its_pickled_state():
    coverage = _core._pickle_coverage()
    assert {"Engine", "Gearbox", "Machine", "Cell", "ConventionalCar", "ParallelCar", "SeriesCar", "BasCar", "Cycle",
            "HybridOptions", "OopOptions"} <= set(coverage)
    missing = {name: counts for name, counts in coverage.items() if counts[0] != counts[1]}
    assert not missing, ("members without a place in the pickled state (struct members, state fields): "
                         f"{missing}; add them to cpp/src/bindings_pickle.hpp")


def _evaluate(problem, controls=None):
    """What a problem gives, as bits: a conventional problem's totals and audit, a hybrid's
    evaluation of its rule's controls and of ``controls``."""
    if isinstance(problem, _core.ConventionalProblem):
        r = problem.evaluate()
        return _bits(r.totals), _bits(r.audit)
    out = [_bits(problem.evaluate(problem.rule_genes()))]
    if controls is not None:
        out.append(_bits(problem.evaluate(controls)))
        out.append(problem.evaluate_batch(np.atleast_2d(controls), 1).tobytes())
    return tuple(out)


def _problem(name, cycle="nedc", **kw):
    car = hevcpp.load_vehicle(name)
    if isinstance(car, _core.ConventionalCar):
        return _core.ConventionalProblem(car, hevcpp.load_cycle(cycle), _core.SimOptions(**kw))
    return hevcpp.hybrid_problem(car, cycle, **kw)


def _random_controls(problem, seed=0):
    lo, hi = problem.bounds()
    return np.random.default_rng(seed).uniform(lo, hi)


@pytest.mark.parametrize("name", _presets())
def test_a_car_and_its_problem_round_trip_to_bit_identical_results(name):
    car = hevcpp.load_vehicle(name)
    back = pickle.loads(pickle.dumps(car))
    assert type(back) is type(car) and back.name == car.name
    assert back.engine.fuel_map_kg_s.tobytes() == car.engine.fuel_map_kg_s.tobytes()
    problem = _problem(name, "artemis-urban")
    controls = None if isinstance(problem, _core.ConventionalProblem) else _random_controls(problem)
    again = pickle.loads(pickle.dumps(problem))
    assert type(again) is type(problem)
    assert _evaluate(again, controls) == _evaluate(problem, controls)


def _evaluate_in_worker(problem, controls):
    return _evaluate(problem, controls)


def test_problems_sent_to_spawned_workers_evaluate_there_bit_for_bit_as_here():
    objective = _core.Objective()
    objective.fuel_weight, objective.nox_weight = 0.0, 1.0
    achieved = hevcpp.achieved_cycle(hevcpp.load_cycle("nedc"), seed=3)  # a cycle that exists in memory only
    problems = [
        _problem("conventional-ci-ss", "wltc-3b", hot_start=True),
        _problem("parallel-ci", "nedc"),
        hevcpp.hybrid_problem("parallel-si-plugin", achieved, hold_steps=4, soc_start=0.7),
        hevcpp.hybrid_problem("series-ci", "artemis-urban", objective=objective),
        hevcpp.hybrid_problem("series-si", "udds", quasi_static=True, hold_steps=3),
        hevcpp.hybrid_problem("bas-ci", "artemis-urban", hot_start=True),
    ]
    controls = [None if isinstance(p, _core.ConventionalProblem) else _random_controls(p, i)
                for i, p in enumerate(problems)]
    here = [_evaluate(p, c) for p, c in zip(problems, controls)]
    with ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("spawn")) as pool:
        there = list(pool.map(_evaluate_in_worker, problems, controls))
    assert there == here
    assert here[3] != _evaluate(hevcpp.hybrid_problem("series-ci", "artemis-urban"), controls[3]), \
        "the NOx objective (and its OOP cube) travelled with the problem"


def test_a_series_problem_keeps_its_own_oop_cube():
    car = hevcpp.load_vehicle("series-ci")
    options = _core.oop_variant(_core.OopVariant.engine_hot_stationary, car.oop_options(_core.OopTarget.fuel))
    cube = _core.OopCube.generate(car.engine, car.generator, options)
    problem = _core.SeriesProblem(car, hevcpp.load_cycle("nedc"), _core.HybridOptions(), cube)
    default = _core.SeriesProblem(car, hevcpp.load_cycle("nedc"))
    controls = _random_controls(problem)
    back = pickle.loads(pickle.dumps(problem))
    assert _evaluate(back, controls) == _evaluate(problem, controls)
    assert _evaluate(default, controls) != _evaluate(problem, controls), "the variant's cube is another cube"


def test_cycles_and_options_round_trip_field_by_field():
    cycle = hevcpp.load_cycle("artemis-urban")
    back = pickle.loads(pickle.dumps(cycle))
    assert (back.name, back.dt, back.samples) == (cycle.name, cycle.dt, cycle.samples)
    assert back.speed_m_s.tobytes() == cycle.speed_m_s.tobytes() and back.grade_rad.tobytes() == cycle.grade_rad.tobytes()
    options = _core.HybridOptions()
    options.soc_start, options.hold_steps, options.quasi_static = 0.55, 7, True
    options.sim.hot_start, options.sim.ambient_k = True, 268.15
    options.objective.nox_weight, options.objective.soc_target = 2.5, 0.58
    o = pickle.loads(pickle.dumps(options))
    assert (o.soc_start, o.hold_steps, o.quasi_static, o.sim.hot_start, o.sim.ambient_k) == (0.55, 7, True, True, 268.15)
    assert (o.objective.nox_weight, o.objective.soc_target, o.objective.fuel_weight) == (2.5, 0.58, 1.0)
    oop = _core.oop_variant(_core.OopVariant.system_stationary)
    assert pickle.loads(pickle.dumps(oop)).transient is False


def _restore(kind, state):
    value = kind.__new__(kind)
    value.__setstate__(state)
    return value


def test_a_bad_state_is_an_input_error_naming_the_field():
    car = hevcpp.load_vehicle("parallel-ci")
    state = car.__getstate__()
    assert state["state_version"] == 1 and "drivetrain" in state["ParallelCar"]

    def edited(edit):
        s = pickle.loads(pickle.dumps(state))  # a deep copy of the plain data
        edit(s["ParallelCar"])
        return s

    with pytest.raises(hevcpp.InputError, match=r"pickle: ParallelCar.state_version: must be 1 \(got 99"):
        _restore(_core.ParallelCar, dict(state, state_version=99))
    cases = [
        (lambda s: s["drivetrain"]["engine"].pop("idle_speed"),
         r"pickle: ParallelCar.drivetrain.engine.idle_speed: missing from the state"),
        (lambda s: s.update(soc_start="high"), r"pickle: ParallelCar.soc_start: must be a number \(got str\)"),
        (lambda s: s["machine"].update(efficiency=None), r"pickle: ParallelCar.machine.efficiency: must be a map"),
        (lambda s: s["drivetrain"]["engine"]["nox"].update(x=s["drivetrain"]["engine"]["nox"]["x"][:-1]),
         r"pickle: ParallelCar.drivetrain.engine.nox"),
        (lambda s: s["drivetrain"]["gearbox"]["efficiency_2"].pop(),
         r"pickle: ParallelCar.drivetrain.gearbox.efficiency_1: must hold one map per gear"),
        (lambda s: s["drivetrain"]["engine"]["fuel"].update(x=s["drivetrain"]["engine"]["fuel"]["x"][::-1]),
         r"ParallelCar.drivetrain.engine.fuel.x: axis\[1\]: must be strictly increasing"),
    ]
    for edit, message in cases:
        with pytest.raises(hevcpp.InputError, match=message):
            _restore(_core.ParallelCar, edited(edit))
    problem = hevcpp.parallel_problem(car, "nedc")
    with pytest.raises(hevcpp.InputError, match=r"pickle: ParallelProblem: must be a tuple of 3 parts \(got 2\)"):
        _restore(_core.ParallelProblem, problem.__getstate__()[:2])
    with pytest.raises(hevcpp.InputError, match=r"pickle: ParallelProblem.car: has the wrong type \(got SeriesCar\)"):
        _restore(_core.ParallelProblem, (hevcpp.load_vehicle("series-ci"), *problem.__getstate__()[1:]))


def test_an_imported_fastsim_car_keeps_its_efficiency_curve_gearless_gearbox_and_gravity(tmp_path):
    """The FASTSim forms (an engine given as efficiency over power, a gearless transmission, the
    file's own g) are fields like any other: they travel, and the car runs the same."""
    import pathlib

    import hevcpp.io

    fixtures = pathlib.Path(__file__).parent / "data" / "fastsim"
    for name in ("2012_Ford_Fusion.yaml", "2016_TOYOTA_Prius_Two.yaml"):
        car = hevcpp.load_vehicle(str(hevcpp.io.from_fastsim(fixtures / name, tmp_path / name)))
        state = car.__getstate__()
        fields = state[type(car).__name__]
        drivetrain = fields.get("drivetrain", fields)
        engine = drivetrain["engine"]
        assert engine["efficiency_curve"] is not None and engine["efficiency_curve"]["rated_power_w"] > 0
        assert drivetrain["body"]["gravity"] > 0
        back = pickle.loads(pickle.dumps(car))
        assert back.__getstate__()["state_version"] == 1
        problem = _problem_of(car, "udds")
        assert _evaluate(pickle.loads(pickle.dumps(problem))) == _evaluate(problem)


def _problem_of(car, cycle):
    if isinstance(car, _core.ConventionalCar):
        return _core.ConventionalProblem(car, hevcpp.load_cycle(cycle), _core.SimOptions(hot_start=True))
    return hevcpp.hybrid_problem(car, cycle, hot_start=True)

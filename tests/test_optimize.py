"""The benchmark optimizer from Python: improvement, determinism, checkpoint and resume."""
import numpy as np
import pytest

import hevcpp


@pytest.fixture(scope="module")
def problem():
    return hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)


def test_bo_never_loses_to_its_rule_seed_and_converges(problem):
    r = hevcpp.benchmark_optimize(problem, population=40, generations=30, progress=False)
    assert r.objective <= problem.evaluate(problem.rule_genes()).objective
    conv = r.convergence
    assert conv["generation"][-1] == r.ga.generations
    assert np.all(np.diff(conv["best_so_far"]) <= 0)
    assert r.evaluation.objective == pytest.approx(r.objective)
    assert r.result.audit.closure_rel < 1e-9


def test_same_seed_same_result(problem):
    a = hevcpp.benchmark_optimize(problem, population=20, generations=10, seed=5, progress=False)
    b = hevcpp.benchmark_optimize(problem, population=20, generations=10, seed=5, progress=False)
    np.testing.assert_array_equal(a.controls, b.controls)


def test_checkpoint_and_resume_reproduce_the_uninterrupted_run(problem, tmp_path):
    for defaults in (True, False):  # the default workflow, and the GA alone
        workflow = {} if defaults else {"seed_with_dp": False, "refine": False}
        full = hevcpp.benchmark_optimize(problem, population=20, generations=12, seed=3, progress=False, **workflow)
        path = tmp_path / f"bo-{defaults}.ckpt"
        s = hevcpp.benchmark_settings(problem.dimension)  # what benchmark_optimize uses by default
        s.population, s.generations, s.seed = 20, 12, 3
        # Run the same settings with checkpoints and resume from the file written at the end.
        first = hevcpp.benchmark_optimize(problem, settings=s, checkpoint=path, checkpoint_every=4, progress=False,
                                          **workflow)
        assert path.exists() and not path.with_name(path.name + ".tmp").exists()
        resumed = hevcpp.benchmark_optimize(problem, settings=s, checkpoint=path, resume=True, progress=False,
                                            **workflow)
        np.testing.assert_array_equal(first.controls, full.controls)
        np.testing.assert_array_equal(resumed.controls, full.controls)
        assert [x.refined for x in resumed.run.seeds] == [x.refined for x in full.run.seeds]


def _interrupted_and_resumed(problem, path, budget, **kw):
    """Runs the workflow stopped every `budget` kernel runs (a stop that does not depend on the
    clock) and resumed from its checkpoint until it ends; the last run and the phases it stopped in."""
    r = hevcpp.benchmark_optimize(problem, checkpoint=path, checkpoint_every=3, max_evaluations=budget,
                                  progress=False, **kw)
    phases = []
    while r.run.stopped_in:
        assert r.ga.status == hevcpp._core.GaStatus.interrupted and r.run.checkpoint_written
        phases.append(r.run.stopped_in)
        r = hevcpp.benchmark_optimize(problem, checkpoint=path, checkpoint_every=3, resume=True,
                                      max_evaluations=budget, progress=False, **kw)
    return r, phases


@pytest.fixture(scope="module")
def small():
    return hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=16)


def test_the_default_workflow_interrupted_while_seeding_or_in_the_ga_resumes_to_the_uninterrupted_result(small, tmp_path):
    kw = dict(population=10, generations=6, seed=4)
    full = hevcpp.benchmark_optimize(small, progress=False, **kw)
    assert [x.origin for x in full.run.seeds] == ["rule", "dp-cold", "dp-quasi-static"]
    # Kernel runs before the GA: one per seed, then the refinements (the DPs do not count).
    seeding = full.run.refine_evaluations - full.run.final_refinement.evaluations + len(full.run.seeds)
    # Stopped every 2000 runs: in each seed's race and in the leader's refinement; then once in the GA.
    for name, budget in {"seeding": 2000, "ga": seeding + 15}.items():
        r, phases = _interrupted_and_resumed(small, tmp_path / f"{name}.ckpt", budget, **kw)
        if name == "ga":
            assert phases == ["ga"]
        else:
            assert phases.count("seeding") >= 4
        np.testing.assert_array_equal(r.controls, full.controls)
        assert r.objective == full.objective
        assert [(x.origin, x.objective, x.refined) for x in r.run.seeds] == \
            [(x.origin, x.objective, x.refined) for x in full.run.seeds]
        assert r.ga.evaluations == full.ga.evaluations
        assert r.run.refine_evaluations == full.run.refine_evaluations
        np.testing.assert_array_equal(r.convergence["best"], full.convergence["best"])


def test_the_final_refinement_interrupted_resumes_to_the_uninterrupted_result(small, tmp_path):
    # From a random population the GA's best is no refined seed, so the final refinement runs (with
    # the DP seeds the GA rarely beats the refined leader in a few generations, and it is skipped).
    kw = dict(population=10, generations=4, seed=3, seed_with_rule=False, seed_with_dp=False)
    full = hevcpp.benchmark_optimize(small, progress=False, **kw)
    assert full.run.final_refinement.sweeps > 3
    for budget in (25, 1000):  # stopped in the GA, then every few sweeps; stopped in the refinement at once
        r, phases = _interrupted_and_resumed(small, tmp_path / f"final-{budget}.ckpt", budget, **kw)
        assert phases.count("final refinement") >= 2
        np.testing.assert_array_equal(r.controls, full.controls)
        assert r.run.final_refinement.sweeps == full.run.final_refinement.sweeps
        assert r.run.final_refinement.evaluations == full.run.final_refinement.evaluations
    # A finished run's checkpoint resumes to the same result at once.
    again = hevcpp.benchmark_optimize(small, checkpoint=tmp_path / "final-1000.ckpt", resume=True, progress=False, **kw)
    np.testing.assert_array_equal(again.controls, full.controls)
    assert again.run.stopped_in == "" and again.run.refine_evaluations == full.run.refine_evaluations


def test_a_checkpoint_of_other_workflow_settings_is_refused(small, tmp_path):
    path = tmp_path / "bo.ckpt"
    kw = dict(population=10, generations=2, seed=1)
    r = hevcpp.benchmark_optimize(small, checkpoint=path, max_evaluations=300, progress=False, **kw)
    assert r.run.stopped_in == "seeding" and path.exists()
    with pytest.raises(hevcpp.InputError, match=r"bo\.ckpt: fingerprint\.workflow\.seed_with_dp: .*true.*false"):
        hevcpp.benchmark_optimize(small, checkpoint=path, resume=True, seed_with_dp=False, progress=False, **kw)
    with pytest.raises(hevcpp.InputError, match=r"fingerprint\.workflow\.refine"):
        hevcpp.benchmark_optimize(small, checkpoint=path, resume=True, refine=False, progress=False, **kw)
    with pytest.raises(hevcpp.InputError, match=r"fingerprint\.workflow\.seeds"):
        hevcpp.benchmark_optimize(small, checkpoint=path, resume=True, seeds=small.rule_genes(), progress=False, **kw)
    # Written before the GA's first generation: the GA alone cannot resume it.
    s = hevcpp.benchmark_settings(small.dimension)
    s.population, s.generations, s.seed = 10, 2, 1
    with pytest.raises(hevcpp.InputError, match="bo.ckpt"):
        hevcpp._core.run_ga(small, s, None, str(path))


def test_stopped_without_a_checkpoint_says_nothing_was_saved(small):
    r = hevcpp.benchmark_optimize(small, population=10, generations=2, max_evaluations=300, progress=False)
    assert r.run.stopped_in == "seeding" and not r.run.checkpoint_written
    assert r.ga.status == hevcpp._core.GaStatus.interrupted and r.ga.generations == 0
    assert r.evaluation.objective == pytest.approx(r.objective)
    assert r.objective <= small.evaluate(small.rule_genes()).objective


def test_mismatched_checkpoint_is_rejected(problem, tmp_path):
    path = tmp_path / "bo.ckpt"
    hevcpp.benchmark_optimize(problem, population=10, generations=2, checkpoint=path, progress=False)
    other = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=8)
    with pytest.raises(ValueError, match="bo.ckpt"):
        hevcpp.benchmark_optimize(other, population=10, generations=2, checkpoint=path, resume=True, progress=False)
    path.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError):
        hevcpp.benchmark_optimize(problem, population=10, generations=2, checkpoint=path, resume=True, progress=False)


def test_bad_settings_are_value_errors(problem):
    with pytest.raises(ValueError, match="population"):
        hevcpp.benchmark_optimize(problem, population=1, generations=2, progress=False)
    with pytest.raises(ValueError, match="generations"):
        hevcpp.benchmark_optimize(problem, population=10, generations=0, progress=False)


def test_ctrl_c_returns_the_best_so_far_and_leaves_a_checkpoint_that_resumes_exactly(tmp_path):
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    path = tmp_path / "run.ckpt"
    kw = dict(population=10, generations=3, seed=1)
    script = textwrap.dedent(f"""
        import hevcpp
        p = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)
        r = hevcpp.benchmark_optimize(p, progress=False, checkpoint=r"{path}", checkpoint_every=5, **{kw!r})
        print(r.ga.status.name, r.run.stopped_in.replace(" ", "-") or "-", r.run.checkpoint_written, r.objective)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    # The first checkpoint is written once the DP seeds are solved: signal in their refinement.
    deadline = time.monotonic() + 120
    while not path.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0
    status, stopped_in, written, objective = out.split()
    assert status == "interrupted" and stopped_in != "-" and written == "True" and float(objective) > 0
    # Wherever the signal landed, the resumed run ends where the uninterrupted one does.
    p = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)
    resumed = hevcpp.benchmark_optimize(p, checkpoint=path, resume=True, progress=False, **kw)
    full = hevcpp.benchmark_optimize(p, progress=False, **kw)
    np.testing.assert_array_equal(resumed.controls, full.controls)


def test_dp_beats_the_ga_alone_and_the_default_optimizer_reaches_dp():
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True, quasi_static=True)
    s = hevcpp.DpSettings()
    s.soc_points, s.control_points = 201, 21
    dp = hevcpp.solve_dp(problem, s)
    ev = problem.evaluate(dp.genes)
    assert dp.soc.shape == (problem.steps + 1,)
    assert abs(ev.final_soc - problem.soc_start) < 0.005
    ga_alone = hevcpp.benchmark_optimize(problem, population=30, generations=10, seed_with_dp=False, refine=False,
                                         progress=False)
    assert ev.objective < ga_alone.objective
    assert ev.objective < problem.evaluate_rule().objective
    # With its defaults (the quasi-static DP's path on a coarser grid as a seed, the balanced
    # coordinate search) the optimizer meets this finer DP's optimum within 0.5 %.
    bo = hevcpp.benchmark_optimize(problem, population=30, generations=10, progress=False)
    assert bo.objective < ev.objective * 1.005
    assert [x.origin for x in bo.run.seeds] == ["rule", "dp-quasi-static"]
    with pytest.raises(ValueError, match="quasi_static"):
        hevcpp.solve_dp(hevcpp.parallel_problem("parallel-ci", "artemis-urban"))


def test_cold_optimizer_seeds_with_both_dps_and_refines_below_them_and_the_rule():
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban")  # cold start, full model
    bo = hevcpp.benchmark_optimize(problem, population=20, generations=5, progress=False)
    seeds = {x.origin: x for x in bo.run.seeds}
    assert list(seeds) == ["rule", "dp-cold", "dp-quasi-static"]
    for x in seeds.values():
        assert x.refined <= x.objective
        assert bo.objective <= x.refined
    assert bo.objective < min(x.objective for x in seeds.values())
    assert bo.objective <= bo.run.ga_best_objective
    assert bo.evaluation.objective == pytest.approx(bo.objective)
    assert abs(bo.evaluation.final_soc - problem.soc_target) < 1e-3
    assert bo.run.refine_evaluations > 0 and bo.run.wall_seconds >= bo.run.seed_seconds


def test_without_dp_seeds_and_refinement_the_optimizer_is_the_ga_from_the_rule(problem):
    plain = hevcpp.benchmark_optimize(problem, population=10, generations=3, seed=2, seed_with_dp=False,
                                      refine=False, progress=False)
    assert [x.origin for x in plain.run.seeds] == ["rule"]
    assert plain.run.refine_evaluations == 0 and plain.run.final_refinement.sweeps == 0
    ga = hevcpp._core.run_ga(problem, _plain_settings(problem, 10, 3, 2), problem.rule_genes()[None, :])
    np.testing.assert_array_equal(plain.controls, ga.best)


def _plain_settings(problem, population, generations, seed):
    s = hevcpp.benchmark_settings(problem.dimension)
    s.population, s.generations, s.seed = population, generations, seed
    return s


@pytest.mark.parametrize("algorithm", ["LN_BOBYQA", "LN_COBYLA"])
def test_nlopt_refinement_improves_the_rule(algorithm):
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True, hold_steps=10)
    start = problem.rule_genes()
    controls, evaluation, r = hevcpp.nlopt_optimize(problem, start, algorithm=algorithm, max_evaluations=3000,
                                                   max_seconds=20)
    assert evaluation.objective <= problem.evaluate(start).objective
    assert r.evaluations > 0 and r.algorithm
    lo, hi = problem.bounds()
    assert np.all(controls >= lo - 1e-9) and np.all(controls <= hi + 1e-9)


def test_nlopt_global_method_and_bad_name():
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True, hold_steps=20)
    _, evaluation, r = hevcpp.nlopt_optimize(problem, algorithm="GN_CRS2_LM", max_evaluations=2000, seed=1)
    assert np.isfinite(evaluation.objective) and r.evaluations <= 2001
    with pytest.raises(ValueError, match="unknown NLopt algorithm"):
        hevcpp.nlopt_optimize(problem, algorithm="LN_NOPE")


def test_dp_solves_the_series_hybrid_over_engine_speeds():
    # series_problem() has no quasi_static switch: the problem is built from its options.
    options = hevcpp.HybridOptions()
    options.quasi_static = True
    options.sim = hevcpp.SimOptions(hot_start=True)
    problem = hevcpp.SeriesProblem(hevcpp.load_vehicle("series-ci"), hevcpp.load_cycle("nedc"), options)
    s = hevcpp.DpSettings()
    s.soc_points, s.control_points = 201, 21
    dp = hevcpp.solve_dp(problem, s)
    assert dp.genes.shape == (problem.dimension,) and problem.dimension == problem.steps
    assert dp.soc.shape == (problem.steps + 1,)
    lo, hi = problem.bounds()
    assert np.all(dp.genes >= lo) and np.all(dp.genes <= hi)
    ev = problem.evaluate(dp.genes)
    assert ev.final_soc == pytest.approx(dp.soc[-1], abs=1e-12)
    assert abs(ev.final_soc - problem.soc_target) < 0.01
    assert ev.objective == pytest.approx(dp.value, rel=0.01)
    assert ev.objective < problem.evaluate_rule().objective
    with pytest.raises(ValueError, match="quasi_static"):
        hevcpp.solve_dp(hevcpp.series_problem("series-ci", "nedc", hot_start=True))


def test_populations_of_any_real_dtype_and_layout_are_converted(problem):
    rows = np.vstack([problem.rule_genes()] * 3)
    expected = problem.evaluate_batch(rows)["objective"]
    wide = np.repeat(rows, 2, axis=1)
    for same in (np.asfortranarray(rows), wide[:, ::2], rows.tolist()):  # exact copies of float64
        np.testing.assert_array_equal(problem.evaluate_batch(same)["objective"], expected)
    as_float32 = rows.astype(np.float32)
    np.testing.assert_array_equal(problem.evaluate_batch(as_float32)["objective"],
                                  problem.evaluate_batch(as_float32.astype(np.float64))["objective"])
    assert problem.evaluate(rows[0].astype(np.float32)).objective == problem.evaluate(
        rows[0].astype(np.float32).astype(float)).objective


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda g: g[None, :5], r"population: shape: must be \(n, {d}\) \(got \(1, 5\)\)"),
        (lambda g: g, r"population: shape: must be \(n, {d}\) \(got \({d},\)\)"),
        (lambda g: np.vstack([g, g]).astype(complex), "population: dtype: must be a real number type .*complex128"),
        (lambda g: np.array([["x"] * g.size]), "population: dtype: must be a real number type"),
        (lambda g: np.vstack([g, g]).astype(bool), "population: dtype: must be a real number type .*bool"),
    ],
    ids=["columns", "1-D", "complex", "text", "bool"],
)
def test_bad_populations_name_the_expected_shape_or_dtype(problem, make, message):
    with pytest.raises(hevcpp.InputError, match=message.format(d=problem.dimension)):
        problem.evaluate_batch(make(problem.rule_genes()))


def test_bad_control_vectors_and_seeds_are_input_errors(problem):
    with pytest.raises(hevcpp.InputError, match=r"controls: shape: must be 1-D \(got shape \(2, 3\)\)"):
        problem.evaluate(np.zeros((2, 3)))
    with pytest.raises(hevcpp.InputError, match="controls: dtype"):
        problem.simulate(np.zeros(problem.dimension, dtype=complex))
    with pytest.raises(hevcpp.InputError, match=r"seeds: shape: must be \(k, {d}\)".format(d=problem.dimension)):
        hevcpp.benchmark_optimize(problem, population=10, generations=1, seeds=np.zeros((2, 3)), progress=False)


@pytest.mark.parametrize("threads", [2**40, -(2**70)])
def test_huge_thread_counts_are_refused_not_wrapped(problem, threads):
    rows = problem.rule_genes()[None, :]
    with pytest.raises(hevcpp.InputError, match=f"threads: value: is far out of range \\(got {threads}\\)"):
        problem.evaluate_batch(rows, threads=threads)
    s = hevcpp.GaSettings()
    with pytest.raises(hevcpp.InputError, match="threads: value"):
        s.threads = threads
    with pytest.raises(hevcpp.InputError, match="threads: type"):
        problem.evaluate_batch(rows, threads=1.5)

"""A process pool with the default `fork` start method, in a parent that has already run OpenMP
loops, finishes: in a forked child hevcpp runs every loop on one thread (same results)."""
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="fork() is POSIX")

# Run in a subprocess with a timeout, so that a regression fails instead of hanging the suite.
SCRIPT = textwrap.dedent(
    """
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    import numpy as np
    import hevcpp

    def population(problem, seed):
        lo, hi = problem.bounds()
        return lo + np.random.default_rng(seed).random((24, problem.dimension)) * (hi - lo)

    def parallel(seed):
        p = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)
        return hevcpp._core._forked(), p.evaluate_batch(population(p, seed), threads=2)["objective"].tolist()

    def series(seed):
        p = hevcpp.series_problem("series-ci", "nedc", hot_start=True, hold_steps=8)
        ga = hevcpp.benchmark_optimize(p, population=8, generations=2, seed=seed, progress=False)
        return p.evaluate_batch(population(p, seed))["objective"].tolist(), ga.objective

    def bred_in_parallel(seed):
        # 200 rows x 179 genes: large enough for the GA to breed on several threads in the parent
        p = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)
        s = hevcpp.benchmark_settings(p.dimension)
        s.population, s.generations, s.seed, s.threads = 200, 2, seed, 2
        return hevcpp.benchmark_optimize(p, settings=s, progress=False).controls.tolist()

    if __name__ == "__main__":
        p = hevcpp.parallel_problem("parallel-ci", "nedc", hot_start=True, hold_steps=4)
        p.evaluate_batch(population(p, 0), threads=2)  # the parent's OpenMP team exists now
        expected = [parallel(s)[1] for s in (1, 2, 3)]
        expected_series = [series(s) for s in (1, 2)]
        expected_ga = bred_in_parallel(4)
        assert not hevcpp._core._forked()
        with ProcessPoolExecutor(2, mp_context=mp.get_context("fork")) as pool:
            got = list(pool.map(parallel, (1, 2, 3)))
            got_series = list(pool.map(series, (1, 2)))
            assert pool.submit(bred_in_parallel, 4).result() == expected_ga
        assert all(forked for forked, _ in got), "the child did not see the fork"
        assert [rows for _, rows in got] == expected, "a forked child computed other results"
        assert got_series == expected_series
        print("ok")
    """
)


def test_fork_pool_after_openmp_finishes_with_the_same_results(tmp_path):
    script = tmp_path / "pool.py"
    script.write_text(SCRIPT)
    try:
        out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("a fork pool whose parent ran OpenMP loops hangs")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_the_parent_keeps_its_threads():
    import hevcpp

    assert not hevcpp._core._forked()

"""Plot helpers draw what they claim: the trace and the operating points on the map."""
import numpy as np

import hevcpp
from hevcpp import plots


def test_speed_trace_draws_the_cycle(tmp_path):
    run = hevcpp.simulate("conventional-ci", "nedc")
    fig = plots.speed_trace(run)
    line = fig.axes[0].lines[0]
    np.testing.assert_allclose(line.get_ydata(), run.history.speed_m_s * 3.6)
    fig.savefig(tmp_path / "trace.png")
    assert (tmp_path / "trace.png").stat().st_size > 10_000


def test_operating_points_over_bsfc_map(tmp_path):
    run = hevcpp.simulate("conventional-si", "artemis-urban")
    fig = plots.operating_points(run)
    ax = fig.axes[0]
    points = ax.collections[-1].get_offsets()
    assert len(points) == int((run.history.engine_mode != 0).sum())
    fig.savefig(tmp_path / "points.png")
    assert (tmp_path / "points.png").stat().st_size > 10_000


def test_convergence_hybrid_trace_and_time_independence_plots(tmp_path):
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True, hold_steps=8)
    bo = hevcpp.benchmark_optimize(problem, population=20, generations=6, progress=False)
    fig = plots.convergence(bo)
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), bo.convergence["best_so_far"])
    fig.savefig(tmp_path / "conv.png")
    fig = plots.hybrid_trace(bo.history, "BO on AUC")
    np.testing.assert_allclose(fig.axes[2].lines[0].get_ydata(), bo.history.soc)
    fig.savefig(tmp_path / "trace.png")
    table = hevcpp.time_independence("parallel-ci", "artemis-urban", holds=(4, 16), seconds_each=0.5, population=20)
    assert [row["hold"] for row in table] == [4, 16]
    assert table[0]["genes"] > table[1]["genes"]
    fig = plots.time_independence(table)
    assert list(fig.axes[0].lines[0].get_xdata()) == [row["genes"] for row in table]
    fig.savefig(tmp_path / "ti.png")
    assert all((tmp_path / f).stat().st_size > 10_000 for f in ("conv.png", "trace.png", "ti.png"))


def test_strategy_gap_bars_and_recalibration_plot(tmp_path):
    rows = [{"vehicle": "v", "cycle": "c", "target": "fuel", "method": m, "gap_pct": g}
            for m, g in (("DP", 0.0), ("BO", 0.3), ("ECMS", 0.1))]
    fig = plots.strategy_gaps(rows)
    heights = sorted(p.get_height() for p in fig.axes[0].patches)
    np.testing.assert_allclose(heights, [0.1, 0.3])
    fig.savefig(tmp_path / "gaps.png")
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True)
    params = hevcpp.calibrate(problem, "ecms", progress=False).params
    achieved = hevcpp.ParallelProblem(problem.car, hevcpp.achieved_cycle(problem.cycle, seed=2), problem.options)
    r = hevcpp.recalibrate_on_road(problem, achieved, params)
    fig = plots.recalibration(r)
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), r.coefficient)
    fig.savefig(tmp_path / "recal.png")
    assert (tmp_path / "recal.png").stat().st_size > 10_000

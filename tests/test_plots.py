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

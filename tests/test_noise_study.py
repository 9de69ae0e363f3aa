"""Thesis §4.3.3: the conventional car's ΔCN history, the Tab. 4.3 study (tiny budgets), its
command, Fig. 4.45's plot, and the Fig. 4.46 and Fig. 4.42 studies with their plots."""
import sys

import matplotlib
import numpy as np
import pytest

import hevcpp
from hevcpp import plots, studies

matplotlib.use("Agg")

TINY = dict(population=6, generations=1, c6_scan=(30.0, 300.0), c6_bisections=1)


def test_conventional_history_records_delta_cn_where_the_engine_fires():
    run = hevcpp.simulate("conventional-ci", "nedc")
    h = run.history
    dcn = np.asarray(h.combustion_noise_delta_db)
    fires = np.asarray(h.fuel_rate_kg_s) > 0
    assert np.all(dcn[~fires] == 0.0)
    engine = run.car.engine
    ref = engine.combustion_noise_reference_db()
    i = int(np.flatnonzero(fires)[len(np.flatnonzero(fires)) // 2])
    expected = engine.combustion_noise_db(h.engine_speed_rad_s[i], h.engine_torque_nm[i]) - ref
    assert dcn[i] == pytest.approx(expected, abs=1e-9)
    # The first ECE's first acceleration is the loudest point (thesis: about 7.6 dB).
    assert 6.0 < studies.first_ece_noise_peak(h) < 9.0


def test_conventional_history_without_noise_map_and_evaluation_unchanged():
    si = hevcpp.simulate("conventional-si", "nedc").history
    assert not np.any(np.asarray(si.combustion_noise_delta_db))
    with_history = hevcpp.simulate("conventional-ci", "nedc").totals
    without = hevcpp.simulate("conventional-ci", "nedc", history=False).totals
    assert with_history.fuel_kg == without.fuel_kg and with_history.nox_kg == without.nox_kg


def test_first_ece_peak_by_window_and_gear():
    class H:
        time_s = np.array([0.0, 1.0, 2.0, 200.0])
        combustion_noise_delta_db = np.array([1.0, 5.0, 3.0, 9.0])
        gear = np.array([1, 3, 2, 1])

    assert studies.first_ece_noise_peak(H) == 5.0
    assert studies.first_ece_noise_peak(H, max_gear=2) == 3.0
    assert studies.first_ece_noise_peak(H, window_s=1.0, max_gear=2) == 1.0


def test_local_noise_dose_weights_low_speed_and_ignores_the_rest():
    class H:
        speed_m_s = np.array([0.0, 25.0, 50.0, 10.0]) / 3.6
        fuel_rate_kg_s = np.array([1e-4, 1e-4, 1e-4, 0.0])
        combustion_noise_delta_db = np.array([10.0, 10.0, 10.0, 10.0])

    # v = 0: weight 1; v = 25 of 50, a = 1: 0.5; v = 50: none; not firing: none. 10 dB over a 0 dB target: ×10.
    assert studies.local_noise_dose(H, 1.0, 50.0, 0.0) == pytest.approx(10.0 * 1.5)
    assert studies.local_noise_dose(H, 3.0, 50.0, 10.0) == pytest.approx(1.0 + 0.125)


@pytest.fixture(scope="module")
def tab43(tmp_path_factory):
    out = tmp_path_factory.mktemp("tab43") / "tab43"
    return out, studies.noise_study(out, cases=((3.0, 50.0),), **TINY)


def test_noise_study_rows_and_files(tab43):
    out, rows = tab43
    assert [r["case"] for r in rows] == ["a=3, v_limit=50", "Stop&Start", "baseline"]
    base = rows[-1]
    assert base["fuel_reduction_pct"] == 0.0 and base["thesis_dcn_peak_db"] == 7.6
    assert base["dcn_peak_diff_db"] == pytest.approx(base["dcn_peak_db"] - 7.6)
    bas = rows[0]
    assert bas["thesis_fuel_reduction_pct"] == 5.17
    assert bas["fuel_diff_pts"] == pytest.approx(bas["fuel_reduction_pct"] - 5.17)
    # The c6 chosen is one of the runs tried, and it is the smallest that meets the target, if any does.
    runs = dict(bas["c6_runs"])
    assert bas["c6"] in runs and runs[bas["c6"]] == pytest.approx(bas["dcn_peak_db"])
    met = [c6 for c6, peak in bas["c6_runs"] if peak <= 4.0]
    assert bas["c6"] == (min(met) if met else bas["c6"])
    assert bas["note"].startswith("target met" if met else "target not reached")
    assert bas["final_soc"] == pytest.approx(0.6, abs=0.001)
    # The BAS car burns less than the conventional one and Stop&Start alone saves some.
    assert bas["fuel_reduction_pct"] > 0 and rows[1]["fuel_reduction_pct"] > 0
    md = out.with_suffix(".md").read_text()
    assert "a=3, v_limit=50" in md and "ΔCN peak" in md and "None" not in md and "history" not in md
    header = out.with_suffix(".csv").read_text().splitlines()[0].split(",")
    assert "dcn_peak_db" in header and "note" in header and "history" not in header and "c6_runs" not in header


def test_a_target_met_without_the_term_keeps_c6_zero_and_a_lower_one_needs_it():
    loose = studies.noise_study(cases=((3.0, 70.0),), cn_target_db=9.0, **TINY)[0]
    assert loose["c6"] == 0.0 and loose["dcn_peak_db"] <= 9.0 and loose["note"] == "target met"
    strict = studies.noise_study(cases=((3.0, 70.0),), cn_target_db=5.0, **TINY)[0]
    assert strict["c6"] > 0.0 and strict["dcn_peak_db"] <= 5.0
    assert strict["dcn_peak_db"] < loose["dcn_peak_db"] - 1.0


def _stepped(peaks):
    """A fake run: the peak of the first threshold of ``peaks`` (c6, peak), sorted, at or above c6."""
    def run(c6):
        peak = [p for c, p in peaks if c <= c6][-1]
        return peak, ("result", c6)
    return run


def test_calibrate_noise_weight_bisects_to_the_smallest_c6_meeting_the_target():
    run = _stepped([(0.0, 8.0), (5.0, 6.0), (37.0, 3.9), (500.0, 7.0)])
    r = studies.calibrate_noise_weight(run, 4.0, scan=(1.0, 10.0, 100.0, 1000.0), bisections=10)
    assert r["reached"] and r["peak_db"] == 3.9 and r["result"] == ("result", r["c6"])
    assert 37.0 <= r["c6"] < 37.0 * 10 ** (1 / 1024) * 1.01  # the bracket [10, 100] bisected to the step
    assert r["monotone"]  # 8, 8, 6, 6, 3.9: falls up to the first value that meets the target
    assert [c for c, _ in r["tried"][:4]] == [0.0, 1.0, 10.0, 100.0] and len(r["tried"]) == 4 + 10


def test_calibrate_noise_weight_keeps_zero_and_falls_back_to_the_quietest():
    assert studies.calibrate_noise_weight(_stepped([(0.0, 3.0)]), 4.0)["c6"] == 0.0
    r = studies.calibrate_noise_weight(_stepped([(0.0, 8.0), (5.0, 4.5), (50.0, 6.0), (40.0, 7.0)][:3]), 4.0,
                                       scan=(1.0, 10.0, 100.0), bisections=3)
    assert not r["reached"] and r["c6"] == 10.0 and r["peak_db"] == 4.5
    assert not r["monotone"]  # 8, 8, 4.5, 6: rises again
    assert len(r["tried"]) == 4  # no bisection without a value that meets the target


def test_fig445_draws_one_labelled_line_per_case(tab43):
    _, rows = tab43
    fig = plots.combustion_noise_history(rows)
    ax_n, ax_v = fig.axes
    labels = [line.get_label() for line in ax_n.get_lines()]
    assert labels == [r["case"] for r in rows]
    assert ax_n.get_ylabel() == "ΔCN [dB]" and ax_v.get_ylabel() == "speed [km/h]"
    assert ax_v.get_xlabel() == "time [s]"
    t, y = ax_n.get_lines()[-1].get_data()
    assert t.max() < 195.0
    np.testing.assert_array_equal(y, np.asarray(rows[-1]["history"].combustion_noise_delta_db)[: len(y)])
    assert ax_n.get_lines()[-1].get_color() == "black"
    with pytest.raises(ValueError):
        plots.combustion_noise_history([])


def test_hevsim_table_noise_writes_the_table(tmp_path, monkeypatch, capsys):
    from hevcpp import _cli

    out = tmp_path / "t"
    monkeypatch.setattr(sys, "argv", ["hevsim", "table", "noise", "--out", str(out), "--population", "4",
                                      "--generations", "1", "--cn-target-db", "9", "--plot", str(tmp_path / "f.png")])
    with pytest.raises(SystemExit) as stop:
        _cli.main()
    assert stop.value.code == 0
    assert "| baseline |" in capsys.readouterr().out
    assert out.with_suffix(".csv").exists() and (tmp_path / "f.png").stat().st_size > 0


def test_fig446_sweep_rows_and_plot(tmp_path):
    rows = studies.noise_sweep(tmp_path / "s", cases=((3.0, 70.0),), population=6, generations=1,
                               c6_grid=(0.0, 30.0, 3000.0))
    assert [r["c6"] for r in rows] == [0.0, 30.0, 3000.0]
    # A noise weight quiets the low gears (at a price in NOx: the engine is pushed up its map)...
    assert rows[1]["dcn_peak_db"] < rows[0]["dcn_peak_db"] - 1.0
    # ...but c6 is Eq. 4.9's threshold too: c6/b = 3, 4.8 dB over the target at standstill, lies
    # above every step's weighted noise, so the term is off and the run is the one without it.
    assert rows[-1]["dcn_peak_db"] == rows[0]["dcn_peak_db"]
    assert rows[-1]["fuel_reduction_pct"] == rows[0]["fuel_reduction_pct"]
    assert all(abs(r["final_soc"] - 0.6) < 0.005 for r in rows)
    assert (tmp_path / "s.csv").exists()
    fig = plots.noise_calibration_sweep(rows)
    assert [ax.get_ylabel() for ax in fig.axes] == ["fuel reduction [%]", "NOx reduction [%]",
                                                    "ΔCN peak, 1st ECE, gears 1-2 [dB]"]
    x, y = fig.axes[1].get_lines()[0].get_data()
    np.testing.assert_array_equal(x, [0.0, 30.0, 3000.0])
    np.testing.assert_allclose(y, [r["nox_reduction_pct"] for r in rows])
    assert fig.axes[0].get_xlabel() == "noise weight c6 [-]"


def test_fig442_bars_per_cycle_and_method(tmp_path):
    rows = studies.bas_fuel_study(tmp_path / "f", cycles=("artemis-urban",), bo_seconds=0.5, bo_population=8,
                                  bo_dp_seeds=False, bo_refine=False, calibration_generations=1)
    assert [r["method"] for r in rows] == ["BO", "TLM TOT", "TLM REC"]
    assert all(r["cycle"] == "artemis-urban" and r["fuel_reduction_pct"] > 0 for r in rows)
    fig = plots.fuel_reduction_bars(rows)
    ax = fig.axes[0]
    assert ax.get_ylabel() == "fuel reduction [%]" and ax.get_xlabel() == "cycle"
    assert [t.get_text() for t in ax.get_xticklabels()] == ["artemis-urban"]
    heights = [p.get_height() for p in ax.patches]
    np.testing.assert_allclose(heights, [r["fuel_reduction_pct"] for r in rows])
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["BO", "TLM TOT", "TLM REC"]

"""Plot helpers draw what they claim: the trace and the operating points on the map."""
import matplotlib.pyplot as plt
import numpy as np
import pytest

import hevcpp
from hevcpp import plots


@pytest.fixture(autouse=True)
def _close_figures():
    """Every plot returns its figure to the caller, who closes it: here, after each test."""
    yield
    plt.close("all")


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
    fuel, objective = fig.axes
    assert list(fuel.lines[0].get_xdata()) == [4.0, 16.0]  # the time step: hold x the cycle's 1 s
    assert list(fuel.lines[0].get_ydata()) == [row["fuel_g"] for row in table]
    assert list(objective.lines[0].get_ydata()) == [row["objective"] for row in table]
    assert [t.get_text() for t in fuel.texts] == [f"{row['genes']} genes" for row in table]
    _assert_units_on_every_axis(fig)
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
    fig = plots.recalibration(r, problem, achieved)
    axes = {ax.get_ylabel(): ax for ax in fig.axes}
    assert set(axes) == {"speed [km/h]", "SOC-steering coefficient [-]", "final SOC [-]"}
    np.testing.assert_allclose(axes["speed [km/h]"].lines[1].get_ydata(), achieved.cycle.speed_m_s * 3.6)
    np.testing.assert_allclose(axes["SOC-steering coefficient [-]"].lines[0].get_ydata(), r.coefficient)
    bars = axes["final SOC [-]"].patches
    assert [b.get_height() for b in bars] == [r.without_recalibration.final_soc, r.with_recalibration.final_soc]
    assert axes["final SOC [-]"].lines[0].get_ydata()[0] == pytest.approx(problem.soc_target)
    _assert_units_on_every_axis(fig)
    _assert_no_overlap(fig, axes["final SOC [-]"].texts)
    fig.savefig(tmp_path / "recal.png")
    assert (tmp_path / "recal.png").stat().st_size > 10_000


# ------------------------------------------------------------------ the study figures, on a real store

import matplotlib.text

import hevcpp.study as hs

SMALL_STUDY = """
[study]
name = "small"
description = "two hybrids against both baselines, NEDC, fast methods"

[settings.dp]
soc_points = 41
control_points = 11

[settings.ecms]
calibration = "none"

[baselines.conventional]
vehicles = { "parallel-ci" = "conventional-ci", "series-ci" = "conventional-ci" }

[baselines.stop-start]
vehicles = { "parallel-ci" = "conventional-ci-ss", "series-ci" = "conventional-ci-ss" }

[[cases]]
vehicles = ["conventional-ci", "conventional-ci-ss"]
cycles = ["nedc"]
methods = ["rule"]

[[cases]]
vehicles = ["parallel-ci", "series-ci"]
cycles = ["nedc"]
targets = ["fuel", "nox"]
methods = ["rule", "dp", "ecms"]
baselines = ["conventional", "stop-start"]
"""


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("small")
    (folder / "small.toml").write_text(SMALL_STUDY)
    summary = hs.run(folder / "small.toml", folder / "out", executor="inline", progress=False)
    assert summary.failed == 0
    return folder / "out"


def _case_id(store, vehicle, method="rule"):
    frame = hs.load(store)
    return frame[(frame["vehicle"] == vehicle) & (frame["method"] == method)]["case_id"].iloc[0]


def _numeric(labels) -> bool:
    texts = [t.get_text().replace("\u2212", "-") for t in labels if t.get_text()]
    try:
        return bool(texts) and all(float(t) is not None for t in texts)
    except ValueError:
        return False


def _assert_units_on_every_axis(fig):
    """Every axis with a numeric scale names its quantity and its unit ("[...]"); a categorical
    axis (vehicles, modes) is named."""
    fig.canvas.draw()
    for ax in fig.axes:
        for axis, labels, name in ((ax.xaxis, ax.get_xticklabels(), ax.get_xlabel()),
                                   (ax.yaxis, ax.get_yticklabels(), ax.get_ylabel())):
            if axis.get_visible() and _numeric(labels):  # a twin's shared axis is hidden
                assert "[" in name and "]" in name, f"a numeric axis without a unit: {name!r}"
    assert any(ax.get_xlabel() for ax in fig.axes), "no x axis is labelled"


def _boxes(fig, texts):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    return [t.get_window_extent(renderer) for t in texts if t.get_text() and t.get_visible()]


def _assert_no_overlap(fig, texts):
    boxes = _boxes(fig, texts)
    assert len(boxes) >= 2
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            assert not a.overlaps(b), f"labels overlap: {a} and {b}"


@pytest.mark.parametrize("vehicle", ["series-ci", "parallel-ci", "conventional-ci"])
def test_time_history_has_no_empty_panel_and_units_everywhere(vehicle):
    run = hevcpp.simulate(vehicle, "nedc")
    fig = plots.time_history(run)
    _assert_units_on_every_axis(fig)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[0] == "speed [km/h]" and "engine mode [-]" in labels
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), run.history.speed_m_s * 3.6)
    gear_axes = [ax for ax in fig.axes if ax.get_ylabel() == "gear [-]"]
    if vehicle == "series-ci":
        assert not gear_axes, "a series hybrid drives no gearbox: no gear panel"
    else:
        assert len(gear_axes) == 1 and max(gear_axes[0].lines[0].get_ydata()) >= 5
    assert ("SOC [-]" in labels) == (vehicle != "conventional-ci")
    for ax in fig.axes:
        assert ax.lines and any(np.ptp(line.get_ydata()) > 0 for line in ax.lines), f"empty panel {ax.get_ylabel()}"


def test_time_history_from_the_store_matches_the_stored_arrays(store):
    cid = _case_id(store, "parallel-ci", "dp")
    stored = hs.load_history(store, cid)
    fig = plots.time_history(plots.case(store, cid))
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(), stored["speed_m_s"] * 3.6)
    soc_ax = next(ax for ax in fig.axes if ax.get_ylabel() == "SOC [-]")
    np.testing.assert_allclose(soc_ax.lines[0].get_ydata(), stored["soc"])


def test_operating_density_is_the_running_time_over_both_maps_with_a_colour_bar(tmp_path):
    run = hevcpp.simulate("parallel-ci", "nedc")
    fig = plots.operating_density(run)
    maps = [ax for ax in fig.axes if ax.get_title().startswith(("BSFC", "BSNOx"))]
    assert [ax.get_title() for ax in maps] == ["BSFC [g/kWh]", "BSNOx [g/kWh]"]
    colour_bar = [ax for ax in fig.axes if ax not in maps]
    assert len(colour_bar) == 1 and colour_bar[0].get_ylabel() == "time while running [s per cell]"
    _assert_units_on_every_axis(fig)
    h = run.history
    running = h.engine_mode != 0
    mesh = maps[0].collections[0]
    # every running second sits in one cell (the last step lasts as long as the one before)
    assert mesh.get_array().sum() == pytest.approx(float(running.sum()), rel=1e-9)
    for ax in maps:
        labels = [t for t in ax.texts if t.get_text()]
        assert len(labels) >= 3, f"{ax.get_title()}: the contours carry labels"
        _assert_no_overlap(fig, labels)
        frame = ax.get_window_extent(fig.canvas.get_renderer())
        assert all(frame.contains(b.x0, b.y0) and frame.contains(b.x1, b.y1) for b in _boxes(fig, labels))
    fig.savefig(tmp_path / "density.png")
    assert (tmp_path / "density.png").stat().st_size > 10_000


def test_operating_density_from_the_store_loads_the_engine(store):
    fig = plots.operating_density(plots.case(store, _case_id(store, "series-ci", "dp")))
    assert fig.axes[0].collections[0].get_array().sum() > 0


def test_energy_sankey_draws_every_term_of_the_audit_that_is_not_zero(store):
    run = hevcpp.simulate("parallel-ci", "nedc")
    fig = plots.energy_sankey(run)
    texts = " ".join(t.get_text() for t in fig.axes[0].texts)
    audit = run.audit.to_dict()
    names = dict(plots._SOURCES + plots._POWERTRAIN_SINKS + plots._ROAD_SINKS)
    for key, name in names.items():
        if abs(audit[key]) > 1e-6 * audit["sources"]:
            assert f"{name}\n{abs(audit[key]) / 1e6:.2f} MJ" in texts, key
    assert "to the wheel" in texts and "[MJ]" in fig.axes[0].get_xlabel()
    stored = plots.energy_sankey(plots.case(store, _case_id(store, "series-ci", "ecms")))
    assert "machines" in " ".join(t.get_text() for t in stored.axes[0].texts)


def test_wtw_bars_put_each_hybrid_beside_both_baselines(store):
    frame = hs.load(store)
    fig = plots.wtw_bars(store, method="dp")
    co2, nox = fig.axes
    assert co2.get_ylabel() == "WTW CO2 [g/km]" and nox.get_ylabel() == "NOx [mg/km]"
    _assert_units_on_every_axis(fig)
    assert [t.get_text() for t in co2.get_xticklabels()] == ["parallel-ci", "series-ci"]
    heights = [p.get_height() for p in co2.patches]  # baseline 1 ×2, baseline 2 ×2, hybrid ×2
    value = {v: frame[(frame.vehicle == v) & (frame.method.isin(["rule"]))]["co2_wtw_g_per_km"].iloc[0]
             for v in ("conventional-ci", "conventional-ci-ss")}
    np.testing.assert_allclose(heights[:4], [value["conventional-ci"]] * 2 + [value["conventional-ci-ss"]] * 2)
    dp = frame[(frame.method == "dp") & (frame.target == "fuel")].sort_values("vehicle")["co2_wtw_g_per_km"]
    np.testing.assert_allclose(heights[4:], dp.to_numpy())
    assert len(co2.texts) == 2 and all(t.get_text().endswith("%") for t in co2.texts)


def test_convergence_draws_the_worst_individual_too():
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True, hold_steps=8)
    bo = hevcpp.benchmark_optimize(problem, population=20, generations=6, progress=False)
    fig = plots.convergence(bo)
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    np.testing.assert_allclose(lines["worst of the generation"].get_ydata(), bo.convergence["worst"])
    np.testing.assert_allclose(lines["best so far"].get_ydata(), bo.convergence["best_so_far"])
    assert np.all(lines["worst of the generation"].get_ydata() >= lines["population mean"].get_ydata())
    _assert_units_on_every_axis(fig)


def test_strategy_gap_labels_never_overlap(store):
    rows = plots.gaps_to_dp(store)
    assert {r["method"] for r in rows} == {"DP", "ECMS", "rule"}
    assert all(r["gap_pct"] == 0.0 for r in rows if r["method"] == "DP")
    many = [dict(r, vehicle=f"{r['vehicle']}-variant-{i}") for i in range(6) for r in rows]
    for data in (rows, many):
        fig = plots.strategy_gaps(data)
        ax = fig.axes[0]
        _assert_no_overlap(fig, ax.get_xticklabels())
        inside = fig.bbox
        assert all(inside.contains(b.x0, b.y0) for b in _boxes(fig, ax.get_xticklabels())), "labels cut off"
        _assert_units_on_every_axis(fig)


# ------------------------------------------------------------------ GA convergence and time steps from a store

GA_STUDY = """
[study]
name = "ga"

[settings.bo]
population = 6
generations = 4
seed_with_dp = false
refine = false

[settings.tlst]
population = 4
generations = 2

[[cases]]
vehicles = ["parallel-ci"]
cycles = ["artemis-urban"]
methods = ["bo", "tlst", "ecms"]
starts = ["hot"]
settings = { ecms = { calibration = "none" } }

[[cases]]
vehicles = ["parallel-ci"]
cycles = ["artemis-urban"]
methods = ["bo"]
starts = ["hot"]
hold_steps = 8
"""


@pytest.fixture(scope="module")
def ga_store(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ga")
    (folder / "ga.toml").write_text(GA_STUDY)
    assert hs.run(folder / "ga.toml", folder / "out", executor="inline", progress=False).failed == 0
    return folder / "out"


def _ga_case(store, method, hold=1):
    frame = hs.load(store)
    rows = frame[(frame.method == method) & (frame.definition.map(lambda d: d["hold_steps"]) == hold)]
    return rows["case_id"].iloc[0]


def test_the_store_keeps_the_ga_convergence_and_convergence_draws_it_from_a_case(ga_store):
    cid = _ga_case(ga_store, "bo")
    stored = hs.load_convergence(ga_store, cid)
    assert list(stored["generation"]) == list(range(5))  # the first generation and 4 more
    # the very same GA as the case's, run here: the store holds its history, generation by generation
    problem = hevcpp.parallel_problem("parallel-ci", "artemis-urban", hot_start=True)
    settings = hevcpp.benchmark_settings(problem.dimension)
    settings.population, settings.generations, settings.seed = 6, 4, 0
    direct = hevcpp.benchmark_optimize(problem, settings=settings, seed_with_dp=False, refine=False,
                                       progress=False).convergence
    assert hs.load(ga_store).set_index("case_id").loc[cid, "method_info"]["first_individuals"] == ["rule"]
    for field in ("best", "best_so_far", "mean", "worst", "evaluations"):
        assert stored[field].tolist() == direct[field].tolist(), field
    fig = plots.convergence(plots.case(ga_store, cid))
    lines = {line.get_label(): line for line in fig.axes[0].lines}
    np.testing.assert_array_equal(lines["worst of the generation"].get_ydata(), stored["worst"])
    np.testing.assert_array_equal(lines["best of the generation"].get_ydata(), stored["best"])
    assert np.all(stored["worst"] >= stored["best"]) and np.all(np.diff(stored["best_so_far"]) <= 0)
    assert "evaluations" in fig.axes[0].get_title()
    _assert_units_on_every_axis(fig)
    # a GA-calibrated strategy keeps its GA's too; a strategy run with its defaults has none
    assert len(hs.load_convergence(ga_store, _ga_case(ga_store, "tlst"))["generation"]) == 3
    assert hs.load_convergence(ga_store, _ga_case(ga_store, "ecms")) is None
    with pytest.raises(ValueError, match="ran no GA"):
        plots.convergence(plots.case(ga_store, _ga_case(ga_store, "ecms")))


def test_a_case_recorded_again_replaces_its_convergence(ga_store, tmp_path):
    from hevcpp.study.store import Store

    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(ga_store, copy)
    cid = _ga_case(copy, "bo")
    case = next(c for c in hs.load_study(ga_store.parent / "ga.toml").cases if c.id == cid)
    convergence = {k: v[:2] for k, v in hs.load_convergence(copy, cid).items()}
    with Store(copy) as store:
        store.record(case, {"status": "ok", "convergence": convergence})
    assert hs.load_convergence(copy, cid)["generation"].tolist() == [0, 1]
    with Store(copy) as store:
        store.record(case, {"status": "failed", "error": "x"})
    assert hs.load_convergence(copy, cid) is None


def test_time_independence_from_the_store_of_cases_over_several_time_steps(ga_store):
    rows = plots.time_independence_rows(ga_store)
    assert list(rows) == ["parallel-ci · artemis-urban · BO · fuel · hot · seed 0"]
    frame = hs.load(ga_store)
    bo = frame[frame.method == "bo"].sort_values("fuel_g")
    fig = plots.time_independence(ga_store)
    fuel = fig.axes[0]
    line = fuel.lines[0]
    assert list(line.get_xdata()) == [1.0, 8.0]
    by_step = {r["definition"]["hold_steps"]: r["fuel_g"] for r in bo.to_dict("records")}
    assert list(line.get_ydata()) == [by_step[1], by_step[8]]
    genes = [t.get_text() for t in fuel.texts]
    assert len(genes) == 2 and all(t.endswith(" genes") for t in genes)
    assert int(genes[0].split()[0]) > int(genes[1].split()[0])
    _assert_units_on_every_axis(fig)
    _assert_no_overlap(fig, fuel.texts)
    with pytest.raises(ValueError, match="no results over several time steps"):
        plots.time_independence(hs.load(ga_store).query("method != 'bo'"))


@pytest.mark.parametrize("vehicle", ["series-ci", "series-si"])
def test_oop_efficiencies_along_the_line_for_both_targets(vehicle, tmp_path):
    car = hevcpp.load_vehicle(vehicle)
    fig = plots.oop_efficiencies(car)
    lines = plots.oop_lines(car)
    panels = [ax for ax in fig.axes if ax.get_xlabel()]
    assert [ax.get_title().split(":")[0] for ax in panels] == (["fuel target", "nox target"] if vehicle == "series-ci"
                                                               else ["fuel target"])
    fuel_ax = panels[0]
    drawn = {line.get_label(): line for line in fuel_ax.lines}
    line = lines["fuel"]
    running = line["engine_power_w"] > 0
    np.testing.assert_allclose(drawn["generator EM2: P_el / P_ICE"].get_ydata(), line["generator_efficiency"][running])
    np.testing.assert_allclose(drawn["combined: P_el / (ṁ_fuel·Q_HV)"].get_ydata(), line["system_efficiency"][running],
                               rtol=1e-12)
    np.testing.assert_allclose(drawn["engine: P_ICE / (ṁ_fuel·Q_HV)"].get_ydata(), line["engine_efficiency"][running],
                               rtol=1e-12)
    np.testing.assert_allclose(drawn["combined: P_el / (ṁ_fuel·Q_HV)"].get_xdata(),
                               line["electric_power_w"][running] / 1e3)
    assert all(0 < v < 1 for v in drawn["combined: P_el / (ṁ_fuel·Q_HV)"].get_ydata())
    if vehicle == "series-ci":
        nox_twin = next(ax for ax in fig.axes if ax.get_ylabel().startswith("NOx-equivalent"))
        np.testing.assert_allclose(nox_twin.lines[1].get_ydata(), lines["nox"]["system_efficiency"][
            lines["nox"]["engine_power_w"] > 0], rtol=1e-12)
    _assert_units_on_every_axis(fig)
    # each legend sits clear of the curves it explains
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in panels:
        box = ax.get_legend().get_window_extent(renderer)
        for a in fig.axes:
            if a.get_position().overlaps(ax.get_position()):
                for drawn_line in a.lines:
                    xy = a.transData.transform(np.column_stack([drawn_line.get_xdata(), drawn_line.get_ydata()]))
                    assert not any(box.contains(x, y) for x, y in xy), f"the legend covers {drawn_line.get_label()}"
    fig.savefig(tmp_path / "oop.png")
    assert (tmp_path / "oop.png").stat().st_size > 10_000
    with pytest.raises(ValueError, match="needs a series car"):
        plots.oop_efficiencies("parallel-ci")

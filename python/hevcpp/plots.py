"""Plots people would rather look at than read: traces, operating points, convergence, and the
strategy studies.

Every function returns the matplotlib Figure, leaving saving and showing to the caller.
"""
from __future__ import annotations

import numpy as np

from .simulation import Run

RPM_PER_RAD_S = 30.0 / np.pi


def _figure(**kwargs):
    import matplotlib.pyplot as plt

    return plt.figure(**kwargs)


def speed_trace(run: Run):
    """Vehicle speed [km/h], gear and engine speed over time."""
    if run.history is None:
        raise ValueError("speed_trace needs a run with history (simulate(..., history=True))")
    h = run.history
    fig = _figure(figsize=(10, 5.5))
    ax_v, ax_g = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax_v.plot(h.time_s, h.speed_m_s * 3.6, color="black", lw=1.2, label="speed")
    ax_v.set_ylabel("speed [km/h]")
    ax_v.set_title(f"{run.car.name} on {run.cycle.name}")
    ax_e = ax_v.twinx()
    ax_e.plot(h.time_s, h.engine_speed_rad_s * RPM_PER_RAD_S, color="tab:red", lw=0.8, alpha=0.7)
    ax_e.set_ylabel("engine speed [rpm]", color="tab:red")
    ax_g.step(h.time_s, h.gear, where="post", color="tab:blue", lw=1.0)
    ax_g.set_ylabel("gear [-] (0 = neutral)")
    ax_g.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def operating_points(run: Run, levels: int = 12):
    """Engine operating points over the BSFC map, each point weighted by its time (thesis Fig. 4.4)."""
    if run.history is None:
        raise ValueError("operating_points needs a run with history (simulate(..., history=True))")
    engine = run.car.engine
    speed, torque = engine.speed_axis, engine.torque_axis
    fuel = engine.fuel_map_kg_s
    w, t = np.meshgrid(speed, torque, indexing="ij")
    power = w * t
    with np.errstate(divide="ignore", invalid="ignore"):
        bsfc = np.where(power > 1.0, fuel * 3.6e9 / power, np.nan)  # g/kWh
    full_load = engine.full_load_torque
    bsfc[t > full_load[:, None]] = np.nan

    fig = _figure(figsize=(8, 5.5))
    ax = fig.add_subplot()
    finite = bsfc[np.isfinite(bsfc)]
    lo = float(np.nanmin(finite))
    contour = ax.contour(speed * RPM_PER_RAD_S, torque, bsfc.T,
                         levels=np.linspace(lo, min(lo * 2.0, float(np.nanmax(finite))), levels),
                         cmap="viridis_r", linewidths=0.8)
    ax.clabel(contour, fmt="%.0f", fontsize=7)
    ax.plot(speed * RPM_PER_RAD_S, full_load, color="black", lw=1.5, label="full load")
    ax.plot(speed * RPM_PER_RAD_S, engine.motoring_torque, color="gray", lw=1.0, ls="--", label="motoring")
    h = run.history
    running = h.engine_mode != 0
    pts_w = h.engine_speed_rad_s[running] * RPM_PER_RAD_S
    pts_t = h.engine_torque_nm[running]
    ax.scatter(pts_w, pts_t, s=6, color="tab:red", alpha=0.35, label="operating points (1 s each)")
    ax.set_xlabel("engine speed [rpm]")
    ax.set_ylabel("brake torque [N·m]")
    ax.set_title(f"{engine.name}: BSFC [g/kWh] and operating points on {run.cycle.name}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return fig


def convergence(result):
    """Best individual of each generation, the best so far, the population mean and the worst
    individual of each generation, J per generation of a benchmark-optimizer run (thesis Fig. 4.2).
    ``result``: a :class:`BenchmarkResult`, its GA history (``result.convergence``), a stored
    case of a GA method (:func:`case`: BO or a GA-calibrated strategy) or
    :func:`hevcpp.study.load_convergence`'s dict."""
    h = getattr(result, "convergence", result)
    if h is None:
        raise ValueError("convergence: this case ran no GA (only BO and GA-calibrated strategies have a convergence)")
    fig = _figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    ax.plot(h["generation"], h["best_so_far"], color="tab:green", lw=1.5, label="best so far")
    ax.plot(h["generation"], h["best"], color="tab:green", lw=0.8, ls=":", label="best of the generation")
    ax.plot(h["generation"], h["mean"], color="tab:blue", lw=1.0, label="population mean")
    ax.plot(h["generation"], h["worst"], color="tab:red", lw=1.0, label="worst of the generation")
    ax.set_yscale("log")
    ax.set_xlabel("generation [-]")
    ax.set_ylabel("objective J (Eq. 3.16) [-]")
    ax.legend(fontsize=8)
    ga = getattr(result, "ga", None)
    if ga is not None:
        ax.set_title(f"benchmark optimizer: {ga.evaluations} evaluations in {ga.wall_seconds:.1f} s")
    elif isinstance(result, StoredCase):
        info = result.method_info
        seconds = info.get("optimizer_s")
        ax.set_title(f"{result.label}: {int(h['evaluations'][-1])} evaluations"
                     + (f" in {seconds:.1f} s" if _number(seconds) else ""))
    fig.tight_layout()
    return fig


def hybrid_trace(history, title: str = ""):
    """Speed, machine and battery power, and SOC over time for a hybrid run's history."""
    fig = _figure(figsize=(10, 7))
    ax_v, ax_p, ax_s = fig.subplots(3, 1, sharex=True)
    ax_v.plot(history.time_s, history.speed_m_s * 3.6, color="black", lw=1.0)
    ax_v.set_ylabel("speed [km/h]")
    ax_v.set_title(title)
    ax_p.plot(history.time_s, history.machine_power_w / 1e3, color="tab:orange", lw=0.9, label="machine (mech.)")
    ax_p.plot(history.time_s, history.battery_power_w / 1e3, color="tab:purple", lw=0.9, label="battery")
    ax_p.axhline(0, color="gray", lw=0.5)
    ax_p.set_ylabel("power [kW]")
    ax_p.legend(loc="upper left", fontsize=8)
    ax_s.plot(history.time_s, history.soc, color="tab:green", lw=1.2)
    ax_s.set_ylabel("SOC [-]")
    ax_s.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def time_independence(source, *, dt_s: float = 1.0):
    """The result against the control's time step (thesis Fig. 3.17): fuel [g] and J (Eq. 3.16)
    of the optimized controls when each gene holds the control over ``hold`` steps, i.e. a time
    step of hold·dt; each point is labelled with its number of genes. ``source``: the rows of
    :func:`hevcpp.time_independence` (``dt_s``: the cycle's step), or a study's store (a folder
    or :func:`hevcpp.study.load`'s frame) whose cases differ only in ``hold_steps`` (one line per
    vehicle, cycle, method, target, start and seed; see :func:`time_independence_rows`)."""
    if isinstance(source, (list, tuple)):
        groups = {"": [dict(r, control_step_s=r.get("control_step_s", r["hold"] * dt_s)) for r in source]}
    else:
        groups = time_independence_rows(source)
    if not groups or not any(groups.values()):
        raise ValueError("time_independence: no results over several time steps (hold_steps) to draw")
    fig = _figure(figsize=(8, 6))
    ax_f, ax_j = fig.subplots(2, 1, sharex=True)
    steps = sorted({r["control_step_s"] for rows in groups.values() for r in rows})
    for i, (label, rows) in enumerate(groups.items()):
        rows = sorted(rows, key=lambda r: r["control_step_s"])
        x = [r["control_step_s"] for r in rows]
        colour = f"C{i % 10}"
        ax_f.plot(x, [r["fuel_g"] for r in rows], marker="o", color=colour, label=label or None)
        ax_j.plot(x, [r["objective"] for r in rows], marker="s", color=colour, label=label or None)
        for r in rows:
            if r.get("genes"):
                ax_f.annotate(f"{int(r['genes'])} genes", (r["control_step_s"], r["fuel_g"]), textcoords="offset points",
                              xytext=(0, 6), ha="center", fontsize=7)
    ax_f.set_xscale("log", base=2)
    ax_j.set_xticks(steps, [f"{v:g}" for v in steps])
    ax_j.minorticks_off()
    ax_f.set_ylabel("fuel [g]")
    ax_j.set_ylabel("objective J (Eq. 3.16) [-]")
    ax_j.set_xlabel("control time step: gene hold × cycle step [s]")
    ax_f.set_title("time-step independence of the optimized result")
    if any(groups):
        ax_f.legend(fontsize=7)
    ax_f.margins(y=0.2)
    fig.tight_layout()
    return fig


def time_independence_rows(source) -> dict[str, list[dict]]:
    """From a study's store: the finished cases that differ only in ``hold_steps`` (same vehicle,
    cycle, method, target, start, model and seed; two or more time steps), grouped by what they
    share: {label: [{"hold", "genes", "control_step_s", "fuel_g", "objective", "final_soc"}]}."""
    frame = _finished(_frame_of(source))
    groups: dict[tuple, list[dict]] = {}
    for r in frame.to_dict("records"):
        d, info = r["definition"], r["method_info"] or {}
        if d["architecture"] == "conventional" or not _number(r["objective"]):
            continue
        key = (d["vehicle"], d["cycle"], d["method"], _target(r), d["start"], d["model"], d.get("seed"))
        hold = d["hold_steps"]
        groups.setdefault(key, []).append({
            "hold": hold, "genes": info.get("genes"), "control_step_s": info.get("control_step_s", float(hold)),
            "fuel_g": r["fuel_g"], "objective": r["objective"], "final_soc": r["final_soc"]})
    out = {}
    for (vehicle, cycle, method, target, start, model, seed), rows in groups.items():
        if len({r["hold"] for r in rows}) < 2:
            continue
        parts = [vehicle, cycle, _METHOD_LABEL.get(method, method), target, start]
        parts += [model] if model != "full" else []
        parts += [f"seed {seed}"] if seed is not None else []
        out[" · ".join(parts)] = rows
    return out


def strategy_gaps(rows):
    """Thesis Tab. 5.2 at a glance: each method's gap to DP [%] per case (rows of
    :func:`hevcpp.strategy_comparison` or :func:`gaps_to_dp`), one group of bars per vehicle,
    cycle and target. The case labels are one line each, upright (a slanted label's box reaches
    under its neighbours'), and the figure widens with the cases, so that they never overlap."""
    cases = list(dict.fromkeys((r["vehicle"], r["cycle"], r["target"]) for r in rows))
    methods = [m for m in dict.fromkeys(r["method"] for r in rows) if m != "DP"]
    gap = {(r["vehicle"], r["cycle"], r["target"], r["method"]): r["gap_pct"] for r in rows}
    fig = _figure(figsize=(max(8.0, 0.35 * len(cases) * max(len(methods), 2) ** 0.5 + 2), 6.0))
    ax = fig.subplots()
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(cases))
    for i, m in enumerate(methods):
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, [gap.get((*c, m), np.nan) for c in cases], width, label=m)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xticks(x, [" · ".join(str(p) for p in c if p) for c in cases], fontsize=8, rotation=90)
    ax.set_xlim(-0.6, len(cases) - 0.4)
    ax.set_xlabel("vehicle · cycle · target")
    ax.set_ylabel("gap to DP [%]")
    ax.legend(ncol=min(len(methods), 6), fontsize=8)
    fig.tight_layout()
    return fig


def recalibration(result, reference=None, achieved=None):
    """On-road recalibration (thesis Fig. 4.19/4.20, :func:`hevcpp.recalibrate_on_road`): the
    SOC-steering coefficient chosen at each search over time; the final SOC and the fuel on the
    achieved cycle with and without recalibration, against the SOC target; and, given the
    ``reference`` and ``achieved`` problems, the speed of the cycle the strategy was calibrated on
    beside the one driven."""
    w, wo = result.with_recalibration, result.without_recalibration
    has_cycles = reference is not None and achieved is not None
    fig = _figure(figsize=(11, 7.5 if has_cycles else 4.2))
    grid = fig.add_gridspec(2 if has_cycles else 1, 3, height_ratios=[1, 1] if has_cycles else [1])
    row = 0
    if has_cycles:
        ax_v = fig.add_subplot(grid[0, :])
        for problem, label, colour in ((reference, "reference (calibrated on)", "0.5"),
                                       (achieved, "achieved (driven)", "black")):
            cycle = problem.cycle
            ax_v.plot(np.arange(cycle.samples) * cycle.dt, cycle.speed_m_s * 3.6, color=colour, lw=0.9, label=label)
        ax_v.set_xlabel("time [s]")
        ax_v.set_ylabel("speed [km/h]")
        ax_v.legend(fontsize=8, loc="upper left")
        ax_v.set_title("the cycle the strategy was calibrated on and the one driven")
        row = 1
    ax_c = fig.add_subplot(grid[row, :2])
    ax_c.step(result.time_s, result.coefficient, where="post", color="tab:blue", marker=".", label="chosen")
    ax_c.set_xlabel("time on the achieved cycle [s]")
    ax_c.set_ylabel("SOC-steering coefficient [-]")
    ax_c.set_title(f"the coefficient each search chose ({len(result.coefficient)} searches, "
                   f"{result.strategy_runs} strategy runs)")
    ax_s = fig.add_subplot(grid[row, 2])
    labels = ["without", "with"]
    bars = ax_s.bar(labels, [wo.final_soc, w.final_soc], color=["0.65", "tab:blue"], width=0.6)
    for bar, e in zip(bars, (wo, w)):
        ax_s.annotate(f"{e.fuel_kg * 1e3:.0f} g fuel", (bar.get_x() + bar.get_width() / 2, bar.get_height()),
                      ha="center", va="bottom", fontsize=7)
    target = getattr(reference, "soc_target", None)
    if target is not None and _number(target):
        ax_s.axhline(target, color="tab:green", lw=1.2, ls="--", label=f"target {target:.3f}")
        ax_s.legend(fontsize=7, loc="lower right")
    values = [wo.final_soc, w.final_soc] + ([target] if target is not None and _number(target) else [])
    spread = max(max(values) - min(values), 0.01)
    ax_s.set_ylim(min(values) - 0.6 * spread, max(values) + 0.6 * spread)
    ax_s.set_xlabel("recalibration")
    ax_s.set_ylabel("final SOC [-]")
    ax_s.set_title("final SOC (and fuel)")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ time histories, from a run or the store

ENGINE_MODES = ("off", "idle", "drive", "slip")  # hev::EngineMode's values 0..3


class _HistoryView:
    """A stored history ({field: array}, :func:`hevcpp.study.load_history`) read like a History."""

    def __init__(self, arrays: dict):
        self._arrays = arrays

    def __getattr__(self, name):
        try:
            return self._arrays[name]
        except KeyError:
            raise AttributeError(name) from None


class StoredCase:
    """One finished case of a study's store, read like a :class:`Run` by the plots: ``history``,
    ``audit`` (a dict), ``totals`` (a dict), ``method_info`` (a dict), ``convergence`` (the GA's,
    {field: array}; None without a GA), ``car`` (loaded again from the case's vehicle; None
    where it cannot be) and ``label``."""

    def __init__(self, folder, case_id: str):
        from .study.store import load, load_convergence, load_history

        frame = load(folder)
        rows = frame[frame["case_id"] == case_id]
        if rows.empty:
            from . import _core

            raise _core.InputError(f"{folder}: case_id: {case_id}: no such case in the store")
        row = rows.iloc[0]
        self.case_id, self.label, self.definition = case_id, row["label"] or case_id, row["definition"]
        self.audit, self.totals = row["audit"] or {}, row["totals"] or {}
        self.method_info = row["method_info"] or {}
        has_history = isinstance(row["history_file"], str)
        self.history = _HistoryView(load_history(folder, case_id)) if has_history else None
        self.convergence = load_convergence(folder, case_id)
        self.car = self._car(folder)

    def _car(self, folder):
        from .simulation import load_vehicle
        from .study.store import Store

        name = self.definition["vehicle"]
        with Store(folder, create=False) as store:
            study_path = store.meta().get("study_path") or ""
        from pathlib import Path

        for candidate in (name, str(Path(study_path).parent / name)):
            try:
                return load_vehicle(candidate)
            except (ValueError, OSError):
                continue
        return None


def case(folder, case_id: str) -> StoredCase:
    """A finished case of the store in ``folder``, for :func:`time_history`,
    :func:`operating_density`, :func:`energy_sankey`, :func:`convergence` (BO, GA calibrations)
    and :func:`oop_efficiencies` (series cars)."""
    return StoredCase(folder, case_id)


def _history_of(source):
    if isinstance(source, dict):
        return _HistoryView(source)
    history = getattr(source, "history", source)
    if history is None or not hasattr(history, "time_s"):
        raise ValueError("this plot needs a time history (simulate(..., history=True), or a stored case)")
    return history


def _title_of(source, title: str) -> str:
    if title:
        return title
    if isinstance(source, StoredCase):
        return source.label
    car, cycle = getattr(source, "car", None), getattr(source, "cycle", None)
    if car is not None and cycle is not None:
        return f"{car.name} on {cycle.name}"
    return ""


def time_history(source, title: str = ""):
    """Speed, powers, SOC, engine mode and gear over time (thesis Fig. 4.3/4.11) of a :class:`Run`,
    a benchmark-optimizer result, a History, a stored case (:func:`case`) or a history dict. The
    SOC panel is left out for a car without a battery (a constant SOC), the gear panel for one without a gearbox
    in use (a series hybrid), so that no panel is empty."""
    h = _history_of(source)
    t = np.asarray(h.time_s)
    soc = np.asarray(h.soc, dtype=float)
    gear = np.asarray(h.gear)
    # a conventional car's history holds a constant (or NaN) SOC and no battery power
    has_battery = np.isfinite(soc).any() and (np.nanmax(soc) > np.nanmin(soc) or np.any(np.asarray(h.battery_power_w)))
    panels = ["speed", "power"] + (["soc"] if has_battery else []) + ["mode"] + \
             (["gear"] if (gear > 0).any() else [])
    ratios = {"speed": 2.0, "power": 2.0, "soc": 1.3, "mode": 0.9, "gear": 1.0}
    fig = _figure(figsize=(10, 1.7 * sum(ratios[p] for p in panels) + 0.8))
    axes = dict(zip(panels, np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, gridspec_kw={
        "height_ratios": [ratios[p] for p in panels]}))))
    axes["speed"].plot(t, np.asarray(h.speed_m_s) * 3.6, color="black", lw=1.0)
    axes["speed"].set_ylabel("speed [km/h]")
    axes["speed"].set_title(_title_of(source, title))
    ax = axes["power"]
    engine_power = np.asarray(h.engine_speed_rad_s) * np.asarray(h.engine_torque_nm)
    ax.plot(t, np.asarray(h.wheel_power_w) / 1e3, color="black", lw=0.8, label="wheel")
    ax.plot(t, engine_power / 1e3, color="tab:red", lw=0.8, label="engine (brake)")
    for name, colour, label in (("machine_power_w", "tab:orange", "machine (mech.)"),
                                ("battery_power_w", "tab:purple", "battery")):
        values = np.asarray(getattr(h, name), dtype=float)
        if np.any(values != 0):
            ax.plot(t, values / 1e3, color=colour, lw=0.8, label=label)
    ax.axhline(0, color="gray", lw=0.5)
    ax.set_ylabel("power [kW]")
    ax.legend(loc="upper left", fontsize=7, ncol=4)
    if "soc" in axes:
        axes["soc"].plot(t, soc, color="tab:green", lw=1.2)
        axes["soc"].set_ylabel("SOC [-]")
    ax = axes["mode"]
    ax.step(t, np.asarray(h.engine_mode), where="post", color="tab:red", lw=0.9)
    ax.set_yticks(range(len(ENGINE_MODES)), ENGINE_MODES, fontsize=7)
    ax.set_ylim(-0.4, len(ENGINE_MODES) - 0.6)
    ax.set_ylabel("engine mode [-]")
    if "gear" in axes:
        axes["gear"].step(t, gear, where="post", color="tab:blue", lw=0.9)
        axes["gear"].set_ylabel("gear [-]")
    axes[panels[-1]].set_xlabel("time [s]")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ operating points over the maps


def _specific_map(engine, rate_kg_s):
    """A map [kg/s] over the engine's grid as g/kWh of brake work (NaN at no load and above full load)."""
    w, t = np.meshgrid(engine.speed_axis, engine.torque_axis, indexing="ij")
    power = w * t
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(power > 1.0, np.asarray(rate_kg_s) * 3.6e9 / power, np.nan)
    out[t > np.asarray(engine.full_load_torque)[:, None]] = np.nan
    return out


def _ratio_levels(values, ratios=(1.02, 1.05, 1.1, 1.2, 1.35, 1.6, 2.0, 2.6, 3.5)):
    """Contour levels at fixed ratios to the map's minimum: dense near the optimum, sparse where
    the map climbs steeply towards no load (evenly spaced levels all crowd there)."""
    finite = values[np.isfinite(values)]
    lo, hi = float(finite.min()), float(finite.max())
    return [lo * r for r in ratios if lo * r < hi]


def _overlaps(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def _declutter(fig, ax, texts) -> list:
    """Removes the labels that overlap a label kept before them or leave the axes; returns the kept."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    kept, boxes = [], []
    for text in texts:
        box = text.get_window_extent(renderer)
        inside = frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
        if inside and not any(_overlaps(box, other) for other in boxes):
            kept.append(text)
            boxes.append(box)
        else:
            text.remove()
    return kept


def operating_density(source, engine=None, *, bins=(36, 28), title: str = ""):
    """Where the engine ran and for how long (thesis Fig. 4.4/4.9): the time [s] spent in each
    speed × torque cell while running, over the BSFC map (left) and the BSNOx map (right) with a
    colour bar. ``source``: a :class:`Run`, a stored case (:func:`case`) or a history (then
    ``engine`` is needed). Contour labels that would overlap are dropped."""
    h = _history_of(source)
    if engine is None:
        car = getattr(source, "car", None)
        engine = getattr(car, "engine", None)
    if engine is None:
        raise ValueError("operating_density needs the engine (a run, a stored case whose vehicle loads, or engine=)")
    rpm = np.asarray(engine.speed_axis) * RPM_PER_RAD_S
    torque = np.asarray(engine.torque_axis)
    t = np.asarray(h.time_s, dtype=float)
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 1.0))
    running = np.asarray(h.engine_mode) != 0
    x_edges = np.linspace(rpm.min(), rpm.max(), bins[0] + 1)
    y_edges = np.linspace(min(0.0, float(np.min(engine.motoring_torque))), float(np.max(engine.full_load_torque)),
                          bins[1] + 1)
    density, _, _ = np.histogram2d(np.asarray(h.engine_speed_rad_s)[running] * RPM_PER_RAD_S,
                                   np.asarray(h.engine_torque_nm)[running], bins=(x_edges, y_edges),
                                   weights=dt[running])
    density = np.ma.masked_equal(density, 0.0)
    vmax = max(float(density.max()) if density.count() else 1.0, 1e-9)

    fig = _figure(figsize=(13, 5.2))
    axes = fig.subplots(1, 2, sharey=True)
    maps = (("BSFC", _specific_map(engine, engine.fuel_map_kg_s)), ("BSNOx", _specific_map(engine, engine.nox_map_kg_s)))
    mesh = None
    label_sets = []
    for ax, (name, values) in zip(axes, maps):
        mesh = ax.pcolormesh(x_edges, y_edges, density.T, cmap="Reds", vmin=0.0, vmax=vmax, shading="flat")
        if np.isfinite(values).any():
            contour = ax.contour(rpm, torque, values.T, levels=_ratio_levels(values), colors="0.25",
                                 linewidths=0.7)
            fmt = "%.0f" if name == "BSFC" else "%.2g"
            texts = ax.clabel(contour, fmt=fmt, fontsize=7, inline=False)
            for text in texts:
                text.set_bbox({"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none", "alpha": 0.8})
            label_sets.append((ax, texts))
        ax.plot(rpm, engine.full_load_torque, color="black", lw=1.5, label="full load")
        ax.plot(rpm, engine.motoring_torque, color="gray", lw=1.0, ls="--", label="motoring")
        ax.set_xlabel("engine speed [rpm]")
        ax.set_title(f"{name} [g/kWh]")
        ax.legend(loc="upper right", fontsize=7)
    axes[0].set_ylabel("brake torque [N·m]")
    fig.suptitle(_title_of(source, title) or engine.name)
    fig.tight_layout()
    bar = fig.colorbar(mesh, ax=list(axes), pad=0.015, fraction=0.03)
    bar.set_label("time while running [s per cell]")
    for ax, texts in label_sets:
        _declutter(fig, ax, texts)
    return fig


# ------------------------------------------------------------------ the series car's optimal operating line

OOP_NOX_HEATING_VALUE = 220e6  # Q_NOx [J/kg] of the NOx-equivalent efficiency (Eq. 4.7; OopOptions' default)


def _series_car(source):
    from . import _core

    car = getattr(source, "car", source)
    if isinstance(car, str):
        from .simulation import load_vehicle

        car = load_vehicle(car)
    if not isinstance(car, _core.SeriesCar):
        raise ValueError("oop_efficiencies needs a series car (a SeriesCar, its preset or file, a run or a stored case "
                         f"of one; got {type(car).__name__})")
    return car


def oop_lines(source) -> dict:
    """The optimal operating lines (dω/dt = 0, hot engine) of a series car for the fuel and the
    NOx target (where the engine has a NOx map), from the OOP cubes the car's problems use:
    {target: the cube's ``line``}."""
    from . import _core

    car = _series_car(source)
    lines = {}
    for target in (_core.OopTarget.fuel, _core.OopTarget.nox):
        if target == _core.OopTarget.nox and not np.any(np.asarray(car.engine.nox_map_kg_s) > 0):
            continue  # an engine without a NOx map (the SI engines) has no NOx line
        lines[target.name] = _core.OopCube.cached(car.engine, car.generator, car.oop_options(target)).line
    return lines


def oop_efficiencies(source, title: str = ""):
    """Efficiencies along the series car's optimal operating line against the electric power
    delivered (thesis Fig. 4.24), for the fuel target (left) and the NOx target (right): the
    engine's (P_ICE over the fuel's, or the NOx-equivalent, power), the generator's
    (P_EM2,el/P_ICE) and the two combined (P_EM2,el over the fuel's or the NOx-equivalent power,
    Eq. 4.7 with Q_NOx = 220 MJ/kg). The NOx line's fuel efficiency combined is drawn dashed: what
    the NOx target costs in fuel. An engine without a NOx map has the fuel panel only. ``source``: a SeriesCar, its preset or file, a run or a stored
    case of one."""
    car = _series_car(source)
    lines = oop_lines(car)
    lhv = car.engine.lhv_j_per_kg
    fig = _figure(figsize=(6.5 * len(lines), 4.8))
    axes = np.atleast_1d(fig.subplots(1, len(lines)))
    for ax, (target, line) in zip(axes, lines.items()):
        run = np.asarray(line["engine_power_w"]) > 0  # the idle end of the line delivers nothing
        p_el = np.asarray(line["electric_power_w"])[run] / 1e3
        p_ice = np.asarray(line["engine_power_w"])[run]
        fuel = np.asarray(line["fuel_rate_kg_s"])[run]
        generator = np.asarray(line["generator_efficiency"])[run]
        if target == "fuel":
            source_power, kind = fuel * lhv, "fuel"
        else:
            source_power, kind = np.asarray(line["nox_rate_kg_s"])[run] * OOP_NOX_HEATING_VALUE, "NOx-equivalent"
        with np.errstate(divide="ignore", invalid="ignore"):
            engine = p_ice / source_power
            combined = p_el * 1e3 / source_power
            combined_fuel = p_el * 1e3 / (fuel * lhv)
        ax.plot(p_el, generator, color="tab:orange", lw=1.4, label="generator EM2: P_el / P_ICE")
        if target == "fuel":
            ax.plot(p_el, engine, color="tab:red", lw=1.4, label="engine: P_ICE / (ṁ_fuel·Q_HV)")
            ax.plot(p_el, combined, color="black", lw=1.8, label="combined: P_el / (ṁ_fuel·Q_HV)")
            ax.set_ylabel("efficiency [-]")
        else:
            ax2 = ax.twinx()
            ax2.plot(p_el, engine, color="tab:red", lw=1.4, label="engine: P_ICE / (ṁ_NOx·Q_NOx)")
            ax2.plot(p_el, combined, color="black", lw=1.8, label="combined: P_el / (ṁ_NOx·Q_NOx)")
            ax2.set_ylabel("NOx-equivalent efficiency (Eq. 4.7) [-]")
            ax2.set_ylim(0, 1.4 * float(np.nanmax(engine[np.isfinite(engine)], initial=1.0)))
            ax.plot(p_el, combined_fuel, color="0.4", lw=1.2, ls="--", label="combined fuel: P_el / (ṁ_fuel·Q_HV)")
            ax.set_ylabel("efficiency [-] (generator, fuel)")
        # one legend for both scales, in the room above the curves (the efficiencies stay below 1)
        entries = [a.get_legend_handles_labels() for a in ([ax] if target == "fuel" else [ax, ax2])]
        ax.legend([h for e in entries for h in e[0]], [t for e in entries for t in e[1]], fontsize=7,
                  loc="upper center", ncol=2)
        ax.set_ylim(0, 1.35)
        ax.set_xlabel("electric power delivered P_EM2,el [kW]")
        ax.set_title(f"{target} target: {kind} efficiency along the OOP line")
    fig.suptitle(title or f"{car.name}: efficiencies on the optimal operating line (hot, dω/dt = 0)")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ the energy audit as a Sankey diagram

_POWERTRAIN_SINKS = (("engine_losses", "engine"), ("auxiliaries", "auxiliaries"), ("speed_changes", "speed changes"),
                     ("clutch_slip", "clutch slip"), ("gearbox_losses", "gearbox"),
                     ("final_drive_losses", "final drive"), ("machine_losses", "machines"),
                     ("battery_losses", "battery"), ("rotational", "stored: rotation"))
_ROAD_SINKS = (("friction_brakes", "friction brakes"), ("rolling", "rolling"), ("aero", "aero"),
               ("potential", "stored: height"), ("kinetic", "stored: speed"))
_SOURCES = (("fuel_chemical", "fuel"), ("battery_chemical", "battery (net)"), ("not_supplied", "not supplied"))


def _audit_of(source) -> dict:
    audit = getattr(source, "audit", source)
    if hasattr(audit, "to_dict"):
        audit = audit.to_dict()
    if not isinstance(audit, dict) or "fuel_chemical" not in audit:
        raise ValueError("energy_sankey needs an energy audit (a run, a stored case, an EnergyAudit or its dict)")
    return audit


def energy_sankey(source, title: str = ""):
    """The energy flow of one run (thesis Fig. 4.6) [MJ]: from fuel and battery (and energy not
    supplied) through the powertrain, less each of its losses, to the wheel, and at the wheel
    into brakes, rolling, aero and the change of stored energy: every term of the energy audit
    that is not zero. A negative term (a battery charged over the run) flows the other way."""
    from matplotlib.sankey import Sankey

    audit = _audit_of(source)
    sources = audit["fuel_chemical"] + audit["battery_chemical"] + audit["not_supplied"]
    scale_j = max(abs(sources), 1.0)
    tiny = 1e-6 * scale_j
    road = sum(audit[k] for k, _ in _ROAD_SINKS)

    def terms(entries, sign):
        return [(sign * audit[k] / 1e6, name) for k, name in entries if abs(audit[k]) > tiny]

    fig = _figure(figsize=(11, 7))
    ax = fig.add_subplot(xticks=[], yticks=[])
    sankey = Sankey(ax=ax, scale=1.0 / (scale_j / 1e6), unit=" MJ", format="%.2f", gap=0.5, offset=0.15,
                    margin=0.9, shoulder=0.03, head_angle=120)
    first = terms(_SOURCES, +1) + terms(_POWERTRAIN_SINKS, -1)
    flows = [f for f, _ in first] + [-road / 1e6]
    labels = [n for _, n in first] + ["to the wheel"]
    orientations = [0 if f > 0 else 0 for f in flows]
    # inputs from the left; the losses leave alternately up and down; the wheel's flow to the right
    # and neighbours on one side alternate short and long paths, so that their labels stagger
    outs = 0
    paths = [0.4] * len(flows)
    for i, f in enumerate(flows[:-1]):
        if f < 0:
            orientations[i] = 1 if outs % 2 == 0 else -1
            paths[i] = 0.25 + 0.5 * ((outs // 2) % 2)
            outs += 1
    orientations[-1] = 0
    sankey.add(flows=flows, labels=labels, orientations=orientations, pathlengths=paths,
               facecolor="#f4a259", edgecolor="0.3", label="powertrain", rotation=0)
    second = terms(_ROAD_SINKS, -1)
    flows2 = [road / 1e6] + [f for f, _ in second]
    labels2 = [None] + [n for _, n in second]
    orientations2 = [0] + [(1 if i % 2 == 0 else -1) if i < len(second) - 1 else 0 for i in range(len(second))]
    sankey.add(flows=flows2, labels=labels2, orientations=orientations2, pathlengths=[0.4] * len(flows2),
               prior=0, connect=(len(flows) - 1, 0), facecolor="#8cb369", edgecolor="0.3", label="at the wheel")
    diagrams = sankey.finish()
    ax.set_adjustable("box")  # equal aspect by the box, the limits Sankey chose kept (no datalim warning)
    for d in diagrams:
        for text in d.texts:
            text.set_fontsize(8)
    ax.legend(loc="lower left", fontsize=8)
    residual = audit.get("residual", 0.0)
    ax.set_title((_title_of(source, title) + "\n" if _title_of(source, title) else "") +
                 f"energy flow [MJ]; closure {audit.get('closure_rel', float('nan')):.1e}, "
                 f"residual {residual / 1e6:+.3f} MJ")
    ax.set_xlabel("energy [MJ] (flow widths to scale)")
    for side in ax.spines.values():
        side.set_visible(False)
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------ from a study's store


def _frame_of(source):
    if hasattr(source, "columns"):
        return source
    from .study.store import load

    return load(source)


def _finished(frame):
    return frame[(frame["status"] == "ok") & frame["in_plan"]]


def _target(row) -> str:
    """A case's target; the rule-based cases have none (SQL NULL, NaN in the frame): fuel."""
    return row["target"] if isinstance(row["target"], str) else "fuel"


def _number(value) -> bool:
    return isinstance(value, (int, float)) and bool(np.isfinite(value))


_METHOD_ORDER = ("bo", "dp", "tlm-tot", "tlm-rec", "tlst", "ecms", "aecms", "rule")
_METHOD_LABEL = {"bo": "BO", "dp": "DP", "tlm-tot": "TLM TOT", "tlm-rec": "TLM REC", "tlst": "TLST", "ecms": "ECMS",
                 "aecms": "A-ECMS", "rule": "rule"}


def wtw_bars(source, *, method: str | None = None, cycle: str = "nedc", start: str = "cold"):
    """Well-to-wheel CO2 [g/km] under the fuel target and NOx [mg/km] under the NOx target of
    each hybrid beside its declared baselines, the conventional car without and with
    Stop&Start (thesis Fig. 4.8/4.10), from a study's store (a folder or :func:`hevcpp.study.load`'s
    frame). ``method``: whose hybrid results (default: the first of BO, DP, ... the store has).
    Each hybrid bar is marked with its change against the first baseline [%]."""
    frame = _finished(_frame_of(source))
    by_id = {r["case_id"]: r for r in frame.to_dict("records")}
    here = [r for r in by_id.values() if r["cycle"] == cycle and r["start"] == start and r["baselines"]]
    if method is None:
        present = {r["method"] for r in here}
        method = next((m for m in _METHOD_ORDER if m in present), None)
    here = [r for r in here if r["method"] == method]
    if not here:
        raise ValueError(f"wtw_bars: no finished hybrid case with baselines on {cycle}, {start} start"
                         + (f", method {method}" if method else ""))
    names = list(dict.fromkeys(n for r in here for n in r["baselines"]))
    panels = (("fuel", "co2_wtw_g_per_km", "WTW CO2 [g/km]"), ("nox", "nox_mg_per_km", "NOx [mg/km]"))
    panels = [p for p in panels if any(_target(r) == p[0] for r in here)]
    fig = _figure(figsize=(max(8.0, 1.1 * len({r["vehicle"] for r in here}) + 3), 4.2 * len(panels)))
    axes = np.atleast_1d(fig.subplots(len(panels), 1))
    colours = ["0.55", "0.8", "0.35", "0.65"]
    for ax, (target, quantity, ylabel) in zip(axes, panels):
        groups: dict[str, list] = {}
        for r in here:
            if _target(r) == target and _number(r[quantity]):
                groups.setdefault(r["vehicle"], []).append(r)
        vehicles = sorted(groups)
        width = 0.8 / (len(names) + 1)
        x = np.arange(len(vehicles))
        for j, name in enumerate(names):
            values = []
            for v in vehicles:
                ref = by_id.get(groups[v][0]["baselines"].get(name))
                values.append(ref[quantity] if ref is not None and _number(ref[quantity]) else np.nan)
            ax.bar(x + (j - len(names) / 2) * width, values, width, color=colours[j % len(colours)],
                   label=f"baseline: {name}")
        hybrid = [float(np.mean([r[quantity] for r in groups[v]])) for v in vehicles]
        bars = ax.bar(x + (len(names) / 2) * width, hybrid, width, color="tab:green",
                      label=f"hybrid ({_METHOD_LABEL.get(method, method)})")
        for bar, v, value in zip(bars, vehicles, hybrid):
            ref = by_id.get(groups[v][0]["baselines"].get(names[0]))
            if ref is not None and _number(ref[quantity]) and ref[quantity] > 0:
                ax.annotate(f"{100 * (value / ref[quantity] - 1):+.0f} %", (bar.get_x() + bar.get_width() / 2,
                            bar.get_height()), ha="center", va="bottom", fontsize=7)
        ax.set_xticks(x, vehicles, fontsize=8, rotation=25, ha="right", rotation_mode="anchor")
        ax.set_xlabel("hybrid vehicle")
        ax.set_ylabel(ylabel)
        ax.set_ylim(0, 1.3 * max(ax.get_ylim()[1], 1e-9))  # room for the legend above the bars
        ax.set_title(f"{ylabel.split(' [')[0]} under the {target} target, {cycle}, {start} start")
        ax.legend(fontsize=7, ncol=len(names) + 1)
    fig.tight_layout()
    return fig


def gaps_to_dp(source) -> list[dict]:
    """Each method's gap to DP [%] of the target's quantity (WTW CO2 under the fuel target, NOx
    under the NOx target), per vehicle, cycle, start and target of a study's store that has a DP
    case; seeds averaged. Rows for :func:`strategy_gaps`."""
    frame = _finished(_frame_of(source))
    quantity = {"fuel": "co2_wtw_g_per_km", "nox": "nox_mg_per_km"}
    values: dict[tuple, list] = {}
    for r in frame.to_dict("records"):
        target = _target(r)
        q = r[quantity[target]]
        if r["method"] == "rule" and r["definition"]["architecture"] == "conventional":
            continue
        if _number(q):
            values.setdefault((r["vehicle"], r["cycle"], r["start"], target, r["method"]), []).append(q)
    means = {k: float(np.mean(v)) for k, v in values.items()}
    rows = []
    for (vehicle, cycle, start, target, method), value in means.items():
        dp = means.get((vehicle, cycle, start, target, "dp"))
        if dp is None or dp <= 0:
            continue
        rows.append({"vehicle": vehicle, "cycle": cycle if start == "cold" else f"{cycle} ({start})",
                     "target": target, "method": _METHOD_LABEL.get(method, method),
                     "gap_pct": 100.0 * (value / dp - 1.0)})
    order = {m: i for i, m in enumerate(_METHOD_LABEL.values())}
    rows.sort(key=lambda r: (r["target"] != "fuel", r["vehicle"], r["cycle"], order.get(r["method"], 99)))
    return rows


def combustion_noise_history(source, *, window_s: float = 195.0, title: str = "first ECE"):
    """Thesis Fig. 4.45: ΔCN [dB] over the first ``window_s`` seconds (NEDC: the first ECE) for
    each case, with the vehicle speed beneath. ``source``: the rows of
    :func:`hevcpp.studies.noise_study` (each with its ``history``) or a mapping label → History.
    One line per case, labelled by it; the baseline drawn black."""
    items = source.items() if isinstance(source, dict) else [(r["case"], r["history"]) for r in source]
    items = list(items)
    if not items:
        raise ValueError("combustion_noise_history: no cases to draw")
    fig = _figure(figsize=(10, 6))
    ax_n, ax_v = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for label, h in items:
        t = np.asarray(h.time_s)
        keep = t < window_s
        baseline = label == "baseline"
        ax_n.plot(t[keep], np.asarray(h.combustion_noise_delta_db)[keep], label=label,
                  color="black" if baseline else None, lw=1.4 if baseline else 1.0)
    t = np.asarray(items[0][1].time_s)
    keep = t < window_s
    ax_v.plot(t[keep], np.asarray(items[0][1].speed_m_s)[keep] * 3.6, color="0.4", lw=1.0)
    ax_n.set_ylabel("ΔCN [dB]")
    ax_n.set_title(f"combustion noise above the reference level, {title}")
    ax_n.legend(fontsize=8)
    ax_v.set_ylabel("speed [km/h]")
    ax_v.set_xlabel("time [s]")
    fig.tight_layout()
    return fig


def noise_calibration_sweep(rows):
    """Thesis Fig. 4.46: fuel (left) and NOx (middle) reduction [%] against the noise term's
    weight c6, one line per (a, v_limit) case (rows of :func:`hevcpp.studies.noise_sweep`), and
    (right, beyond the thesis' figure) the first ECE's ΔCN peak in gears 1–2 [dB] it leaves."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    if not cases:
        raise ValueError("noise_calibration_sweep: no rows to draw")
    fig = _figure(figsize=(14, 4.5))
    axes = fig.subplots(1, 3, sharex=True)
    panels = (("fuel_reduction_pct", "fuel reduction [%]", "fuel consumption"),
              ("nox_reduction_pct", "NOx reduction [%]", "NOx emissions"),
              ("dcn_peak_db", "ΔCN peak, 1st ECE, gears 1-2 [dB]", "combustion noise"))
    for case in cases:
        mine = sorted((r for r in rows if r["case"] == case), key=lambda r: r["c6"])
        for ax, (key, _, _) in zip(axes, panels):
            ax.plot([r["c6"] for r in mine], [r[key] for r in mine], marker="o", ms=3, label=case)
    for ax, (_, ylabel, title) in zip(axes, panels):
        ax.set_xscale("symlog", linthresh=0.1)
        ax.set_xlabel("noise weight c6 [-]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.axhline(0.0, color="black", lw=0.6)
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    return fig


def fuel_reduction_bars(rows):
    """Thesis Fig. 4.42: fuel reduction [%] against the conventional car per cycle, one bar per
    method (rows of :func:`hevcpp.studies.bas_fuel_study`: ``cycle``, ``method``,
    ``fuel_reduction_pct``)."""
    cycles = list(dict.fromkeys(r["cycle"] for r in rows))
    methods = list(dict.fromkeys(r["method"] for r in rows))
    if not cycles:
        raise ValueError("fuel_reduction_bars: no rows to draw")
    value = {(r["cycle"], r["method"]): r["fuel_reduction_pct"] for r in rows}
    fig = _figure(figsize=(max(7.0, 1.6 * len(cycles) + 2), 4.5))
    ax = fig.subplots()
    width = 0.8 / len(methods)
    x = np.arange(len(cycles))
    for i, m in enumerate(methods):
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, [value.get((c, m), np.nan) for c in cycles], width, label=m)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xticks(x, cycles)
    ax.set_xlabel("cycle")
    ax.set_ylabel("fuel reduction [%]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig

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
    ax_g.set_ylabel("gear (0 = neutral)")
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
    """Best-so-far, mean and worst J per generation of a benchmark-optimizer run (thesis Fig. 4.2)."""
    h = result.convergence
    fig = _figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    ax.plot(h["generation"], h["best_so_far"], color="tab:green", lw=1.5, label="best so far")
    ax.plot(h["generation"], h["mean"], color="tab:blue", lw=1.0, label="population mean")
    ax.set_yscale("log")
    ax.set_xlabel("generation")
    ax.set_ylabel("objective J (Eq. 3.16)")
    ax.legend()
    ax.set_title(f"benchmark optimizer: {result.ga.evaluations} evaluations in {result.ga.wall_seconds:.1f} s")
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


def time_independence(table):
    """Objective and fuel against the number of genes (thesis Fig. 3.17) from
    :func:`hevcpp.time_independence`."""
    fig = _figure(figsize=(7, 4.5))
    ax = fig.add_subplot()
    genes = [row["genes"] for row in table]
    ax.plot(genes, [row["fuel_g"] for row in table], marker="o", color="tab:red", label="fuel [g]")
    ax.set_xscale("log")
    ax.set_xlabel("genes (control held over `hold` steps)")
    ax.set_ylabel("fuel [g]")
    ax.legend()
    fig.tight_layout()
    return fig


def strategy_gaps(rows):
    """Thesis Tab. 5.2 at a glance: each method's gap to DP [%] per case (rows of
    :func:`hevcpp.strategy_comparison`), one group of bars per vehicle, cycle and target."""
    cases = list(dict.fromkeys((r["vehicle"], r["cycle"], r["target"]) for r in rows))
    methods = [m for m in dict.fromkeys(r["method"] for r in rows) if m != "DP"]
    gap = {(r["vehicle"], r["cycle"], r["target"], r["method"]): r["gap_pct"] for r in rows}
    fig = _figure(figsize=(max(8.0, 0.9 * len(cases) + 2), 5))
    ax = fig.subplots()
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(cases))
    for i, m in enumerate(methods):
        ax.bar(x + (i - (len(methods) - 1) / 2) * width, [gap.get((*c, m), np.nan) for c in cases], width, label=m)
    ax.axhline(0.0, color="black", lw=0.8)
    ax.set_xticks(x, [f"{v}\n{c}\n{t}" for v, c, t in cases], fontsize=7)
    ax.set_ylabel("gap to DP [%]")
    ax.legend(ncol=len(methods), fontsize=8)
    fig.tight_layout()
    return fig


def recalibration(result):
    """On-road recalibration (:func:`hevcpp.recalibrate_on_road`): the SOC-steering coefficient
    chosen at each search."""
    fig = _figure(figsize=(9, 3.5))
    ax = fig.subplots()
    ax.step(result.time_s, result.coefficient, where="post", color="tab:blue")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("coefficient")
    w, wo = result.with_recalibration, result.without_recalibration
    ax.set_title(f"final SOC {wo.final_soc:.3f} without, {w.final_soc:.3f} with recalibration")
    fig.tight_layout()
    return fig

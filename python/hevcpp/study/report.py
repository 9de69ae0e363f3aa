"""``hevsim study report DIR``: one self-contained HTML file of a study's results.

Everything is inside the file: the figures as base64 PNG, the tables of ``study show``, the study
file and the versions that made the report. No script, no style sheet or font from elsewhere, so
that the file opens the same anywhere, mailed or archived.
"""
from __future__ import annotations

import base64
import html
import io
import platform
import sys
import time
from os import PathLike
from pathlib import Path

from .tables import TITLES, _cell, _header, tables
from .store import Store, load

_METHOD_PREFERENCE = ("bo", "dp", "ecms", "tlm-tot", "tlm-rec", "tlst", "aecms", "rule")
_STYLE = """
body { font-family: sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.8em 0; }
th, td { border: 1px solid #bbb; padding: 2px 6px; text-align: right; }
th { background: #eee; } td:first-child, th:first-child { text-align: left; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
figure { margin: 1em 0; } figcaption { font-size: 0.9em; color: #555; }
img { max-width: 100%; height: auto; } .error { color: #a00; }
"""


def _png(fig, dpi: int = 80) -> str:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _figure(caption: str, make) -> str:
    """A figure as an <img> with a data: URI; a figure that cannot be drawn becomes a note."""
    try:
        data = _png(make())
    except Exception as e:  # noqa: BLE001 - one figure that fails leaves the rest of the report
        return f'<p class="error">{html.escape(caption)}: not drawn ({html.escape(type(e).__name__)}: ' \
               f'{html.escape(str(e))})</p>'
    return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _table(rows: list[dict], title: str) -> str:
    out = [f"<h3>{html.escape(title)}</h3>"]
    if not rows:
        return out[0] + "<p>(no finished cases with a baseline)</p>"
    columns = list(rows[0])
    out.append("<table><thead><tr>" + "".join(f"<th>{html.escape(_header(c))}</th>" for c in columns)
               + "</tr></thead><tbody>")
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(_cell(r.get(c), c))}</td>" for c in columns) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    from .. import _core

    out = {"hevcpp": _core.__version__, "Python": sys.version.split()[0], "platform": platform.platform()}
    for name in ("numpy", "pandas", "matplotlib"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def _showcase_cases(frame, limit: int) -> list[dict]:
    """One finished case with a history per vehicle (the first method of _METHOD_PREFERENCE it
    ran, fuel target first): the cases whose time history, operating points and energy flow
    the report draws."""
    ok = frame[(frame["status"] == "ok") & frame["in_plan"] & frame["history_file"].notna()]
    rank = {m: i for i, m in enumerate(_METHOD_PREFERENCE)}
    chosen: dict[str, dict] = {}
    for r in ok.to_dict("records"):
        target = r["target"] if isinstance(r["target"], str) else "fuel"
        key = (target != "fuel", rank.get(r["method"], 99))
        best = chosen.get(r["vehicle"])
        if best is None or key < best[0]:
            chosen[r["vehicle"]] = (key, r)
    return [r for _, r in list(chosen.values())[:limit]]


def _case_figures(folder, row: dict) -> str:
    from .. import plots

    label = row["label"]
    try:
        case = plots.case(folder, row["case_id"])
    except Exception as e:  # noqa: BLE001
        return f'<p class="error">{html.escape(label)}: {html.escape(str(e))}</p>'
    parts = [f"<h3>{html.escape(label)}</h3>",
             _figure(f"{label}: speed, powers, SOC, engine mode and gear over time", lambda: plots.time_history(case))]
    if case.car is not None:  # the engine's maps come from the vehicle file
        parts.append(_figure(f"{label}: time spent at each engine operating point over BSFC and BSNOx",
                             lambda: plots.operating_density(case)))
    parts.append(_figure(f"{label}: energy flow from fuel and battery to the wheel", lambda: plots.energy_sankey(case)))
    if case.convergence is not None:  # BO, a GA-calibrated strategy
        parts.append(_figure(f"{label}: GA convergence, the best, mean and worst individual of each generation",
                             lambda: plots.convergence(case)))
    if case.car is not None and type(case.car).__name__ == "SeriesCar":
        parts.append(_figure(f"{case.car.name}: engine, generator and combined efficiency along the optimal "
                             "operating line, fuel and NOx targets", lambda: plots.oop_efficiencies(case)))
    return "".join(parts)


def write_report(folder: str | PathLike, out: str | PathLike | None = None, *, max_cases: int = 12) -> Path:
    """Writes the report of the study in ``folder`` to ``out`` (default ``folder``/report.html):
    a summary of the cases, the tables, WTW CO2 and NOx against the baselines, the gaps to DP,
    the time-step independence where cases differ only in ``hold_steps``, and for one case per
    vehicle (at most ``max_cases``) its time history, operating points and energy flow, the GA's
    convergence (BO, GA calibrations) and a series car's efficiencies along its optimal
    operating line; the study file and the versions. Returns the path."""
    import matplotlib

    matplotlib.use("Agg")  # no display needed; only PNGs are made
    from .. import plots

    folder = Path(folder)
    frame = load(folder)
    with Store(folder, create=False) as store:
        meta = store.meta()
    name = meta.get("study_name") or folder.name
    ok = int((frame["status"] == "ok").sum())
    failed = frame[frame["status"] != "ok"]
    body = [f"<h1>Study {html.escape(name)}</h1>",
            f"<p>{html.escape(meta.get('study_description') or '')}</p>",
            f"<p>{len(frame)} cases stored: {ok} finished, {len(failed)} failed. Results folder: "
            f"<code>{html.escape(str(folder.resolve()))}</code>; report written "
            f"{html.escape(time.strftime('%Y-%m-%d %H:%M:%S %Z'))}.</p>"]
    if len(failed):
        body.append(_table([{"case": r["label"] or r["case_id"], "error": r["error"]}
                            for r in failed.to_dict("records")], "Failed cases"))

    body.append("<h2>Tables</h2>")
    for key, rows in tables(folder).items():
        body.append(_table(rows, TITLES[key]))

    body.append("<h2>Against the baselines</h2>")
    body.append(_figure("Well-to-wheel CO2 and NOx of each hybrid beside the conventional car without and with "
                        "Stop&Start (NEDC, cold start)", lambda: plots.wtw_bars(frame)))
    gaps = plots.gaps_to_dp(frame)
    if gaps:
        body.append(_figure("Each method's gap to DP of the target's quantity", lambda: plots.strategy_gaps(gaps)))
    if plots.time_independence_rows(frame):
        body.append("<h2>Time-step independence</h2>")
        body.append(_figure("Fuel and J of the cases that differ only in the control's time step (hold_steps)",
                            lambda: plots.time_independence(frame)))

    body.append("<h2>Cases</h2>")
    for row in _showcase_cases(frame, max_cases):
        body.append(_case_figures(folder, row))

    body.append("<h2>Study file</h2>")
    source = meta.get("study_source")
    body.append(f"<p><code>{html.escape(meta.get('study_path') or '')}</code></p>"
                f"<pre>{html.escape(source) if source else '(not stored)'}</pre>")
    body.append("<h2>Versions</h2>")
    body.append(_table([{"software": k, "version": v} for k, v in _versions().items()], "Made with"))

    page = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>Study {html.escape(name)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(body) + "\n</body></html>\n")
    path = Path(out) if out is not None else folder / "report.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(page, encoding="utf-8")
    tmp.replace(path)
    return path


__all__ = ["write_report"]

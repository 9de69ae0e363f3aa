"""Tables from a study's store: each case against its declared baselines, and the thesis'
Tab. 5.1 and Tab. 5.2 forms with the thesis' values beside ours where the case is the thesis'.

A reduction is 100·(case/baseline − 1) [%] of the target's quantity: well-to-wheel CO2 [g/km]
under the fuel target, NOx [mg/km] under the NOx target. The thesis' tables use each case's
first declared baseline (the study files list the conventional car without Stop&Start first).
Where a case ran with several seeds, its values are the seeds' mean.
"""
from __future__ import annotations

import math
from os import PathLike
from pathlib import Path

from . import thesis
from .store import load

QUANTITY = {"fuel": "co2_wtw_g_per_km", "nox": "nox_mg_per_km", None: "co2_wtw_g_per_km"}
METHOD_ORDER = ("bo", "dp", "tlm-tot", "tlm-rec", "tlst", "ecms", "aecms", "rule")
METHOD_LABEL = {"bo": "BO", "dp": "DP", "tlm-tot": "TLM TOT", "tlm-rec": "TLM REC", "tlst": "TLST", "ecms": "ECMS",
                "aecms": "A-ECMS", "rule": "rule"}


def _pct(value, base):
    if value is None or base is None or not (isinstance(base, float) and base > 0) or math.isnan(value):
        return None
    return 100.0 * (value / base - 1.0)


def _rows(frame) -> dict[str, dict]:
    ok = frame[(frame["status"] == "ok") & frame["in_plan"]]
    # pandas reads SQL NULL as NaN in mixed columns: back to None, seeds back to int
    records = [{k: None if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
               for r in ok.to_dict("records")]
    for r in records:
        r["seed"] = None if r["seed"] is None else int(r["seed"])
    return {r["case_id"]: r for r in records}


def reductions(frame) -> list[dict]:
    """One row per finished case that has a baseline: its totals and, per baseline, the CO2 and
    NOx reductions; ``thesis_pct`` the thesis' reduction of the target's quantity against the
    first baseline, where the thesis has the case."""
    rows = _rows(frame)
    out = []
    for r in rows.values():
        links = r["baselines"] or {}
        if not links:
            continue
        row = {k: r[k] for k in ("case_id", "vehicle", "cycle", "start", "target", "method", "seed")}
        row.update(co2_wtw_g_per_km=r["co2_wtw_g_per_km"], nox_mg_per_km=r["nox_mg_per_km"], fuel_g=r["fuel_g"],
                   final_soc=r["final_soc"])
        first = None
        for name, ref in links.items():
            base = rows.get(ref)
            row[f"co2_pct_vs_{name}"] = _pct(r["co2_wtw_g_per_km"], base and base["co2_wtw_g_per_km"])
            row[f"nox_pct_vs_{name}"] = _pct(r["nox_mg_per_km"], base and base["nox_mg_per_km"])
            first = first or (name, base)
        name, base = first
        quantity = QUANTITY[r["target"]]
        row["baseline"] = name
        row["target_pct"] = _pct(r[quantity], base and base[quantity])
        row["thesis_pct"] = None if base is None else thesis.reduction(
            r["vehicle"], r["target"] or "fuel", r["method"], r["cycle"], r["start"], base["vehicle"])
        out.append(row)
    return out


def _mean(values):
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(values) / len(values) if values else None


def _by_case(red: list[dict]) -> dict[tuple, dict]:
    """Seeds averaged: (vehicle, cycle, start, target, method) -> means."""
    groups: dict[tuple, list[dict]] = {}
    for r in red:
        groups.setdefault((r["vehicle"], r["cycle"], r["start"], r["target"], r["method"]), []).append(r)
    return {k: {f: _mean([r[f] for r in g]) for f in ("co2_wtw_g_per_km", "nox_mg_per_km", "target_pct", "final_soc")}
            | {"thesis_pct": g[0]["thesis_pct"], "seeds": len(g)} for k, g in groups.items()}


def tab_5_1(frame, *, cycle: str = "nedc", start: str = "cold", method: str = "bo") -> list[dict]:
    """Tab. 5.1's form: per car, CO2 under the fuel target and NOx under the NOx target with
    their reductions (``method``'s results; the thesis': the benchmark optimizer)."""
    rows = _rows(frame)
    means = _by_case(reductions(frame))
    cars: dict[str, dict] = {}
    for (vehicle, c, s, target, m), v in means.items():
        if c != cycle or s != start or m != method:
            continue
        row = cars.setdefault(vehicle, {"car": vehicle})
        t = target or "fuel"
        paper = thesis.TAB_5_1.get((vehicle, t), (None, None))
        key = "co2" if t == "fuel" else "nox"
        row[f"{key}"] = v["co2_wtw_g_per_km" if t == "fuel" else "nox_mg_per_km"]
        row[f"{key}_pct"] = v["target_pct"]
        row[f"thesis_{key}"], row[f"thesis_{key}_pct"] = paper
    baselines = {}
    for r in rows.values():
        d = r["definition"]
        if d["architecture"] == "conventional" and d["cycle"] == cycle and d["start"] == start:
            baselines[r["vehicle"]] = {"car": r["vehicle"], "co2": r["co2_wtw_g_per_km"], "nox": r["nox_mg_per_km"],
                                       "thesis_co2": thesis.BASELINES.get((r["vehicle"], "co2_wtw_g_per_km")),
                                       "thesis_nox": thesis.BASELINES.get((r["vehicle"], "nox_mg_per_km"))}
    columns = ("car", "co2", "co2_pct", "thesis_co2", "thesis_co2_pct", "nox", "nox_pct", "thesis_nox",
               "thesis_nox_pct")
    ordered = [*sorted(baselines.values(), key=lambda r: r["car"]), *[cars[k] for k in sorted(cars)]]
    return [{c: r.get(c) for c in columns} for r in ordered]


def tab_5_2(frame, *, cycle: str = "nedc", start: str = "cold") -> list[dict]:
    """Tab. 5.2's form: per hybrid and target, the reduction of each method (seeds' mean), with
    the thesis' beside it (``thesis_<method>``) where it has one."""
    means = _by_case(reductions(frame))
    methods = [m for m in METHOD_ORDER if any(k[4] == m and k[1] == cycle and k[2] == start for k in means)]
    table: dict[tuple, dict] = {}
    for (vehicle, c, s, target, m), v in means.items():
        if c != cycle or s != start:
            continue
        t = target or "fuel"
        row = table.setdefault((vehicle, t), {"car": vehicle, "target": t})
        row[m] = v["target_pct"]
        paper = thesis.TAB_5_2.get((vehicle, t), {}).get(m)
        if paper is not None or m in ("bo", "tlm-tot", "tlm-rec", "tlst"):
            row[f"thesis_{m}"] = paper
    methods = [m for m in methods if any(m in r for r in table.values())]
    columns = ["car", "target"]
    for m in methods:
        columns.append(m)
        if any(f"thesis_{m}" in r for r in table.values()):
            columns.append(f"thesis_{m}")
    order = sorted(table, key=lambda k: (k[1] != "fuel", k[0]))
    return [{c: table[k].get(c) for c in columns} for k in order]


def tables(folder: str | PathLike) -> dict[str, list[dict]]:
    """The study's tables: ``reductions`` (every case against every baseline), ``tab51`` and
    ``tab52`` (the thesis' forms, NEDC cold start)."""
    frame = load(folder)
    return {"reductions": reductions(frame), "tab51": tab_5_1(frame), "tab52": tab_5_2(frame)}


def _cell(value, column: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    if isinstance(value, float):
        if "pct" in column or column in METHOD_LABEL or column.startswith("thesis_") and column[7:] in METHOD_LABEL:
            return f"{value:+.1f}"
        if "soc" in column:
            return f"{value:.4f}"
        return f"{value:.1f}"
    return str(value)


_HEADERS = {"co2": "CO2 [g/km]", "co2_pct": "Δ [%]", "thesis_co2": "thesis CO2", "thesis_co2_pct": "thesis Δ [%]",
            "nox": "NOx [mg/km] (NOx target)", "nox_pct": "Δ [%]", "thesis_nox": "thesis NOx",
            "thesis_nox_pct": "thesis Δ [%]", "co2_wtw_g_per_km": "CO2 [g/km]", "nox_mg_per_km": "NOx [mg/km]",
            "fuel_g": "fuel [g]", "final_soc": "final SOC", "target_pct": "Δ target [%]",
            "thesis_pct": "thesis Δ [%]"}


def _header(column: str) -> str:
    if column in _HEADERS:
        return _HEADERS[column]
    if column in METHOD_LABEL:
        return f"{METHOD_LABEL[column]} [%]"
    if column.startswith("thesis_") and column[7:] in METHOD_LABEL:
        return f"thesis {METHOD_LABEL[column[7:]]}"
    for kind in ("co2", "nox"):
        if column.startswith(f"{kind}_pct_vs_"):
            return f"Δ{kind.upper()} vs {column[len(kind) + 8:]} [%]"
    return column


def markdown(rows: list[dict], title: str = "") -> str:
    if not rows:
        return f"{title}\n\n(no finished cases with a baseline)\n" if title else "(no rows)\n"
    columns = list(rows[0])
    lines = [title, ""] if title else []
    lines += ["| " + " | ".join(_header(c) for c in columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(_cell(r.get(c), c) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


TITLES = {
    "reductions": "Every case against its baselines (Δ: 100·(case/baseline − 1))",
    "tab51": "Tab. 5.1 form: benchmark optimizer, NEDC, cold start; thesis values beside ours",
    "tab52": "Tab. 5.2 form: reduction of the target's quantity by method, NEDC, cold start; thesis beside ours",
}


def write_tables(folder: str | PathLike, out: str | PathLike | None = None) -> dict[str, Path]:
    """Writes each table as CSV and Markdown into ``out`` (default ``folder``/tables); returns
    {name: Markdown path}."""
    import csv

    out = Path(out) if out is not None else Path(folder) / "tables"
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    for name, rows in tables(folder).items():
        with (out / f"{name}.csv").open("w", newline="") as f:
            if rows:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)
        path = out / f"{name}.md"
        path.write_text(markdown(rows, f"## {TITLES[name]}"))
        written[name] = path
    return written

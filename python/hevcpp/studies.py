"""Studies users rerun: tables computed from many simulations, written as CSV and Markdown."""
from __future__ import annotations

import csv
from pathlib import Path

from . import _core
from .simulation import load_cycle, load_vehicle

VARIANT_LABELS = {
    _core.OopVariant.engine_hot_stationary: "1. engine only, hot, stationary: OOP(ω)",
    _core.OopVariant.engine_stationary: "2. engine only, stationary: OOP(ω, θ)",
    _core.OopVariant.system_hot_stationary: "3. engine+generator, hot, stationary: OOP(ω)",
    _core.OopVariant.system_stationary: "4. engine+generator, stationary: OOP(ω, θ)",
    _core.OopVariant.system_transient: "5. engine+generator, transient: OOP(ω, dω/dt, θ)",
}


def oop_variant_study(vehicle: str = "series-ci", cycle: str = "nedc", *, hot_start: bool = False,
                      out: str | Path | None = None) -> list[dict]:
    """Thesis Tab. 4.2: fuel of a series hybrid with each of the five OOP map variants.

    Every variant drives the same default rule-based strategy; fuel is relative to variant 5
    (the full system, transient, warm-up map). With ``out``, writes ``out``.csv and ``out``.md.
    """
    car = load_vehicle(vehicle)
    if not isinstance(car, _core.SeriesCar):
        raise ValueError(f"{vehicle}: architecture: the OOP study needs a series hybrid")
    cyc = load_cycle(cycle)
    options = _core.HybridOptions()
    options.sim = _core.SimOptions(hot_start=hot_start)
    rows = []
    for variant, label in VARIANT_LABELS.items():
        cube = _core.OopCube.generate(car.engine, car.generator,
                                      _core.oop_variant(variant, car.oop_options(_core.OopTarget.fuel)))
        ev = _core.SeriesProblem(car, cyc, options, cube).evaluate_rule()
        rows.append({"variant": label, "fuel_g": ev.fuel_kg * 1e3, "final_soc": ev.final_soc})
    reference = rows[-1]["fuel_g"]
    for r in rows:
        r["fuel_pct_vs_5"] = 100.0 * (r["fuel_g"] / reference - 1.0)
    if out is not None:
        out = Path(out)
        with out.with_suffix(".csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        lines = ["| OOP map | fuel [g] | vs 5 [%] | final SOC |", "|---|---|---|---|"]
        lines += [f"| {r['variant']} | {r['fuel_g']:.1f} | {r['fuel_pct_vs_5']:+.2f} | {r['final_soc']:.3f} |"
                  for r in rows]
        out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return rows

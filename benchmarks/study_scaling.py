"""Study runner throughput: cases per second on the process pool and on Dask with 1 and 2
workers, and the runner's overhead per case against the case's own simulation.

    python benchmarks/study_scaling.py [--cases 200] [--no-dask] [--resume-check] [--only-resume]
    python benchmarks/study_scaling.py --identical studies/quick.toml --out DIR [--workers 2]

The cases are uncalibrated (each vehicle's default strategy over the NEDC from a cold start):
the conventional and parallel presets, each also as copies with other masses, so that every case
is a distinct computation. Prints one JSON object:

- `executors`: per executor and worker count, `wall_s` (the whole `hevcpp.study.run` call:
  start-up, cases, store), `cases_per_s` (cases / wall_s) and `steady_cases_per_s` (between the
  first and the last case stored, without the start-up); `ratio_2_over_1` per executor;
- `overhead`: `simulate_ms`, `hevcpp.simulate(vehicle file, cycle file)` per case over the same
  cases (the case's own work: load and simulate with history), against `runner_ms_per_case`
  (the in-process runner: its wall time per case, plan, executor and the store's writes of row
  and history included; those run on the runner's writer thread, beside the next case), each the best of 3 rounds; the floor is `ratio` ≤ 2; `ratio_no_history`
  the same for a study that keeps no time histories (`[study] histories = false`);
- `resume` (with --resume-check): the pool runner killed midway (SIGKILL), then run again: rows
  stored before and after, and whether every case is stored once and the rows of the first run
  are unchanged.

With --identical FILE the study FILE runs in process, on the pool and on a Dask LocalCluster
(`--workers` each) into DIR/inline, DIR/pool and DIR/dask (each resumes what DIR holds), and the
JSON says per executor its wall time and whether every case's totals, audit, evaluation and
time history are bit-identical to the in-process run's (`identical`), listing any that differ.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import hevcpp
import hevcpp.study as hs

VEHICLES = ("conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss", "parallel-ci",
            "parallel-si", "parallel-ci-plugin", "parallel-si-plugin")


def absolute_components(value, folder: Path):
    """The vehicle's component file names made absolute (the copies live elsewhere)."""
    if isinstance(value, dict):
        return {k: absolute_components(v, folder) for k, v in value.items()}
    if isinstance(value, str) and value.endswith(".json"):
        return str((folder / value).resolve())
    return value


def vehicle_files(folder: Path, count: int) -> list[str]:
    """``count`` vehicle files: the presets, then copies with the mass changed by 1 kg steps."""
    files = []
    step = 0
    while len(files) < count:
        for name in VEHICLES:
            preset = Path(hevcpp.vehicle_path(name))
            data = absolute_components(json.loads(preset.read_text()), preset.parent)
            data["mass_kg"] = data["mass_kg"] + step
            path = folder / f"{name}-m{step}.json"
            path.write_text(json.dumps(data))
            files.append(str(path))
            if len(files) == count:
                break
        step += 1
    return files


def study_text(files: list[str]) -> str:
    listed = ", ".join(json.dumps(f) for f in files)
    return f'[study]\nname = "scaling"\n\n[[cases]]\nvehicles = [{listed}]\ncycles = ["nedc"]\nmethods = ["rule"]\n'


def steady_rate(out: Path) -> float | None:
    con = sqlite3.connect(out / "results.sqlite")
    times = sorted(r[0] for r in con.execute("SELECT finished_at FROM results"))
    con.close()
    return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else None


def timed_run(study, out: Path, **kw) -> dict:
    t0 = time.perf_counter()
    summary = hs.run(study, out, progress=False, **kw)
    wall = time.perf_counter() - t0
    assert summary.failed == 0 and summary.finished == len(study), summary
    return {"wall_s": round(wall, 3), "cases_per_s": round(len(study) / wall, 2),
            "steady_cases_per_s": round(steady_rate(out) or float("nan"), 2)}


def overhead(study, folder: Path, rounds: int = 3) -> dict:
    """Both sides warm and each the best of ``rounds`` (a shared machine slows whole stretches)."""
    import dataclasses

    bare = dataclasses.replace(study, histories=False)
    own, runner, runner_bare = [], [], []
    for r in range(rounds):
        t0 = time.perf_counter()
        for c in study.cases:
            hevcpp.simulate(c.vehicle_file, c.cycle_file)
        own.append((time.perf_counter() - t0) / len(study))
        for times, s, name in ((runner, study, "inline"), (runner_bare, bare, "bare")):
            t0 = time.perf_counter()
            hs.run(s, folder / f"{name}{r}", executor="inline", progress=False)
            times.append((time.perf_counter() - t0) / len(study))
    return {"simulate_ms": round(1e3 * min(own), 3), "runner_ms_per_case": round(1e3 * min(runner), 3),
            "ratio": round(min(runner) / min(own), 3), "floor": 2.0,
            "runner_no_history_ms_per_case": round(1e3 * min(runner_bare), 3),
            "ratio_no_history": round(min(runner_bare) / min(own), 3)}


def resume_check(path: Path, folder: Path, total: int) -> dict:
    out = folder / "resume"
    cmd = [sys.executable, "-m", "hevcpp.study", "run", str(path), "--out", str(out), "--workers", "2",
           "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    db = out / "results.sqlite"

    def rows():
        try:
            con = sqlite3.connect(db, timeout=30)
            try:
                return {r[0]: r[1] for r in con.execute("SELECT case_id, finished_at FROM results")}
            finally:
                con.close()
        except sqlite3.OperationalError:
            return {}

    while proc.poll() is None and len(rows()) < total // 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = rows()
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    after = rows()
    return {"cases": total, "rows_after_kill": len(before), "rows_after_rerun": len(after),
            "rerun_wall_s": round(time.perf_counter() - t0, 2), "rerun_rc": done.returncode,
            "first_rows_unchanged": all(after.get(k) == v for k, v in before.items()),
            "every_case_once": len(after) == total}


def _stored(out: Path) -> dict:
    """Every finished case's figures: totals, audit and evaluation (JSON, NaN as null) and its history's bytes."""
    con = sqlite3.connect(out / "results.sqlite")
    rows = con.execute("SELECT case_id, status, totals, audit, evaluation FROM results").fetchall()
    con.close()
    out_rows = {}
    for case_id, status, *figures in rows:
        history = hs.load_history(out, case_id) if status == "ok" else {}
        out_rows[case_id] = (status, *figures, {k: v.tobytes() for k, v in history.items()})
    return out_rows


def identical(path: Path, out: Path, workers: int) -> dict:
    study = hs.load_study(path)
    report = {"study": str(path), "cases": len(study), "workers": workers, "executors": {}}
    kinds = {"inline": {"executor": "inline"}, "pool": {"executor": "process", "workers": workers},
             "dask": {"executor": "dask", "dask": "local", "workers": workers}}
    stored = {}
    for name, kw in kinds.items():
        t0 = time.perf_counter()
        summary = hs.run(study, out / name, progress=False, **kw)
        stored[name] = _stored(out / name)
        report["executors"][name] = {"wall_s": round(time.perf_counter() - t0, 1), "run_now": summary.finished,
                                     "failed": summary.failed, "stored": len(stored[name])}
    reference = stored["inline"]
    for name in ("pool", "dask"):
        differ = sorted(c.id for c in study.cases if stored[name].get(c.id) != reference.get(c.id))
        report["executors"][name].update(identical=not differ, differ=[
            next(c.label for c in study.cases if c.id == i) for i in differ])
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--resume-check", action="store_true")
    ap.add_argument("--only-resume", action="store_true", help="the resume check alone (e.g. --cases 10000)")
    ap.add_argument("--identical", metavar="STUDY", help="run STUDY in process, on the pool and on Dask; compare")
    ap.add_argument("--out", help="with --identical: the folder of the three stores (resumed if there)")
    ap.add_argument("--workers", type=int, default=2, help="with --identical: pool and Dask workers (default 2)")
    args = ap.parse_args()
    if args.identical:
        if not args.out:
            ap.error("--identical needs --out DIR")
        print(json.dumps(identical(Path(args.identical), Path(args.out), args.workers), indent=2))
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = folder / "scaling.toml"
        path.write_text(study_text(vehicle_files(folder, args.cases)))
        study = hs.load_study(path)
        report = {"machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                              "platform": platform.platform()},
                  "cases": len(study), "executors": {}}
        if args.only_resume:
            report["resume"] = resume_check(path, folder, len(study))
            print(json.dumps(report, indent=2))
            return
        report["overhead"] = overhead(study, folder)
        kinds = [("process", {"executor": "process"})]
        if not args.no_dask:
            kinds.append(("dask", {"executor": "dask", "dask": "local"}))
        for name, kw in kinds:
            figures = {}
            for workers in (1, 2):
                figures[f"workers_{workers}"] = timed_run(study, folder / f"{name}{workers}", workers=workers, **kw)
            figures["ratio_2_over_1"] = round(figures["workers_2"]["cases_per_s"] /
                                              figures["workers_1"]["cases_per_s"], 3)
            figures["steady_ratio_2_over_1"] = round(figures["workers_2"]["steady_cases_per_s"] /
                                                     figures["workers_1"]["steady_cases_per_s"], 3)
            report["executors"][name] = figures
        if args.resume_check:
            report["resume"] = resume_check(path, folder, len(study))
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()

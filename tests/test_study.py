"""Studies: study files and their errors, case ids, the executors giving the same results, the
store resuming after a killed runner, failed cases recorded, the DataFrame and the tables."""
import json
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import hevcpp
import hevcpp.study as hs

REPO = Path(__file__).resolve().parents[1]

TINY = """
[study]
name = "tiny"

[baselines.conventional]
vehicles = { "parallel-ci" = "conventional-ci" }

[[cases]]
vehicles = ["conventional-ci"]
cycles = ["nedc", "udds"]
methods = ["rule"]

[[cases]]
vehicles = ["parallel-ci"]
cycles = ["nedc", "udds"]
methods = ["rule"]
baselines = ["conventional"]
"""


def tiny(tmp_path, text=TINY, name="tiny.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


# ------------------------------------------------------------------------------------ study files


@pytest.mark.parametrize("edit, message", [
    (("[study]\n", "[study]\ncolour = 1\n"), r"tiny.toml: study.colour: unknown key"),
    (('methods = ["rule"]\nbaselines', 'methods = ["rule"]\nrepeat = 2\nbaselines'), r"cases\[1\].repeat: unknown key"),
    (('methods = ["rule"]\nbaselines', 'methods = ["rule", "magic"]\nbaselines'),
     r"cases\[1\].methods\[1\]: must be one of rule, bo, dp"),
    (("[[cases]]\nvehicles = [\"conventional-ci\"]", "[settings.bo]\npopulations = 3\n\n[[cases]]\n"
      "vehicles = [\"conventional-ci\"]"), r"settings.bo.populations: unknown setting"),
    (("[[cases]]\nvehicles = [\"conventional-ci\"]", "[settings.bo]\npopulation = 1\n\n[[cases]]\n"
      "vehicles = [\"conventional-ci\"]"), r"settings.bo.population: must be >= 2 \(got 1\)"),
    (('cycles = ["nedc", "udds"]\nmethods = ["rule"]\n\n', 'cycles = ["nedc"]\nmethods = ["rule"]\n\n'),
     r"cases\[1\].baselines: conventional: the study has no case conventional-ci / udds / rule / cold"),
    (('baselines = ["conventional"]', 'baselines = ["stop-start"]'), r"cases\[1\].baselines\[0\]: 'stop-start': no such"),
    (('vehicles = ["conventional-ci"]\ncycles = ["nedc", "udds"]\nmethods = ["rule"]',
      'vehicles = ["conventional-ci"]\ncycles = ["nedc", "udds"]\nmethods = ["bo"]'),
     r"cases\[0\].methods\[0\]: bo: conventional-ci is a conventional car"),
    (('vehicles = ["parallel-ci"]', 'vehicles = ["parallel-cj"]'), r"cases\[1\].vehicles\[0\]: 'parallel-cj': no such"),
    (("[study]", "[study]"), None),
])
def test_a_bad_study_file_is_an_error_naming_file_field_and_rule(tmp_path, edit, message):
    text = textwrap.dedent(TINY)
    assert edit[0] in text
    path = tiny(tmp_path, text.replace(*edit))
    if message is None:  # the untouched file parses
        assert len(hs.load_study(path)) == 4
        return
    with pytest.raises(hevcpp.InputError, match=message):
        hs.load_study(path)


def test_a_study_expands_into_cases_with_baselines_and_collapses_seeds_where_no_random_number_is_drawn(tmp_path):
    study = hs.load_study(tiny(tmp_path, TINY.replace('methods = ["rule"]\nbaselines',
                                                      'methods = ["rule", "bo", "tlst"]\nseeds = [1, 2]\n'
                                                      'targets = ["fuel", "nox"]\nbaselines')))
    methods = [c.definition["method"] for c in study.cases]
    # per cycle: rule once (no target, no seed), bo and a GA-calibrated tlst for 2 targets x 2 seeds
    assert methods.count("rule") == 4 and methods.count("bo") == 8 and methods.count("tlst") == 8
    base = next(c for c in study.cases if c.definition["vehicle"] == "conventional-ci"
                and c.definition["cycle"] == "nedc")
    hybrids = [c for c in study.cases if c.definition["vehicle"] == "parallel-ci"]
    nedc = [c for c in hybrids if c.definition["cycle"] == "nedc"]
    assert all(c.baselines == {"conventional": base.id} for c in nedc)
    assert len({c.id for c in study.cases}) == len(study.cases)
    with pytest.raises(hevcpp.InputError, match="no case conventional-ci / udds"):
        hs.parse(study.source.replace('cycles = ["nedc", "udds"]\nmethods = ["rule"]\n\n',
                                      'cycles = ["nedc"]\nmethods = ["rule"]\n\n'), "x.toml")


def test_case_ids_are_stable_and_change_with_the_definition(tmp_path):
    a = hs.load_study(tiny(tmp_path))
    b = hs.load_study(tiny(tmp_path))
    assert [c.id for c in a.cases] == [c.id for c in b.cases]
    assert all(c.id == hs.case_id(c.definition) for c in a.cases)
    assert a.cases[0].definition["version"] == hevcpp.__version__
    hot = hs.load_study(tiny(tmp_path, TINY.replace('cycles = ["nedc", "udds"]', 'cycles = ["nedc", "udds"]\n'
                                                     'starts = ["hot"]'), "hot.toml"))
    assert not {c.id for c in hot.cases} & {c.id for c in a.cases}  # every case changed
    # a changed setting changes the ids of the cases it applies to, and only those
    with_tlst = TINY.replace('methods = ["rule"]\nbaselines', 'methods = ["rule", "tlst"]\nbaselines')
    b1 = hs.load_study(tiny(tmp_path, with_tlst, "b1.toml"))
    b2 = hs.load_study(tiny(tmp_path, "[settings.tlst]\npopulation = 5\n" + with_tlst, "b2.toml"))
    ids = {c.definition["method"]: set() for c in b1.cases}
    for c in b1.cases:
        ids[c.definition["method"]].add(c.id)
    changed = {c.id for c in b2.cases} ^ {c.id for c in b1.cases}
    assert changed and changed & ids["tlst"] == ids["tlst"] and not changed & ids["rule"]


# ------------------------------------------------------------------------------------ executors


def _totals_by_id(out):
    frame = hs.load(out)
    assert (frame["status"] == "ok").all(), frame["error"].tolist()
    return {r["case_id"]: (r["totals"], r["audit"]) for _, r in frame.iterrows()}


def test_in_process_process_pool_and_dask_give_identical_results_case_by_case(tmp_path):
    pytest.importorskip("distributed")
    study = hs.load_study(tiny(tmp_path, TINY.replace('vehicles = ["parallel-ci"]',
                                                      'vehicles = ["parallel-ci", "parallel-si"]')
                               .replace('"parallel-ci" = "conventional-ci"',
                                        '"parallel-ci" = "conventional-ci", "parallel-si" = "conventional-ci"')))
    assert len(study) == 6
    results = {}
    for name, kw in {"inline": {"executor": "inline"}, "pool": {"executor": "process", "workers": 2},
                     "dask": {"executor": "dask", "dask": "local", "workers": 2}}.items():
        summary = hs.run(study, tmp_path / name, progress=False, **kw)
        assert (summary.finished, summary.failed, summary.skipped) == (6, 0, 0)
        results[name] = _totals_by_id(tmp_path / name)
    assert set(results["inline"]) == {c.id for c in study.cases}
    assert results["pool"] == results["inline"]
    assert results["dask"] == results["inline"]
    for case in study.cases:
        a = hs.load_history(tmp_path / "inline", case.id)
        b = hs.load_history(tmp_path / "dask", case.id)
        assert a.keys() == b.keys() and all(a[k].tobytes() == b[k].tobytes() for k in a)


def test_the_study_command_through_hevsim_and_python_m_and_the_tables(tmp_path):
    path = tiny(tmp_path)
    launcher = "import sys; from hevcpp._cli import main; sys.argv[0] = 'hevsim'; main()"
    out = subprocess.run([sys.executable, "-c", launcher, "study", "run", str(path), "--out", str(tmp_path / "r"),
                          "--inline", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "4 cases, 0 already finished, 4 run now (0 failed)" in out.stdout
    again = subprocess.run([sys.executable, "-m", "hevcpp.study", "run", str(path), "--out", str(tmp_path / "r"),
                            "--workers", "1", "--no-progress"], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "4 already finished, 0 run now" in again.stdout, again.stderr
    shown = subprocess.run([sys.executable, "-m", "hevcpp.study", "show", str(tmp_path / "r")], capture_output=True,
                           text=True, timeout=300)
    assert shown.returncode == 0, shown.stderr
    assert "Tab. 5.1 form" in shown.stdout and (tmp_path / "r/tables/reductions.csv").exists()
    frame = hs.load(tmp_path / "r")
    red = {r["cycle"]: r for r in hs.tables(tmp_path / "r")["reductions"]}
    base = frame[(frame["vehicle"] == "conventional-ci") & (frame["cycle"] == "nedc")].iloc[0]
    hybrid = frame[(frame["vehicle"] == "parallel-ci") & (frame["cycle"] == "nedc")].iloc[0]
    assert red["nedc"]["target_pct"] == pytest.approx(100 * (hybrid["co2_wtw_g_per_km"] /
                                                             base["co2_wtw_g_per_km"] - 1))
    assert red["nedc"]["thesis_pct"] is None  # the thesis has no "rule" column
    bad = subprocess.run([sys.executable, "-m", "hevcpp.study", "run", str(tmp_path / "missing.toml"), "--out",
                          str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "missing.toml: cannot read the study file" in bad.stderr


def test_the_thesis_value_stands_beside_ours_for_the_thesis_case(tmp_path):
    text = TINY.replace('methods = ["rule"]\nbaselines',
                        'methods = ["tlst"]\nsettings = { tlst = { population = 4, generations = 1 } }\nbaselines')
    out = tmp_path / "r"
    hs.run(tiny(tmp_path, text), out, executor="inline", progress=False)
    tabs = hs.tables(out)
    thesis = {r["cycle"]: r["thesis_pct"] for r in tabs["reductions"]}
    assert thesis == {"nedc": -12.4, "udds": None}  # Tab. 5.2: parallel CI, CO2, TLST; the thesis has no UDDS
    row = tabs["tab52"][0]
    assert row["car"] == "parallel-ci" and row["thesis_tlst"] == -12.4 and isinstance(row["tlst"], float)


# ------------------------------------------------------------------------------------ store


def test_load_gives_a_dataframe_with_every_total_and_the_history_beside_it(tmp_path):
    import pandas as pd

    out = tmp_path / "r"
    hs.run(tiny(tmp_path), out, executor="inline", progress=False)
    frame = hs.load(out)
    assert isinstance(frame, pd.DataFrame) and len(frame) == 4
    for column in ("case_id", "vehicle", "cycle", "method", "status", "fuel_g", "nox_mg", "co2_wtw_g_per_km",
                   "final_soc", "energy_not_supplied_pct", "closure_rel", "wall_s", "version", "definition"):
        assert column in frame.columns, column
    run = hevcpp.simulate("parallel-ci", "udds")
    row = frame[(frame["vehicle"] == "parallel-ci") & (frame["cycle"] == "udds")].iloc[0]
    assert row["totals"] == pytest.approx(run.totals.to_dict())
    assert row["closure_rel"] < 1e-9 and row["version"] == hevcpp.__version__
    history = hs.load_history(out, row["case_id"])
    assert history["soc"].tolist() == run.history.soc.tolist()
    con = sqlite3.connect(out / "results.sqlite")
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_a_failing_case_is_recorded_with_its_error_and_the_study_goes_on(tmp_path):
    vehicle = tmp_path / "my-car.json"
    preset = Path(hevcpp.vehicle_path("parallel-ci"))
    vehicle.write_text(preset.read_text().replace('"../', f'"{preset.parent.parent}/'))
    assert isinstance(hevcpp.load_vehicle(vehicle), hevcpp.ParallelCar)
    text = TINY.replace('vehicles = ["parallel-ci"]', 'vehicles = ["parallel-ci", "my-car.json"]').replace(
        '"parallel-ci" = "conventional-ci"', '"parallel-ci" = "conventional-ci", "my-car.json" = "conventional-ci"')
    study = hs.load_study(tiny(tmp_path, text))
    vehicle.write_text('{"format": "hevcpp-vehicle"')  # broken after the study was planned
    summary = hs.run(study, tmp_path / "r", executor="process", workers=2, progress=False)
    assert (summary.finished, summary.failed) == (6, 2)
    frame = hs.load(tmp_path / "r")
    failed = frame[frame["status"] == "failed"]
    assert sorted(failed["cycle"]) == ["nedc", "udds"]
    assert all("my-car.json" in e for e in failed["error"]) and failed["history_file"].isna().all()
    assert (frame[frame["status"] == "ok"]["vehicle"] != "my-car.json").all()


RESUMABLE = """
[study]
name = "many"

[[cases]]
vehicles = ["conventional-ci", "conventional-si", "conventional-ci-ss", "conventional-si-ss", "parallel-ci",
            "parallel-si", "parallel-ci-plugin", "parallel-si-plugin"]
cycles = ["nedc", "udds", "hwfet", "us06", "wltc-3b", "artemis-urban", "artemis-road", "artemis-motorway-130",
          "artemis-motorway-150"]
methods = ["rule"]
starts = ["cold", "hot"]
"""


def _rows(db):
    con = sqlite3.connect(db, timeout=30)
    try:
        return {r[0]: (r[1], r[2]) for r in con.execute("SELECT case_id, finished_at, wall_s FROM results")}
    except sqlite3.OperationalError:  # the runner has not made the table yet
        return {}
    finally:
        con.close()


def _stop_midway(cmd, db, sig):
    """Starts the runner and sends ``sig`` once a few cases are stored; returns (process, rows
    then, its stderr)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists() and len(_rows(db)) >= 4:
            proc.send_signal(sig)
            break
        time.sleep(0.02)
    _, stderr = proc.communicate(timeout=120)
    return proc, _rows(db), stderr


@pytest.mark.parametrize("how", ["kill", "ctrl-c"])
def test_a_study_resumes_after_its_runner_is_stopped_with_nothing_lost_or_repeated(tmp_path, how):
    path = tiny(tmp_path, RESUMABLE, "many.toml")
    total = len(hs.load_study(path))
    assert total == 144
    out = tmp_path / "r"
    db = out / "results.sqlite"
    workers = ["--inline"] if how == "kill" else ["--workers", "2"]
    cmd = [sys.executable, "-m", "hevcpp.study", "run", str(path), "--out", str(out), "--no-progress", *workers]
    proc, before, stderr = _stop_midway(cmd, db, signal.SIGKILL if how == "kill" else signal.SIGINT)
    assert proc.returncode == (-signal.SIGKILL if how == "kill" else 130), stderr
    assert 4 <= len(before) < total, "the runner was not stopped midway"
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert f"{len(before)} already finished, {total - len(before)} run now (0 failed)" in done.stdout
    after = _rows(db)
    assert len(after) == total
    assert {k: after[k] for k in before} == before  # the finished rows were not recomputed
    histories = list((out / "histories").glob("*.npz"))
    assert len(histories) == total and not list((out / "histories").glob("*.tmp"))


# ------------------------------------------------------------------------------------ result objects


def test_results_have_to_dict_and_readable_reprs():
    run = hevcpp.simulate("parallel-ci", "nedc")
    totals = run.totals.to_dict()
    assert totals["fuel_g"] == run.totals.fuel_g and totals["final_soc"] == run.totals.final_soc
    assert set(totals) >= {"fuel_kg", "nox_mg", "co2_wtw_g_per_km", "distance_km", "energy_not_supplied_pct"}
    audit = run.audit.to_dict()
    assert audit["closure_rel"] == run.audit.closure_rel and audit["rolling"] == run.audit.rolling
    assert repr(run.totals).startswith(f"Totals(fuel_g={run.totals.fuel_g:.6g}, nox_mg=")
    assert f"final_soc={run.totals.final_soc:.6g}" in repr(run.totals)
    assert repr(run.audit).startswith("EnergyAudit(sources_mj=")
    problem = hevcpp.parallel_problem("parallel-ci", "nedc")
    ev = problem.evaluate(problem.rule_genes())
    assert ev.to_dict()["objective"] == ev.objective and repr(ev).startswith("Evaluation(objective=")
    d = run.to_dict()
    assert d["vehicle"] == "parallel-ci" and d["cycle"] == "nedc" and d["totals"] == totals
    json.dumps({k: v for k, v in d.items() if k != "totals"})  # plain data
    assert repr(run).startswith(f"Run('parallel-ci', parallel, 'nedc': fuel {run.totals.fuel_g:.1f} g")


def test_a_transaction_an_interrupt_left_open_does_not_block_the_next_case(tmp_path):
    """Ctrl-C can land in a transaction's exit before its COMMIT: the next case's row must still
    be stored (not fail on a nested BEGIN), and the interrupted one is simply not there."""
    from types import SimpleNamespace

    from hevcpp.study.store import Store

    store = Store(tmp_path / "s")
    case = SimpleNamespace(id="abc", definition={"vehicle": "parallel-ci", "cycle": "nedc", "method": "rule"})
    store.db.execute("BEGIN IMMEDIATE")  # as an interrupted record() leaves it
    store.record(case, {"status": "failed", "error": "x"})
    store.close()
    with sqlite3.connect(tmp_path / "s" / "results.sqlite") as db:
        assert db.execute("SELECT case_id, status FROM results").fetchall() == [("abc", "failed")]


def test_results_pickle_to_equal_values():
    import pickle

    problem = hevcpp.parallel_problem("parallel-ci", "nedc")
    result, _, evaluation = hevcpp.run_strategy(problem, "tlm-tot")
    for value in (result.totals, result.audit, evaluation):
        back = pickle.loads(pickle.dumps(value))
        assert type(back) is type(value) and back.to_dict() == value.to_dict()
    back = pickle.loads(pickle.dumps(result))
    assert back.totals.to_dict() == result.totals.to_dict() and back.audit.to_dict() == result.audit.to_dict()


def test_a_store_write_that_fails_stops_the_study_with_its_error_and_keeps_what_was_stored(tmp_path, monkeypatch):
    """The store writes on a thread of its own: its error still reaches the caller, and the cases
    stored before it stay (the next run resumes from them)."""
    from hevcpp.study.store import Store

    original, calls = Store.record, []

    def record(self, case, outcome):
        calls.append(case.id)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        original(self, case, outcome)

    monkeypatch.setattr(Store, "record", record)
    path = tiny(tmp_path, RESUMABLE, "many.toml")
    with pytest.raises(OSError, match="No space left on device"):
        hs.run(path, tmp_path / "r", executor="inline", progress=False)
    assert len(calls) == 3, "the study stopped at the failed write, not at its end"
    assert sorted(_rows(tmp_path / "r" / "results.sqlite")) == sorted(calls[:2])
    monkeypatch.setattr(Store, "record", original)
    summary = hs.run(path, tmp_path / "r", executor="inline", progress=False)
    assert (summary.skipped, summary.finished, summary.failed) == (2, 142, 0)

"""The results store of a study: one SQLite file (standard library, WAL) and one NPZ file per case.

``DIR/results.sqlite`` holds one row per case, written in one transaction when the case
finishes (a killed runner leaves whole rows or none); ``DIR/histories/<case id>.npz`` holds the
case's time history (``fields``: names, ``dtypes``, ``values``: one row a field; read it with
:func:`load_history`), written (atomically, by rename) before its row, so that a row's history
always exists. A GA method's convergence (BO's, a GA calibration's: the best, worst and mean
individual of each generation) goes to the table ``convergence``, in the transaction of its
case's row, so that it is there exactly when the row is (:func:`load_convergence`).

NPZ and not Parquet: numpy is already a dependency and a case's history is a handful of
equal-length arrays read back whole; Parquet would add pyarrow (~100 MB) for columnar scans the
study does not make.
"""
from __future__ import annotations

import json
import math
import os
import sqlite3
from pathlib import Path

DB_NAME = "results.sqlite"
HISTORY_DIR = "histories"
SCHEMA_VERSION = 1

# Totals copied into their own columns (the whole dict is kept as JSON too), for queries.
TOTAL_COLUMNS = ("fuel_g", "nox_mg", "co2_wtw_g_per_km", "fuel_l_per_100km", "nox_mg_per_km", "final_soc",
                 "energy_not_supplied_pct", "distance_km")
_CASE_COLUMNS = ("vehicle", "cycle", "target", "method", "start", "model", "seed")

_SCHEMA = f"""
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS plan (
    case_id TEXT PRIMARY KEY, position INTEGER NOT NULL, block TEXT NOT NULL, label TEXT NOT NULL,
    definition TEXT NOT NULL, baselines TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS results (
    case_id TEXT PRIMARY KEY, status TEXT NOT NULL, error TEXT, traceback TEXT,
    vehicle TEXT, cycle TEXT, target TEXT, method TEXT, start TEXT, model TEXT, seed INTEGER,
    {", ".join(f"{c} REAL" for c in TOTAL_COLUMNS)}, closure_rel REAL, objective REAL,
    definition TEXT NOT NULL, settings TEXT, totals TEXT, audit TEXT, evaluation TEXT, method_info TEXT,
    history_file TEXT, wall_s REAL, compute_s REAL, version TEXT, worker TEXT,
    started_at REAL, finished_at REAL);
CREATE TABLE IF NOT EXISTS convergence (
    case_id TEXT NOT NULL, generation INTEGER NOT NULL, evaluations INTEGER, best REAL, best_so_far REAL,
    mean REAL, worst REAL, seconds REAL, PRIMARY KEY (case_id, generation)) WITHOUT ROWID;
"""
_CONVERGENCE_COLUMNS = ("generation", "evaluations", "best", "best_so_far", "mean", "worst", "seconds")


def _json(value) -> str | None:
    """JSON with NaN as null (a conventional car's final SOC is NaN; JSON has no NaN)."""
    if value is None:
        return None
    if isinstance(value, dict) and all(type(v) is float for v in value.values()):
        # totals, audit, evaluation: flat dicts of floats, cleaned in one pass (no failed first try)
        value = {k: v if math.isfinite(v) else None for k, v in value.items()}
    try:
        return json.dumps(value, sort_keys=True, allow_nan=False)
    except ValueError:
        pass

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(value), sort_keys=True, allow_nan=False)


class Store:
    """The store of one study folder; only the process that runs the study writes it."""

    def __init__(self, folder: str | os.PathLike, *, create: bool = True):
        self.folder = Path(folder)
        db = self.folder / DB_NAME
        if not create and not db.exists():
            from .. import _core

            raise _core.InputError(f"{self.folder}: no study results here ({DB_NAME} is missing)")
        (self.folder / HISTORY_DIR).mkdir(parents=True, exist_ok=True)
        self._remove_stale_files()
        # transactions are explicit; the runner hands the connection to its writer thread and back
        # (one thread uses it at a time)
        self.db = sqlite3.connect(db, timeout=60, isolation_level=None, check_same_thread=False)
        self._plan_json: dict[str, tuple[str, str]] = {}
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")  # WAL: a commit survives a killed process
        self.db.executescript(_SCHEMA)
        self.db.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))

    def _remove_stale_files(self) -> None:
        """Half-written histories of a killed runner (its process id in their name)."""
        for tmp in (self.folder / HISTORY_DIR).glob("*.tmp"):
            try:
                pid = int(tmp.suffixes[-2][1:])
                os.kill(pid, 0)  # that runner still lives: its file, not ours
            except (ValueError, IndexError, ProcessLookupError):
                tmp.unlink(missing_ok=True)
            except PermissionError:
                pass

    def close(self) -> None:
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- the plan: the study's cases as last run, in order, with their baselines
    def save_plan(self, study) -> None:
        # each case's definition and settings as JSON once: its row repeats them
        self._plan_json = {c.id: (_json(c.definition), _json(c.definition.get("settings"))) for c in study.cases}
        with self._transaction():
            self.db.execute("DELETE FROM plan")
            self.db.executemany(
                "INSERT INTO plan VALUES (?, ?, ?, ?, ?, ?)",
                [(c.id, i, c.block, c.label, self._plan_json[c.id][0], _json(c.baselines))
                 for i, c in enumerate(study.cases)])
            for key, value in (("study_name", study.name), ("study_description", study.description),
                               ("study_source", study.source), ("study_path", study.path)):
                self.db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))

    def meta(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT key, value FROM meta"))

    def finished_ids(self) -> set[str]:
        return {r[0] for r in self.db.execute("SELECT case_id FROM results WHERE status = 'ok'")}

    def rows(self) -> int:
        return self.db.execute("SELECT COUNT(*) FROM results").fetchone()[0]

    # -- one finished case
    def record(self, case, outcome: dict) -> None:
        """Writes the case's history (if any) and then its row, in one transaction."""
        history_file = None
        if outcome.get("status") == "ok" and outcome.get("history") is not None:
            history_file = f"{HISTORY_DIR}/{case.id}.npz"
            self._write_history(self.folder / history_file, outcome["history"])
        d = case.definition
        definition_json, settings_json = self._plan_json.get(case.id) or (_json(d), _json(d.get("settings")))
        totals = outcome.get("totals") or {}
        audit = outcome.get("audit") or {}
        evaluation = outcome.get("evaluation") or {}
        row = {
            "case_id": case.id, "status": outcome.get("status", "failed"), "error": outcome.get("error"),
            "traceback": outcome.get("traceback"),
            **{c: d.get(c) for c in _CASE_COLUMNS},
            **{c: _finite(totals.get(c)) for c in TOTAL_COLUMNS},
            "closure_rel": _finite(audit.get("closure_rel")), "objective": _finite(evaluation.get("objective")),
            "definition": definition_json, "settings": settings_json, "totals": _json(outcome.get("totals")),
            "audit": _json(outcome.get("audit")), "evaluation": _json(outcome.get("evaluation")),
            "method_info": _json(outcome.get("method_info")), "history_file": history_file,
            "wall_s": outcome.get("wall_s"), "compute_s": outcome.get("compute_s"),
            "version": outcome.get("version") or d.get("version"), "worker": outcome.get("worker"),
            "started_at": outcome.get("started_at"), "finished_at": outcome.get("finished_at"),
        }
        names = ", ".join(row)
        marks = ", ".join("?" * len(row))
        convergence = outcome.get("convergence") if outcome.get("status") == "ok" else None
        with self._transaction():
            self.db.execute("DELETE FROM convergence WHERE case_id = ?", (case.id,))
            if convergence:
                self.db.executemany(
                    f"INSERT INTO convergence VALUES (?, {', '.join('?' * len(_CONVERGENCE_COLUMNS))})",
                    _convergence_rows(case.id, convergence))
            self.db.execute(f"INSERT OR REPLACE INTO results ({names}) VALUES ({marks})", tuple(row.values()))

    @staticmethod
    def _write_history(path: Path, arrays: dict) -> None:
        import numpy as np

        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        try:
            with open(tmp, "wb") as f:
                # uncompressed: ~170 kB a NEDC case, written in ~0.2 ms. Packed by the worker as one
                # matrix, not one array a field: a zip member costs ~0.1 ms, a case ~1 ms.
                np.savez(f, **arrays)
            os.replace(tmp, path)
        except BaseException:  # Ctrl-C while writing included: no half-written file stays
            tmp.unlink(missing_ok=True)
            raise

    def _transaction(self):
        db = self.db

        class _Tx:
            def __enter__(self):
                # A Ctrl-C between BEGIN and COMMIT can leave a transaction open (the interrupt
                # lands in __exit__ before its COMMIT runs): its row was never stored, so roll
                # it back and start afresh, rather than fail on a nested BEGIN.
                if db.in_transaction:
                    db.execute("ROLLBACK")
                db.execute("BEGIN IMMEDIATE")

            def __exit__(self, kind, value, tb):
                db.execute("COMMIT" if kind is None else "ROLLBACK")

        return _Tx()


def _convergence_rows(case_id: str, convergence: dict):
    columns = [convergence[c].tolist() for c in _CONVERGENCE_COLUMNS]
    return [(case_id, *(None if isinstance(v, float) and not math.isfinite(v) else v for v in values))
            for values in zip(*columns)]


def _finite(value):
    return value if isinstance(value, (int, float)) and math.isfinite(value) else None


_JSON_COLUMNS = ("definition", "settings", "totals", "audit", "evaluation", "method_info")


def load(folder: str | os.PathLike):
    """The study's results as a pandas DataFrame, one row per stored case (plan order first):
    the case's dimensions, status and error, the main totals as columns, the JSON columns
    (definition, settings, totals, audit, evaluation, method_info) as dicts, ``baselines``
    (baseline name → case id), ``label`` and ``history_file`` (relative to ``folder``)."""
    import pandas as pd

    store = Store(folder, create=False)
    try:
        frame = pd.read_sql_query(
            "SELECT r.*, p.label AS label, p.block AS block, p.baselines AS baselines, p.position AS position "
            "FROM results r LEFT JOIN plan p USING (case_id) "
            "ORDER BY p.position IS NULL, p.position, r.finished_at", store.db)
    finally:
        store.close()
    for column in (*_JSON_COLUMNS, "baselines"):
        frame[column] = [json.loads(v) if isinstance(v, str) else None for v in frame[column]]
    frame["in_plan"] = frame["position"].notna()
    return frame.drop(columns=["position"])


def load_history(folder: str | os.PathLike, case_id: str) -> dict:
    """The time history of one finished case: {field: numpy array}."""
    import numpy as np

    path = Path(folder) / HISTORY_DIR / f"{case_id}.npz"
    with np.load(path) as data:
        values = data["values"]
        return {str(name): values[i].astype(dtype) for i, (name, dtype) in enumerate(zip(data["fields"], data["dtypes"]))}


def load_convergence(folder: str | os.PathLike, case_id: str) -> dict | None:
    """The GA convergence of one case (BO, a GA-calibrated strategy): {field: numpy array} with
    ``generation``, ``evaluations``, ``best``, ``best_so_far``, ``mean``, ``worst`` (J of each
    generation) and ``seconds``; None for a case without a GA."""
    import numpy as np

    store = Store(folder, create=False)
    try:
        rows = store.db.execute(f"SELECT {', '.join(_CONVERGENCE_COLUMNS)} FROM convergence WHERE case_id = ? "
                                "ORDER BY generation", (case_id,)).fetchall()
    finally:
        store.close()
    if not rows:
        return None
    columns = list(zip(*rows))
    return {name: np.array(values, dtype=np.int64 if name in ("generation", "evaluations") else np.float64)
            for name, values in zip(_CONVERGENCE_COLUMNS, columns)}

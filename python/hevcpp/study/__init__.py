"""Studies: many cases (vehicles × cycles × targets × methods × start conditions) from one study
file, run on an executor (in-process, a process pool, Dask), stored as they finish (SQLite and
NPZ, resumable), and read back as a DataFrame and the thesis' tables.

>>> import hevcpp.study as hs
>>> study = hs.load_study("studies/quick.toml")          # doctest: +SKIP
>>> hs.run(study, out="results/quick", workers=2)        # doctest: +SKIP
>>> hs.load("results/quick")                             # doctest: +SKIP

From a shell: ``python -m hevcpp.study run FILE --out DIR`` (or ``hevsim study run ...``) and
``python -m hevcpp.study show DIR`` and ``report DIR`` (one HTML file). See docs/studies.md.
"""
from __future__ import annotations

from .runner import RunSummary, run
from .spec import METHODS, Case, Study, case_id, parse
from .spec import load as load_study
from .store import load, load_convergence, load_history
from .tables import tables, write_tables


def write_report(folder, out=None, *, max_cases: int = 12):
    """The study's report as one self-contained HTML file (see :mod:`hevcpp.study.report`)."""
    from .report import write_report as write

    return write(folder, out, max_cases=max_cases)


__all__ = ["METHODS", "Case", "RunSummary", "Study", "case_id", "load", "load_convergence", "load_history",
           "load_study", "parse", "run", "tables", "write_report", "write_tables"]

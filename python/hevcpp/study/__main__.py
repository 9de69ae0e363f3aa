"""``python -m hevcpp.study run FILE --out DIR``, ``show DIR`` and ``report DIR`` (also ``hevsim study ...``).

The study runner lives in Python, not in the C++ program: its executors (a process pool, Dask),
its store (SQLite, NPZ, pandas) and its tables are Python's; the cases themselves run in the
compiled core. ``hevsim study`` is routed here by the ``hevsim`` launcher.
"""
from __future__ import annotations

import argparse
import sys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hevsim study", description="Run a study file and show its tables.")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run the cases a study file lists (resumes: finished cases are skipped)")
    r.add_argument("file", help="the study file (TOML), e.g. studies/quick.toml")
    r.add_argument("--out", required=True, help="the results folder (created; reused to resume)")
    how = r.add_mutually_exclusive_group()
    how.add_argument("--workers", type=int, default=None,
                     help="worker processes of the local pool (default: the CPU count); 0: in this process")
    how.add_argument("--inline", action="store_true", help="every case in this process (no pool)")
    r.add_argument("--dask", metavar="local|ADDRESS", default=None,
                   help="run on Dask: 'local' starts a LocalCluster (--dask-workers processes), an address "
                        "(tcp://host:8786) uses a running scheduler")
    r.add_argument("--dask-workers", type=int, default=None, help="processes of the LocalCluster (default: CPUs)")
    r.add_argument("--no-retry-failed", action="store_true", help="keep the cases that failed before as they are")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--tables", action="store_true", help="write and print the tables when done")
    s = sub.add_parser("show", help="print the study's tables and write them as CSV and Markdown")
    s.add_argument("dir", help="the results folder")
    s.add_argument("--out", default=None, help="where the tables go (default: DIR/tables)")
    h = sub.add_parser("report", help="write one self-contained HTML file: tables, figures, the study file, versions")
    h.add_argument("dir", help="the results folder")
    h.add_argument("--out", default=None, help="the HTML file (default: DIR/report.html)")
    h.add_argument("--max-cases", type=int, default=12,
                   help="vehicles whose time history, operating points and energy flow are drawn (default: 12)")
    return p


def _run(args) -> int:
    from .runner import run

    if args.dask is not None:
        executor, workers = "dask", args.dask_workers
    elif args.inline or args.workers == 0:
        executor, workers = "inline", None
    else:
        executor, workers = "process", args.workers
    if workers is not None and workers < 0:
        print("hevsim study run: --workers: must be >= 0", file=sys.stderr)
        return 2
    try:
        summary = run(args.file, args.out, executor=executor, workers=workers, dask=args.dask,
                      progress=not args.no_progress, retry_failed=not args.no_retry_failed)
    except KeyboardInterrupt as e:
        print(f"{e or 'interrupted'}; run the same command again to resume", file=sys.stderr)
        return 130
    print(summary)
    if args.tables:
        _show(args.out, None)
    return 1 if summary.failed else 0


def _show(folder, out) -> int:
    from .tables import write_tables

    for name, path in write_tables(folder, out).items():
        print(path.read_text())
    print(f"tables written to {path.parent} (CSV and Markdown)")
    return 0


def _report(args) -> int:
    from .report import write_report

    if args.max_cases < 0:
        print("hevsim study report: --max-cases: must be >= 0", file=sys.stderr)
        return 2
    print(f"report written to {write_report(args.dir, args.out, max_cases=args.max_cases)}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from .. import _core

    try:
        if args.command == "run":
            return _run(args)
        if args.command == "report":
            return _report(args)
        return _show(args.dir, args.out)
    except _core.InputError as e:
        print(f"hevsim study: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())

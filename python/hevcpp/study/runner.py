"""Runs a study's cases on an executor and records each one in the store as it finishes.

Executors: in-process (``"inline"``), a local process pool (``"process"``, the *spawn* start
method: a forked child of a process that has run OpenMP loops may hang in another library, and a
spawned worker starts clean with one OpenMP thread), Dask distributed (``"dask"``: a
``LocalCluster`` of ``workers`` processes, or ``dask="tcp://host:8786"`` for a running scheduler),
or any ``concurrent.futures.Executor`` or ``distributed.Client`` given as is. Only this process
writes the store; workers return plain data. The store's writes run on a thread of their own
(:class:`_Writer`), so that they overlap the next cases instead of adding to them.
"""
from __future__ import annotations

import os
import queue
import signal
import threading
import time
from dataclasses import dataclass
from os import PathLike

from . import spec as _spec
from .execute import execute, worker_init
from .store import Store


@dataclass(frozen=True)
class RunSummary:
    """What one call of :func:`run` did: cases in the study, skipped as already finished,
    run now (of which failed), and whether Ctrl-C stopped it."""

    out: str
    cases: int
    skipped: int
    finished: int
    failed: int
    interrupted: bool
    wall_s: float

    def __str__(self) -> str:
        state = "interrupted" if self.interrupted else "done"
        return (f"{state}: {self.cases} cases, {self.skipped} already finished, {self.finished} run now "
                f"({self.failed} failed) in {self.wall_s:.1f} s; results in {self.out}")


def _study(spec_or_path) -> _spec.Study:
    if isinstance(spec_or_path, _spec.Study):
        return spec_or_path
    return _spec.load(spec_or_path)


def run(spec_or_path, out: str | PathLike, *, executor="process", workers: int | None = None,
        dask: str | None = None, progress: bool = True, retry_failed: bool = True) -> RunSummary:
    """Runs the cases of a study (a :class:`Study` or a study file) that ``out`` does not hold
    finished yet, and records each as it finishes. A case whose definition changed has a new id,
    so it runs again; ``retry_failed`` reruns the cases that failed before.

    ``executor``: ``"inline"``, ``"process"`` (``workers`` processes, default the CPU count),
    ``"dask"`` (``dask``: ``"local"``/None for a LocalCluster of ``workers`` processes, or a
    scheduler's address), a ``concurrent.futures.Executor`` or a ``distributed.Client``.
    Ctrl-C stops the study (the finished cases stay) and raises KeyboardInterrupt."""
    study = _study(spec_or_path)
    t0 = time.perf_counter()
    store = Store(out)
    try:
        store.save_plan(study)
        done = store.finished_ids()
        if not retry_failed:
            done |= {r[0] for r in store.db.execute("SELECT case_id FROM results WHERE status = 'failed'")}
        todo = [c for c in study.cases if c.id not in done]
        counts = {"finished": 0, "failed": 0}
        bar = _bar(progress, study, len(todo))

        def stored(case, outcome):  # on the writer's thread, once the case is in the store
            counts["finished"] += 1
            counts["failed"] += outcome["status"] != "ok"
            if bar is not None:
                bar.update()
                if counts["failed"]:
                    bar.set_postfix(failed=counts["failed"], refresh=False)

        interrupted = False
        writer = _Writer(store, stored)
        try:
            if todo:
                _executor(executor, workers, dask).run(todo, writer.put, study.histories)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            try:
                interrupted |= writer.close()  # every case handed over is stored first
            finally:
                if bar is not None:
                    bar.close()
        summary = RunSummary(str(out), len(study.cases), len(study.cases) - len(todo), counts["finished"],
                             counts["failed"], interrupted, time.perf_counter() - t0)
    finally:
        store.close()
    if summary.interrupted:
        raise KeyboardInterrupt(str(summary))
    return summary


class _Writer:
    """Stores the finished cases in the order they come, on a thread of its own: the compiled
    core releases the GIL while it runs a case, so the store's writes (history file, SQLite row)
    overlap the next case instead of adding to it. Only this thread uses the store's connection
    until :meth:`close`, which stores every case handed over before it returns. A write that
    fails stops the study with its error (raised by the next :meth:`put` or by :meth:`close`)."""

    def __init__(self, store, stored):
        self.store, self.stored = store, stored
        self.queue: queue.Queue = queue.Queue(maxsize=64)  # a bound: a slow disk slows the cases
        self.error: BaseException | None = None
        self.dropping = False
        self.thread = threading.Thread(target=self._loop, name="hevcpp-study-store", daemon=True)
        self.thread.start()

    def put(self, case, outcome) -> None:
        if self.error is not None:
            raise self.error
        self.queue.put((case, outcome))

    def _loop(self) -> None:
        while (item := self.queue.get()) is not None:
            if self.error is not None or self.dropping:
                continue
            try:
                self.store.record(*item)
                self.stored(*item)
            except BaseException as e:  # noqa: BLE001 - handed to the runner's thread
                self.error = e

    def close(self) -> bool:
        """Waits until every case handed over is stored (a Ctrl-C meanwhile: the cases not yet
        stored are dropped, they run again next time); True if a Ctrl-C came. Raises the error
        of a write that failed."""
        interrupted = False
        while True:  # the end mark must get in, or the thread would wait for more cases forever
            try:
                self.queue.put(None)
                break
            except KeyboardInterrupt:  # a full queue and Ctrl-C: drop what waits, and it soon has room
                interrupted = self.dropping = True
        while self.thread.is_alive():
            try:
                self.thread.join()
            except KeyboardInterrupt:  # stop after the case being written: the store stays whole
                interrupted = self.dropping = True
        if self.error is not None:
            raise self.error
        return interrupted


def _bar(progress: bool, study, total: int):
    if not progress or total == 0:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"study {study.name}", unit="case")


def _executor(executor, workers, dask):
    if isinstance(executor, str):
        if executor == "inline":
            return _Inline()
        if executor == "process":
            return _Pool(workers)
        if executor == "dask":
            return _Dask(dask or "local", workers)
        from .. import _core

        raise _core.InputError(f"study run: executor: must be 'inline', 'process' or 'dask' (got {executor!r})")
    if hasattr(executor, "gather") and hasattr(executor, "scheduler_info"):  # a distributed.Client
        return _Dask(executor, workers)
    return _Futures(executor)


class _Inline:
    """Every case in this process, one after another. Ctrl-C: the optimizers of the compiled core
    catch it themselves (they stop with their best so far), so a handler of our own notes it and
    that case is dropped, not recorded as finished (it reruns next time)."""

    def run(self, cases, record, history=True):
        stopped = []

        def on_sigint(signum, frame):
            stopped.append(True)
            raise KeyboardInterrupt

        previous = signal.getsignal(signal.SIGINT)
        try:
            signal.signal(signal.SIGINT, on_sigint)
        except ValueError:  # not the main thread: Ctrl-C is not ours to handle
            previous = None
        try:
            for case in cases:
                outcome = execute(case.task(history))
                if stopped:
                    raise KeyboardInterrupt
                record(case, outcome)
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)


class _Futures:
    """Any concurrent.futures executor: every case submitted, recorded as it completes. On
    Ctrl-C the cases not started are cancelled and those running finish and are recorded (a
    second Ctrl-C stops waiting for them)."""

    def __init__(self, pool):
        self.pool = pool

    def run(self, cases, record, history=True):
        from concurrent.futures import as_completed

        futures = {}
        recorded = set()

        def take(future):
            recorded.add(future)
            record(futures[future], _outcome(future, futures[future]))

        try:
            for c in cases:
                futures[self.pool.submit(execute, c.task(history))] = c
            for future in as_completed(futures):
                take(future)
        except KeyboardInterrupt:
            finishing = [f for f in futures if not f.cancel() and f not in recorded]
            try:
                for future in as_completed(finishing):
                    take(future)
            except KeyboardInterrupt:
                self.abandon()
            raise

    def abandon(self) -> None:
        """What a second Ctrl-C does: stop waiting for the running cases."""


def _outcome(future, case) -> dict:
    """The worker's outcome, or a failed one when the worker itself died (killed, out of memory)."""
    try:
        return future.result()
    except Exception as e:  # noqa: BLE001
        return {"id": case.id, "status": "failed", "error": f"{type(e).__name__}: {e} (the worker died)"}


class _Pool(_Futures):
    """A local pool of spawned processes (workers ignore Ctrl-C: this process handles it)."""

    def __init__(self, workers):
        self.workers = workers or os.cpu_count() or 1

    def run(self, cases, record, history=True):
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.pool = ProcessPoolExecutor(max_workers=min(self.workers, len(cases)),
                                        mp_context=mp.get_context("spawn"), initializer=worker_init)
        try:
            super().run(cases, record, history)
        finally:
            self.pool.shutdown(wait=not getattr(self, "abandoned", False), cancel_futures=True)

    def abandon(self) -> None:
        # Ending a worker while it sends its result could leave the pool's reader waiting for the
        # rest of the message; only a second Ctrl-C takes that risk.
        self.abandoned = True
        for process in list(getattr(self.pool, "_processes", {}).values()):
            process.terminate()


class _Dask:
    """Dask distributed: a LocalCluster of worker processes (one thread each) or a running
    scheduler's address, or a Client given as is. Each case is one task."""

    def __init__(self, where, workers):
        self.where, self.workers = where, workers

    def run(self, cases, record, history=True):
        from distributed import Client, LocalCluster, as_completed

        cluster = client = None
        if isinstance(self.where, str):
            if self.where == "local":
                # one thread a worker: a case's OpenMP loops run on one thread there too (Dask's
                # nanny sets OMP_NUM_THREADS=1 in the workers it starts)
                cluster = LocalCluster(n_workers=self.workers or os.cpu_count() or 1, threads_per_worker=1,
                                       processes=True, dashboard_address=None, silence_logs=40)
                client = Client(cluster)
            else:
                client = Client(self.where)
            owner = True
        else:
            client, owner = self.where, False
        futures = {}
        try:
            for c in cases:
                futures[client.submit(execute, c.task(history), key=f"hevcpp-case-{c.id}", pure=False)] = c
            for future in as_completed(futures):
                record(futures[future], _outcome(future, futures[future]))
        except BaseException:
            client.cancel(list(futures))
            raise
        finally:
            if owner:
                client.close()
                if cluster is not None:
                    cluster.close()

"""Where a study's runs execute: a local pool (default) or a Dask distributed cluster.

Both run the same task, ``execute``: one ``ibmflow run`` child process (``ibmflow.runner``) with
its thread share, so a row is the same whichever executor ran it. ``submit`` returns a
``concurrent.futures.Future`` of the task's result dict; ``cancel`` makes tasks not yet started
return at once as cancelled and asks running children to save their state and end.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import socket
import threading
import time
import uuid
from dataclasses import asdict
from pathlib import Path

from ibmflow.runner import run_case, threads_per_job
from ibmflow.study.plan import StudyError

__all__ = ["execute", "LocalPool", "DaskPool", "ExecutorError"]


class ExecutorError(RuntimeError):
    """The executor cannot start (Dask not installed, scheduler unreachable)."""


def execute(task: dict, threads: int, stop=None) -> dict:
    """Run one study point: ``ibmflow run`` in ``task['folder']``; the result as a plain dict."""
    from ibmflow import __version__

    if stop is not None and stop.is_set():
        return {"status": "cancelled", "message": "not started: the study was interrupted"}
    if task["ibmflow"] != __version__:
        return {"status": "failed", "message": f"this worker has ibmflow {__version__}, the "
                                               f"study {task['ibmflow']}"}
    res = run_case(task["scene"], task["sets"], Path(task["folder"]), threads, task["timeout"],
                   stop, extra=["--overwrite"])
    if res.status == "interrupted":  # the study runs it again from the start when resumed
        res.message = (f"stopped at step {res.summary.get('steps')}" if res.summary else
                       "stopped before its first step") + "; it runs again when the study resumes"
    return {**asdict(res), "threads": threads, "host": socket.gethostname()}


class LocalPool:
    """``jobs`` runs at a time on this machine, each with ``threads`` (default cores / jobs)."""

    def __init__(self, jobs: int = 1, threads: int | None = None):
        self.threads = threads_per_job(jobs, threads)
        self.stop = threading.Event()
        self.pool = cf.ThreadPoolExecutor(max_workers=jobs)
        self.describe = f"local pool, {jobs} at a time, {self.threads} thread(s) each"

    def submit(self, task: dict) -> cf.Future:
        return self.pool.submit(execute, task, self.threads, self.stop)

    def cancel(self) -> None:
        self.stop.set()

    def close(self) -> None:
        self.pool.shutdown(wait=True)


class _Polled:
    """A cluster-wide ``distributed.Event`` read at most once a second (each read asks the
    scheduler); an unreachable scheduler reads as not set."""

    def __init__(self, event, every: float = 1.0):
        self.event, self.every, self.last, self.value = event, every, -1e9, False

    def is_set(self) -> bool:
        now = time.monotonic()
        if not self.value and now - self.last >= self.every:
            self.last = now
            try:
                self.value = bool(self.event.is_set())
            except Exception:  # noqa: BLE001 - the run goes on; the client still records it
                self.value = False
        return self.value


def dask_execute(task: dict, threads: int | None, event_name: str) -> dict:
    """``execute`` on a Dask worker: its thread share is the worker's cores over its threads."""
    from distributed import Event, get_worker

    if threads is None:
        threads = max(1, (os.cpu_count() or 1) // max(1, get_worker().state.nthreads))
    return execute(task, threads, _Polled(Event(event_name)))


class DaskPool:
    """Tasks on a Dask distributed cluster: the scheduler at ``scheduler`` (tcp://host:port), or
    a local cluster of ``local_cluster`` worker threads. Run folders are written by the workers,
    so a remote cluster needs the study folder on a file system they share; the table is written
    here from the results the tasks return."""

    def __init__(self, scheduler: str | None = None, local_cluster: int | None = None,
                 threads: int | None = None, processes: bool = False):
        try:
            import distributed
        except ImportError:
            raise ExecutorError("the Dask executor needs dask.distributed: pip install "
                                "'ibmflow[dask]'") from None
        self.cluster = None
        self.threads = threads
        try:
            if local_cluster is not None:
                # each task only waits on its child process, so threads are enough
                self.cluster = distributed.LocalCluster(
                    n_workers=1, threads_per_worker=local_cluster, processes=processes,
                    dashboard_address=None)
                self.client = distributed.Client(self.cluster)
                where = f"a local Dask cluster of {local_cluster} worker thread(s)"
            else:
                self.client = distributed.Client(scheduler, timeout=30)
                where = f"the Dask scheduler {scheduler}"
        except (OSError, TimeoutError) as exc:
            self.close()
            raise ExecutorError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        self.event_name = f"ibmflow-study-stop-{uuid.uuid4().hex}"
        self.event = distributed.Event(self.event_name, client=self.client)
        share = f"{threads} thread(s) each" if threads else "each run with its worker's share of the cores"
        self.describe = f"{where}, {share}"

    def submit(self, task: dict) -> cf.Future:
        out: cf.Future = cf.Future()
        out.set_running_or_notify_cancel()
        fut = self.client.submit(dask_execute, task, self.threads, self.event_name, pure=False,
                                 key=f"ibmflow-run-{task['hash']}-{uuid.uuid4().hex[:8]}")

        def done(f):
            try:
                if f.cancelled():
                    out.set_result({"status": "cancelled", "message": "the Dask task was cancelled"})
                else:
                    out.set_result(f.result())
            except Exception as exc:  # noqa: BLE001 - a lost worker or a task error is the row's
                out.set_result({"status": "failed", "message": f"Dask task failed: "
                                                               f"{type(exc).__name__}: {exc}"})

        fut.add_done_callback(done)
        return out

    def cancel(self) -> None:
        try:
            self.event.set()
        except Exception:  # noqa: BLE001 - the scheduler is gone: nothing more will start
            pass

    def close(self) -> None:
        for obj in (getattr(self, "client", None), self.cluster):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001 - closing a cluster that is already gone
                    pass


def make_executor(jobs: int | None, threads: int | None, scheduler: str | None,
                  local_cluster: int | None):
    """The local pool, or a Dask one where a scheduler or a local cluster is named."""
    if scheduler is not None or local_cluster is not None:
        if jobs is not None:
            raise StudyError("--jobs is for the local pool; a Dask cluster runs as many at a "
                             "time as it has worker threads")
        return DaskPool(scheduler=scheduler, local_cluster=local_cluster, threads=threads)
    return LocalPool(jobs or 1, threads)

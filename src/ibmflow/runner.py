"""One ``ibmflow run`` child process per case, shared by ``ibmflow compare`` and ``ibmflow study``.

Each child gets its thread share (NUMBA_NUM_THREADS, OMP_NUM_THREADS and ``--threads``), a log
file in its folder, an optional timeout, and a stop event: when it is set the child gets SIGINT
(it saves a checkpoint and ends) and SIGKILL if it outlasts STOP_GRACE.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

STOP_GRACE = 30.0  # seconds a child has to save its state after SIGINT before it is killed


def threads_per_job(jobs: int, threads: int | None) -> int:
    if threads is not None:
        return threads
    return max(1, (os.cpu_count() or 1) // jobs)


def wait_child(proc, timeout: float | None, stop) -> str:
    """Wait for ``proc``: '' when it ended, 'timeout', or 'stopped' (``stop`` was set: the child
    got SIGINT, so it saves a checkpoint, and SIGKILL if it outlasts STOP_GRACE)."""
    end = None if timeout is None else time.monotonic() + timeout
    while True:
        try:
            proc.wait(timeout=0.2)
            return ""
        except subprocess.TimeoutExpired:
            pass
        if stop is not None and stop.is_set():
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=STOP_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            return "stopped"
        if end is not None and time.monotonic() > end:
            proc.kill()
            proc.wait()
            return "timeout"


@contextmanager
def stop_on_signals(stop):
    """SIGINT and SIGTERM set ``stop``: runs not started are cancelled, running ones are asked
    to save their state and end."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@dataclass
class CaseResult:
    status: str
    rc: int | None = None
    summary: dict = field(default_factory=dict)
    message: str = ""


def run_time(summary: dict) -> float:
    """Stepping time without the first step (which compiles or loads the kernels)."""
    s = summary
    if s.get("ns_per_cell_step") and s.get("steps", 0) > 1:
        return s["ns_per_cell_step"] * s["ncells"] * (s["steps"] - 1) * 1e-9
    return float(s.get("wall_time_s", math.nan))


def run_case(scene: str, sets: list[str], folder: Path, threads: int, timeout: float | None,
             stop=None, extra: list[str] = ()) -> CaseResult:
    """``ibmflow run scene --set ...`` in ``folder`` and what came of it. log.txt there holds the
    command and the run's output: its progress lines as the scene sets them (by default one every
    10 s once a run takes over 3 s), so that a long run in a study can be followed."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "ibmflow", "run", scene, "--out", str(folder), "--quiet",
           "--threads", str(threads), *extra]
    for s in sets:
        cmd += ["--set", s]
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), OMP_NUM_THREADS=str(threads))
    with open(folder / "log.txt", "w") as log:
        log.write(" ".join(cmd) + "\n")
        log.flush()
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        how = wait_child(proc, timeout, stop)
    return case_result(proc.returncode, how, folder, timeout)


def case_result(rc: int | None, how: str, folder: Path, timeout: float | None = None) -> CaseResult:
    """What came of a child that ended with ``rc`` (``how`` from ``wait_child``), from its exit
    status and the summary.json it left in ``folder``."""
    res = CaseResult("pending", rc)
    if how == "timeout":
        res.status, res.message = "timeout", f"no result within {timeout:g} s (killed)"
        return res
    summary = folder / "summary.json"
    done = json.loads(summary.read_text()) if summary.exists() else None
    if done is not None and (res.rc == 0 or how == "stopped" and "interrupted" not in done):
        res.summary, res.status = done, "ok"  # stopped after it wrote its last result
    elif res.rc == 130:
        res.status = "interrupted"
        if done is not None:
            res.summary = done
            res.message = (f"stopped at step {res.summary.get('steps')}; continue it with "
                           f"--restart {res.summary.get('checkpoint')}")
        else:
            res.message = "stopped before its first step"
    elif how == "stopped" and res.rc != -signal.SIGKILL and done is None:
        # SIGINT while the child was still starting: Python's import machinery and pydantic's
        # schema build turn the KeyboardInterrupt into their own errors (exit status 1)
        res.status, res.message = "interrupted", "stopped before its first step"
    elif res.rc is not None and res.rc < 0:
        res.status = "killed"
        res.message = f"killed by {signal.Signals(-res.rc).name}"
    else:
        res.status = {2: "invalid", 3: "unstable"}.get(res.rc, "failed")
        lines = (folder / "log.txt").read_text().strip().splitlines()
        res.message = lines[-1] if len(lines) > 1 else f"exit status {res.rc}"
    return res

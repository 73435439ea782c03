"""``ibmflow study``: resolve every point, run what is not cached, tabulate, search, draw.

A point is one set of parameter values. Its scene is the base scene with ``set:``, the varied
scene keys and the derived values applied, validated like any scene; its hash (the normalised
scene dump and the ibmflow version) names its folder, DIR/runs/<hash>/, where ``result.json``
records what came of it. A finished point (ok, or failed for a reason of its own: invalid,
unstable, failed) is not run again; interrupted, cancelled, killed and timed-out points are.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import queue
import shlex
import threading
import time
from pathlib import Path
from typing import Any

from ibmflow.compare import _MISSING, _cell
from ibmflow.config.loader import ConfigError
from ibmflow.output.atomic import atomic_path, write_json
from ibmflow.runner import run_time, stop_on_signals
from ibmflow.study.config import FIXED_COLUMNS, Study, load_study
from ibmflow.study.plan import (FINAL, RESULT, Planner, Point, SearchResult, StudyError,
                                StudyResult, describe_point, PointEnded, RootFound, StopStudy,
                                bracket_note, sign_change)

__all__ = ["StudyError", "run_study", "Point", "StudyResult"]

class Engine:
    def __init__(self, path: Path, out: Path, study: Study, planner: Planner, executor,
                 retry_failed: bool, echo):
        self.path, self.out, self.study, self.planner = path, out, study, planner
        self.executor, self.retry_failed, self.echo = executor, retry_failed, echo
        self.points: dict[str, Point] = {}
        self.lock = threading.Lock()
        self.results: queue.Queue = queue.Queue()
        self.stop = threading.Event()
        self.ran = 0
        self.finished = 0
        self.searches: list[SearchResult] = []
        self.params = list(study.vary) + ([study.search.along] if study.search and
                                          study.search.along not in study.vary else [])

    # --- points ---------------------------------------------------------------------------
    def make(self, params: dict[str, Any], order: tuple, origin: str) -> Point:
        sets, derived, h = self.planner.resolve(params)
        with self.lock:
            p = self.points.get(h)
            if p is None:
                p = Point(params, derived, sets, h, self.out / "runs" / h, order)
                self.points[h] = p
            elif p.params != params and origin == "grid":
                raise StudyError(f"{describe_point(p.params)} and {describe_point(params)} give the same "
                                 f"scene; does every varied parameter reach it (a symbol that no "
                                 f"derive uses)?")
            else:
                p.order = min(p.order, order)
            if origin not in p.origins:
                p.origins.append(origin)
        return p

    def cached(self, p: Point) -> dict | None:
        f = p.folder / RESULT
        try:
            rec = json.loads(f.read_text())
        except (OSError, ValueError):
            return None
        if rec.get("hash") != p.hash:
            return None
        keep = ("ok",) if self.retry_failed else FINAL
        return rec if rec.get("status") in keep else None

    def request(self, p: Point) -> None:
        """Run ``p`` unless it is cached or already under way (each point runs once)."""
        with self.lock:
            if p.requested:
                return
            p.requested = True
        rec = self.cached(p)
        if rec is not None:
            self.results.put(("run", p, rec, True))
        elif self.stop.is_set():
            self.results.put(("run", p, {"status": "cancelled", "message": "not started: the "
                                         "study was interrupted"}, False))
        else:
            task = {"scene": str(self.planner.base), "sets": p.sets,
                    "folder": str(p.folder.resolve()), "timeout": self.study.timeout,
                    "hash": p.hash, "ibmflow": self.planner.version}
            self.executor.submit(task).add_done_callback(lambda f, p=p: self._finished(p, f))

    def _finished(self, p: Point, fut) -> None:
        try:
            rec = fut.result()
        except BaseException as exc:  # noqa: BLE001 - the task's failure is the row's
            rec = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
        self.results.put(("run", p, rec, False))

    def record(self, p: Point, rec: dict, cached: bool) -> None:
        """A finished point (main thread): result.json, its fields, a line on stdout."""
        if not cached and rec.get("status") != "cancelled":
            self.ran += 1
            write_json(p.folder / RESULT, {"hash": p.hash, "ibmflow": self.planner.version,
                                           "params": p.params, "derived": p.derived,
                                           "sets": p.sets, **rec})
        p.status = rec.get("status", "failed")
        p.message = rec.get("message", "")
        p.summary = rec.get("summary") or {}
        p.threads = rec.get("threads", p.summary.get("threads"))
        p.cached = cached
        self.finished += 1
        p.done.set()
        self.say(p)

    def say(self, p: Point) -> None:
        n = len(self.points)
        head = f"  [{self.finished}/{n}] {describe_point(p.params)}: "
        if p.status == "ok":
            parts = []
            for name, path in self.study.metrics.items():
                v = p.metric(path)
                parts.append(f"{name} " + ("(missing)" if v is _MISSING else
                                           f"{v:.6g}" if isinstance(v, float) else _cell(v)))
            parts.append(f"run time {run_time(p.summary):.3g} s")
            self.echo(head + ", ".join(parts) + (" (cached)" if p.cached else ""))
        else:
            self.echo(head + f"{p.status}: {p.message}")

    # --- search ---------------------------------------------------------------------------
    def search(self, res: SearchResult) -> None:
        s = self.study.search
        values: dict[float, float] = {}
        known: set[float] = set()  # grid points inside the bracket: not the search's own runs

        def point(x: float) -> Point:
            params = {k: (x if k == s.along else res.combo[k]) for k in self.params}
            try:
                p = self.make(params, (1, res.order, len(values)), "search")
            except ConfigError as exc:
                raise PointEnded("failed", f"{s.along}={x:.6g}: " + "; ".join(
                    f"{loc}: {msg}" for loc, msg in exc.errors)) from None
            self.request(p)
            return p

        def value(x: float, p: Point | None = None) -> float:
            if x in values:
                return values[x]
            if len(values) - len(known) >= s.max_runs:
                raise PointEnded("not converged", f"no root within {s.max_runs} runs (max_runs)"
                                 + bracket_note(values, s.along))
            p = p or point(x)
            p.done.wait()
            if self.stop.is_set() and p.status != "ok":
                raise StopStudy
            if p.status != "ok":
                raise PointEnded("failed", f"the run at {s.along}={x:.6g} {p.status}: {p.message}")
            v = p.metric(self.study.metrics[s.metric])
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise PointEnded("failed", f"{s.metric} at {s.along}={x:.6g} is not a number "
                                       f"({_cell(v) or 'missing'})")
            values[x] = float(v) - s.target
            if abs(values[x]) <= s.metric_tolerance:
                raise RootFound(x)
            return values[x]

        a, b = s.bracket
        try:
            pa, pb = point(a), point(b)  # both ends at once
            fa, fb = value(a, pa), value(b, pb)
            for q in self.grid:  # the grid's values inside the bracket narrow it for free
                x = q.params.get(s.along)
                if a < x < b and all(q.params[k] == v for k, v in res.combo.items()):
                    q.done.wait()
                    known.add(x)
                    try:
                        value(x, q)
                    except PointEnded:  # a failed grid run: the bracket does without it
                        known.discard(x)
            pair = sign_change(values)
            if pair is None:
                raise PointEnded("no bracket", f"{s.metric} - {s.target:g} is {fa:.4g} at {s.along}="
                                           f"{a:g} and {fb:.4g} at {b:g}: no sign change")
            a, b = pair
            from scipy.optimize import brentq

            root, info = brentq(value, a, b, xtol=s.xtol, maxiter=s.max_runs, full_output=True,
                                disp=False)
            if not info.converged:
                raise PointEnded("not converged", f"Brent's method: {info.flag}")
            res.status, res.root = "ok", float(root)
        except RootFound as f:
            res.status, res.root = "ok", f.x
        except PointEnded as e:
            res.status, res.message = e.status, e.message
        except StopStudy:
            res.status, res.message = "cancelled", "the study was interrupted"
        except Exception as exc:  # noqa: BLE001 - a search's failure is its row, not the study's
            res.status, res.message = "failed", f"{type(exc).__name__}: {exc}"
        if res.root is not None and res.root in values:
            res.metric = values[res.root] + s.target
        res.runs = len(values) - len(known)
        self.results.put(("search", res))

    # --- tables ---------------------------------------------------------------------------
    def rows(self, final: bool = False) -> list[Point]:
        pts = sorted(self.points.values(), key=lambda p: p.order)
        return [p for p in pts if p.done.is_set() or final]

    def row(self, p: Point) -> dict[str, Any]:
        s = p.summary
        r: dict[str, Any] = {k: p.params.get(k) for k in self.params}
        r.update(p.derived)
        for name, path in self.study.metrics.items():
            v = p.metric(path)
            r[name] = None if v is _MISSING else v
        rt = run_time(s) if s else math.nan
        status = p.status if p.done.is_set() else "cancelled"
        r.update({"status": status,
                  "message": p.message if p.done.is_set() else "not run: the study was interrupted",
                  "run_time_s": rt if math.isfinite(rt) else None,
                  "wall_time_s": s.get("wall_time_s"), "steps": s.get("steps"),
                  "cells": "x".join(map(str, s["cells"])) if s.get("cells") else None,
                  "threads": p.threads, "ns_per_cell_step": s.get("ns_per_cell_step"),
                  "origin": "+".join(p.origins), "cached": p.cached, "hash": p.hash,
                  "folder": str(p.folder)})
        return r

    def columns(self) -> list[str]:
        return self.params + list(self.study.derive) + list(self.study.metrics) + list(FIXED_COLUMNS)

    def write(self, final: bool = False) -> None:
        rows = [self.row(p) for p in self.rows(final)]
        cols = self.columns()
        _write_csv(self.out / "study.csv", cols, rows)
        data = {"study": str(self.path), "scene": str(self.planner.base),
                "parameters": self.params, "derived": list(self.study.derive),
                "metrics": dict(self.study.metrics), "rows": rows}
        s = self.study.search
        if s is not None:
            data["search"] = {"metric": s.metric, "along": s.along, "bracket": list(s.bracket),
                              "target": s.target, "results": [self.search_row(r) for r in
                                                              sorted(self.searches, key=lambda r: r.order)]}
            self.write_search_csv(data["search"]["results"])
        write_json(self.out / "study.json", data)

    def search_row(self, r: SearchResult) -> dict[str, Any]:
        return {**r.combo, "status": r.status, "root": r.root, "metric": r.metric, "runs": r.runs,
                "message": r.message}

    def write_search_csv(self, rows: list[dict]) -> None:
        s = self.study.search
        cols = [k for k in self.study.vary if k != s.along] + ["status", "root", "metric", "runs",
                                                                "message"]
        _write_csv(self.out / "search.csv", cols, rows)

    # --- the loop ---------------------------------------------------------------------------
    def plan(self) -> None:
        """Every grid point and the bracket ends of every search, resolved and validated."""
        st, s = self.study, self.study.search
        axes = [(k, v.values() if not isinstance(v, list) else list(v)) for k, v in st.vary.items()]
        self.grid = []
        if s is None or s.along in st.vary:  # else the searched parameter has no grid of its own
            for i, combo in enumerate(itertools.product(*[vals for _, vals in axes])):
                self.grid.append(self.make(dict(zip([k for k, _ in axes], combo)), (0, i), "grid"))
        self.combos = []
        if s is not None:
            others = [(k, vals) for k, vals in axes if k != s.along]
            self.combos = [dict(zip([k for k, _ in others], c))
                           for c in itertools.product(*[vals for _, vals in others])]
            for i, c in enumerate(self.combos):
                for x in s.bracket:
                    self.make({k: (x if k == s.along else c[k]) for k in self.params}, (1, i, -1),
                              "search")

    def run(self) -> StudyResult:
        st, s = self.study, self.study.search
        todo = sum(self.cached(p) is None for p in self.points.values())
        self.echo(f"study {self.path.name}: {len(self.points)} runs planned "
                  f"({len(self.points) - todo} cached)"
                  + (f", and a search for {s.metric} = {s.target:g} along {s.along} in "
                     f"[{s.bracket[0]:g}, {s.bracket[1]:g}] for {len(self.combos)} "
                     f"combination(s)" if s else "") + f"; {self.executor.describe}")
        threads = []
        with stop_on_signals(self.stop):
            for p in self.grid:
                self.request(p)
            for i, c in enumerate(self.combos):
                r = SearchResult(c, i)
                self.searches.append(r)
                t = threading.Thread(target=self.search, args=(r,), daemon=True)
                t.start()
                threads.append(t)
            cancelled = False
            open_searches = len(threads)
            while True:
                if self.stop.is_set() and not cancelled:
                    cancelled = True
                    self.echo("study: interrupted: cancelling the runs not started; running "
                              "ones save their state and end")
                    self.executor.cancel()
                got = False
                try:
                    item = self.results.get(timeout=0.2)
                    while True:  # everything that has finished, then one table write
                        got = True
                        if item[0] == "search":
                            open_searches -= 1
                            self.say_search(item[1])
                        else:
                            self.record(*item[1:])
                        item = self.results.get_nowait()
                except queue.Empty:
                    pass
                if got:
                    self.write()
                with self.lock:
                    busy = any(q.requested and not q.done.is_set() for q in self.points.values())
                if not busy and open_searches == 0 and self.results.empty():
                    break
        for t in threads:
            t.join()
        self.write(final=True)
        figures = []
        if st.figures:
            from ibmflow.study.figures import draw

            figures = draw(self.out, st, [self.row(p) for p in self.rows(True)],
                           [self.search_row(r) for r in self.searches], self.echo,
                           title=st.name or self.path.stem)
        return StudyResult(self.rows(True), self.searches, self.ran, self.stop.is_set(), figures)

    def say_search(self, r: SearchResult) -> None:
        s = self.study.search
        head = f"  search {describe_point(r.combo)}: "
        if r.status == "ok":
            m = f", {s.metric} {r.metric:.3g}" if r.metric is not None else ""
            self.echo(head + f"{s.along} = {r.root:.6g}{m} ({r.runs} runs)")
        else:
            self.echo(head + f"{r.status}: {r.message}")


def run_study(path: str | Path, out: str | Path, jobs: int | None = None,
              threads: int | None = None, scheduler: str | None = None,
              local_cluster: int | None = None, retry_failed: bool = False, executor=None,
              resume_hint: list[str] | None = None, echo=print) -> StudyResult:
    """Run a study. Bad input (ConfigError, StudyError) is refused before anything runs or is
    written; ``executor`` (anything with submit, cancel, describe) replaces the default."""
    from ibmflow.output.folder import lock_folder

    path, out = Path(path), Path(out)
    if jobs is not None and jobs < 1:
        raise StudyError(f"--jobs must be at least 1 (got {jobs})")
    study, exprs, constants = load_study(path)
    planner = Planner(path, study, exprs, constants)
    t0 = time.perf_counter()
    engine = Engine(path, out, study, planner, executor, retry_failed, echo)
    engine.plan()
    own = executor is None
    if own:  # before the folder is made: an unreachable scheduler leaves nothing behind
        from ibmflow.study.executors import make_executor

        engine.executor = make_executor(jobs, threads, scheduler, local_cluster)
    try:
        with lock_folder(out):
            result = engine.run()
    finally:
        if own:
            engine.executor.close()
    done = sum(p.status == "ok" for p in result.points)
    failed = [p for p in result.points if p.status not in ("ok", "cancelled", "interrupted")]
    echo(f"study: {len(result.points)} rows ({result.ran} ran, "
         f"{sum(p.cached for p in result.points)} cached, {len(failed)} failed) in "
         f"{time.perf_counter() - t0:.1f} s; table {out / 'study.csv'}"
         + (f", figures {', '.join(str(f) for f in result.figures)}" if result.figures else ""))
    if result.interrupted:
        again = resume_hint or ["ibmflow", "study", str(path), "--out", str(out)]
        echo(f"study: interrupted: {done} of {len(result.points)} runs finished (kept in "
             f"{out / 'runs'}); resume, running only what is missing, with:\n  {shlex.join(again)}")
    return result


def _write_csv(path: Path, cols: list[str], rows: list[dict]) -> None:
    """A table, one row per dict (missing cells empty), written atomically."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows([{k: _cell(r.get(k)) for k in cols} for r in rows])
    with atomic_path(path) as tmp:
        tmp.write_text(buf.getvalue())

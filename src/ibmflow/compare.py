"""``ibmflow compare``: run every combination of varied config keys, tabulate error against run time.

Each run is a separate ``ibmflow run`` process with its share of the cores (NUMBA_NUM_THREADS and
the FFT workers set to it), so runs do not disturb each other's timing beyond sharing the memory
bus. The table holds each run's error against the reference the scene declares
(``summary.diagnostics.reference.error``) and its run time; the observed order of each line is the
least-squares slope of log(error) against log(resolution). ``--metric`` adds summary quantities
(dotted paths into each run's summary.json) as columns. Without an error to plot (no reference,
or a reference that reports none) the table is written and the plot is not, and stdout says why.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import subprocess  # noqa: F401 (tests patch compare.subprocess.Popen)
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ibmflow.output.atomic import atomic_path, write_json
from ibmflow.runner import STOP_GRACE, run_case, run_time  # noqa: F401
from ibmflow.runner import stop_on_signals as _stop_on_signals
from ibmflow.runner import threads_per_job as _threads_per_job
from ibmflow.runner import wait_child as _wait  # noqa: F401


class CompareError(ValueError):
    pass


def split_values(raw: str) -> list[str]:
    """Split ``a,b,[1,2],{k: v}`` at the commas outside brackets and braces."""
    out, depth, cur = [], 0, ""
    for ch in raw:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    if depth != 0 or any(v == "" for v in out):
        raise CompareError(f"cannot split {raw!r} into values (empty value or unbalanced brackets)")
    return out


FIXED_COLUMNS = ("status", "error", "run_time_s", "wall_time_s", "steps", "cells", "threads",
                 "ns_per_cell_step", "resolution", "message")
_MISSING = object()


def parse_metrics(items: list[str], axes) -> list[str]:
    """The ``--metric`` keys: dotted paths into summary.json, each a new column."""
    keys: list[str] = []
    taken = {k for k, _ in axes} | set(FIXED_COLUMNS)
    for item in items:
        key = item.strip()
        if not key or any(part.strip() == "" for part in key.split(".")):
            raise CompareError(f"--metric expects a dotted path into summary.json such as "
                               f"diagnostics.kinetic_energy; got {item!r}")
        if key in keys:
            raise CompareError(f"--metric {key} is given twice")
        if key in taken:
            raise CompareError(f"--metric {key} is already a column of compare.csv")
        keys.append(key)
    return keys


def lookup(summary: dict, key: str):
    """The value at dotted ``key`` (list items by index), or ``_MISSING`` and where the path stops."""
    node, parts = summary, key.split(".")
    for i, part in enumerate(parts):
        here = ".".join(parts[:i])
        if isinstance(node, dict):
            if part not in node:
                where = (f"{here} has no {part!r}; keys there" if here
                         else f"no top-level {part!r}; top-level keys")
                return _MISSING, f"{where}: {', '.join(node) or '(none)'}"
            node = node[part]
        elif isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                return _MISSING, f"{here} is a list of {len(node)}; {part!r} is not an index of it"
            node = node[int(part)]
        else:
            return _MISSING, f"{here} is a value, not a section"
    return node, ""


def _cell(value) -> str:
    """A metric value as a CSV cell: numbers and text as they are, lists and sections as JSON."""
    if value is _MISSING or value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def parse_vary(items: list[str]) -> list[tuple[str, list[str]]]:
    axes = []
    for item in items:
        if "=" not in item:
            raise CompareError(f"--vary expects key=v1,v2,...; got {item!r}")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key:
            raise CompareError(f"--vary has an empty key in {item!r}")
        if key in (k for k, _ in axes):
            raise CompareError(f"--vary {key} is given twice")
        axes.append((key, split_values(raw)))
    if not axes:
        raise CompareError("give at least one --vary key=v1,v2,...")
    return axes


@dataclass
class Run:
    index: int
    values: dict[str, str]
    folder: Path
    status: str = "pending"
    rc: int | None = None
    summary: dict = field(default_factory=dict)
    message: str = ""

    def metric(self, key: str):
        return lookup(self.summary, key)[0] if self.summary else _MISSING

    @property
    def reference(self) -> dict:
        return (self.summary.get("diagnostics") or {}).get("reference") or {}

    @property
    def error(self) -> float:
        e = self.reference.get("error")
        return float(e) if isinstance(e, (int, float)) else math.nan

    @property
    def run_time(self) -> float:
        """Stepping time without the first step (which compiles or loads the kernels)."""
        return run_time(self.summary)


def _execute(run: Run, scene: str, sets: list[str], threads: int, timeout: float | None,
             stop=None) -> Run:
    if stop is not None and stop.is_set():
        run.status, run.message = "cancelled", "not started: the compare was interrupted"
        return run
    res = run_case(scene, sets + [f"{k}={v}" for k, v in run.values.items()], run.folder,
                   threads, timeout, stop)
    run.status, run.rc, run.summary, run.message = res.status, res.rc, res.summary, res.message
    return run


def _resolution(run: Run, key: str) -> float:
    """The resolution of a run: cells per diameter when the reference reports it, else the value."""
    cpd = run.reference.get("cells_per_diameter")
    if isinstance(cpd, (int, float)):
        return float(cpd)
    v = yaml.safe_load(run.values[key])
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    if isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
        return float(max(v))
    return math.nan


def observed_order(points: list[tuple[float, float]]) -> float:
    """-d log(error) / d log(resolution), least squares over the points with finite values."""
    pts = [(math.log(r), math.log(e)) for r, e in points if r > 0 and e > 0 and math.isfinite(r * e)]
    if len(pts) < 2:
        return math.nan
    n = len(pts)
    mx = sum(p[0] for p in pts) / n
    my = sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    if sxx == 0:
        return math.nan
    return -sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def group_lines(runs: list[Run], axes: list[tuple[str, list[str]]], res_key: str | None):
    """Lines of the plot: runs that differ only in the resolution key, in resolution order."""
    keys = [k for k, _ in axes if k != res_key]
    lines: dict[str, list[Run]] = {}
    for r in runs:
        label = ", ".join(f"{r.values[k]}" for k in keys) or "runs"
        lines.setdefault(label, []).append(r)
    out = []
    for label, rs in lines.items():
        if res_key is not None:
            rs = sorted(rs, key=lambda r: _resolution(r, res_key))
        order = (observed_order([(_resolution(r, res_key), r.error) for r in rs if r.status == "ok"])
                 if res_key is not None else math.nan)
        out.append((label, rs, order))
    return out


def _pick_resolution_key(axes, explicit: str | None) -> str | None:
    if explicit is not None:
        if explicit not in (k for k, _ in axes):
            raise CompareError(f"--order-key {explicit} is not one of the --vary keys")
        return explicit
    for key, values in reversed(axes):
        parsed = [yaml.safe_load(v) for v in values]
        if all(isinstance(v, (int, float, list)) and not isinstance(v, bool) for v in parsed):
            return key
    return None


def write_table(out: Path, runs: list[Run], axes, lines, res_key, metrics: list[str] = ()) -> None:
    keys = [k for k, _ in axes]
    cols = keys + list(FIXED_COLUMNS) + list(metrics)
    rows = []
    for r in runs:
        s = r.summary
        rows.append({**r.values, "status": r.status, "error": r.error, "run_time_s": r.run_time,
                     "wall_time_s": s.get("wall_time_s", math.nan), "steps": s.get("steps"),
                     "cells": "x".join(map(str, s.get("cells", []))), "threads": s.get("threads"),
                     "ns_per_cell_step": s.get("ns_per_cell_step", math.nan),
                     "resolution": _resolution(r, res_key) if res_key else math.nan,
                     "message": r.message})
    values = [{m: r.metric(m) for m in metrics} for r in runs]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows([{**row, **{m: _cell(v) for m, v in vals.items()}} for row, vals in zip(rows, values)])
    with atomic_path(out / "compare.csv") as tmp:
        tmp.write_text(buf.getvalue())
    write_json(out / "compare.json", {
        "vary": {k: v for k, v in axes},
        "resolution_key": res_key,
        "metrics": list(metrics),
        "runs": [{**row, **{m: None if v is _MISSING else v for m, v in vals.items()},
                  "reference": r.reference, "folder": str(r.folder)}
                 for row, vals, r in zip(rows, values, runs)],
        "lines": [{"label": label, "observed_order": order} for label, _, order in lines],
    })


def _points(rs: list[Run]) -> list[tuple[float, float]]:
    """(run time, error) of the finished runs of a line that a log-log plot can show."""
    return [(r.run_time, r.error) for r in rs if r.status == "ok" and r.error > 0
            and math.isfinite(r.error) and r.run_time > 0 and math.isfinite(r.run_time)]


def no_plot_reason(runs: list[Run], lines) -> str | None:
    """Why there is nothing to plot, or None when some line has points."""
    if any(_points(rs) for _, rs, _ in lines):
        return None
    done = [r for r in runs if r.status == "ok"]
    if not done:
        return "no run finished, so there is no error to plot"
    kinds = sorted({str(r.reference.get("kind")) for r in done if r.reference})
    if not kinds:
        return "the scene declares no reference, so there is no error to plot"
    return (f"the reference {', '.join(kinds)} reports no positive error "
            f"(summary.diagnostics.reference.error), so there is nothing to plot")


def resolution_label(run: Run, key: str | None) -> str:
    """What a point of the plot is labelled with: the value of the resolution key (cells per
    diameter too where the reference reports it)."""
    if key is None:
        return ""
    text = str(run.values.get(key, "")).replace(" ", "")
    cpd = run.reference.get("cells_per_diameter")
    if isinstance(cpd, (int, float)) and not isinstance(cpd, bool):
        text += f" (D/h {cpd:.3g})"
    return text


def figure(lines, title: str, res_key: str | None, plt):
    """Error against run time, one line per value of the other keys, each point labelled with
    its resolution; None when no line has a point."""
    series = []
    for label, rs, order in lines:
        done = [r for r in rs if _points([r])]
        if done:
            series.append((label, done, order))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for label, rs, order in series:
        lab = label + (f" (order {order:.2f})" if math.isfinite(order) else "")
        (line,) = ax.loglog([r.run_time for r in rs], [r.error for r in rs], "o-", label=lab)
        for r in rs:
            text = resolution_label(r, res_key)
            if text:
                ax.annotate(text, (r.run_time, r.error), xytext=(4, 4),
                            textcoords="offset points", fontsize=7, color=line.get_color())
    ax.set_xlabel("run time [s] (stepping, first step excluded)")
    ax.set_ylabel("relative error against the reference")
    ax.set_title(title + (f"\npoints labelled with {res_key}" if res_key else ""), fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[1]:
        ax.legend(fontsize=8)
    return fig


def plot(out: Path, lines, title: str, res_key: str | None = None) -> Path | None:
    if not any(_points(rs) for _, rs, _ in lines):
        return None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    fig = figure(lines, title, res_key, plt)
    with atomic_path(out / "compare.png") as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return out / "compare.png"


def compare(scene: str, vary: list[str], out: str | Path, sets: list[str] = (), jobs: int = 1,
            threads: int | None = None, order_key: str | None = None, timeout: float | None = None,
            metrics: list[str] = (), echo=print) -> tuple[list[Run], list]:
    from ibmflow.config.loader import load_scene

    axes = parse_vary(vary)
    metrics = parse_metrics(list(metrics), axes)
    if jobs < 1:
        raise CompareError(f"--jobs must be at least 1 (got {jobs})")
    res_key = _pick_resolution_key(axes, order_key)
    out = Path(out)
    combos = list(itertools.product(*[vals for _, vals in axes]))
    runs = [Run(i, dict(zip([k for k, _ in axes], c)), out / "runs" / f"run_{i:03d}")
            for i, c in enumerate(combos)]
    # validate every combination before starting any (ConfigError names the field)
    for r in runs:
        load_scene(scene, list(sets) + [f"{k}={v}" for k, v in r.values.items()])
    nthreads = _threads_per_job(jobs, threads)
    echo(f"compare: {len(runs)} runs, {jobs} at a time, {nthreads} thread(s) each")
    t0 = time.perf_counter()
    stop = threading.Event()
    with _stop_on_signals(stop), ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(_execute, r, scene, list(sets), nthreads, timeout, stop)
                   for r in runs]
        for f in futures:
            r = f.result()
            desc = ", ".join(f"{k}={v}" for k, v in r.values.items())
            if r.status == "ok":
                parts = ([f"error {r.error:.4g}"] if math.isfinite(r.error) else [])
                parts.append(f"run time {r.run_time:.3g} s")
                for m in metrics:
                    v = r.metric(m)
                    parts.append(f"{m} " + ("(missing)" if v is _MISSING else
                                            f"{v:.6g}" if isinstance(v, float) else _cell(v)))
                echo(f"  [{r.index + 1}/{len(runs)}] {desc}: {', '.join(parts)}")
            else:
                echo(f"  [{r.index + 1}/{len(runs)}] {desc}: {r.status}: {r.message}")
    lines = group_lines(runs, axes, res_key)
    write_table(out, runs, axes, lines, res_key, metrics)
    if stop.is_set():
        done = sum(r.status == "ok" for r in runs)
        echo(f"compare: interrupted: {done} of {len(runs)} runs finished; the table so far is in "
             f"{out / 'compare.csv'}")
    reason = no_plot_reason(runs, lines)
    png = plot(out, lines, Path(scene).stem, res_key) if reason is None else None
    if png is None:
        (out / "compare.png").unlink(missing_ok=True)  # not left over from an earlier compare
    echo(f"compare: done in {time.perf_counter() - t0:.1f} s; table {out / 'compare.csv'}"
         + (f", plot {png}" if png else ""))
    if reason is not None:
        echo(f"compare: no plot: {reason}" + ("" if metrics else
                                              "; --metric KEY tabulates summary quantities"))
    elif png is None:
        echo("compare: no plot: matplotlib is the viz extra (pip install 'ibmflow[viz]')")
    done = [r for r in runs if r.summary]
    for m in metrics:
        if done and all(r.metric(m) is _MISSING for r in done):
            echo(f"compare: metric {m} is in no run's summary.json ({lookup(done[0].summary, m)[1]})")
    for label, _, order in lines:
        if math.isfinite(order):
            echo(f"  {label}: observed order {order:.2f}")
    return runs, lines

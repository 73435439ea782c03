"""``ibmflow compare``: every combination runs in its own process; table, JSON, plot, orders."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from ibmflow.compare import (CompareError, Run, lookup, no_plot_reason, observed_order, parse_metrics,
                             parse_vary, plot, split_values)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_split_values_respects_brackets():
    assert split_values("a,b") == ["a", "b"]
    assert split_values("[16,16,2],[32,32,2]") == ["[16,16,2]", "[32,32,2]"]
    assert split_values("{kind: rest},{kind: taylor_green, plane: xy}") == [
        "{kind: rest}", "{kind: taylor_green, plane: xy}"]
    for bad in ("a,,b", "[1,2", "a,"):
        with pytest.raises(CompareError):
            split_values(bad)
    with pytest.raises(CompareError, match="given twice"):
        parse_vary(["a=1,2", "a=3"])
    with pytest.raises(CompareError, match="key=v1"):
        parse_vary(["novalue"])


def test_observed_order_of_exact_power_law():
    # error = C h^2 sampled at N = 8, 16, 32: order 2 exactly (least squares on the logs)
    pts = [(n, 3.0 / n**2) for n in (8, 16, 32)]
    assert observed_order(pts) == pytest.approx(2.0, abs=1e-12)


def test_compare_taylor_green_two_schemes(tmp_path):
    out = tmp_path / "cmp"
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(EXAMPLES / "taylor_green.yaml"),
           "--vary", "time.viscous=explicit,crank_nicolson",
           "--vary", "domain.cells=[16,16,2],[32,32,2]",
           "--set", "time.end=0.2", "--out", str(out), "--jobs", "2"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = list(csv.DictReader(open(out / "compare.csv")))
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert {r["time.viscous"] for r in rows} == {"explicit", "crank_nicolson"}
    assert all(float(r["error"]) > 0 and float(r["run_time_s"]) > 0 for r in rows)
    # each run has its own folder and summary with the threads it was given (2 cores / 2 jobs)
    data = json.loads((out / "compare.json").read_text())
    assert data["resolution_key"] == "domain.cells"
    for r in data["runs"]:
        assert (Path(r["folder"]) / "summary.json").exists()
    # second-order central differences: the Taylor-Green error falls as h^2 (observed >= 1.9)
    orders = {line["label"]: line["observed_order"] for line in data["lines"]}
    assert set(orders) == {"explicit", "crank_nicolson"}
    assert all(o >= 1.9 for o in orders.values()), orders
    pytest.importorskip("matplotlib")
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_compare_bad_key_is_a_validation_error(tmp_path):
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(EXAMPLES / "taylor_green.yaml"),
           "--vary", "fluid.viscosity=0.1,-1", "--out", str(tmp_path / "c")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "fluid.viscosity" in proc.stderr
    assert not (tmp_path / "c" / "runs").exists()  # nothing ran


def test_metric_keys_and_lookup():
    axes = parse_vary(["time.viscous=explicit,crank_nicolson"])
    assert parse_metrics([" diagnostics.kinetic_energy ", "last_dt"], axes) == [
        "diagnostics.kinetic_energy", "last_dt"]
    for bad, match in (("", "--metric expects"), ("a..b", "--metric expects"),
                       ("steps", "already a column"), ("time.viscous", "already a column")):
        with pytest.raises(CompareError, match=match):
            parse_metrics([bad], axes)
    with pytest.raises(CompareError, match="--metric last_dt is given twice"):
        parse_metrics(["last_dt", "last_dt"], axes)
    summary = {"steps": 3, "diagnostics": {"particles": {"mean_velocity": [0.0, 0.5, -1.0]}}}
    assert lookup(summary, "diagnostics.particles.mean_velocity.2")[0] == -1.0
    assert "keys there: particles" in lookup(summary, "diagnostics.reference.error")[1]
    assert "top-level keys: steps, diagnostics" in lookup(summary, "nope")[1]
    assert "list of 3" in lookup(summary, "diagnostics.particles.mean_velocity.3")[1]


def _done(error=None, kind=None):
    ref = {} if kind is None else {"kind": kind, **({} if error is None else {"error": error})}
    return Run(0, {}, Path("."), status="ok",
               summary={"wall_time_s": 1.0, "diagnostics": {"reference": ref} if ref else {}})


def test_no_plot_without_an_error_and_no_legend_warning(tmp_path):
    pytest.importorskip("matplotlib")
    cases = [([_done()], "declares no reference"),
             ([_done(kind="settling_sphere")], "reference settling_sphere reports no positive error"),
             ([Run(0, {}, Path("."), status="failed")], "no run finished")]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an empty legend warns; nothing may warn here
        for runs, why in cases:
            lines = [("runs", runs, math.nan)]
            assert why in no_plot_reason(runs, lines)
            assert plot(tmp_path, lines, "t") is None and not (tmp_path / "compare.png").exists()
        runs = [_done(error=0.1, kind="taylor_green")]
        lines = [("runs", runs, math.nan)]
        assert no_plot_reason(runs, lines) is None
        assert plot(tmp_path, lines, "t") == tmp_path / "compare.png"


def test_compare_without_reference_tabulates_metrics(tmp_path):
    # Taylor-Green without its reference: 2 runs of 3 steps on 16 x 16 x 2
    out = tmp_path / "cmp"
    metrics = ["diagnostics.kinetic_energy", "last_dt", "ncells", "diagnostics.nope"]
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(EXAMPLES / "taylor_green.yaml"),
           "--vary", "time.viscous=explicit,crank_nicolson", "--set", "reference=null",
           "--set", "domain.cells=[16,16,2]", "--set", "time.steps=3", "--out", str(out),
           "--threads", "1"] + [a for m in metrics for a in ("--metric", m)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == ""  # no matplotlib warning, nothing else either
    assert "no plot: the scene declares no reference, so there is no error to plot" in proc.stdout
    assert not (out / "compare.png").exists()
    assert ("metric diagnostics.nope is in no run's summary.json (diagnostics has no 'nope'; "
            "keys there: max_divergence, kinetic_energy") in proc.stdout
    rows = list(csv.DictReader(open(out / "compare.csv")))
    data = json.loads((out / "compare.json").read_text())
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    assert data["metrics"] == metrics
    for row, run in zip(rows, data["runs"]):
        summary = json.loads((Path(run["folder"]) / "summary.json").read_text())
        ke, dt = summary["diagnostics"]["kinetic_energy"], summary["last_dt"]
        assert float(row["diagnostics.kinetic_energy"]) == ke and float(row["last_dt"]) == dt
        assert row["ncells"] == "512" and run["ncells"] == 512
        assert row["diagnostics.nope"] == ""
        assert run["diagnostics.kinetic_energy"] == ke and run["last_dt"] == dt
        assert run["diagnostics.nope"] is None
    assert rows[0]["diagnostics.kinetic_energy"] != rows[1]["diagnostics.kinetic_energy"]


def test_compare_varies_the_kind_of_a_short_form_section(tmp_path):
    # ``forcing: direct_forcing`` (the short form) with --vary forcing.kind: 8^3 cells, 2 steps
    scene = tmp_path / "sphere.yaml"
    scene.write_text("""name: sphere
domain: {lengths: [1.0, 1.0, 1.0], cells: [8, 8, 8]}
fluid: {density: 1.0, viscosity: 1.0}
driving: {kind: bulk_velocity, axis: x, value: 0.01}
particles:
  groups:
    - {kind: lattice, n: [1, 1, 1], radius: 0.25, density: 2.0, constraint: fixed}
forcing: direct_forcing
time: {steps: 2, dt: auto, cfl: 0.9, viscous: explicit}
""")
    out = tmp_path / "cmp"
    key = "diagnostics.particles.last_step.hydro_force.0.0"
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(scene), "--vary",
           "forcing.kind=volume_fraction,ghost_cell", "--metric", key, "--out", str(out),
           "--threads", "1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((out / "compare.json").read_text())
    for run in data["runs"]:
        ran = json.loads((Path(run["folder"]) / "scene.json").read_text())
        assert ran["forcing"]["kind"] == run["forcing.kind"]
        assert run[key] > 0  # the drag along the driving
    assert {r["forcing.kind"] for r in data["runs"]} == {"volume_fraction", "ghost_cell"}


def test_compare_bad_metric_is_an_input_error(tmp_path):
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(EXAMPLES / "taylor_green.yaml"),
           "--vary", "time.viscous=explicit", "--metric", "diagnostics..error",
           "--out", str(tmp_path / "c")]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "--metric expects a dotted path" in proc.stderr
    assert not (tmp_path / "c" / "runs").exists()  # nothing ran


def test_an_interrupted_compare_stops_its_runs_and_writes_the_table_so_far(tmp_path):
    """SIGINT to compare while its first of three runs goes: that run saves a checkpoint and is
    reported interrupted (with its --restart), the others are cancelled unstarted, compare.csv
    holds all three rows, and compare exits 130."""
    import signal
    import time

    out = tmp_path / "cmp"
    cmd = [sys.executable, "-m", "ibmflow", "compare", str(EXAMPLES / "square_duct.yaml"),
           "--set", "domain.cells=[4,16,16]", "--set", "time.steady_tolerance=null",
           "--set", "time.steps=200000", "--vary", "fluid.density=998,999,1000", "--out", str(out),
           "--threads", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    while not (out / "runs" / "run_000" / "scene.json").exists() and time.monotonic() - start < 60:
        time.sleep(0.05)
    time.sleep(1.5)  # into its stepping
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=90)
    assert proc.returncode == 130, stderr
    assert "compare: interrupted: 0 of 3 runs finished" in stdout
    rows = list(csv.DictReader(open(out / "compare.csv")))
    assert [r["status"] for r in rows] == ["interrupted", "cancelled", "cancelled"]
    summary = json.loads((out / "runs" / "run_000" / "summary.json").read_text())
    assert summary["stop_reason"] == "interrupted (SIGINT)"
    assert Path(summary["checkpoint"]).exists() and "--restart" in stdout
    assert not (out / "runs" / "run_001").exists()  # never started


def test_a_run_killed_by_a_signal_is_reported_by_it(tmp_path, monkeypatch):
    import subprocess as sp

    from ibmflow import compare as cmp

    real = sp.Popen

    def suicide(cmd, **kw):  # a child that dies of SIGKILL at once
        return real([sys.executable, "-c", "import os, signal; os.kill(os.getpid(), 9)"], **kw)

    monkeypatch.setattr(cmp.subprocess, "Popen", suicide)
    run = cmp._execute(Run(0, {}, tmp_path / "r"), "scene.yaml", [], 1, None)
    assert run.status == "killed" and run.message == "killed by SIGKILL"


def test_the_compare_plot_labels_each_point_with_its_resolution():
    plt = pytest.importorskip("matplotlib.pyplot")
    from ibmflow.compare import figure, group_lines

    def run(i, kind, cells, error, cpd=None):
        ref = {"kind": "zick_homsy", "error": error,
               **({} if cpd is None else {"cells_per_diameter": cpd})}
        return Run(i, {"forcing.kind": kind, "domain.cells": cells}, Path("."), status="ok",
                   summary={"wall_time_s": 1.0 + i, "diagnostics": {"reference": ref}})

    axes = [("forcing.kind", ["a", "b"]), ("domain.cells", ["16", "[32, 32, 32]", "64"])]
    runs = [run(0, "a", "16", 0.1), run(1, "a", "[32, 32, 32]", 0.03), run(2, "a", "64", 0.01),
            run(3, "b", "16", 0.2, cpd=4.0), run(4, "b", "[32, 32, 32]", 0.05, cpd=8.0),
            Run(5, {"forcing.kind": "b", "domain.cells": "64"}, Path("."), status="failed")]
    lines = group_lines(runs, axes, "domain.cells")
    fig = figure(lines, "zick_homsy", "domain.cells", plt)
    (ax,) = fig.axes
    labels = {(t.get_text(), t.xy) for t in ax.texts}
    assert labels == {("16", (1.0, 0.1)), ("[32,32,32]", (2.0, 0.03)), ("64", (3.0, 0.01)),
                      ("16 (D/h 4)", (4.0, 0.2)), ("[32,32,32] (D/h 8)", (5.0, 0.05))}
    # each label has its line's colour; the title says what the labels are
    colours = {line.get_label().split(" ")[0]: line.get_color() for line in ax.get_lines()}
    for t in ax.texts:
        assert t.get_color() == colours["b" if "D/h" in t.get_text() else "a"]
    assert "points labelled with domain.cells" in ax.get_title()
    plt.close(fig)
    # without a resolution key there is nothing to label
    fig = figure([("runs", runs[:1], math.nan)], "t", None, plt)
    assert len(fig.axes[0].texts) == 0
    plt.close(fig)


def test_a_run_stopped_while_it_starts_is_interrupted_not_failed(tmp_path):
    """SIGINT in a child's first second reaches Python's import machinery or pydantic's schema
    build, which turn it into their own error (exit status 1, seen in a study's CI run): a stopped
    child without a summary is interrupted, so a resumed study runs it again; one that had written
    its summary is ok; exit status 1 without a stop stays a failure."""
    from ibmflow.runner import case_result

    log = "ibmflow run ...\npydantic_core.SchemaError: KeyboardInterrupt\n"
    (tmp_path / "log.txt").write_text(log)
    assert case_result(1, "stopped", tmp_path).status == "interrupted"
    assert case_result(-2, "stopped", tmp_path).status == "interrupted"
    assert case_result(-9, "stopped", tmp_path).status == "killed"  # outlasted the grace time
    failed = case_result(1, "", tmp_path)
    assert failed.status == "failed" and "SchemaError" in failed.message
    (tmp_path / "summary.json").write_text(json.dumps({"steps": 3}))
    assert case_result(-2, "stopped", tmp_path).status == "ok"
    assert case_result(-2, "stopped", tmp_path).summary == {"steps": 3}
    (tmp_path / "summary.json").write_text(json.dumps({"steps": 2, "interrupted": "SIGINT",
                                                       "checkpoint": "c"}))
    assert case_result(130, "stopped", tmp_path).status == "interrupted"

"""``ibmflow study``: grid, derived values, root search, cache and resume, Dask, failures, bad input.

Every run is an ``ibmflow run`` child of a tiny scene (Taylor-Green at 16 x 16 x 2 for 3 steps, or
a 2 x 2 x 8 channel for 3 steps), so the file stays well under a minute and a half on 2 cores.
"""

from __future__ import annotations

import csv
import json
import math
import re
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.registry import REGISTRIES
from ibmflow.study.config import Grid
from ibmflow.study.plan import scene_value
from ibmflow.study.expr import ExprError, parse

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TG = EXAMPLES / "taylor_green.yaml"

# A channel between walls at z = 0 and 1, both sliding at U_w along x, with the flow rate held
# at U_b (bulk_velocity driving) and the flow started uniform at U_w (initial couette). The
# flow u(z) is unidirectional, so advection vanishes and the problem is linear: u = U_w + a
# profile driven by U_b - U_w, and the pressure gradient that holds the flow rate is linear in
# U_b - U_w at every step. At U_w = U_b the uniform flow is exact and needs none: the
# metric mean_pressure_gradient crosses zero at U_w = U_b exactly, after 3 steps on 2 x 2 x 8.
CHANNEL = """
name: channel
domain:
  lengths: [1.0, 1.0, 1.0]
  cells: [2, 2, 8]
  boundaries:
    z: {kind: wall, low: {velocity: [0.5, 0, 0]}, high: {velocity: [0.5, 0, 0]}}
fluid: {density: 1.0, viscosity: 1.0}
driving: {kind: bulk_velocity, axis: x, value: 1.0}
initial: {kind: couette}
time: {steps: 3, dt: auto}
"""


def _study(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "ibmflow", "study", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout)


def _rows(out: Path) -> list[dict]:
    with open(out / "study.csv") as fh:
        return list(csv.DictReader(fh))


def test_expressions_are_arithmetic_only():
    look = {"Re": 20.0, "fluid.viscosity": 1e-3, "domain.lengths.2": 4.0}.__getitem__
    assert parse("Re * fluid.viscosity / (2 * domain.lengths.2)").evaluate(look) == \
        pytest.approx(20 * 1e-3 / 8)
    assert parse("-2^2").evaluate(look) == -4.0  # power binds tighter than the sign
    assert parse("2 ** 3 ** 2").evaluate(look) == 2.0 ** 9  # and to the right
    assert parse("sqrt(Re - 4) + max(1, 3, 2) + pi * 0").evaluate(look) == 7.0
    assert parse("Re / fluid.viscosity").names == ("Re", "fluid.viscosity")
    for bad, why in (("__import__('os')", "cannot read"), ("open(1)", "unknown function"),
                     ("Re +", "ends too soon"), ("(Re", "expected ')'"), ("Re Re", "unexpected"),
                     ("sqrt", "is a function"), ("min()", "unexpected ')'"),
                     ("sqrt(1, 2)", "takes 1 argument")):
        with pytest.raises(ExprError, match=re.escape(why)):
            parse(bad)
    with pytest.raises(ExprError, match="division by zero"):
        parse("1 / (Re - 20)").evaluate(look)
    with pytest.raises(ExprError, match="not a real number"):
        parse("(-8) ^ 0.5").evaluate(look)
    # grids: ends exact, inner values rounded to 12 digits; numbers keep every digit in --set
    assert Grid(start=0.1, stop=0.7, num=4).values() == [0.1, 0.3, 0.5, 0.7]
    assert Grid(start=1, stop=100, num=3, scale="log").values() == [1.0, 10.0, 100.0]
    import yaml

    for v in (1e-05, 0.1 + 0.2, 1e20, [16, 16, 2], "10 um", "crank_nicolson"):
        assert yaml.safe_load(scene_value(v)) == v


GRID = f"""
name: tg_grid
scene: {TG}
set: {{domain.cells: [16, 16, 2], time.steps: 3, reference: {{kind: taylor_green}}}}
constants: {{nu0: "0.1 Pa s"}}
vary:
  time.viscous: [explicit, crank_nicolson]
  factor: [0.5, 1.0]
derive:
  fluid.viscosity: "nu0 * factor / fluid.density"
metrics:
  ke: diagnostics.kinetic_energy
  error: diagnostics.reference.error
  run_time: run_time_s
  nope: diagnostics.nope
figures:
  - {{x: factor, y: ke, lines: time.viscous}}
  - {{x: factor, y: nope, name: empty}}
"""


def test_a_grid_study_tabulates_every_combination(tmp_path):
    """2 x 2 runs, a derived viscosity from a symbol and a constant; the table's metrics are
    each run's summary values, the derived value is what the run was given, the figure has one
    line per scheme, and a figure with no point is not drawn (and says so)."""
    out = tmp_path / "out"
    proc = _cli(_study(tmp_path, GRID), "--out", out, "--jobs", "2")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert proc.stderr == ""  # no matplotlib (or any other) warning
    rows = _rows(out)
    assert [(r["time.viscous"], r["factor"]) for r in rows] == [
        ("explicit", "0.5"), ("explicit", "1.0"), ("crank_nicolson", "0.5"),
        ("crank_nicolson", "1.0")]
    assert list(rows[0])[:7] == ["time.viscous", "factor", "fluid.viscosity", "ke", "error",
                                 "run_time", "nope"]
    data = json.loads((out / "study.json").read_text())
    for row, r in zip(rows, data["rows"]):
        folder = Path(r["folder"])
        assert folder.name == r["hash"] == row["hash"] and folder.parent == out / "runs"
        summary = json.loads((folder / "summary.json").read_text())
        ran = json.loads((folder / "scene.json").read_text())
        assert ran["fluid"]["viscosity"] == r["fluid.viscosity"] == 0.1 * r["factor"]
        assert ran["time"]["viscous"] == r["time.viscous"]
        assert r["ke"] == summary["diagnostics"]["kinetic_energy"] == float(row["ke"])
        assert r["error"] == summary["diagnostics"]["reference"]["error"] > 0
        assert r["run_time"] == r["run_time_s"] > 0 and r["nope"] is None and row["nope"] == ""
        assert r["status"] == "ok" and r["steps"] == 3 and r["cells"] == "16x16x2"
        assert r["threads"] == 1 and r["origin"] == "grid" and r["cached"] is False
    assert len({r["hash"] for r in data["rows"]}) == 4
    # Crank-Nicolson at half the viscosity decays less than at the full one
    ke = {(r["time.viscous"], r["factor"]): r["ke"] for r in data["rows"]}
    assert ke["crank_nicolson", 0.5] > ke["crank_nicolson", 1.0]
    assert "figure empty.png not drawn: no finished run has a number for nope" in proc.stdout
    assert not (out / "empty.png").exists()
    plt = pytest.importorskip("matplotlib.pyplot")
    assert (out / "ke_vs_factor.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from ibmflow.study.config import load_study
    from ibmflow.study.figures import _line_keys, series

    fig = load_study(tmp_path / "study.yaml")[0].figures[0]
    lines = series(fig, data["rows"], _line_keys(fig, data["rows"], ["time.viscous", "factor"]))
    assert [label for label, _ in lines] == ["time.viscous=explicit", "time.viscous=crank_nicolson"]
    assert all([x for x, _, _ in pts] == [0.5, 1.0] for _, pts in lines)
    plt.close("all")


SEARCH = """
scene: channel.yaml
vary:
  driving.value: [1.0, 4.0]
derive:
  domain.boundaries.z.low.velocity.0: "U_w"
  domain.boundaries.z.high.velocity.0: "U_w"
metrics:
  dpdx: diagnostics.mean_pressure_gradient
search: {metric: dpdx, along: U_w, bracket: [0.25, 2.0], metric_tolerance: 1.0e-9, max_runs: 8}
figures:
  - {x: U_w, y: dpdx, lines: driving.value}
  - {x: driving.value, y: root}
"""


def test_a_root_search_finds_the_known_root_and_checks_its_bracket(tmp_path):
    """The channel's pressure gradient vanishes at U_w = U_b (see CHANNEL): with U_b = 1 the
    root is 1, which Brent's first step (a secant step on a line) hits: 3 runs; with U_b = 4 the bracket [0.25, 2] holds
    no sign change, which the search reports after its two bracket runs, running no more."""
    (tmp_path / "channel.yaml").write_text(CHANNEL)
    out = tmp_path / "out"
    proc = _cli(_study(tmp_path, SEARCH), "--out", out, "--jobs", "2", "--threads", "1")
    assert proc.returncode == 1, proc.stdout + proc.stderr  # one search found no root
    assert proc.stderr == ""
    data = json.loads((out / "study.json").read_text())
    found, none = data["search"]["results"]
    assert found["driving.value"] == 1.0 and found["status"] == "ok"
    assert found["root"] == pytest.approx(1.0, abs=1e-6)
    assert abs(found["metric"]) < 1e-9 and found["runs"] == 3
    assert none["driving.value"] == 4.0 and none["status"] == "no bracket" and none["runs"] == 2
    assert "no sign change" in none["message"] and none["root"] is None
    with open(out / "search.csv") as fh:
        assert [r["status"] for r in csv.DictReader(fh)] == ["ok", "no bracket"]
    rows = data["rows"]
    assert all(r["origin"] == "search" and r["status"] == "ok" for r in rows)
    assert len(rows) == found["runs"] + none["runs"]
    # each row's wall velocity is the derived value, and the metric is linear in U_b - U_w
    for r in rows:
        ran = json.loads((Path(r["folder"]) / "scene.json").read_text())
        walls = ran["domain"]["boundaries"]["z"]
        assert walls["low"]["velocity"][0] == walls["high"]["velocity"][0] == r["U_w"]
    slope = [r["dpdx"] / (r["driving.value"] - r["U_w"]) for r in rows
             if abs(r["driving.value"] - r["U_w"]) > 0.1]
    assert max(slope) == pytest.approx(min(slope), rel=1e-9)
    assert "search driving.value=1.0: U_w = 1" in proc.stdout
    pytest.importorskip("matplotlib")
    assert (out / "dpdx_vs_U_w.png").exists() and (out / "root_vs_driving.value.png").exists()


def test_the_grid_inside_the_bracket_narrows_the_search(tmp_path):
    """Grid points along the searched parameter are known values: with U_w = 0.5, 1.0 and 1.5
    on the grid (U_b = 1, root 1) the search finds the root at the grid point 1.0 after its two
    bracket runs, with no run of its own beyond them (without the grid's values, Brent's
    secant step lands near 1 and runs a third point)."""
    (tmp_path / "channel.yaml").write_text(CHANNEL)
    text = SEARCH.replace("driving.value: [1.0, 4.0]",
                          "driving.value: [1.0]\n  U_w: [0.5, 1.0, 1.5]")
    out = tmp_path / "out"
    proc = _cli(_study(tmp_path, text), "--out", out, "--jobs", "2", "--threads", "1")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    data = json.loads((out / "study.json").read_text())
    (found,) = data["search"]["results"]
    assert found["status"] == "ok" and found["root"] == 1.0, found
    assert found["runs"] == 2, found
    assert len(data["rows"]) == 5  # 3 grid + 2 bracket ends


def test_a_search_out_of_runs_names_its_bracket_and_estimate(tmp_path):
    """max_runs 3 and metric_tolerance 0: the bracket ends and Brent's secant step (within
    round-off of the root, the metric being linear in U_w, root 1) run, the next step is
    refused; the row says where the root lies and the secant's estimate there."""
    (tmp_path / "channel.yaml").write_text(CHANNEL)
    text = SEARCH.replace("driving.value: [1.0, 4.0]", "driving.value: [1.0]").replace(
        "metric_tolerance: 1.0e-9, max_runs: 8", "metric_tolerance: 0.0, max_runs: 3")
    out = tmp_path / "out"
    proc = _cli(_study(tmp_path, text), "--out", out, "--jobs", "2", "--threads", "1")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    (res,) = json.loads((out / "study.json").read_text())["search"]["results"]
    assert res["status"] == "not converged" and res["runs"] == 3 and res["root"] is None
    lo, hi = map(float, res["message"].split("U_w = [", 1)[1].split("]", 1)[0].split(", "))
    assert lo <= 1.0 + 1e-9 and hi >= 1.0 - 1e-9 and (lo, hi) != (0.25, 2.0), res["message"]
    est = float(res["message"].rsplit("linear estimate ", 1)[1])
    assert est == pytest.approx(1.0, rel=1e-6), res["message"]


def _log_times(out: Path) -> dict[str, int]:
    return {p.parent.name: p.stat().st_mtime_ns for p in (out / "runs").glob("*/log.txt")}


def test_an_interrupted_study_resumes_running_only_what_is_missing(tmp_path):
    """SIGINT once the first of four runs (two at a time) is in the table: exit 130, finished rows kept, the
    resume command printed; running it again runs only the rows not finished (their log.txt is
    new, the others' untouched); extending the study by a value runs only that value."""
    text = f"""
scene: {TG}
set: {{domain.cells: [16, 16, 2], time.steps: 3}}
vary:
  initial.amplitude: [0.5, 1.0, 1.5, 2.0]
metrics: {{ke: diagnostics.kinetic_energy}}
"""
    path = _study(tmp_path, text)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ibmflow", "study", str(path), "--out", str(out), "--jobs", "2",
           "--threads", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    while time.monotonic() - start < 60:
        if (out / "study.csv").exists() and any(r["status"] == "ok" for r in _rows(out)):
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout + stderr
    rows = _rows(out)
    assert len(rows) == 4
    done = [r for r in rows if r["status"] == "ok"]
    assert 1 <= len(done) < 4
    assert {r["status"] for r in rows if r not in done} <= {"interrupted", "cancelled"}
    assert "resume, running only what is missing, with:" in stdout
    assert f"ibmflow study {path} --out {out} --jobs 2 --threads 1" in stdout
    before = _log_times(out)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    after = _log_times(out)
    rerun = {h for h in after if after[h] != before.get(h)}
    assert rerun == {r["hash"] for r in rows if r["status"] != "ok"}
    assert f"({4 - len(done)} ran, {len(done)} cached, 0 failed)" in proc.stdout
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok"] * 4
    assert [r["cached"] for r in rows] == [str(r["hash"] in {d["hash"] for d in done})
                                            for r in rows]
    # extended by one value: one run
    path.write_text(text.replace("2.0]", "2.0, 2.5]"))
    before = _log_times(out)
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and "(1 ran, 4 cached, 0 failed)" in proc.stdout, proc.stdout
    assert len(_log_times(out)) == 5 and all(_log_times(out)[h] == t for h, t in before.items())


FAILING = f"""
scene: {TG}
set: {{domain.cells: [16, 16, 2], time.steps: 3, time.dt: 0.01}}
vary:
  initial.amplitude: [1.0, 1.0e4]
metrics: {{ke: diagnostics.kinetic_energy}}
figures: [{{x: initial.amplitude, y: ke}}]
"""


def test_a_failed_run_is_a_row_with_its_error(tmp_path):
    """At amplitude 1e4 and dt = 0.01 the advective CFL number is 500: that run stops unstable.
    Its row says so with the run's own message; the others finish and are drawn; exit 1. It is
    not run again on resume (the failure is the result) unless --retry-failed."""
    out = tmp_path / "out"
    path = _study(tmp_path, FAILING)
    proc = _cli(path, "--out", out, "--threads", "1", "--jobs", "2")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    rows = _rows(out)
    assert [r["status"] for r in rows] == ["ok", "unstable"]
    assert float(rows[1]["initial.amplitude"]) == 1e4  # 1.0e4, which YAML 1.1 reads as text
    assert "advective CFL number" in rows[1]["message"] and rows[1]["ke"] == ""
    assert float(rows[0]["ke"]) > 0 and (Path(rows[1]["folder"]) / "log.txt").exists()
    assert "(2 ran, 0 cached, 1 failed)" in proc.stdout
    assert (out / "ke_vs_initial.amplitude.png").exists() or "viz extra" in proc.stdout
    proc = _cli(path, "--out", out, "--threads", "1")
    assert proc.returncode == 1 and "(0 ran, 2 cached, 1 failed)" in proc.stdout, proc.stdout
    proc = _cli(path, "--out", out, "--threads", "1", "--retry-failed")
    assert proc.returncode == 1 and "(1 ran, 1 cached, 1 failed)" in proc.stdout, proc.stdout


def test_the_dask_executor_gives_the_local_pool_s_table(tmp_path):
    """The failing study above on a Dask LocalCluster (threads in this process) and on the
    local pool: the same rows, failure included, apart from timings, folders and cache flags."""
    pytest.importorskip("distributed")
    from ibmflow.study import run_study

    path = _study(tmp_path, FAILING.replace("figures: [{x: initial.amplitude, y: ke}]", ""))
    quiet = [].append
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither executor may warn
        local = run_study(path, tmp_path / "local", jobs=2, threads=1, echo=quiet)
        dask = run_study(path, tmp_path / "dask", local_cluster=2, threads=1, echo=quiet)
    assert dask.ran == local.ran == 2

    def table(out):
        skip = {"run_time_s", "wall_time_s", "ns_per_cell_step", "folder", "cached", "message"}
        rows = json.loads((out / "study.json").read_text())["rows"]
        return [{k: v for k, v in r.items() if k not in skip} for r in rows], \
            [r["message"].replace(str(out), "OUT") for r in rows]

    a, b = table(tmp_path / "local"), table(tmp_path / "dask")
    assert a == b
    assert [r["status"] for r in a[0]] == ["ok", "unstable"]
    assert all(isinstance(r["ke"], float) and math.isfinite(r["ke"]) for r in a[0] if r["ke"])


@pytest.mark.parametrize("text, field, why", [
    ("vary: {{time.viscous: [explicit]}}\ncolour: red\n", "colour", "unknown key 'colour'"),
    ("vary: {{Re: [1, 2]}}\nderive: {{initial.amplitude: 'Re * / 2'}}\n", "derive.initial.amplitude",
     "unexpected '/'"),
    ("vary: {{Re: [1, 2]}}\nderive: {{initial.amplitude: 'Re * nu'}}\n", "derive.initial.amplitude",
     "unknown name 'nu'"),
    ("vary: {{Re: [1, 2]}}\nmetrics: {{ke: diagnostics.kinetic_energy}}\n"
     "search: {{metric: lift, along: Re, bracket: [1, 2]}}\n", "search.metric", "'lift' is not a metric"),
    ("vary: {{Re: [1, 2]}}\nsearch: {{metric: ke, along: Re, bracket: [1, 1]}}\n", "search",
     "ends must differ"),
    ("vary: {{fluid.viscosity: [0.1, -1]}}\n", "fluid.viscosity", "greater than 0"),
    ("vary: {{Re: [1, 2]}}\n", "", "give the same scene"),
    ("vary: {{factor: {{start: 1, stop: 2}}}}\n", "vary.factor.num", "Field required"),
    ("metrics: {{status: steps}}\n", "metrics.status", "already a column"),
    ("figures: [{{x: Re, y: steps}}]\n", "figures.0.x", "'Re' is not a parameter"),
])
def test_a_bad_study_file_is_refused_naming_the_field(tmp_path, capsys, text, field, why):
    from ibmflow.cli import main

    path = _study(tmp_path, f"scene: {TG}\n" + text.format())
    rc = main(["study", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert why in err and (f"  {field}:" in err if field else True), err
    assert not (tmp_path / "out").exists()  # nothing written, nothing ran


def test_the_documented_study_plans_as_described(tmp_path):
    """docs/study.md's example (the seed's lift study) is valid and plans 16 grid runs and 4
    searches without running anything: Re = 20 gives duct_lift's own bulk velocity, and the
    bracket end z/h = 0.8, a grid value, is the grid's run (one run, both origins)."""
    from ibmflow.study.config import load_study
    from ibmflow.study.engine import Engine
    from ibmflow.study.plan import Planner

    doc = (Path(__file__).resolve().parents[1] / "docs" / "study.md").read_text()
    text = doc.split("```yaml\n", 1)[1].split("```", 1)[0]
    path = _study(tmp_path, text.replace("../examples/duct_lift.yaml", str(EXAMPLES / "duct_lift.yaml")))
    study, exprs, constants = load_study(path)
    engine = Engine(path, tmp_path / "out", study, Planner(path, study, exprs, constants), None,
                    False, print)
    engine.plan()
    assert len(engine.grid) == 16 and len(engine.combos) == 4
    assert len(engine.points) == 16 + 4  # z/h = 0.3 per combination; 0.8 is on the grid
    p = engine.grid[0]
    assert p.params == {"Re": 20, "z_over_h": 0.2, "forcing.kind": "volume_fraction"}
    assert p.derived["driving.value"] == pytest.approx(0.957904, rel=1e-5)
    assert p.derived["particles.groups.0.items.0.position.2"] == pytest.approx(6e-6)
    assert sum(q.origins == ["grid", "search"] for q in engine.points.values()) == 4
    assert not (tmp_path / "out").exists()


STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.mark.parametrize("name, grid, searches, radius, cells", [
    ("seed_lift.yaml", 54, 9, 0.625e-6, (80, 80, 80)),
    ("seed_lift_large.yaml", 54, 9, 0.875e-6, (80, 57, 57)),
    ("seed_lift_coarse.yaml", 9, 3, 0.625e-6, (40, 40, 40)),
])
def test_the_seed_lift_studies_plan_the_seed_s_case(tmp_path, name, grid, searches, radius, cells):
    """studies/seed_lift*.yaml: Re from u_max and D_h (seed eq. 5; Re 20 gives duct_lift's own
    bulk velocity, u_max = 2.09626 u_bulk), the sphere of the seed's size at z/h on the line to
    the middle of the top wall, 10 (coarse: 5) cells per diameter, every scheme, the walls and
    flow rate shifted by the grid's speed frame_u; planned without running anything, every
    point's scene valid."""
    from ibmflow.study.config import load_study
    from ibmflow.study.engine import Engine
    from ibmflow.study.plan import Planner

    path = STUDIES / name
    study, exprs, constants = load_study(path)
    engine = Engine(path, tmp_path / "out", study, Planner(path, study, exprs, constants), None,
                    False, print)
    engine.plan()
    assert len(engine.grid) == grid and len(engine.combos) == searches
    kinds = {p.params["forcing.kind"] for p in engine.grid}
    assert kinds == set(REGISTRIES["forcing"].names())
    for p in engine.grid:
        d = p.derived
        re = p.params["Re"]
        assert d["u_max"] * 0.998e3 * 10e-6 / 1.002e-3 == pytest.approx(re, rel=1e-9)
        # the grid moves at frame_u (0: the lab): walls and bulk velocity shifted alike
        frame = d["frame_u"]
        assert (d["driving.value"] + frame) * 2.09626 == pytest.approx(d["u_max"], rel=1e-12)
        assert d["particles.groups.0.items.0.velocity.0"] + frame == pytest.approx(
            d["u_max"] * (1 - p.params["z_over_h"] ** 2), rel=1e-12)
        for ax in "yz":
            for side in ("low", "high"):
                assert d[f"domain.boundaries.{ax}.{side}.velocity.0"] == -d["frame_u"]
        assert d["particles.groups.0.items.0.radius"] == pytest.approx(radius, rel=1e-12)
        assert d["particles.groups.0.items.0.position.2"] == pytest.approx(
            5e-6 * (1 + p.params["z_over_h"]), rel=1e-12)
    p = next(q for q in engine.grid if q.params["Re"] == 20)
    assert p.derived["driving.value"] + p.derived["frame_u"] == pytest.approx(0.957904, rel=1e-5)
    scene = load_scene(EXAMPLES / "duct_lift.yaml", p.sets)
    assert tuple(scene.domain.cells) == cells
    per_d = 2 * scene.particles.groups[0].items[0].radius * cells[1] / scene.domain.lengths[1]
    assert per_d == pytest.approx(5 if "coarse" in name else 10, rel=0.01)
    assert scene.domain.lengths[0] == pytest.approx(16 * radius, rel=1e-9)  # 8 d long
    assert not (tmp_path / "out").exists()


def test_the_seed_rheology_studies_plan_the_seed_s_case(tmp_path):
    """studies/seed_rheology.yaml: 400 and 338 spheres at 10-2500 1/s, walls at -+gamma H/2
    (gamma = u_wall / (H/2)), a shear stage of strain 1 after the rest; every point's scene
    valid. The aggregates' study needs its dry packing first and says so, naming the field."""
    from ibmflow.study.config import load_study
    from ibmflow.study.engine import Engine
    from ibmflow.study.plan import Planner

    path = STUDIES / "seed_rheology.yaml"
    study, exprs, constants = load_study(path)
    engine = Engine(path, tmp_path / "out", study, Planner(path, study, exprs, constants), None,
                    False, print)
    engine.plan()
    assert len(engine.grid) == 10
    for p in engine.grid:
        scene = load_scene(EXAMPLES / "seed_rheology.yaml", p.sets)
        walls = scene.domain.boundaries.z
        gamma = (walls.high.velocity[0] - walls.low.velocity[0]) / scene.domain.lengths[2]
        assert gamma == pytest.approx(p.params["shear_rate"], rel=1e-12)
        assert scene.stages[1].duration * gamma == pytest.approx(1.0, rel=1e-12)
        assert scene.particles.groups[0].count == p.params["particles.groups.0.count"]
    path = STUDIES / "seed_rheology_aggregates.yaml"
    study, exprs, constants = load_study(path)
    with pytest.raises(ConfigError) as exc:
        Engine(path, tmp_path / "out2", study, Planner(path, study, exprs, constants), None,
               False, print).plan()
    assert any("packing" in m and "run it first" in m for _, m in exc.value.errors), exc.value.errors


@pytest.mark.slow
def test_the_coarse_seed_lift_study_finds_the_equilibrium(tmp_path):
    """studies/seed_lift_coarse.yaml end to end (about 2 min on 2 cores): at 5 cells per
    diameter, Re 20, d = 1.25 um, every scheme's lift points to the wall at z/h = 0.3 and to the
    centre at 0.8, and each search finds z_eq/h within 0.1 of the seed's 0.58 (seed ch. 5
    table; measured 0.61-0.67 at this resolution, 0.61-0.62 at 10 cells per diameter,
    docs/forcing.md), the schemes within 0.08 of each other."""
    proc = _cli(STUDIES / "seed_lift_coarse.yaml", "--out", tmp_path / "out", "--jobs", "2",
                timeout=1200)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    rows = _rows(tmp_path / "out")
    for kind in REGISTRIES["forcing"].names():
        mine = {float(r["z_over_h"]): float(r["f_L"]) for r in rows if r["forcing.kind"] == kind}
        assert mine[0.3] > 0 > mine[0.8], (kind, mine)
    found = list(csv.DictReader(open(tmp_path / "out" / "search.csv")))
    roots = [float(r["root"]) for r in found if r["status"] == "ok"]
    assert len(roots) == len(REGISTRIES["forcing"].names()), found
    assert all(abs(z - 0.58) < 0.1 for z in roots) and max(roots) - min(roots) < 0.08, roots

"""``ibmflow compare``: every combination runs in its own process; table, JSON, plot, orders."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ibmflow.compare import CompareError, observed_order, parse_vary, split_values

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

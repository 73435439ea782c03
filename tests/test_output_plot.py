"""``ibmflow plot DIR``: the time series of a run and the figures its scene declares, as PNG."""

import csv

import pytest

from ibmflow.cli import main

PNG = b"\x89PNG\r\n\x1a\n"


def test_plot_draws_timeseries_and_profile(tmp_path, example, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "duct"
    assert main(["run", example("square_duct.yaml"), "--set", "domain.cells=[4,16,16]",
                 "--set", "time.steps=40", "--threads", "1", "--quiet", "--out", str(out),
                 "--set", "output.diagnostics={every: 10, quantities: [kinetic_energy, "
                          "wall_shear_stress, bulk_velocity]}",
                 "--set", "output.plot={figures: [{name: centreline, component: x, along: z, "
                          "average: true}]}"]) == 0
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["step", "time", "kinetic_energy", "wall_shear_stress", "bulk_velocity"]
    assert [int(r[0]) for r in rows[1:]] == [0, 10, 20, 30, 40]
    profile = (out / "profiles" / "centreline.csv").read_text().splitlines()
    assert profile[1] == "z,numerical,exact" and len(profile) == 2 + 16
    exact = [float(line.split(",")[2]) for line in profile[2:]]
    assert min(exact) > 0 and max(exact) == pytest.approx(2.0963 * 0.05, rel=0.05)  # White
    assert main(["plot", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    pngs = [out / "timeseries.png", out / "profiles" / "centreline.png"]
    assert printed == [str(p) for p in pngs]
    for p in pngs:
        data = p.read_bytes()
        assert data[:8] == PNG and len(data) > 5000


def test_plot_with_nothing_to_draw(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 1
    assert "nothing to plot" in capsys.readouterr().err
    assert main(["plot", str(tmp_path / "missing")]) == 2

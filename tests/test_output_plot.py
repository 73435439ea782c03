"""``ibmflow plot DIR``: the time series of a run and the figures its scene declares, as PNG."""

import csv
import json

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


def _panels(fig):
    fig.canvas.draw()
    return {ax.get_ylabel().split("\n")[0]: ax for ax in fig.axes}


def test_a_constant_is_drawn_flat_with_its_value_not_as_a_noise_axis():
    """A series varying by rounding only (here 1e-16 relative) gets a flat line, its value in the
    label and no offset notation; a series that varies keeps a real axis."""
    plt = pytest.importorskip("matplotlib.pyplot")
    import numpy as np

    from ibmflow.output.plots import is_constant, timeseries_figure

    n = 20
    noise = 0.05 * (1 + 1e-16 * np.arange(n) * (-1) ** np.arange(n))
    header = ["step", "time", "bulk_velocity", "kinetic_energy", "dt", "contacts", "cfl"]
    rows = [[k, 1e-3 * k, noise[k], 1e-4 * np.exp(-0.1 * k), 1e-7, 0.0, float("nan")]
            for k in range(n)]
    assert is_constant(noise) and not is_constant(np.array([1.0, 1.0 + 1e-9]))
    assert is_constant(np.zeros(3))
    fig = timeseries_figure(header, rows, plt)
    panels = _panels(fig)
    assert set(panels) == {"bulk_velocity", "kinetic_energy", "dt", "contacts"}  # cfl: n/a
    for name, v, text in (("bulk_velocity", 0.05, "0.05 m/s"), ("dt", 1e-7, "1e-07 s"),
                          ("contacts", 0.0, "0 1")):
        ax = panels[name]
        assert ax.yaxis.get_offset_text().get_text() == ""
        assert ax.get_title(loc="left") == f"{name} constant at {text}"
        lo, hi = ax.get_ylim()
        assert (lo + hi) / 2 == pytest.approx(v, abs=1e-30)
        assert hi - lo == pytest.approx(0.1 * v or 2.0)  # a readable span, not the noise
        assert list(ax.get_yticks()) == [pytest.approx(v, abs=1e-30)]
    ke = panels["kinetic_energy"]
    assert ke.get_title(loc="left") == "" and len(ke.get_yticks()) > 2
    plt.close(fig)


def test_plot_of_a_dry_dem_run_shows_energies_contacts_and_packing(tmp_path, capsys):
    plt = pytest.importorskip("matplotlib.pyplot")
    from output_scenes import dry_scene

    from ibmflow.output.plots import timeseries_figure
    from ibmflow.output.timeseries import read_timeseries

    out = tmp_path / "dry"
    assert main(["run", dry_scene(tmp_path), "--threads", "1", "--quiet", "--out", str(out),
                 "--set", "output.diagnostics={every: 10}"]) == 0
    header, rows = read_timeseries(out / "timeseries.csv")
    dem = ["particle_kinetic_energy", "potential_energy", "max_particle_speed", "contacts",
           "wall_contacts", "coordination_number", "packing_fraction", "bed_height"]
    assert header == ["step", "time"] + dem  # the dry default: no fluid columns
    last = dict(zip(header, rows[-1]))
    summary = json.loads((out / "summary.json").read_text())["diagnostics"]["particles"]
    for key in ("contacts", "wall_contacts", "coordination_number", "packing_fraction",
                "bed_height"):
        assert last[key] == pytest.approx(summary[key], rel=1e-12), key
    assert last["contacts"] > 0 and last["coordination_number"] == 2 * last["contacts"] / 40
    assert rows[0][header.index("particle_kinetic_energy")] == 0.0  # released at rest
    assert rows[-1][header.index("potential_energy")] < rows[0][header.index("potential_energy")]
    assert main(["plot", str(out)]) == 0
    assert capsys.readouterr().out.split() == [str(out / "timeseries.png")]
    assert (out / "timeseries.png").read_bytes()[:8] == PNG
    fig = timeseries_figure(header, rows, plt)
    assert set(_panels(fig)) == set(dem)
    plt.close(fig)

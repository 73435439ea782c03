"""The focusing analysis (seed ch. 5, fig. 5-4): folded cross-section positions, their spread
about the focusing point, and `ibmflow focusing` on a run's particle series."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ibmflow.cli import main
from ibmflow.diagnostics.focusing import analyse, fold, spread

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_the_eight_symmetric_images_of_a_point_fold_onto_one():
    a, b = 0.6, 0.1
    images = np.array([[sa * a, sb * b] for sa in (1, -1) for sb in (1, -1)]
                      + [[sb * b, sa * a] for sa in (1, -1) for sb in (1, -1)])
    folded = fold(images)
    assert np.allclose(folded, [[a, b]] * 8)
    s, centre = spread(folded)
    assert s == pytest.approx(0.0, abs=1e-15) and np.allclose(centre, [a, b])


def test_spread_of_evenly_spread_particles():
    """Uniform over the square [-1, 1]^2: the folded triangle 0 <= b <= a <= 1 has its centroid
    at (2/3, 1/3) and an RMS distance from it of sqrt(1/9) = 1/3 (second moments of the
    triangle: var a = 1/18, var b = 1/18); the ring spread is std a = sqrt(1/18)."""
    yz = np.random.default_rng(0).uniform(-1, 1, (400_000, 2))
    s, centre = spread(fold(yz))
    assert np.allclose(centre, [2 / 3, 1 / 3], atol=2e-3)
    assert s == pytest.approx(1 / 3, rel=3e-3)
    out = analyse(np.zeros(1), np.concatenate([np.ones((1, len(yz), 1)), 1 + yz[None]], axis=2),
                  (2.0, 2.0, 2.0), 0, samples=1)
    assert out["ring_spread"][0] == pytest.approx(np.sqrt(1 / 18), rel=3e-3)
    assert out["spread"][0] == pytest.approx(s)


def test_analyse_splits_the_records_into_windows_and_histograms_count_every_record():
    rng = np.random.default_rng(1)
    times = np.linspace(0, 1e-5, 11)
    pos = rng.uniform(0, 1, (11, 30, 3)) * np.array([20e-6, 10e-6, 10e-6])
    out = analyse(times, pos, (20e-6, 10e-6, 10e-6), 0, samples=3, bins=8)
    # records 0-3, 4-6, 7-10 (edges 0, 4, 7, 11)
    assert np.allclose(out["window_start"], [0.0, 4e-6, 7e-6]) and out["cross_axes"] == ["y", "z"]
    assert np.allclose(out["times"], [3e-6, 6e-6, 1e-5])
    assert [int(np.sum(h)) for h in out["histograms"]] == [4 * 30, 3 * 30, 4 * 30]
    assert np.array(out["histograms"]).shape == (3, 8, 8)
    # the spread of a window is that of all its records together
    yz = (pos[4:7][:, :, 1:] - 5e-6) / 5e-6
    assert out["spread"][1] == pytest.approx(spread(fold(yz.reshape(-1, 2)))[0])


def test_focusing_command_on_a_short_run(tmp_path, capsys):
    """A few steps of examples/focusing.yaml (coarse): the command prints a spread per sampled
    time, writes focusing.json into the run and the figure; a folder without a particle series
    is an error naming what is missing."""
    run = tmp_path / "run"
    assert main(["run", str(EXAMPLES / "focusing.yaml"), "--out", str(run), "--threads", "1",
                 "--set", "domain.cells=[40,20,20]", "--set", "time.end=null",
                 "--set", "time.steps=6", "--set", "output.particle_series.every=2"]) == 0
    fig = tmp_path / "f.png"
    assert main(["focusing", str(run), "--samples", "3", "--figure", str(fig)]) == 0
    text = capsys.readouterr().out
    assert text.count("  t to ") == 3 and text.count("ring spread") == 3 and fig.is_file()
    data = json.loads((run / "focusing.json").read_text())
    assert data["particles"] == 40 and len(data["spread"]) == 3
    assert 0.2 < data["spread"][0] < 0.4  # random placement: spread evenly (0.29-0.33)
    empty = tmp_path / "empty"
    assert main(["run", str(EXAMPLES / "focusing.yaml"), "--out", str(empty), "--threads", "1",
                 "--set", "domain.cells=[40,20,20]", "--set", "time.end=null",
                 "--set", "time.steps=1", "--set", "output.particle_series=null"]) == 0
    assert main(["focusing", str(empty)]) == 2
    assert "no particle series" in capsys.readouterr().out

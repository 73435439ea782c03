"""Schedules: every N steps, or at the first step past each multiple of a simulated time."""


import pytest

from ibmflow.cli import main
from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.output.timeseries import read_timeseries


def test_interval_fires_at_the_first_step_past_each_multiple(tmp_path, example):
    T = 0.05
    assert main(["run", example("taylor_green.yaml"), "--set", "domain.cells=[16,16,2]",
                 "--set", "time.end=0.3", "--threads", "1", "--quiet", "--out", str(tmp_path),
                 "--set", f"output.diagnostics={{interval: {T}, quantities: [dt]}}"]) == 0
    header, rows = read_timeseries(tmp_path / "timeseries.csv")
    assert header == ["step", "time", "dt"] and rows[0][:2] == [0, 0.0]
    for k, (step, t, dt) in enumerate(rows[1:], start=1):
        assert t - dt < k * T * (1 + 1e-9) and k * T <= t * (1 + 1e-9), (k, step, t, dt)
    assert len(rows) == 1 + 6 and rows[-1][1] == pytest.approx(0.3, rel=1e-12)
    assert rows[-1][0] > rows[-2][0] + 1  # the steps between are not recorded


def test_every_and_interval_exclude_each_other(example):
    with pytest.raises(ConfigError, match="not both"):
        load_scene(example("taylor_green.yaml"), ["output.hdf5={every: 10, interval: 0.1}"])

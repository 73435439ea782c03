"""timeseries.csv: one appended line per record, torn last lines dropped, restarts rewrite once."""

from __future__ import annotations

from ibmflow.output.timeseries import TimeSeriesWriter, read_timeseries


class _Sim:
    def __init__(self, step):
        self.step_count, self.time = step, step * 0.5


class _Cache:
    def get(self, sim, quantities):
        return {q: float(sim.step_count) for q in quantities}


def test_records_append_and_repeat_steps_are_skipped(tmp_path):
    w = TimeSeriesWriter(tmp_path / "ts.csv", ["a", "b"], _Cache())
    for s in (1, 2, 2, 3):
        w(_Sim(s))
    header, rows = read_timeseries(tmp_path / "ts.csv")
    assert header == ["step", "time", "a", "b"]
    assert [r[0] for r in rows] == [1, 2, 3] and rows[-1] == [3, 1.5, 3.0, 3.0]


def test_a_torn_last_line_is_no_record_and_a_restart_drops_it(tmp_path):
    path = tmp_path / "ts.csv"
    w = TimeSeriesWriter(path, ["a"], _Cache())
    for s in (1, 2, 3):
        w(_Sim(s))
    with open(path, "a") as fh:
        fh.write("4,2.0")  # a crash in the middle of a record
    assert [r[0] for r in read_timeseries(path)[1]] == [1, 2, 3]
    w = TimeSeriesWriter(path, ["a"], _Cache(), start_step=2)  # restart from step 2's checkpoint
    assert [r[0] for r in read_timeseries(path)[1]] == [1, 2]
    w(_Sim(3))
    text = path.read_text()
    assert text.endswith("\n") and text.count("\n") == 4  # header, 1, 2, 3
    assert [r[0] for r in read_timeseries(path)[1]] == [1, 2, 3]


def test_every_scalar_has_a_function_and_a_unit():
    from typing import get_args

    from ibmflow.config.output import DEFAULT_SCALARS, DRY_DEFAULT_SCALARS, Scalar
    from ibmflow.output.scalars import SCALARS, UNITS, label

    names = set(get_args(Scalar))
    assert names == set(SCALARS) and names <= set(UNITS)
    assert set(DEFAULT_SCALARS) | set(DRY_DEFAULT_SCALARS) <= names
    assert label("kinetic_energy") == "kinetic_energy (m^2/s^2)"

"""The scalar time series of a run: ``timeseries.csv`` (step, time, then one column per quantity).

The file is rewritten atomically at each record, so it is always complete; a restarted run keeps
the rows up to its checkpoint's step and goes on from there.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ibmflow.output.atomic import atomic_path


def read_timeseries(path: str | Path) -> tuple[list[str], list[list[float]]]:
    """(columns, rows) of a timeseries.csv; empty cells (quantity n/a) come back as NaN."""
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [[float(x) if x != "" else float("nan") for x in r] for r in reader]
    return header, rows


class TimeSeriesWriter:
    def __init__(self, path: Path, quantities, cache, start_step: int = 0):
        self.path = Path(path)
        self.columns = ["step", "time"] + list(quantities)
        self.quantities = list(quantities)
        self.cache = cache
        self.rows: list[list] = []
        if start_step > 0 and self.path.exists():  # a restart: keep what the run had written
            header, rows = read_timeseries(self.path)
            if header == self.columns:
                self.rows = [r for r in rows if r[0] <= start_step]

    def __call__(self, sim) -> None:
        if self.rows and self.rows[-1][0] == sim.step_count:
            return
        vals = self.cache.get(sim, self.quantities)
        self.rows.append([sim.step_count, sim.time] + [vals[q] for q in self.quantities])
        self.write()

    def write(self) -> None:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(self.columns)
        for r in self.rows:
            w.writerow([int(r[0])] + ["" if x is None or x != x else repr(float(x)) for x in r[1:]])
        with atomic_path(self.path) as tmp:
            tmp.write_text(buf.getvalue())

    def close(self, sim, ok: bool) -> None:
        if ok:
            self(sim)  # the last step, whatever the schedule

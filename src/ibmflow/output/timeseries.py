"""The scalar time series of a run: ``timeseries.csv`` (step, time, then one column per quantity).

Records are kept in memory and appended in blocks (``ibmflow.output.blocks``): one write, flush
and fsync per block of ``block`` rows, or sooner once ``flush_seconds`` of wall time have passed,
and before every checkpoint, so a record costs the same however long the file is. A block is
appended whole rows first; a line cut short by a crash is no record: the reader drops a last line
without its newline or with the wrong number of fields. A restarted run rewrites the file once,
atomically, with the rows up to its checkpoint's step, and appends from there.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

from ibmflow.output.atomic import atomic_path
from ibmflow.output.blocks import BlockBuffer


def _parse(text: str) -> tuple[list[str], list[list[float]]]:
    lines = text.split("\n")
    complete = lines[:-1]  # the part after the last newline is a line cut short, or empty
    reader = csv.reader(complete)
    header = next(reader, [])
    rows = []
    for r in reader:
        if len(r) != len(header):
            break  # a torn record
        rows.append([float(x) if x != "" else float("nan") for x in r])
    return header, rows


def read_timeseries(path: str | Path) -> tuple[list[str], list[list[float]]]:
    """(columns, rows) of a timeseries.csv; empty cells (quantity n/a) come back as NaN."""
    with open(path, newline="") as fh:
        return _parse(fh.read())


def _line(row) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        [int(row[0])] + ["" if x is None or x != x else repr(float(x)) for x in row[1:]])
    return buf.getvalue()


class TimeSeriesWriter:
    def __init__(self, path: Path, quantities, cache, start_step: int = 0, block: int = 1,
                 flush_seconds: float = 0.0):
        self.path = Path(path)
        self.columns = ["step", "time"] + list(quantities)
        self.quantities = list(quantities)
        self.cache = cache
        self.last_step: int | None = None
        rows: list[list[float]] = []
        if start_step > 0 and self.path.exists():  # a restart: keep what the run had written
            header, old = read_timeseries(self.path)
            if header == self.columns:
                rows = [r for r in old if r[0] <= start_step]
        head = io.StringIO()
        csv.writer(head, lineterminator="\n").writerow(self.columns)
        with atomic_path(self.path) as tmp:
            tmp.write_text(head.getvalue() + "".join(_line(r) for r in rows))
        if rows:
            self.last_step = int(rows[-1][0])
        self.blocks = BlockBuffer(self._append, block, flush_seconds)

    def _append(self, lines: list[str]) -> None:
        with open(self.path, "a", newline="") as fh:
            fh.write("".join(lines))
            fh.flush()
            os.fsync(fh.fileno())

    def flush(self) -> None:
        self.blocks.flush()

    def __call__(self, sim) -> None:
        if self.last_step == sim.step_count:
            return
        vals = self.cache.get(sim, self.quantities)
        self.blocks.add(_line([sim.step_count, sim.time] + [vals[q] for q in self.quantities]))
        self.last_step = sim.step_count

    def close(self, sim, ok: bool) -> None:
        if ok:
            self(sim)  # the last step, whatever the schedule
        self.flush()  # a failed run keeps the records up to its last good step

"""Cost of one record of ``timeseries.csv`` as the file grows.

Writes N records through the run's TimeSeriesWriter (fake simulation, 6 quantities) into a
temporary folder on the disk given by --dir, and prints the mean time per record over the
first and the last 1000 records: a writer whose cost grows with the file shows a ratio well
above 1.

    python benchmarks/timeseries_cost.py [--records 20000] [--dir .]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from ibmflow.output.timeseries import TimeSeriesWriter


class _Sim:
    step_count = 0
    time = 0.0


class _Cache:
    def get(self, sim, quantities):
        return {q: 1.0 + sim.step_count * 1e-6 for q in quantities}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=20000)
    ap.add_argument("--dir", default=".")
    a = ap.parse_args()
    qs = [f"q{i}" for i in range(6)]
    with tempfile.TemporaryDirectory(dir=a.dir) as d:
        w = TimeSeriesWriter(Path(d) / "timeseries.csv", qs, _Cache())
        sim = _Sim()
        times = []
        for i in range(a.records):
            sim.step_count, sim.time = i + 1, (i + 1) * 1e-3
            t0 = time.perf_counter()
            w(sim)
            times.append(time.perf_counter() - t0)
        size = (Path(d) / "timeseries.csv").stat().st_size
    k = min(1000, a.records // 2)
    first, last = sum(times[:k]) / k, sum(times[-k:]) / k
    print(f"{a.records} records, file {size / 1e6:.2f} MB: first {k} {first * 1e6:.0f} us/record, "
          f"last {k} {last * 1e6:.0f} us/record, ratio {last / first:.1f}, "
          f"total {sum(times):.2f} s")


if __name__ == "__main__":
    main()

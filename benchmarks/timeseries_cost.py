"""Cost of a record of ``timeseries.csv`` and of ``particles.h5`` as the files grow.

Writes N records through the run's TimeSeriesWriter (fake simulation, 6 quantities), once with a
write and fsync per record (block 1) and once in blocks (the default, 100 rows), and N records of
M particles through the ParticleSeriesWriter (position, velocity, angular velocity), into a
temporary folder on the disk given by --dir. Prints the mean time per record over the first and
the last 1000 records (a writer whose cost grows with the file shows a ratio well above 1) and
the total.

    python benchmarks/timeseries_cost.py [--records 100000] [--particles 400] [--dir .]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from ibmflow.output.particle_series import ParticleSeriesWriter
from ibmflow.output.timeseries import TimeSeriesWriter


class _State:
    def __init__(self, m):
        rng = np.random.default_rng(0)
        self.position, self.velocity, self.angular_velocity = rng.random((3, m, 3))
        self.radius = np.full(m, 0.5e-6)


class _Scene:
    name, fluid, interactions = "bench", None, []


class _Sim:
    step_count = 0
    time = 0.0

    def __init__(self, m=1):
        self.particles, self.scene = _State(m), _Scene()


class _Section:
    every, file, quantities, select, flush_seconds = 1, "particles.h5", None, "all", 5.0

    def __init__(self, block):
        self.block = block


class _Cache:
    def get(self, sim, quantities):
        return {q: 1.0 + sim.step_count * 1e-6 for q in quantities}


def _time(writer, sim, n) -> list[float]:
    times = []
    for i in range(n):
        sim.step_count, sim.time = i + 1, (i + 1) * 1e-3
        sim.particles.position += 1e-9
        t0 = time.perf_counter()
        writer(sim)
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    writer.close(sim, True)
    return times, time.perf_counter() - t0


def _report(label, timed, path) -> None:
    times, closing = timed
    k = min(1000, len(times) // 2)
    first, last = sum(times[:k]) / k, sum(times[-k:]) / k
    print(f"{label}: {len(times)} records, file {path.stat().st_size / 1e6:.2f} MB: first {k} "
          f"{first * 1e6:.1f} us/record, last {k} {last * 1e6:.1f} us/record, ratio "
          f"{last / first:.2f}, total {sum(times):.2f} s, closing (last block, XDMF) "
          f"{closing:.3f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=100000)
    ap.add_argument("--particles", type=int, default=400)
    ap.add_argument("--dir", default=".")
    a = ap.parse_args()
    qs = [f"q{i}" for i in range(6)]
    for block in (1, 100):
        with tempfile.TemporaryDirectory(dir=a.dir) as d:
            path = Path(d) / "timeseries.csv"
            w = TimeSeriesWriter(path, qs, _Cache(), block=block, flush_seconds=5.0)
            times = _time(w, _Sim(), a.records)
            _report(f"timeseries.csv, block {block}", times, path)
    n = max(2, a.records // 10)
    with tempfile.TemporaryDirectory(dir=a.dir) as d:
        sim = _Sim(a.particles)
        w = ParticleSeriesWriter(Path(d) / "particles.h5", _Section(100), sim)
        times = _time(w, sim, n)
        _report(f"particles.h5, {a.particles} particles, block 100", times, Path(d) / "particles.h5")


if __name__ == "__main__":
    main()

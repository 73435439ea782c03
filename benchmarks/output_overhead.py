"""Cost of output: a 64^3 square duct run with Rerun (an .rrd file) and HDF5 snapshots every 100
steps against the same run without an output section, in one process.

The variants run side by side in one process, alternating in chunks of a few steps (bare,
output, output, bare, ...), so that the load of a busy machine, which changes over seconds,
falls on all of them alike. Each variant's time is its setup (writers, initial state), its
steps with their callbacks, and its close (final records, renaming the recording). Printed:
each repeat's times, the overhead (median over repeats), and the part spent inside the writers.

A third variant, guards relaxed (no divergence threshold, no copy of the last good state),
shows what the always-on guards cost.

    python benchmarks/output_overhead.py [--cells 64] [--steps 300] [--repeats 3] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from ibmflow.config.loader import load_scene
from ibmflow.output.wiring import install_outputs
from ibmflow.simulation import Simulation

ROOT = Path(__file__).resolve().parent.parent
VARIANTS = {
    "bare": [],
    "output": ["output.rerun={every: 100}", "output.hdf5={every: 100}"],
    "guards_relaxed": ["output.guard={divergence: null, keep_last_good: false}"],
}


class Run:
    """One variant: a simulation with its writers, stepped a chunk at a time."""

    def __init__(self, cells: int, steps: int, threads, extra, out: Path):
        scene = load_scene(ROOT / "examples" / "square_duct.yaml",
                           [f"domain.cells=[{cells},{cells},{cells}]", f"time.steps={steps}",
                            "time.steady_tolerance=null", *extra])
        self.sim = Simulation(scene, threads)
        t0 = time.perf_counter()
        self.outputs = install_outputs(self.sim, scene.output, out)
        self.writers = self.elapsed = time.perf_counter() - t0
        for cb in self.sim.callbacks:
            cb.func = self._timed(cb.func)

    def _timed(self, func):
        def call(sim):
            t0 = time.perf_counter()
            func(sim)
            self.writers += time.perf_counter() - t0
        return call

    def advance(self, n: int) -> None:
        """n steps of Simulation.run's loop: step, then the callbacks that are due."""
        sim = self.sim
        t0 = time.perf_counter()
        for _ in range(n):
            if sim.finished():
                break
            sim.step()
            for cb in sim.callbacks:
                if cb.due(sim.step_count):
                    cb.func(sim)
        self.elapsed += time.perf_counter() - t0

    def close(self) -> None:
        t0 = time.perf_counter()
        self.outputs.close(self.sim, True)
        dt = time.perf_counter() - t0
        self.elapsed += dt
        self.writers += dt


def one_repeat(args, names, tmp: Path, tag: str) -> dict[str, Run]:
    runs = {n: Run(args.cells, args.steps, args.threads, VARIANTS[n], tmp / f"{n}_{tag}")
            for n in names}
    for chunk in range(-(-args.steps // args.chunk)):
        for n in (names if chunk % 2 == 0 else names[::-1]):
            runs[n].advance(args.chunk)
    for r in runs.values():
        r.close()
    return runs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=10, help="steps per turn")
    ap.add_argument("--threads", type=int, default=None, help="default: all cores")
    ap.add_argument("--variants", default="bare,output,guards_relaxed")
    args = ap.parse_args()
    names = args.variants.split(",")
    over: dict[str, list[float]] = {n: [] for n in names}
    attributed = []
    with tempfile.TemporaryDirectory() as tmp:
        warm = argparse.Namespace(**{**vars(args), "steps": 3})
        one_repeat(warm, names, Path(tmp), "warm")  # load kernels and rerun, untimed
        for r in range(args.repeats):
            runs = one_repeat(args, names, Path(tmp), str(r))
            base = runs["bare"].elapsed
            print(f"repeat {r}  " + "  ".join(f"{n} {runs[n].elapsed:6.2f} s" for n in names),
                  flush=True)
            for n in names:
                over[n].append(runs[n].elapsed / base - 1)
            if "output" in runs:
                out = runs["output"]
                attributed.append(out.writers / (out.elapsed - out.writers))
        if "output" in names:
            folder = Path(tmp) / "output_0"
            snaps = sorted((folder / "snapshots").glob("snap_*.h5"))
            print(f"output run: {len(snaps)} snapshots of {snaps[-1].stat().st_size / 1e6:.1f} MB, "
                  f"a {(folder / 'recording.rrd').stat().st_size / 1e6:.2f} MB recording")
    import numba

    print(f"grid {args.cells}^3 square duct, {args.steps} steps, {numba.get_num_threads()} "
          f"thread(s), {args.repeats} repeats, turns of {args.chunk} steps")
    for n in names[1:] if names[0] == "bare" else names:
        line = f"  {n:15s} overhead {100 * statistics.median(over[n]):+.1f} % (median of repeats)"
        if n == "output":
            line += f", of which in the writers {100 * statistics.median(attributed):.1f} %"
        print(line)


if __name__ == "__main__":
    main()

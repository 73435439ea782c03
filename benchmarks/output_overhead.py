"""Cost of output: a 64^3 square duct run with Rerun (an .rrd file) and HDF5 snapshots every 100
steps against the same run without an output section, in one process.

Two figures:

- end to end: wall time and CPU time (all threads of the process, Rerun's included) of whole
  runs (setup of the writers, stepping, closing), interleaved (bare, output, bare, output, ...)
  so a change in machine load hits both; the overhead is the median of the per-pair ratios. On a
  busy machine the CPU time is the steadier of the two;
- attributed: inside each output run, the time spent in the writers (initial state, scheduled
  calls, close) against the rest of that run, which a busy machine disturbs much less.

A third variant, guards relaxed (no divergence check, no copy of the last good state), shows
what the always-on guards cost.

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


def timed_run(cells: int, steps: int, threads: int | None, extra, out: Path):
    """(wall time of the run, of which in output writers, CPU time of the run)."""
    scene = load_scene(ROOT / "examples" / "square_duct.yaml",
                       [f"domain.cells=[{cells},{cells},{cells}]", f"time.steps={steps}",
                        "time.steady_tolerance=null", *extra])
    sim = Simulation(scene, threads)
    c0, t0 = time.process_time(), time.perf_counter()
    outputs = install_outputs(sim, scene.output, out)
    spent = time.perf_counter() - t0
    for cb in sim.callbacks:
        def timed(s, f=cb.func):
            nonlocal spent
            t = time.perf_counter()
            f(s)
            spent += time.perf_counter() - t
        cb.func = timed
    sim.run()
    t = time.perf_counter()
    outputs.close(sim, True)
    spent += time.perf_counter() - t
    return time.perf_counter() - t0, spent, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="default: all cores")
    ap.add_argument("--variants", default="bare,output,guards_relaxed")
    args = ap.parse_args()
    names = args.variants.split(",")
    wall: dict[str, list[float]] = {n: [] for n in names}
    cpu: dict[str, list[float]] = {n: [] for n in names}
    attributed: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:  # load kernels and rerun once, untimed
            timed_run(args.cells, 3, args.threads, VARIANTS[n], Path(tmp) / f"warm_{n}")
        for r in range(args.repeats):
            for n in names:
                total, spent, used = timed_run(args.cells, args.steps, args.threads, VARIANTS[n],
                                         Path(tmp) / f"{n}_{r}")
                wall[n].append(total)
                cpu[n].append(used)
                line = f"repeat {r}  {n:15s} {total:8.2f} s wall {used:8.2f} s CPU"
                if n == "output":
                    attributed.append(spent / (total - spent))
                    line += f"  (writers {spent:.2f} s)"
                print(line, flush=True)
        if "output" in names:
            run = Path(tmp) / "output_0"
            snaps = sorted((run / "snapshots").glob("snap_*.h5"))
            print(f"output run: {len(snaps)} snapshots of {snaps[-1].stat().st_size / 1e6:.1f} MB, "
                  f"a {(run / 'recording.rrd').stat().st_size / 1e6:.2f} MB recording")
    import numba

    print(f"grid {args.cells}^3 square duct, {args.steps} steps, {numba.get_num_threads()} "
          f"thread(s), {args.repeats} interleaved repeats")
    for n in names:
        line = f"  {n:15s} median {statistics.median(wall[n]):7.2f} s wall {statistics.median(cpu[n]):7.2f} s CPU"
        if n != "bare":
            pw = statistics.median(t / b for t, b in zip(wall[n], wall["bare"]))
            pc = statistics.median(t / b for t, b in zip(cpu[n], cpu["bare"]))
            line += f"   end to end {100 * (pw - 1):+.1f} % wall, {100 * (pc - 1):+.1f} % CPU"
        if n == "output":
            line += f", attributed {100 * statistics.median(attributed):.2f} %"
        print(line)


if __name__ == "__main__":
    main()

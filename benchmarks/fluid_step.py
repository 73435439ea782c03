"""Cost of one full fluid time step (3 RK3 stages, 3 Poisson solves) and its memory.

Periodic square duct (flow along x, no-slip walls on y and z, constant flow rate), the case of
CaNS's figures in shared/REFERENCES.md. Prints ns per cell per step (median over timed steps) for
1 and 2 threads, explicit and Crank–Nicolson diffusion, and the memory in doubles per cell:
arrays the solver keeps, plus the peak of temporaries during a step (tracemalloc sees numpy's).

Each figure is also given as a multiple of its bandwidth floor (``benchmarks/machine.py``): the
fields a step must stream at least, per RK stage the predictor reading 6 and writing 6 fields, the
divergence reading 3 and writing 1, the Poisson solve reading and writing 1 each, the projection
reading 4 and writing 3 (25 doubles), plus with Crank–Nicolson the Helmholtz solves reading and
writing 3 each (31): 600 or 744 bytes per cell and step.

    python benchmarks/fluid_step.py [--steps 7] [--grids 128x64x64,128x128x128] [--threads 1,2]
                                    [--advection central,galilean]

``--advection central,galilean`` times both advection schemes (``time.advection``), the one
after the other for each grid, viscous term and thread count.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc

import numba
import numpy as np

from machine import bandwidth_line, floor_ns

from ibmflow.fluid.timestepper import Drive, FluidSolver, viscous_dt_limit
from ibmflow.grid import Grid

# doubles per cell and step a step must stream at least (the module's docstring)
FLOOR_DOUBLES = {"explicit": 3 * 25, "crank_nicolson": 3 * 31, "backward_euler": 3 * 31}


def persistent_bytes(solver: FluidSolver) -> int:
    seen, total = set(), 0
    arrays = [solver.u, solver.v, solver.w, solver.phi, *solver._star, *solver._hold, solver._rhs]
    for s in [solver.poisson, *solver.helmholtz]:
        arrays.append(s.lam)
        arrays += list(s._inverse_cache.values())
    for a in arrays:
        if id(a) not in seen:
            seen.add(id(a))
            total += a.nbytes
    return total


def measure(cells, threads, viscous, steps, advection="central"):
    numba.set_num_threads(threads)
    grid = Grid(cells, (2.0, 1.0, 1.0), (True, False, False))
    nu = 1e-3
    solver = FluidSolver(grid, nu, viscous, Drive("bulk_velocity", 0, 1.0), workers=threads,
                         advection=advection)
    rng = np.random.default_rng(0)
    solver.set_velocity(*(1.0 + 0.1 * rng.standard_normal(grid.shape) for _ in range(3)))
    dt = 0.5 * viscous_dt_limit(grid, nu)
    solver.step(dt)  # compile / load kernels, fill caches
    solver.step(dt)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        solver.step(dt)
        times.append(time.perf_counter() - t0)
    tracemalloc.start()
    solver.step(dt)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    n = grid.ncells
    return {"ns": statistics.median(times) / n * 1e9, "min_ns": min(times) / n * 1e9,
            "doubles": (persistent_bytes(solver) + peak) / 8 / n,
            "persistent": persistent_bytes(solver) / 8 / n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=7)
    ap.add_argument("--grids", default="128x64x64,128x128x128")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--viscous", default="explicit,crank_nicolson")
    ap.add_argument("--advection", default="central")
    args = ap.parse_args()
    grids = [tuple(int(c) for c in g.split("x")) for g in args.grids.split(",")]
    threads = [int(t) for t in args.threads.split(",")]
    print(f"numba {numba.__version__}, threads available {numba.config.NUMBA_NUM_THREADS}")
    line, bw = bandwidth_line(threads)
    print(line)
    print(f"{'grid (x flow)':>14} {'viscous':>15} {'advection':>9} {'threads':>7} "
          f"{'ns/cell/step':>13} "
          f"{'min':>7} {'x floor':>8} {'doubles/cell':>13} {'(kept)':>7}")
    for cells in grids:
        for viscous in args.viscous.split(","):
            for th, adv in ((t, a) for t in threads for a in args.advection.split(",")):
                r = measure(cells, th, viscous, args.steps, adv)
                floor = floor_ns(8 * FLOOR_DOUBLES[viscous], bw[th])
                print(f"{'x'.join(map(str, cells)):>14} {viscous:>15} {adv:>9} {th:>7} "
                      f"{r['ns']:13.1f} {r['min_ns']:7.1f} {r['ns'] / floor:8.1f} "
                      f"{r['doubles']:13.1f} {r['persistent']:7.1f}", flush=True)


if __name__ == "__main__":
    main()

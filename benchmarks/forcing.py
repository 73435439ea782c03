"""Cost of each immersed-boundary scheme: per particle per step, and over the bare fluid step.

1. Cost per particle per step at 10 and 16 cells per diameter: 8 free spheres on a 2x2x2 lattice
   in a periodic box of 8 diameters per side (80^3 and 128^3 cells): the time spent in the
   coupling (geometry, forcing, impulses, motion) divided by 8, and the step time difference to
   the bare fluid step (noisier: a few per cent of a large step).
2. The issue's case: 400 free spheres (diameter 1 um, density ratio 1.05, in water) at random
   positions, 10 cells per diameter, a 120^3 periodic grid (phi = 0.12), flow driven at 1 mm/s:
   overhead of each scheme over the bare fluid step, and where the time goes (per-step geometry:
   boxes, volume fractions and the scheme's markers or ghost nodes; forcing inside the three RK
   stages; the impulse integrals and the rigid-body update).

Medians over the timed steps, after two warm-up steps (kernel compilation). Schemes and the bare
step are measured in the same process, interleaved, so their ratios come from one run.

    python benchmarks/forcing.py [--steps 5] [--threads 2] [--skip-small] [--skip-large]
                                 [--schemes volume_fraction,ghost_cell,direct_forcing:start]
                                 [--geometry-tolerance 1e-3]

A scheme written kind:start or kind:midpoint sets its ``forcing.stage_positions`` (where moving
particles sit in each RK stage; midpoints build the geometry in every stage).
``--geometry-tolerance`` keeps the 400 spheres' geometry between steps
(``forcing.geometry_tolerance``); the line after each scheme then gives what a step that builds
it adds, and its share per step at the rebuild interval, which the timed steps may not reach.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from machine import bandwidth_line, floor_ns

from ibmflow.config.loader import validate_scene
from ibmflow.simulation import Simulation

SCHEMES = ("volume_fraction", "direct_forcing", "ghost_cell")
DRIVE = 1e-3  # m/s, the flow's bulk velocity


def scene(cells: int, length: float, particles: dict | None, kind: str | None) -> dict:
    d = {
        "name": "forcing_bench",
        "domain": {"lengths": [length] * 3, "cells": cells},
        "fluid": {"density": "998 kg/m^3", "viscosity": "1.0 mPa s"},
        "driving": {"kind": "bulk_velocity", "axis": "x", "value": DRIVE},
        "time": {"steps": 1000, "dt": "2 ns"},
        "output": {"guard": {"keep_last_good": False, "divergence": None}},
    }
    if particles is not None:
        d["particles"] = {"groups": [particles]}
        kind, _, positions = kind.partition(":")
        d["forcing"] = {"kind": kind} | ({"stage_positions": positions} if positions else {})
    return d


class Timer:
    """Wraps methods of the coupling to see where a step's forcing time goes."""

    def __init__(self):
        self.t = {"geometry": 0.0, "forcing": 0.0, "impulse+motion": 0.0}

    def wrap(self, obj, name, key):
        fn = getattr(obj, name)

        def timed(*a, **k):
            t0 = time.perf_counter()
            r = fn(*a, **k)
            self.t[key] += time.perf_counter() - t0
            return r

        setattr(obj, name, timed)

    def reset(self):
        for k in self.t:
            self.t[k] = 0.0


def build(d: dict, threads: int):
    sim = Simulation(validate_scene(d), threads)
    timer = Timer()
    if sim.forcing is not None:
        cp = sim.forcing
        timer.wrap(cp, "_geometry", "geometry")  # at the step's start, or in every stage
        timer.wrap(cp.scheme, "apply", "forcing")
        timer.wrap(cp, "impulses", "impulse+motion")
        timer.wrap(cp, "move", "impulse+motion")
    for _ in range(2):
        sim.step()
    timer.reset()
    return sim, timer


def time_steps(sims: dict, steps: int) -> dict:
    """Median step time of each simulation, stepping them in turn (interleaved)."""
    times = {k: [] for k in sims}
    for _ in range(steps):
        for k, (sim, _) in sims.items():
            t0 = time.perf_counter()
            sim.step()
            times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def per_particle(cpd: int, steps: int, threads: int, schemes=SCHEMES) -> None:
    d_p = 1.0
    cells = 8 * cpd
    lat = {"kind": "lattice", "n": [2, 2, 2], "radius": d_p / 2, "density": 1.05 * 998}
    sims = {"bare": build(scene(cells, 8 * d_p, None, None), threads)}
    for k in schemes:
        sims[k] = build(scene(cells, 8 * d_p, lat, k), threads)
    med = time_steps(sims, steps)
    bare = med["bare"]
    print(f"\n{cpd} cells per diameter, {cells}^3 grid, 8 spheres, {threads} thread(s): "
          f"bare fluid step {bare * 1e3:.1f} ms")
    for k in schemes:
        _, timer = sims[k]
        own = sum(timer.t.values()) / steps
        print(f"  {k:22s} step {med[k] * 1e3:8.1f} ms, forcing {own / 8 * 1e3:7.2f} ms per particle "
              f"per step (timed inside the coupling; step difference {(med[k] - bare) / 8 * 1e3:.2f})")


def many(steps: int, threads: int, schemes=SCHEMES, keep: float = 0.0) -> None:
    cpd, cells = 10, 120
    radius = 0.5e-6  # 1 um spheres (the seed's a is the diameter)
    length = cells * 2 * radius / cpd
    grp = {"kind": "random", "count": 400, "radius": radius, "density": 1.05 * 998, "seed": 1}
    sims = {"bare": build(scene(cells, length, None, None), threads)}
    for k in schemes:
        d = scene(cells, length, grp, k)
        d["forcing"]["geometry_tolerance"] = keep
        sims[k] = build(d, threads)
    phi = 400 * 4 / 3 * np.pi * radius**3 / length**3
    med = time_steps(sims, steps)
    bare = med["bare"]
    print(f"\n400 free spheres, diameter 1 um, {cpd} cells per diameter, {cells}^3 grid, phi = {phi:.3f}, "
          f"{threads} thread(s): bare fluid step {bare * 1e3:.0f} ms "
          f"({bare / cells**3 * 1e9:.1f} ns/cell)")
    for k in schemes:
        sim, timer = sims[k]
        total = sum(timer.t.values()) / steps
        parts = ", ".join(f"{n} {v / steps * 1e3:.0f} ms" for n, v in timer.t.items())
        print(f"  {k:22s} step {med[k] * 1e3:6.0f} ms, overhead {100 * (med[k] / bare - 1):6.1f} % "
              f"({(med[k] - bare) / 400 * 1e6:.0f} us per particle per step; {parts}; "
              f"sum {total * 1e3:.0f} ms)")
        print(f"  {'':22s} {kept(sim, cells / length)}")


def kept(sim, cells_per_m: float) -> str:
    """How often the geometry is built again (``forcing.geometry_tolerance``) and what a step
    that builds it costs more (steps with a build forced, interleaved with steps without),
    per step amortised: the timed steps above may hold none."""
    cp = sim.forcing
    tol = cp.built.tolerance
    if tol == 0.0:
        return "geometry: built every step (geometry_tolerance 0)"
    # the spheres start at rest and follow the flow at 1 mm/s within about 30 steps
    speed = max(float(np.max(np.linalg.norm(cp.state.velocity, axis=1))), DRIVE)
    cross = speed * sim.dt * cells_per_m
    forced, normal = [], []
    for _ in range(3):
        for out, stale in ((forced, True), (normal, False)):
            if stale:
                cp.built.position = None
            t0 = time.perf_counter()
            sim.step()
            out.append(time.perf_counter() - t0)
    b = statistics.median(forced) - statistics.median(normal)
    if cp._dt:
        return "geometry: midpoints, built in every stage"
    # the first step past the tolerance builds (tests/test_geometry_reuse.py)
    every = int(tol // cross) + 1 if cross > 0 and tol > 0 else 1
    return (f"geometry: a build adds {b * 1e3:.0f} ms to its step; the spheres cross "
            f"{cross:.1e} cells per step, so at geometry_tolerance {tol:g} it is built every "
            f"{every} steps, {b / every * 1e3:.1f} ms per step amortised")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-small", action="store_true")
    ap.add_argument("--skip-large", action="store_true")
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--geometry-tolerance", type=float, default=0.0,
                    help="forcing.geometry_tolerance of the 400-sphere case (default 0: every step)")
    a = ap.parse_args()
    schemes = tuple(a.schemes.split(","))
    if not {k.partition(":")[0] for k in schemes} <= set(SCHEMES) or \
            not {k.partition(":")[2] for k in schemes} <= {"", "start", "midpoint"}:
        ap.error(f"--schemes: each of {', '.join(SCHEMES)}, optionally with :start or :midpoint")
    line, bw = bandwidth_line([a.threads])
    # the bare step's bandwidth floor: 600 bytes per cell (benchmarks/fluid_step.py)
    print(f"{line}; the bare step's floor {floor_ns(600, bw[a.threads]):.1f} ns per cell")
    if not a.skip_small:
        for cpd in (10, 16):
            per_particle(cpd, a.steps, a.threads, schemes)
    if not a.skip_large:
        many(a.steps, a.threads, schemes, a.geometry_tolerance)


if __name__ == "__main__":
    main()

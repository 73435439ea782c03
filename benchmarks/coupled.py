"""The coupled step the users run: the seed's dispersed rheology case (examples/seed_rheology.yaml:
12 um box, 400 glass spheres of 1 um, phi = 0.121, 10 cells per diameter on 120^3, walls sheared
at 2500 1/s), in three forms measured side by side in one process, stepped in turn:

- bare flow: the same grid, walls and fluid, no particles;
- flow + forcing: the spheres held by the immersed-boundary scheme, no contact models;
- flow + forcing + DEM: with the scene's spring-dashpot contacts and van der Waals adhesion.

Explicit diffusion at dt: auto (the step the seed's method takes); ``--forcing`` picks the scheme.
Prints ns per cell per step (median over the timed steps, after two warm-up steps), each as a
multiple of the bare step and of the bare step's bandwidth floor (``benchmarks/machine.py``, 600
bytes per cell and step).

    python benchmarks/coupled.py [--steps 5] [--threads 2] [--forcing volume_fraction]
                                 [--geometry-tolerance 1e-3]
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
import time
from pathlib import Path

import numba
import yaml
from machine import bandwidth_line, floor_ns

from ibmflow.config.loader import validate_scene
from ibmflow.simulation import Simulation

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "seed_rheology.yaml"
FLOOR_BYTES = 600  # per cell and step, explicit (benchmarks/fluid_step.py)


def scenes(forcing: str, keep: float = 0.0) -> dict:
    base = yaml.safe_load(EXAMPLE.read_text())
    for key in ("stages", "reference", "averaging"):
        base.pop(key, None)
    base["time"] = {"steps": 10**6, "dt": "auto", "viscous": "explicit"}
    base["forcing"] = {"kind": forcing, "geometry_tolerance": keep}
    base["output"] = {"progress": {"every": 0},
                      "guard": {"keep_last_good": False, "divergence": None}}
    full = copy.deepcopy(base)
    wet = copy.deepcopy(base)
    wet.pop("interactions")
    wet.pop("dem")
    bare = copy.deepcopy(wet)
    bare.pop("particles")
    bare.pop("forcing")
    return {"bare flow": bare, "flow + forcing": wet, "flow + forcing + DEM": full}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--forcing", default="volume_fraction")
    ap.add_argument("--geometry-tolerance", type=float, default=0.0,
                    help="forcing.geometry_tolerance (default 0: the geometry every step)")
    args = ap.parse_args()
    line, bw = bandwidth_line([args.threads])
    print(f"numba {numba.__version__}, {args.threads} thread(s); {line}", flush=True)
    sims = {}
    for name, data in scenes(args.forcing, args.geometry_tolerance).items():
        sim = Simulation(validate_scene(data), args.threads)
        for _ in range(2):  # compile or load the kernels
            sim.step()
        sims[name] = sim
    times = {k: [] for k in sims}
    for _ in range(args.steps):
        for k, sim in sims.items():
            t0 = time.perf_counter()
            sim.step()
            times[k].append(time.perf_counter() - t0)
    n = next(iter(sims.values())).grid.ncells
    bare = statistics.median(times["bare flow"]) / n * 1e9
    floor = floor_ns(FLOOR_BYTES, bw[args.threads])
    print(f"\nthe seed's dispersed case, {n} cells, 400 spheres, {args.forcing} "
          f"(geometry_tolerance {args.geometry_tolerance:g}), "
          f"dt {sims['bare flow'].dt:.3g} s ({sims['bare flow'].dt_limit}), {args.steps} steps:")
    print(f"{'':24s} {'ns/cell/step':>13} {'x bare':>7} {'x floor':>8} {'spread':>8}")
    for k, ts in times.items():
        ns = statistics.median(ts) / n * 1e9
        spread = (max(ts) - min(ts)) / statistics.median(ts)
        print(f"{k:24s} {ns:13.1f} {ns / bare:7.2f} {ns / floor:8.1f} {100 * spread:7.1f}%")
    dem = sims["flow + forcing + DEM"].dem
    print(f"DEM sub-steps per step: {dem.substeps}", file=sys.stdout)


if __name__ == "__main__":
    main()

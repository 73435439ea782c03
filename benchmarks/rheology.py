"""Cost of the seed's rheology case (ch. 6) per unit strain, and the time step it runs at.

The dispersed suspension: a 12 um box, walls at +-u_wall along x (gamma = u_wall / (H/2)), 400
glass spheres of 1 um (phi = 0.121), rho_f = 0.996 g/cm^3, mu = 8.5 mPa s, spring-dashpot
(k_n = 1 N/m, e = 0.9, mu = 0.3) and van der Waals (A = 0.1 zJ, h0 = 0.4 nm), 10 cells per
diameter (120^3). For each shear rate and thread count it times --steps steps after two warm-up
steps and prints the dt the scene runs at (what set it), the seconds per step, the steps per
unit strain 1 / (gamma dt) and the wall seconds per unit strain, with the days a strain of 1
would take. Run it on a quiet machine, one process at a time:

    python benchmarks/rheology.py [--cells 120] [--steps 5] [--rates 2500,100] [--threads 1,2]
        [--forcing volume_fraction] [--viscous explicit] [--dt-factor F]
        [--viscous-tolerance T] [--scheme euler] [--preconditioner reference]

With ``--viscous crank_nicolson --forcing direct_forcing`` the step may pass the explicit viscous
limit: ``dt: auto`` then sets it (advective CFL, the particles' surface speed), or
``--dt-factor F`` sets F times the explicit limit; ``--scheme euler`` takes one implicit stage
per step instead of RK3's three. The settings of examples/seed_rheology.yaml's marker solve:
``--viscous-tolerance 1e-2 --preconditioner reference`` (docs/forcing.md, "The seed's
dispersed case in minutes").
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

SCENE = {
    "name": "seed_rheology_dispersed",
    "domain": {"lengths": ["12 um"] * 3, "cells": None,
               "boundaries": {"z": {"kind": "wall", "low": {"velocity": [None, 0, 0]},
                                    "high": {"velocity": [None, 0, 0]}}}},
    "fluid": {"density": "0.996 g/cm^3", "viscosity": "8.5 mPa s"},
    "initial": {"kind": "couette"},
    "particles": {"groups": [{"kind": "random", "count": 400, "radius": "0.5 um",
                              "density": "2.5 g/cm^3", "seed": 0}]},
    "interactions": [
        {"kind": "spring_dashpot", "normal_stiffness": "1 N/m", "restitution": 0.9,
         "friction": 0.3},
        {"kind": "van_der_waals", "hamaker": 1.0e-22, "cutoff": "0.4 nm", "outer_range": "20 nm"}],
    "forcing": None,
    "dem": {"max_substeps": 100000},
    "time": {"steps": None, "dt": "auto", "cfl": 0.9, "viscous": "explicit"},
    "reference": {"kind": "shear_rheology"},
    "output": {"progress": {"every": 0}},
}


def _one(cells: int, rate: float, steps: int, threads: int, forcing: str, viscous: str = "explicit",
         factor: float = 0.0, tolerance: float = 0.0, scheme: str = "rk3",
         preconditioner: str = "") -> dict:
    import copy

    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import Simulation

    data = copy.deepcopy(SCENE)
    data["domain"]["cells"] = [cells] * 3
    u = rate * 6e-6  # gamma = u_wall / (H / 2)
    data["domain"]["boundaries"]["z"]["low"]["velocity"][0] = -u
    data["domain"]["boundaries"]["z"]["high"]["velocity"][0] = u
    data["forcing"] = {"kind": forcing}
    if tolerance > 0:
        data["forcing"]["viscous_tolerance"] = tolerance
    if preconditioner:
        data["forcing"]["viscous_preconditioner"] = preconditioner
    data["time"]["steps"] = steps + 2
    data["time"]["viscous"] = viscous
    data["time"]["scheme"] = scheme
    sim = Simulation(load_scene(data), threads)
    if factor > 0:
        data["time"]["dt"] = factor * sim.viscous_limit
        sim = Simulation(load_scene(data), threads)
    for _ in range(2):  # kernels loaded, neighbour lists built
        sim.step()
    marker = getattr(sim.forcing, "scheme", None)
    iterations = []
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
        iterations.append(getattr(marker, "last_iterations", 0))
    per_step = (time.perf_counter() - t0) / steps
    per_strain = 1.0 / (rate * sim.dt)
    return {"dt": sim.dt, "limit": sim.dt_limit, "s_per_step": per_step,
            "steps_per_strain": per_strain, "s_per_strain": per_strain * per_step,
            "substeps": int(getattr(sim.dem, "substeps", 0)), "iterations": iterations,
            "explicit_limit": sim.viscous_limit}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=120)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--rates", default="2500,100")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--forcing", default="volume_fraction")
    ap.add_argument("--viscous", default="explicit",
                    choices=["explicit", "crank_nicolson", "backward_euler"])
    ap.add_argument("--dt-factor", type=float, default=0.0,
                    help="dt as a multiple of the explicit viscous limit (default: dt auto)")
    ap.add_argument("--viscous-tolerance", type=float, default=0.0,
                    help="direct_forcing's viscous_tolerance (default: the scheme's)")
    ap.add_argument("--scheme", default="rk3", choices=["rk3", "euler"],
                    help="time.scheme (euler: one implicit stage per step)")
    ap.add_argument("--preconditioner", default="", choices=["", "per_particle", "reference"],
                    help="direct_forcing's viscous_preconditioner (default: the scheme's)")
    ap.add_argument("--child", nargs=3, metavar=("RATE", "THREADS", "FORCING"),
                    help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:  # one configuration per process: the thread count is set before numba starts
        r = _one(a.cells, float(a.child[0]), a.steps, int(a.child[1]), a.child[2], a.viscous,
                 a.dt_factor, a.viscous_tolerance, a.scheme, a.preconditioner)
        print(json.dumps(r))
        return
    print(f"seed rheology, dispersed (400 spheres, phi 0.121), {a.cells}^3 cells, "
          f"{a.forcing}, viscous {a.viscous}, scheme {a.scheme}; load average {os.getloadavg()[0]:.2f}")
    for rate in (float(x) for x in a.rates.split(",")):
        for threads in (int(x) for x in a.threads.split(",")):
            env = dict(os.environ, NUMBA_NUM_THREADS=str(threads))
            out = subprocess.run([sys.executable, __file__, "--cells", str(a.cells), "--steps",
                                  str(a.steps), "--viscous", a.viscous, "--dt-factor",
                                  str(a.dt_factor), "--viscous-tolerance",
                                  str(a.viscous_tolerance), "--scheme", a.scheme,
                                  "--preconditioner", a.preconditioner, "--child", str(rate),
                                  str(threads), a.forcing],
                                 capture_output=True, text=True, env=env)
            if out.returncode != 0:
                print(f"  {rate:g} 1/s, {threads} thread(s): failed: {out.stderr.strip()[-300:]}")
                continue
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(f"  {rate:6g} 1/s, {threads} thread(s): dt {r['dt']:.3g} s ({r['limit']}; "
                  f"{r['dt'] / r['explicit_limit']:.3g} x the explicit viscous limit, "
                  f"{r['dt'] / 1e-10:.3g} x the seed's 0.1 ns), "
                  f"{r['s_per_step']:.3f} s/step, {r['steps_per_strain']:.3g} steps and "
                  f"{r['s_per_strain']:.3g} s per unit strain ({r['s_per_strain'] / 86400:.3g} "
                  f"days), DEM sub-steps per step {r['substeps']}, marker-solve iterations in "
                  f"the last stage of each timed step {r['iterations']}")


if __name__ == "__main__":
    main()

"""The seed's case 1 (chapter 5): lift profile and equilibrium position of one sphere in the
10 um square channel at Re = rho u_max D_h / mu = 20, d = 1.25 um, 10 cells per diameter.

Runs examples/duct_lift.yaml with the sphere at z/h on the line from the channel axis to the
middle of the top wall, for each scheme, and prints the windowed f_L = F_L D_h^2 / (rho u_max^2 d^4)
(mean over the second half of the run, its spread and drift) and the zero crossing z_eq/h from
the quadratic through the three positions (seed: 0.58).

``--frame particle`` computes each position in a frame moving along the flow at the undisturbed
local velocity there: the four walls slide at -u, the bulk velocity and the initial profile are
shifted alike, and the sphere stays nearly still on the grid. Forces are frame-independent; the
discretisation is not: a sphere crossing the grid (``--frame lab``, the default) carries an
error linear in its speed across the grid, one nearly still on it the bias of its place in the
cell, large for volume fraction and ghost cell at 5 cells per diameter (docs/forcing.md, "Lift
in a frame moving with the sphere").

    python benchmarks/seed_lift_profile.py [--schemes a,b] [--positions 0.5,0.6,0.7]
                                           [--cells 80,80,80] [--length 8] [--end 7e-6]
                                           [--threads 2] [--frame lab|particle]
                                           [--json rows.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from ibmflow.config.loader import load_scene
from ibmflow.fluid.analytic import square_duct_line
from ibmflow.simulation import Simulation

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "duct_lift.yaml"


def run(kind: str, zh: float, cells, end: float, threads: int, length: float | None,
        frame: str = "lab", sets=()) -> dict:
    base = load_scene(EXAMPLE)
    lengths = list(base.domain.lengths)
    if length is not None:
        lengths[0] = length * 2 * base.particles.groups[0].items[0].radius
    side = base.domain.lengths[2]
    u_max = 2.09626 * base.driving.value
    u, om = square_duct_line(zh, side, u_max)
    x, y = lengths[0] / 2, lengths[1] / 2
    U = u if frame == "particle" else 0.0
    walls = {"kind": "wall", "low": {"velocity": [-U, 0, 0]}, "high": {"velocity": [-U, 0, 0]}}
    bulk = base.driving.value - U
    scene = load_scene(EXAMPLE, [f"domain.lengths=[{','.join(map(str, lengths))}]",
        f"forcing.kind={kind}", f"domain.cells=[{','.join(map(str, cells))}]", f"time.end={end}",
        f"domain.boundaries.y={walls}", f"domain.boundaries.z={walls}",
        f"driving.value={bulk}", f"initial.bulk_velocity={bulk}",
        f"particles.groups.0.items.0.position=[{x},{y},{side / 2 * (1 + zh)}]",
        f"particles.groups.0.items.0.velocity=[{u - U},0,0]",
        f"particles.groups.0.items.0.angular_velocity=[0,{om},0]", *sets])
    t0 = time.perf_counter()
    sim = Simulation(scene, threads)
    ref = sim.run()["diagnostics"]["reference"]
    return {"scheme": kind, "frame": frame, "z_over_h": zh, "f_L": ref["f_L_z"], "f_L_std": ref["f_L_z_std"],
            "f_L_drift": ref["f_L_z_drift"], "steps": sim.step_count,
            "window_steps": ref["window"]["steps"], "u_p_over_u_max":
            ref["velocity_along_flow_over_u_max"], "reynolds_max": ref["reynolds_max"],
            "seconds": time.perf_counter() - t0}


def zero_crossing(zs, fs) -> float:
    """Root of the quadratic through the points, inside their range (nan if none)."""
    c = np.polyfit(zs, fs, min(2, len(zs) - 1))
    roots = [r.real for r in np.roots(c) if abs(r.imag) < 1e-12 and min(zs) <= r.real <= max(zs)]
    return float(roots[0]) if roots else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--schemes", default="direct_forcing,volume_fraction,ghost_cell")
    ap.add_argument("--positions", default="0.5,0.6,0.7")
    ap.add_argument("--cells", default="80,80,80")
    ap.add_argument("--end", type=float, default=7e-6)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--length", type=float, default=None,
                    help="periodic length in diameters (default: the example's, 8)")
    ap.add_argument("--frame", choices=("lab", "particle"), default="lab",
                    help="grid frame: at rest with the walls, or moving with the local flow")
    ap.add_argument("--json", default=None, help="also write the rows here")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="scene override after the script's own (repeatable), e.g. time.cfl=0.45")
    a = ap.parse_args()
    cells = [int(c) for c in a.cells.split(",")]
    rows = []
    print(f"grid {cells}, periodic length {a.length or 8:g} d, end {a.end:g} s, {a.threads} threads, "
          f"{a.frame} frame; f_L windowed over the second half"
          + (f"; set {', '.join(a.set)}" if a.set else ""))
    print(f"{'scheme':16s} {'z/h':>5s} {'f_L':>9s} {'std':>8s} {'drift':>9s} {'u_p/u_max':>9s} "
          f"{'s':>7s}")
    for kind in a.schemes.split(","):
        zs, fs = [], []
        for zh in (float(z) for z in a.positions.split(",")):
            r = run(kind, zh, cells, a.end, a.threads, a.length, a.frame, a.set)
            rows.append(r)
            zs.append(zh)
            fs.append(r["f_L"])
            print(f"{kind:16s} {zh:5.2f} {r['f_L']:9.4f} {r['f_L_std']:8.4f} {r['f_L_drift']:9.4f} "
                  f"{r['u_p_over_u_max']:9.4f} {r['seconds']:7.1f}", flush=True)
        print(f"{kind:16s} z_eq/h = {zero_crossing(zs, fs):.3f} (seed: 0.58)", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

"""DLVO at short Debye lengths: a dry head-on collision of two spheres, and its sub-step count.

Two glass spheres (d = 1 um, 2.5 g/cm^3) approach head-on at 0.2 m/s from a gap of 25 nm, with
the spring-dashpot contact (k_n = 1 N/m, e = 0.9) and dlvo (A = 10 zJ, h0 = 0.4 nm, psi0 = 50 mV,
outer range 20 nm) for Debye lengths from 10 nm to 1e-4 nm, and with van_der_waals alone (same A,
h0, range). Each run reports the rebound ratio (relative speed after / before), the largest
overlap, the time in contact, the DEM sub-steps the collision took and those a 1 us fluid step
would take (dem.max_substeps is 1000 by default). ``--old-estimate`` sizes the step as before
issue 15, with the double-layer stiffness kappa^2 R Z taken at h = 0 instead of at the cutoff.

    python benchmarks/dlvo_short_debye.py [--old-estimate]

docs/interactions.md quotes the figures.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ibmflow.dem import DemSolver
from ibmflow.interactions import dlvo
from ibmflow.interactions.base import stiffness_dt
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

R, RHO, V0, GAP0, BOX = 0.5e-6, 2500.0, 0.2, 25e-9, 4e-6
A, H0, PSI0, OUTER = 1e-20, 4e-10, 0.05, 20e-9
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9)
DEBYE = [1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 3e-11, 2e-11, 1e-11, 1e-12, 1e-13]


def old_max_dt(params, meff, reff, steps_per_contact):
    kappa = 1.0 / params.debye()
    k = params.hamaker * reff / (3.0 * params.cutoff**3) + kappa**2 * reff * params.z()
    return stiffness_dt(k, meff, steps_per_contact)


def collide(model) -> dict:
    x1 = BOX / 2 - R - GAP0 / 2
    s = ParticleState(np.array([[x1, BOX / 2, BOX / 2], [BOX - x1, BOX / 2, BOX / 2]]),
                      np.array([[V0 / 2, 0, 0], [-V0 / 2, 0, 0]]), np.zeros((2, 3)), [R, R],
                      [RHO, RHO], [0, 0])
    dem = DemSolver(s, [CONTACT, model], [BOX] * 3, [True] * 3)
    per_fluid_step = dem.substeps_for(1e-6)
    dt_out = 1e-9  # outer step: sampling of gap and contact
    t, overlap, contact, t0 = 0.0, 0.0, 0.0, time.perf_counter()
    substeps = 0
    while True:
        dem.advance(dt_out)
        substeps += dem.substeps
        t += dt_out
        gap = s.position[1, 0] - s.position[0, 0] - 2 * R
        overlap = max(overlap, -gap)
        contact += dt_out if gap < 0 else 0.0
        vrel = s.velocity[0, 0] - s.velocity[1, 0]
        if (gap > OUTER and vrel < 0) or t > 2e-6:  # left the range, or stuck
            break
    return {"rebound": -vrel / V0 if gap > OUTER else 0.0, "overlap": overlap,
            "contact": contact, "substeps": substeps, "per_fluid_step": per_fluid_step,
            "seconds": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old-estimate", action="store_true",
                    help="double-layer stiffness at h = 0 (before issue 15)")
    args = ap.parse_args()
    if args.old_estimate:
        dlvo.DLVO.max_dt = staticmethod(old_max_dt)
    print(f"{'model':>22s} {'rebound':>16s} {'max overlap m':>14s} {'contact s':>10s} "
          f"{'sub-steps':>10s} {'per 1 us':>10s} {'wall s':>7s}")
    rows = [(f"dlvo 1/kappa={lam:.0e} m", dlvo.DLVO.Params(
        hamaker=A, cutoff=H0, outer_range=OUTER, surface_potential=PSI0, debye_length=lam))
        for lam in DEBYE]
    rows.append(("van_der_waals", VanDerWaals.Params(hamaker=A, cutoff=H0, outer_range=OUTER)))
    for name, p in rows:
        r = collide(p)
        w = f"  weight {dlvo.double_layer_weight(p):.1e}" if p.kind == "dlvo" else ""
        print(f"{name:>22s} {r['rebound']:16.12f} {r['overlap']:14.6e} {r['contact']:10.3e} "
              f"{r['substeps']:10d} {r['per_fluid_step']:10d} {r['seconds']:7.2f}{w}")
    print(f"screened (weight <= 1e-6) for 1/kappa <= "
          f"{dlvo.screened_debye_length(rows[0][1]):.3g} m")


if __name__ == "__main__":
    main()

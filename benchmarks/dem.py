"""DEM cost: microseconds per particle per step and nanoseconds per contact.

Setups follow REFERENCES.md ('What peers cost'): monodisperse spheres (d = 1 um glass, k_n = 1 N/m,
e = 0.9, mu = 0.3: spring-dashpot + tangential history + Coulomb friction), DEM step = contact
time / 37, periodic box; a settled bed under gravity (a jittered, slightly compressed cubic stack
on a floor wall, about 5 contacts per particle) and a dilute colliding gas (no gravity, phi = 0.1, speeds ~ 1 m/s), each with
and without van der Waals (A = 0.1 zJ, h0 = 0.4 nm, outer range 10 nm); N = 400 and 10 000.
Then the plugin path against a built-in of the same cost. The loop is single-threaded numba.

    python benchmarks/dem.py [--quick]

LAMMPS (gran/hooke/history, 1 core, this machine kind): 0.147 us/particle/step for the settled
bed at N = 10 000 (62 ns per contact); 0.044 for the dilute gas; 0.107 / 0.041 at N = 400.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

R, RHO = 0.5e-6, 2500.0
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9, friction=0.3)
VDW = VanDerWaals.Params(hamaker=1e-22, cutoff=4e-10, outer_range=1e-8)
STEPS_PER_CONTACT = 37


def settled_bed(n: int, rng):
    side = max(2, round((n / 4) ** 0.5 * 1.0))  # about four layers... then fill
    layers = math.ceil(n / side**2)
    a = 2 * R * 0.9995
    idx = np.array(list(np.ndindex(side, side, layers)))[:n]
    pos = (idx + 0.5) * a
    pos[:, 2] = R * 0.9995 + idx[:, 2] * a
    pos += rng.normal(0, 1e-3 * R, pos.shape)
    lengths = [side * a, side * a, layers * a * 3]
    return pos, lengths, (True, True, False), (0.0, 0.0, -2e4)


def dilute_gas(n: int, rng):
    phi = 0.1
    side = (n * 4 / 3 * math.pi * R**3 / phi) ** (1 / 3)
    m = math.ceil(n ** (1 / 3))
    idx = np.array(list(np.ndindex(m, m, m)))[:n]
    pos = (idx + 0.5) * side / m + rng.uniform(-0.2, 0.2, (n, 3)) * (side / m - 2 * R)
    return pos, [side] * 3, (True, True, True), (0.0, 0.0, 0.0)


def make(setup, n, models, seed=0):
    rng = np.random.default_rng(seed)
    pos, lengths, periodic, g = setup(n, rng)
    vel = rng.normal(0, 1.0, (n, 3)) if setup is dilute_gas else np.zeros((n, 3))
    s = ParticleState(pos, vel, np.zeros((n, 3)), np.full(n, R), np.full(n, RHO), np.zeros(n, np.int64))
    return DemSolver(s, models, lengths, periodic, gravity=g, steps_per_contact=STEPS_PER_CONTACT)


def contacts(dem) -> float:
    """Contacts (overlapping pairs and sphere-wall contacts) in the current state."""
    s = dem.state
    p = dem.pairs
    if len(p) == 0:
        return 0.0
    d = s.position[p[:, 0]] - s.position[p[:, 1]]
    for a in range(3):
        if dem.periodic[a]:
            d[:, a] -= dem.lengths[a] * np.round(d[:, a] / dem.lengths[a])
    wall = np.sum(s.position[:, 2] < s.radius) if not dem.periodic[2] else 0
    return float(np.sum(np.sqrt((d**2).sum(1)) < 2 * R) + wall)


def timed(dem, steps: int, repeats: int = 3) -> tuple[float, float]:
    dt = dem.contact_time() / STEPS_PER_CONTACT
    dem.advance(dt * 50)  # warm up, settle the jitter
    best = math.inf
    c = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        dem.advance(dt * steps * (1 - 1e-9))
        best = min(best, time.perf_counter() - t)
        assert dem.substeps == steps
        c = contacts(dem)
    return best / steps, c


def row(name, n, dem, steps):
    per_step, c = timed(dem, steps)
    us = per_step / n * 1e6
    ns = per_step / c * 1e9 if c > 0 else float("nan")
    # coordination number 2 contacts / N (LAMMPS's "contacts per particle"), cost per contact
    print(f"{name:<36s} {n:>6d} {2 * c / n:>9.2f} {us:>12.3f} {ns:>12.1f}")
    return us


COPY = textwrap.dedent('''
    from typing import Literal
    from ibmflow.interactions.base import Interaction
    from ibmflow.interactions.spring_dashpot import SpringDashpot, spring_dashpot_pair

    class SpringDashpotPlugin(Interaction):
        Params = SpringDashpot.Params.__class__(
            "Params", (SpringDashpot.Params,),
            {"__annotations__": {"kind": Literal["sd_plugin"]}, "kind": "sd_plugin"})
        pair = spring_dashpot_pair
        history_size = 3
        pack = staticmethod(SpringDashpot.pack)
        max_dt = staticmethod(SpringDashpot.max_dt)
''')


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = ap.parse_args()
    f = 0.2 if args.quick else 1.0
    print("ibmflow DEM benchmark (single-threaded numba); dt = t_c / 37")
    print(f"{'case':<36s} {'N':>6s} {'coord.':>9s} {'us/part/step':>12s} {'ns/contact':>12s}")
    figures = {}
    for setup, label in ((settled_bed, "settled bed"), (dilute_gas, "dilute gas")):
        for models, mlabel in (([CONTACT], ""), ([CONTACT, VDW], " + vdW")):
            for n, steps in ((400, 4000), (10_000, 300)):
                figures[(label + mlabel, n)] = row(label + mlabel, n, make(setup, n, models),
                                                   max(20, int(steps * f)))
    for label in ("settled bed", "dilute gas"):
        r = figures[(label, 10_000)] / figures[(label, 400)]
        print(f"scaling {label}: cost per particle at 10 000 / at 400 = {r:.2f} (aim <= 1.5)")
    print(f"settled bed, 10 000: {figures[('settled bed', 10_000)]:.3f} us/particle/step against "
          f"LAMMPS 0.147 (ratio {figures[('settled bed', 10_000)] / 0.147:.2f})")

    # plugin path: the built-in contact compiled from a module outside ibmflow, and Hertz-Mindlin
    tmp = Path(tempfile.mkdtemp())
    (tmp / "bench_sd_plugin.py").write_text(COPY)
    sys.path.insert(0, str(tmp))
    from bench_sd_plugin import SpringDashpotPlugin  # noqa: E402

    from ibmflow.registry import REGISTRIES
    REGISTRIES["interactions"].entries()  # built-ins registered
    n, steps = 10_000, max(20, int(300 * f))
    args_sd = CONTACT.model_dump(exclude={"kind"})
    t_builtin = row("settled bed, built-in spring_dashpot", n, make(settled_bed, n, [CONTACT]), steps)
    reg = REGISTRIES["interactions"]
    reg._builtin.setdefault("sd_plugin", type(reg.entries()["spring_dashpot"])(
        "sd_plugin", SpringDashpotPlugin, "plugin (benchmark)"))
    reg.refresh()
    t_plugin = row("settled bed, same model as plugin", n,
                   make(settled_bed, n, [SpringDashpotPlugin.Params(**args_sd)]), steps)
    print(f"plugin path / built-in: {t_plugin / t_builtin:.3f} (aim <= 1.2)")
    if "hertz_mindlin" in reg:
        hm = reg.get("hertz_mindlin").Params(youngs_modulus=3e5, restitution=0.9, friction=0.3,
                                             impact_velocity=1e-2)
        t_h = row("settled bed, hertz_mindlin plugin", n, make(settled_bed, n, [hm]), steps)
        print(f"hertz_mindlin plugin / spring_dashpot built-in: {t_h / t_builtin:.3f}")


if __name__ == "__main__":
    main()

"""DEM cost: microseconds per particle per step and nanoseconds per contact.

Setups follow REFERENCES.md ('What peers cost'): monodisperse spheres (d = 1 um glass, k_n = 1 N/m,
e = 0.9, mu = 0.3: spring-dashpot + tangential history + Coulomb friction), DEM step = contact
time / 37, periodic box; a settled bed under gravity (a jittered, slightly compressed cubic stack
of four layers on a floor wall let settle for 3000 steps, about 5 contacts per particle; at
N = 10 000 the settled 400-sphere bed tiled 5 x 5) and a dilute colliding gas (no gravity,
phi = 0.1, speeds ~ 1 m/s), each with and without van der Waals (A = 0.1 zJ, h0 = 0.4 nm, outer range
10 nm); N = 400 and 10 000. A settled bed given in shuffled particle order checks that the loop's
renumbering in cell order makes the input order irrelevant. Then the plugin path against the
same model built in, and the Hertz-Mindlin plugin.

Every case is warmed up, its state saved, and each timing restarts from that state, so that all
repeats (and both N) time the same physical interval: a dissipative gas cools as it runs, and an
unequal number of steps per N would compare a hot gas with a cold one. The cases run
round-robin in one process, so load from other programs spreads over all of them; the figures
are the minimum over the rounds of the wall time per step (the median in brackets). One thread,
and for the large cases two as well (the pairs in parallel, the same trajectories to the bit:
dem/pairs.py); the speed-up is printed from the same rounds.

    python benchmarks/dem.py [--quick] [--rounds N]

LAMMPS (gran/hooke/history, 1 core, this machine kind): 0.147 us/particle/step for the settled
bed at N = 10 000 (62 ns per contact); 0.044 for the dilute gas; 0.107 / 0.041 at N = 400.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numba
import numpy as np

from machine import bandwidth_line, floor_ns

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

R, RHO = 0.5e-6, 2500.0
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9, friction=0.3)
VDW = VanDerWaals.Params(hamaker=1e-22, cutoff=4e-10, outer_range=1e-8)
STEPS_PER_CONTACT = 37
LAMMPS = {("settled bed", 10_000): 0.147, ("settled bed", 400): 0.107,
          ("dilute gas", 10_000): 0.044, ("dilute gas", 400): 0.041}


def settled_bed(n: int, rng):
    side = max(2, round((n / 4) ** 0.5))  # four layers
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


_SETTLED: dict = {}


def settled(models, steps=3000):
    """The 400-sphere bed after ``steps`` sub-steps under gravity (kinetic energy down ~1e3)."""
    key = tuple(m.model_dump_json() for m in models)
    if key not in _SETTLED:
        pos, lengths, periodic, g = settled_bed(400, np.random.default_rng(0))
        s = ParticleState(pos, np.zeros((400, 3)), np.zeros((400, 3)), np.full(400, R),
                          np.full(400, RHO), np.zeros(400, np.int64))
        dem = DemSolver(s, models, lengths, periodic, gravity=g, steps_per_contact=STEPS_PER_CONTACT)
        dem.advance(dem.contact_time() / STEPS_PER_CONTACT * steps * (1 - 1e-9))
        _SETTLED[key] = (s.position.copy(), s.velocity.copy(), s.angular_velocity.copy(), lengths)
    return _SETTLED[key]


def make(setup, n, models, seed=0, shuffle=False):
    """A solver for the setup; the settled bed of N = 400 k^2 tiles the settled 400-sphere bed
    k x k times across the periodic axes (the same state per particle at every N)."""
    rng = np.random.default_rng(seed)
    pos, lengths, periodic, g = setup(n, rng)
    vel = rng.normal(0, 1.0, (n, 3)) if setup is dilute_gas else np.zeros((n, 3))
    omg = np.zeros((n, 3))
    if setup is settled_bed:
        k = round((n / 400) ** 0.5)
        assert 400 * k * k == n, "the settled bed takes N = 400 k^2"
        p0, v0, w0, l0 = settled(models)
        shift = np.array([(ix * l0[0], iy * l0[1], 0.0) for ix in range(k) for iy in range(k)])
        pos = (shift[:, None, :] + p0[None]).reshape(n, 3)
        vel, omg = np.tile(v0, (k * k, 1)), np.tile(w0, (k * k, 1))
        lengths = [k * l0[0], k * l0[1], l0[2]]
    if shuffle:  # particle order unrelated to position (as random placement leaves it)
        p = np.random.default_rng(seed + 1).permutation(n)
        pos, vel, omg = pos[p], vel[p], omg[p]
    s = ParticleState(pos, vel, omg, np.full(n, R), np.full(n, RHO), np.zeros(n, np.int64))
    return DemSolver(s, models, lengths, periodic, gravity=g, steps_per_contact=STEPS_PER_CONTACT)


def contacts(dem) -> float:
    """Contacts (overlapping pairs and sphere-wall contacts) in the current state."""
    from ibmflow.dem.packing import contact_counts

    pp, wall = contact_counts(dem)
    return float(pp + wall), float(pp)


class Case:
    """One setup, warmed up; ``time()`` restores the saved state and times ``steps`` sub-steps."""

    def __init__(self, label, n, dem, steps, threads=1):
        self.label, self.n, self.dem, self.steps = label, n, dem, steps
        self.threads = threads
        numba.set_num_threads(threads)
        self.dt = dem.contact_time() / STEPS_PER_CONTACT
        dem.advance(self.dt * 50 * (1 - 1e-9))  # compile, settle the jitter
        self.saved = {k: np.copy(v) for k, v in dem.state_dict().items()}
        self.c, self.pp = contacts(dem)
        self.times: list[float] = []
        self.rebuilds = 0

    def time(self) -> None:
        self.dem.load_state_dict(self.saved)
        numba.set_num_threads(self.threads)
        r0 = self.dem.rebuilds
        t = time.perf_counter()
        self.dem.advance(self.dt * self.steps * (1 - 1e-9))
        self.times.append((time.perf_counter() - t) / self.steps)
        assert self.dem.substeps == self.steps
        self.rebuilds = self.dem.rebuilds - r0

    @property
    def us(self) -> float:
        return min(self.times) / self.n * 1e6

    @property
    def us_median(self) -> float:
        return statistics.median(self.times) / self.n * 1e6

    def row(self) -> str:
        # per contact only where contacts carry the cost (not in the dilute gas)
        ns = min(self.times) / self.c * 1e9 if self.c > 0.5 * self.n else float("nan")
        # coordination number 2 contacts / N (LAMMPS's "contacts per particle"), cost per contact
        return (f"{self.label:<34s} {self.threads:>3d} {self.n:>6d} {2 * self.pp / self.n:>7.2f} "
                f"{self.us:>9.3f} "
                f"({self.us_median:.3f}) {ns:>9.1f} {100 * self.rebuilds / self.steps:>8.1f}")


def run_rounds(cases, rounds: int) -> None:
    for _ in range(rounds):
        for c in cases:
            c.time()


HEADER = (f"{'case':<34s} {'thr':>3s} {'N':>6s} {'coord.':>7s} {'us/part/step (median)':>21s} "
          f"{'ns/contact':>9s} {'rebuilds/100 steps':>8s}")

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
    ap.add_argument("--quick", action="store_true", help="fewer steps and rounds (a smoke run)")
    ap.add_argument("--rounds", type=int, default=None, help="timing rounds (default 9, quick 3)")
    args = ap.parse_args()
    rounds = args.rounds or (3 if args.quick else 9)
    steps = 60 if args.quick else 200
    print(f"ibmflow DEM benchmark: dt = t_c / 37, {steps} steps per timing from a saved state, "
          f"{rounds} rounds round-robin, wall time, 1 and 2 threads")
    line, bw = bandwidth_line([1])
    # bandwidth floor per particle and sub-step: the sweep reads position, velocity, angular
    # velocity, force, torque and 4 constants (19 doubles) and writes position, velocities,
    # predicted velocities and forces (21): 320 bytes
    floor_us = floor_ns(320, bw[1]) / 1e3
    print(f"{line}; floor {floor_us:.4f} us per particle and step")
    print(HEADER)
    cases = []
    for setup, label in ((settled_bed, "settled bed"), (dilute_gas, "dilute gas")):
        for models, mlabel in (([CONTACT], ""), ([CONTACT, VDW], " + vdW")):
            for n in (400, 10_000):
                cases.append(Case(label + mlabel, n, make(setup, n, models), steps))
    cases.append(Case("settled bed, shuffled input order", 10_000,
                      make(settled_bed, 10_000, [CONTACT], shuffle=True), steps))
    two = []
    if numba.config.NUMBA_NUM_THREADS >= 2:
        for setup, label, models in ((settled_bed, "settled bed", [CONTACT]),
                                     (settled_bed, "settled bed + vdW", [CONTACT, VDW]),
                                     (dilute_gas, "dilute gas", [CONTACT])):
            for n in (400, 10_000):
                two.append(Case(label, n, make(setup, n, models), steps, threads=2))
    run_rounds(cases + two, rounds)
    fig = {(c.label, c.n): c for c in cases}
    for c in cases + two:
        print(c.row())
    for c in two:
        r = fig[(c.label, c.n)].us / c.us
        print(f"{c.label}, {c.n}: 2 threads {c.us:.3f} us/particle/step, speed-up over 1 thread "
              f"{r:.2f} (aim >= 1.7 at 10 000)")
    for label in ("settled bed", "settled bed + vdW", "dilute gas", "dilute gas + vdW"):
        r = fig[(label, 10_000)].us / fig[(label, 400)].us
        print(f"scaling {label}: cost per particle at 10 000 / at 400 = {r:.2f} (aim <= 1.5)")
    for key, ref in LAMMPS.items():
        us = fig[key].us
        print(f"{key[0]}, {key[1]}: {us:.3f} us/particle/step against LAMMPS {ref:.3f} "
              f"(ratio {us / ref:.2f}), {us / floor_us:.1f} x the bandwidth floor")

    # plugin path: the built-in contact compiled from a module outside ibmflow, and Hertz-Mindlin
    tmp = Path(tempfile.mkdtemp())
    (tmp / "bench_sd_plugin.py").write_text(COPY)
    sys.path.insert(0, str(tmp))
    from bench_sd_plugin import SpringDashpotPlugin  # noqa: E402

    from ibmflow.registry import REGISTRIES
    reg = REGISTRIES["interactions"]
    reg.entries()  # built-ins registered
    reg._builtin.setdefault("sd_plugin", type(reg.entries()["spring_dashpot"])(
        "sd_plugin", SpringDashpotPlugin, "plugin (benchmark)"))
    reg.refresh()
    n = 10_000
    args_sd = CONTACT.model_dump(exclude={"kind"})
    plug = [Case("settled bed, built-in spring_dashpot", n, make(settled_bed, n, [CONTACT]), steps),
            Case("settled bed, same model as plugin", n,
                 make(settled_bed, n, [SpringDashpotPlugin.Params(**args_sd)]), steps)]
    if "hertz_mindlin" in reg:
        hm = reg.get("hertz_mindlin").Params(youngs_modulus=3e5, restitution=0.9, friction=0.3,
                                             impact_velocity=1e-2)
        plug.append(Case("settled bed, hertz_mindlin plugin", n, make(settled_bed, n, [hm]), steps))
    run_rounds(plug, rounds)
    print(HEADER)
    for c in plug:
        print(c.row())
    print(f"plugin path / built-in: {plug[1].us / plug[0].us:.3f} (aim <= 1.2)")
    if len(plug) > 2:
        print(f"hertz_mindlin plugin / spring_dashpot built-in: {plug[2].us / plug[0].us:.3f}")


if __name__ == "__main__":
    main()

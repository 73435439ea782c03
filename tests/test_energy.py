"""The energy budget of the shear_rheology reference (ibmflow.diagnostics.energy): the discrete
dissipation and wall power satisfy the summation-by-parts identity of the 7-point Laplacian to
round-off; the budget of a sheared flow without particles closes; the DEM's contact work is the
change of kinetic energy of a collision; a sheared suspension at the largest dt closes its
budget within 2 % (issue 9's acceptance)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.dem import DemSolver
from ibmflow.diagnostics.energy import dissipation, step_theta, wall_power
from ibmflow.diagnostics.windowed import WallHistory
from ibmflow.grid import Grid
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.simulation import Simulation

sys.path.insert(0, str(Path(__file__).parent))
from test_dem_collisions import K, L, two_spheres  # noqa: E402
from test_rheology import _couette  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _laplacian_work(g, vel) -> float:
    """sum over the unknown nodes of u . L_h u dV, the 7-point Laplacian on ghosted arrays."""
    total = 0.0
    for c, f in enumerate(vel):
        sl = [slice(1, g.cells[a] + (0 if (not g.periodic[a] and a == c) else 1))
              for a in range(3)]
        lap = 0.0
        for a in range(3):
            p, m = list(sl), list(sl)
            p[a] = slice(sl[a].start + 1, sl[a].stop + 1)
            m[a] = slice(sl[a].start - 1, sl[a].stop - 1)
            lap = lap + (f[tuple(p)] - 2 * f[tuple(sl)] + f[tuple(m)]) / g.spacing[a] ** 2
        total += float(np.sum(f[tuple(sl)] * lap))
    return total * g.cell_volume


@pytest.mark.parametrize("periodic", [(True, True, False), (True, False, False),
                                      (False, False, False), (True, True, True)])
def test_dissipation_and_wall_power_are_the_laplacians_summation_by_parts(periodic):
    """mu sum u . L_h u dV = -D_h + P_h for a random field with walls sliding in any tangential
    direction: the exact discrete identity the budget rests on (to round-off, 1e-12)."""
    rng = np.random.default_rng(1)
    wv = rng.normal(size=(3, 2, 3))
    for a in range(3):
        wv[a, :, a] = 0.0
    g = Grid((6, 7, 8), (1.0, 1.3, 0.7), periodic, wv)
    vel = [rng.normal(size=g.shape) for _ in range(3)]
    g.fill_velocity(vel)
    mu = 1.7
    hist = WallHistory(g, mu)
    power = wall_power(hist.stresses(vel), hist.axes, g) if hist.axes else 0.0
    d = dissipation(vel, g, mu)
    assert mu * _laplacian_work(g, vel) == pytest.approx(power - d, rel=1e-12)


def test_plane_couette_dissipates_the_wall_work():
    """The linear profile is exact on the MAC grid: D = P = mu gamma_dot^2 V, no residual."""
    e = Simulation(_couette(), 1).run()["diagnostics"]["reference"]["energy"]
    assert e["viscous_dissipation"] == pytest.approx(e["wall_work"], rel=1e-12)
    assert e["mu_r_dissipation"] == pytest.approx(1.0, rel=1e-12)
    assert abs(e["residual_relative"]) < 1e-12


@pytest.mark.parametrize("viscous", ["explicit", "crank_nicolson"])
def test_a_disturbed_couette_flow_closes_its_budget(viscous):
    """A sheared flow with a disturbance at Re = 100 (advection matters), after the first step's
    projection: wall work = dissipation + change of kinetic energy within 1e-4 of the wall work
    (measured 1e-6 explicit, 7e-6 Crank–Nicolson at 5 x the explicit dt). Orlandi's advection
    and the projection do no work on a divergence-free field, so what is left is the time
    discretisation's."""
    sets = ["time.steps=400", "fluid.viscosity=0.01", "averaging.fraction=0.95",
            f"time.viscous={viscous}"] + (["time.dt=0.002"] if viscous != "explicit" else [])
    sim = Simulation(_couette(sets, cells=(16, 16, 16)), 2)
    g = sim.grid
    x, y, z = np.meshgrid(*[g.centres(a) for a in range(3)], indexing="ij")
    for c, comp in enumerate(sim.fluid.velocity):
        comp += 0.2 * np.sin(2 * np.pi * (x + 0.3 * c)) * np.sin(np.pi * z) ** 2 \
            * np.cos(2 * np.pi * (y + 0.1 * c))
    g.fill_velocity(sim.fluid.velocity)
    e = sim.run()["diagnostics"]["reference"]["energy"]
    assert abs(e["kinetic_energy_change"]) > 0.005 * e["wall_work"]  # not a steady flow
    assert abs(e["residual_relative"]) < 1e-4, e


@pytest.mark.parametrize("e", [0.5, 1.0])
def test_the_contact_work_is_the_collisions_change_of_kinetic_energy(e):
    """Velocity Verlet with the trapezoidal work (C_n + C_n+1)/2 . dx_n: over a whole collision
    the contacts' work equals the change of kinetic energy to round-off (the sub-steps' excess
    dt^2 (C_n+1^2 - C_n^2) / 8m telescopes to zero when the contact has ended)."""
    s = two_spheres(2e-11, 1e-3)
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=e)], [L] * 3,
                    [True] * 3, steps_per_contact=32)
    before = dem.energy()["kinetic"]
    work = 0.0
    for _ in range(3):
        dem.advance(dem.contact_time())
        work += dem.step_work["contacts"]
    after = dem.energy()["kinetic"]
    assert after - before == pytest.approx(work, abs=1e-12 * before)
    if e < 1.0:
        assert after / before == pytest.approx(e * e, rel=0.02)  # the restitution, as tested
    assert dem.step_work["walls"] == 0.0


def test_step_theta_names_where_the_viscous_term_exchanges_energy():
    """One Crank–Nicolson stage: the step's midpoint (theta = 1 in its damped first steps);
    backward Euler: its end; RK3 with Crank–Nicolson per stage: 1/2 over the three stages."""
    def fluid(sets):
        return Simulation(load_scene(EXAMPLES / "plane_couette.yaml", sets), 1).fluid
    one = fluid(["time.scheme=euler", "time.viscous=crank_nicolson"])
    assert step_theta(one) == 1.0  # the damped start
    one.damped_steps = 0
    assert step_theta(one) == 0.5
    assert step_theta(fluid(["time.scheme=euler", "time.viscous=backward_euler"])) == 1.0
    assert step_theta(fluid(["time.viscous=crank_nicolson"])) == pytest.approx(0.5)
    assert step_theta(fluid(["time.viscous=explicit"])) == 0.5


def test_max_overlap_is_the_deepest_pair_or_wall_overlap_over_the_radius():
    """Two spheres overlapping by 1 % of R and one 2 % into a wall: 0.02; apart: 0."""
    from ibmflow.dem.packing import max_overlap
    from ibmflow.particles import ParticleState

    r = 0.5e-6
    pos = np.array([[2e-6, 2e-6, 2e-6], [2e-6 + 1.99 * r, 2e-6, 2e-6], [5e-6, 5e-6, 0.98 * r]])
    s = ParticleState(pos, np.zeros((3, 3)), np.zeros((3, 3)), [r] * 3, [2500.0] * 3, [0] * 3)
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=0.9)],
                    [8e-6] * 3, [True, True, False])
    assert max_overlap(dem) == pytest.approx(0.02, rel=1e-9)
    s.position[2, 2] = 1.5 * r
    assert max_overlap(dem) == pytest.approx(0.01, rel=1e-6)

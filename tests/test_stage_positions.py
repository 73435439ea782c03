"""Moving particles in each RK stage's forcing (``forcing.stage_positions``).

Reference: the forcing's impulse over a step is the sum of the stages' impulses alpha_k dt F_k;
with the particle placed at x_n + c_k dt u_n in stage k, the quadrature is second order in time
when sum_k alpha_k c_k = 1/2 (the stages' midpoints; at the step's start the lab frame's error is
first order in the particle's speed across the grid). The case: a sphere carried across a
periodic box at U and turning at Omega (Re = U d / nu = 10, 5 cells per diameter), whose
windowed lateral force (along U x Omega) is compared at dt and dt/2. Measured 2026-12-24 (the
windowed F_y at dt = 0.0752 / 0.0376 / 0.0188 / 0.0094): midpoint 0.11494 / 0.11556 / 0.11557 /
0.11575, start 0.10825 / 0.11256 / 0.11432 / 0.11526 (first order: 0.0043, 0.0018, 0.0009).
"""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.forcing.coupling import stage_times
from ibmflow.simulation import Simulation

BOX = """
name: swept_sphere
domain: {lengths: [4.0, 4.0, 4.0], cells: [20, 20, 20]}
fluid: {density: 1.0, viscosity: 0.1}
driving: {kind: bulk_velocity, axis: x, value: 0.0}
particles:
  groups:
    - kind: list
      items:
        - {position: [2.0, 2.0, 2.0], radius: 0.5, density: 2.0, velocity: [1.0, 0, 0],
           angular_velocity: [0, 0, 1.0], constraint: prescribed}
forcing: {kind: direct_forcing}
time: {end: 20.0, dt: 0.0752, viscous: explicit, advection: galilean}
averaging: {fraction: 0.5}
"""


def _lateral(path, positions: str, dt: float) -> float:
    scene = load_scene(path, [f"forcing.stage_positions={positions}", f"time.dt={dt}"])
    sim = Simulation(scene, 2)
    sim.run()
    return float(sim.history.statistics(sim.averaging)["particle0"]["hydro_force"]["mean"][1])


def test_midpoints_sum_to_a_second_order_quadrature(tmp_path):
    """The RK3 stages' midpoints c_k weighted by their alpha_k sum to 1/2 (second order); the
    stages' ends would give 0.707."""
    scene = load_scene(_write(BOX, tmp_path))
    sim = Simulation(scene, 1)
    c = np.array(stage_times(sim.model.coupling.scheme, sim.model.fluid))
    alpha = np.array([g + z for g, z in sim.model.fluid.stages])
    assert np.isclose(alpha.sum(), 1.0)
    assert abs(float(alpha @ c) - 0.5) < 1e-12, (c, alpha)
    assert np.all(np.diff(c) > 0) and 0.0 < c[0] and c[-1] < 1.0


@pytest.mark.parametrize("positions, bound", [("midpoint", 0.01), ("start", None)])
def test_the_lateral_force_of_a_swept_turning_sphere_converges_in_dt(tmp_path, positions, bound):
    """Midpoint: the windowed lateral force at dt and dt/2 within 1 % (measured 0.54 %). Start:
    more than 2 % apart (measured 3.9 %), the first-order error the midpoints remove."""
    path = _write(BOX, tmp_path)
    coarse, fine = _lateral(path, positions, 0.0752), _lateral(path, positions, 0.0376)
    assert fine > 0.1, fine  # along U x Omega
    change = abs(coarse / fine - 1)
    if bound is not None:
        assert change < bound, (coarse, fine)
    else:
        assert change > 0.02, (coarse, fine)


def test_positions_are_restored_after_the_step(tmp_path):
    """The stages move the particles and put them back: after one step the prescribed sphere is
    at x_0 + u dt, to round-off."""
    scene = load_scene(_write(BOX, tmp_path), ["time.end=0.0752"])
    sim = Simulation(scene, 1)
    x0 = sim.particles.position.copy()
    sim.run()
    assert np.allclose(sim.particles.position[0], x0[0] + np.array([0.0752, 0.0, 0.0]),
                       atol=1e-12)


@pytest.mark.parametrize("speed, staged", [(1.0, True), (1e-4, False)])
def test_unset_positions_take_the_midpoints_only_where_a_particle_crosses_cells(tmp_path, speed,
                                                                                staged):
    """Unset, the midpoints are taken in a step where a particle crosses more than
    MIDPOINT_CROSSING = 1e-3 cells (here 0.376 cells at U = 1; geometry in each of the 3 stages),
    and the step's start otherwise (4e-5 cells at U = 1e-4; one geometry per step, with
    geometry_tolerance 0: tests/test_geometry_reuse.py keeps it); set to midpoint, every step
    takes them."""
    text = BOX.replace("velocity: [1.0, 0, 0]", f"velocity: [{speed}, 0, 0]")
    for positions, want in ((None, staged), ("midpoint", True)):
        sets = ["time.end=0.3008", "forcing.geometry_tolerance=0"] + (
            [f"forcing.stage_positions={positions}"] if positions else [])
        sim = Simulation(load_scene(_write(text, tmp_path), sets), 1)
        cp = sim.model.coupling
        calls = []
        build = cp._geometry
        cp._geometry = lambda *a, **k: (calls.append(1), build(*a, **k))[1]
        sim.run()
        # 4 steps; staged, the first also builds its start's geometry (the inside integral's)
        assert len(calls) == (1 + 3 * 4 if want else 4), (positions, speed, len(calls))


def _write(text, folder):
    path = folder / "swept_sphere.yaml"
    path.write_text(text)
    return path

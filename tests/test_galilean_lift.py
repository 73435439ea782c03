"""Galilean invariance of the lift on a sphere held at its lateral position in the square duct
(issue 8's acceptance): the windowed lift is the same within 2 % when the flow is computed in a
frame moving along the flow at the undisturbed local velocity (walls sliding at -u, flow rate
and initial profile shifted alike, the sphere nearly still on the grid).

Set-up of docs/forcing.md ("The seed's lift measurement", Galilean invariance): the seed's case 1
(Re = 20 with u_max and D_h), direct forcing, 10 cells per diameter, periodic length 4 d,
z/h = 0.3, free along the flow and in rotation, window t = 3.5-7 us, ``time.advection:
galilean`` (the example's), the sphere at the middle of each RK stage in the forcing (the
default ``forcing.stage_positions``; at the step's start the lab frame was 4.4 % low at CFL 0.9).
Measured 2026-12-24: lab 0.1946 / moving 0.1974 at CFL 0.9, 0.1979 / 0.1977 at 0.45. About
2 x 100 s at CFL 0.9 and 2 x 190 s at CFL 0.45 on 2 cores.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ibmflow.config.loader import load_scene
from ibmflow.fluid.analytic import square_duct_line
from ibmflow.simulation import Simulation

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "duct_lift.yaml"


def _lift(frame: str, cfl: float) -> float:
    base = load_scene(EXAMPLE)
    d = 2 * base.particles.groups[0].items[0].radius
    side = base.domain.lengths[2]
    u_max = 2.09626 * base.driving.value  # White's series: u_max / u_bulk in the square duct
    zh = 0.3
    u, om = square_duct_line(zh, side, u_max)
    U = u if frame == "moving" else 0.0
    walls = {"kind": "wall", "low": {"velocity": [-U, 0, 0]}, "high": {"velocity": [-U, 0, 0]}}
    bulk = base.driving.value - U
    scene = load_scene(EXAMPLE, [
        f"domain.lengths=[{4 * d},{side},{side}]", "domain.cells=[40,80,80]",
        f"time.cfl={cfl}", f"domain.boundaries.y={walls}", f"domain.boundaries.z={walls}",
        f"driving.value={bulk}", f"initial.bulk_velocity={bulk}",
        f"particles.groups.0.items.0.position=[{2 * d},{side / 2},{side / 2 * (1 + zh)}]",
        f"particles.groups.0.items.0.velocity=[{u - U},0,0]",
        f"particles.groups.0.items.0.angular_velocity=[0,{om},0]"])
    assert scene.time.advection == "galilean"
    return Simulation(scene, 2).run()["diagnostics"]["reference"]["f_L_z"]


@pytest.mark.slow
@pytest.mark.parametrize("cfl", [0.9, 0.45])
def test_lift_in_a_frame_moving_with_the_sphere(cfl):
    lab, moving = _lift("lab", cfl), _lift("moving", cfl)
    assert lab > 0 and moving > 0  # toward the wall inside the equilibrium (seed fig. 5-5)
    assert lab == pytest.approx(moving, rel=0.02), (lab, moving)  # issue 8: within 2 %

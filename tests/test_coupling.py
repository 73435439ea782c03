"""The fluid–particle coupling: the force on moving, turning spheres, windowed force output, and
answers converged in dt, for every registered scheme. Long versions are marked ``slow``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.registry import REGISTRIES
from ibmflow.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCHEMES = sorted(REGISTRIES["forcing"].names())


def _box(kind: str, cells: int, nu: float, u, omega, steps: int, extra=(),
         still: bool = True) -> Simulation:
    """A sphere of diameter 0.5 moving at u and turning at omega (prescribed) in a periodic unit
    box, with no mean flow along x if ``still``."""
    data = {"name": "box", "domain": {"lengths": [1.0, 1.0, 1.0], "cells": [cells] * 3},
            "fluid": {"density": 1.0, "viscosity": nu},
            "driving": ({"kind": "bulk_velocity", "axis": "x", "value": 0.0} if still
                        else {"kind": "none"}),
            "particles": {"groups": [{"kind": "list", "items": [
                {"position": [0.43, 0.52, 0.47], "radius": 0.25, "density": 1.5,
                 "velocity": list(u), "angular_velocity": list(omega),
                 "constraint": "prescribed"}]}]},
            "forcing": {"kind": kind}, "time": {"steps": steps, "dt": "auto", "cfl": 0.5}}
    return Simulation(load_scene(data, list(extra)), 2)


@pytest.mark.parametrize("kind", SCHEMES)
def test_rigid_motion_has_no_inside_momentum_rate(kind):
    """With the fluid inside a translating, turning sphere in that rigid motion (and the fluid
    outside translating with it), the rate of the fluid momentum over the moving particle volume
    along omega x u_p, over steps 3 to 40 (the sphere crosses 6 cells), is below 1 % of
    rho_f V |omega| |u_p|. The rate over a region held fixed over each step is
    -rho_f V omega x u_p, 100 %, every step. Single steps scatter by up to ~10 % as cells enter
    and leave the sphere; the first two turn the initial field into the form the flow takes
    around a moving sphere."""
    u, om = np.array([1.0, 0.0, 0.0]), np.array([0.0, 4.0, 0.0])
    sim = _box(kind, 24, 0.05, u, om, 40, still=False)
    g, st = sim.grid, sim.particles
    from ibmflow.fluid.initial import component_mesh

    fields = []
    for c in range(3):  # the translation everywhere, the rotation inside the sphere only
        X, Y, Z = np.broadcast_arrays(*component_mesh(g, c))
        r = np.stack([X, Y, Z]) - st.position[0][:, None, None, None]
        rigid = u[c] + np.cross(om, r, axis=0)[c]
        fields.append(np.where(np.sum(r * r, axis=0) < 0.25**2, rigid, u[c]))
    sim.fluid.set_velocity(*fields)
    scale = sim.rho * st.volume[0] * 4.0 * 1.0
    change, t0 = np.zeros(3), 0.0
    for _ in range(40):
        sim.step()
        if sim.step_count == 2:
            t0 = sim.time
        elif sim.step_count > 2:
            change += sim.forcing.inside_change[0][0]
    rate = change / (sim.time - t0)
    assert abs(rate[2]) < 0.01 * scale, rate / scale
    assert np.all(np.abs(rate) < 0.01 * scale), rate / scale


@pytest.mark.parametrize("kind", SCHEMES)
def test_stokes_reversibility_no_lateral_force(kind):
    """Stokes flow is reversible: a sphere translating at U and turning at Omega perpendicular to
    it in a periodic cubic array feels no lateral force along Omega x U. At Re_p = U d / nu =
    0.005 the windowed lateral force stays below 1 % of the drag (the issue's tolerance)."""
    sim = _box(kind, 16, 1.0, (0.01, 0.0, 0.0), (0.0, 0.0, 0.04), 400,
               ["averaging={fraction: 0.5}"])
    sim.run()
    f = sim.history.statistics(sim.scene.averaging)["particle0"]["hydro_force"]["mean"]
    assert f[0] < 0  # drag against the motion
    assert abs(f[1]) < 0.01 * abs(f[0]), f
    assert abs(f[2]) < 0.01 * abs(f[0]), f


def test_windowed_mean_is_dt_weighted_and_the_end_step_is_no_sliver():
    """A run that meets time.end: its last two steps share the time left (no sliver of a step,
    whose impulse would carry the step before's lagged terms); the reported lift is the
    dt-weighted mean over the window (impulse over the window by its length), within 1 % of the
    mean without the last step."""
    scene = load_scene(EXAMPLES / "duct_lift.yaml", [
        "domain.cells=[40,40,40]", "time.end=2.0013e-6", "averaging={fraction: 0.5}"])
    sim = Simulation(scene, 2)
    summary = sim.run()
    rows = sim.history.rows
    assert rows[-1, 1] < 0.99 * rows[-3, 1]  # the end was met by shortened steps
    assert np.all(rows[1:, 1] >= 0.5 * rows[:-1, 1] * (1 - 1e-9))
    ref = summary["diagnostics"]["reference"]
    win = sim.history.window(scene.averaging)
    fz, dt = rows[win, 2 + 2], rows[win, 1]
    assert ref["lift_z"] == pytest.approx(np.sum(fz * dt) / np.sum(dt), rel=1e-12)
    assert ref["lift_z"] == pytest.approx(np.sum(fz[:-1] * dt[:-1]) / np.sum(dt[:-1]), rel=0.01)
    assert ref["lift_z_std"] > 0 and np.isfinite(ref["lift_z_drift"])
    assert ref["reynolds_max"] == pytest.approx(20.0, rel=1e-3)  # seed eq. 5, u_max of White's series


@pytest.mark.parametrize("kind", SCHEMES)
def test_sphere_on_the_duct_axis_feels_no_lift(kind):
    """Symmetry: on the duct axis the windowed lateral force vanishes, |f_L| < 0.01 on both wall
    axes (f_L = F_L D_h^2 / (rho u_max^2 d^4), seed eq. 3), at 5 cells per diameter."""
    scene = load_scene(EXAMPLES / "duct_lift.yaml", [
        f"forcing.kind={kind}", "domain.cells=[40,40,40]", "time.end=3e-6",
        "particles.groups.0.items.0.position=[5e-6,5e-6,5e-6]",
        "particles.groups.0.items.0.velocity=[2.0,0,0]",
        "particles.groups.0.items.0.angular_velocity=[0,0,0]"])
    sim = Simulation(scene, 2)
    ref = sim.run()["diagnostics"]["reference"]
    assert abs(ref["f_L_y"]) < 0.01 and abs(ref["f_L_z"]) < 0.01, ref


@pytest.mark.parametrize("kind", SCHEMES)
def test_seed_lift_signs_at_5_cells_per_diameter(kind):
    """Seed ch. 5 (Re = 20, d/D_h = 0.125): the lift points toward the wall at z/h = 0.3 and
    toward the centre at z/h = 0.8, every scheme (the short version of the lift profile, at half
    the seed's resolution). Before the moving-volume fix it pointed to the centre at both."""
    signs = []
    for zh, u, om in ((0.3, 1.852, -105566), (0.8, 0.7916, -335130)):
        scene = load_scene(EXAMPLES / "duct_lift.yaml", [
            f"forcing.kind={kind}", "domain.cells=[40,40,40]", "time.end=3.5e-6",
            f"particles.groups.0.items.0.position=[5e-6,5e-6,{5e-6 * (1 + zh)}]",
            f"particles.groups.0.items.0.velocity=[{u},0,0]",
            f"particles.groups.0.items.0.angular_velocity=[0,{om},0]"])
        ref = Simulation(scene, 2).run()["diagnostics"]["reference"]
        signs.append(np.sign(ref["f_L_z"]))
        assert abs(ref["f_L_z"]) > 2 * ref["f_L_z_std"] / np.sqrt(ref["window"]["steps"])
    assert signs == [1.0, -1.0]


@pytest.mark.slow
def test_seed_equilibrium_position():
    """Seed ch. 5, Re = 20, d = 1.25 um, 10 cells per diameter, periodic length 8 d, window
    t = 3.5-7 us: the lift points to the wall at z/h = 0.55 and to the centre at 0.65; z_eq/h,
    interpolated between them, is within 0.05 of the seed's 0.58 in every scheme, and the
    schemes agree within 0.03 (the issue's tolerances). The bracket holds every scheme's root
    (0.597-0.613 from z/h = 0.5, 0.6, 0.7, docs/forcing.md). About 20 minutes on 2 cores."""
    from ibmflow.fluid.analytic import square_duct_line

    zeq = {}
    for kind in SCHEMES:
        f = []
        for zh in (0.55, 0.65):
            u, om = square_duct_line(zh, 10e-6, 2.09626 * 0.957904)
            scene = load_scene(EXAMPLES / "duct_lift.yaml", [
                f"forcing.kind={kind}", f"particles.groups.0.items.0.position=[5e-6,5e-6,{5e-6 * (1 + zh)}]",
                f"particles.groups.0.items.0.velocity=[{u},0,0]",
                f"particles.groups.0.items.0.angular_velocity=[0,{om},0]"])
            f.append(Simulation(scene, 2).run()["diagnostics"]["reference"]["f_L_z"])
        assert f[0] > 0 > f[1], (kind, f)
        zeq[kind] = 0.55 + 0.1 * f[0] / (f[0] - f[1])
        assert abs(zeq[kind] - 0.58) < 0.05, zeq
    assert max(zeq.values()) - min(zeq.values()) < 0.03, zeq


def _settling(kind: str, cfl: float, cells=(24, 24, 72), end=5.0, start=3.5) -> float:
    scene = load_scene(EXAMPLES / "settling_sphere.yaml", [
        f"forcing.kind={kind}", f"time.cfl={cfl}", f"domain.cells={list(cells)}",
        f"time.end={end}", f"averaging={{start: {start}}}"])
    ref = Simulation(scene, 2).run()["diagnostics"]["reference"]
    assert abs(ref["settling_velocity_drift"]) < 0.02 * abs(ref["settling_velocity"])
    return abs(ref["settling_velocity"])


@pytest.mark.parametrize("kind", SCHEMES)
def test_settling_velocity_converged_in_dt(kind):
    """The windowed settling velocity of a heavy sphere (density ratio 1.5, Re about 12) at the
    default CFL (0.5) is within 1 % of the run at a quarter of its dt (the issue's tolerance),
    at 6 cells per diameter."""
    coarse, fine = _settling(kind, 0.5), _settling(kind, 0.125)
    assert abs(coarse / fine - 1) < 0.01, (coarse, fine)


@pytest.mark.slow
@pytest.mark.parametrize("kind", SCHEMES)
def test_settling_velocity_order_in_dt(kind):
    """At 8 cells per diameter (the example): error against the run at dt/4 below 1 % at the
    default CFL, and observed order >= 1 over dt, dt/2, dt/4 unless the differences are already
    at round-off of the windowed mean (1e-4). Measured at CFL 0.5 / 0.25 / 0.125, 32x32x96.
    Volume fraction (relaxed before the projection, stage midpoints): 1.229889 / 1.229828 /
    1.229805, differences below the floor (relaxed after it: 1.22562 / 1.22735 / 1.22846,
    order 0.64). Ghost cell: 1.21618 / 1.21558 / 1.21529, order
    1.07. Direct forcing, the sphere at each stage's middle: 1.20303 / 1.20226 / 1.20214, order
    2.65 (at the step's start: 1.20142 / 1.20168 / 1.20188, order 0.35)."""
    v = [_settling(kind, c, (32, 32, 96), 7.0, 5.0) for c in (0.5, 0.25, 0.125)]
    assert abs(v[0] / v[2] - 1) < 0.01, v
    d1, d2 = abs(v[0] - v[1]), abs(v[1] - v[2])
    assert d1 < 1e-4 * v[2] or np.log2(d1 / max(d2, 1e-300)) >= 1.0, v


def test_crank_nicolson_with_particles_is_limited():
    """Crank–Nicolson with a scheme that forces outside the implicit solve (volume fraction): a
    fixed dt beyond the explicit viscous limit is refused, naming time.dt and the limit; dt: auto
    is held to the limit, with a warning (tests/test_large_dt.py has the schemes that may)."""
    sets = ["time.viscous=crank_nicolson", "domain.cells=[40,40,40]", "time.end=1e-7",
            "forcing.kind=volume_fraction"]
    with pytest.raises(ConfigError) as exc:
        load_scene(EXAMPLES / "duct_lift.yaml", sets + ["time.dt=1e-7"])
    text = exc.value.format()
    assert "time.dt" in text and "explicit viscous limit" in text
    with pytest.warns(UserWarning, match="crank_nicolson with particles"):
        sim = Simulation(load_scene(EXAMPLES / "duct_lift.yaml", sets), 1)
    assert sim.choose_dt() <= sim.scene.time.cfl * sim.viscous_limit * (1 + 1e-12)


def test_prescribed_motion_moves_and_keeps_its_velocity():
    sim = _box("direct_forcing", 12, 1.0, (0.02, 0.0, 0.0), (0.0, 0.0, 0.1), 5)
    x0 = sim.particles.position[0].copy()
    sim.run()
    st = sim.particles
    assert np.all(st.velocity[0] == [0.02, 0.0, 0.0]) and np.all(st.angular_velocity[0] == [0, 0, 0.1])
    assert st.position[0, 0] - x0[0] == pytest.approx(0.02 * sim.time, rel=1e-12)


def test_prescribed_with_interactions_is_refused():
    with pytest.raises(ConfigError) as exc:
        load_scene(EXAMPLES / "duct_lift.yaml", [
            "particles.groups.0.items.0.constraint=prescribed",
            "interactions=[{kind: spring_dashpot, normal_stiffness: 1.0, restitution: 0.9}]"])
    assert "prescribed" in exc.value.format()


def _duct_frame(kind: str, frame_u: float, u_p: float, omega: float, zh: float, cells: int = 5):
    """The seed's duct (Re 20) at ``cells`` per diameter and periodic length 4 d, computed in a
    frame moving at frame_u along the flow (the four walls sliding at -frame_u, the bulk velocity
    and the initial profile shifted alike), the sphere prescribed at u_p and omega (lab frame)."""
    n, nx = 8 * cells, 4 * cells
    walls = {"kind": "wall", "low": {"velocity": [-frame_u, 0, 0]},
             "high": {"velocity": [-frame_u, 0, 0]}}
    bulk = 0.957904 - frame_u
    scene = load_scene(EXAMPLES / "duct_lift.yaml", [
        f"forcing.kind={kind}", f"domain.cells=[{nx},{n},{n}]", "domain.lengths=[5e-6,10e-6,10e-6]",
        f"domain.boundaries.y={walls}", f"domain.boundaries.z={walls}", "time.end=3.5e-6",
        f"driving.value={bulk}", f"initial.bulk_velocity={bulk}",
        f"particles.groups.0.items.0.position=[2.5e-6,5e-6,{5e-6 * (1 + zh)}]",
        f"particles.groups.0.items.0.velocity=[{u_p - frame_u},0,0]",
        f"particles.groups.0.items.0.angular_velocity=[0,{omega},0]",
        "particles.groups.0.items.0.constraint=prescribed"])
    return Simulation(scene, 2).run()["diagnostics"]["reference"]


@pytest.mark.parametrize("kind", SCHEMES)
def test_galilean_drag_in_a_frame_moving_with_the_flow(kind):
    """Galilean invariance of the coupled discretisation: a sphere on the duct axis held 5 %
    slower than the flow (u_max = 2.008 m/s) has the same windowed drag, within 1 %, when computed
    in the lab (walls at rest, sphere crossing the grid) and in a frame moving with the fluid
    (walls sliding, sphere slow on the grid), at 5 cells per diameter."""
    lab = _duct_frame(kind, 0.0, 1.908, 0.0, 0.0)
    moving = _duct_frame(kind, 2.008, 1.908, 0.0, 0.0)
    assert lab["drag"] == pytest.approx(moving["drag"], rel=0.01), (lab["drag"], moving["drag"])
    assert lab["drag"] > 0  # the slow sphere is pushed along the flow
    # the reference's flow figures are relative to the walls, so the frame does not show in them
    for key in ("u_max", "u_bulk", "reynolds_max", "reynolds_bulk"):
        assert moving[key] == pytest.approx(lab[key], rel=1e-12), key
    assert moving["velocity_along_flow"] == pytest.approx(lab["velocity_along_flow"], rel=1e-9)

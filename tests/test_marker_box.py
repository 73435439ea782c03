"""Direct forcing's marker solve in each particle's box (forcing/marker_solve.py) against the same
operators taken on the whole field (forcing/markers.py): the constraint met, the field change
the spread of the solution, the impulse its sum. Inside the domain, with the box wrapping a
periodic axis shorter than itself, and with kernel nodes beyond a wall."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.forcing.kernels import SUPPORT
from ibmflow.forcing.markers import interp_component, spread_component
from ibmflow.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def solved(case: str, kernel: str, iterations: int):
    """A sphere of 10 cells per diameter (h = 0.1) whose marker solve ran once on a random field
    (tolerance 1e-13, at most ``iterations``); "wrapped": 16 cells along y, fewer than its box;
    "wall": its markers 1.3 cells from the lower wall, the kernels reach past it."""
    cells = {"inside": [32, 32, 32], "wrapped": [32, 16, 32], "wall": [32, 32, 32]}[case]
    z = 0.6 if case == "wall" else 1.63
    scene = load_scene(EXAMPLES / "couette_sphere.yaml", [
        f"domain.cells={cells}", f"domain.lengths=[3.2,{cells[1] / 10},3.2]",
        *([] if case == "wall" else ["domain.boundaries.z=periodic"]),
        "initial={kind: rest}", "reference=null", f"forcing.kernel={kernel}",
        "forcing.tolerance=1e-13", f"forcing.max_iterations={iterations}",
        f"particles.groups.0.items.0.position=[1.57,{cells[1] / 20 + 0.031},{z}]",
        "particles.groups.0.items.0.radius=0.5",
        "particles.groups.0.items.0.velocity=[0.3,-0.2,0.1]",
        "particles.groups.0.items.0.angular_velocity=[0.5,0.2,-0.4]"])
    sim = Simulation(scene, 2)
    cp, sc = sim.forcing, sim.forcing.scheme
    cp.begin_step()
    rng = np.random.default_rng(3)
    fields = [f.copy() for f in sim.fluid.velocity]
    for f in fields:
        f[...] = rng.normal(size=f.shape)
    before = [f.copy() for f in fields]
    sc.begin_stage(0, 1e-3)
    force, torque = sc.apply(fields, cp.state, 1e-3, cp._groups)
    st = cp.state
    r = sc.mk_r[:, None] * sc.mk_dir
    target = st.velocity[0] + np.cross(st.angular_velocity[0], r)
    return sim, sc, before, fields, force, torque, target, r


def inside(sc, c):
    """Markers of component c with a node in the domain (the others get no force)."""
    return np.all(np.any((sc.IDX[:, c] >= 0) & (sc.W[:, c] != 0.0), axis=2), axis=1)


def global_ops(sc, c, nx, shape, scale):
    """The marker system's operator (dV/h^3) W W^T on the whole field (markers.py)."""
    ok = inside(sc, c)

    def apply(x):
        buf = np.zeros(shape)
        spread_component(buf, c, sc.IDX, sc.W, nx, scale * x)
        out = np.empty(x.size)
        interp_component(buf, c, sc.IDX, sc.W, nx, ok, out)
        return out

    return apply, ok


@pytest.mark.parametrize("case", ["inside", "wrapped", "wall"])
def test_box_solve_meets_the_constraint_on_the_field(case):
    sim, sc, before, fields, force, torque, target, r = solved(case, "roma3", 500)
    nx = SUPPORT["roma3"]
    x = sc._X[0]
    scale = sc.mk_dv / sim.grid.cell_volume
    beyond = 0
    for c in range(3):
        ok = inside(sc, c)
        beyond += int(np.sum(np.any(sc.IDX[:, c] < 0, axis=(1, 2))))
        got = np.empty(sc.mk_r.size)
        interp_component(fields[c], c, sc.IDX, sc.W, nx, ok, got)
        got += sc.AFF[:, c]  # the walls' part of the interpolation (reflected kernels)
        # the constraint of the marker system (Uhlmann 2005 eq. 13: u(X_l) = U_d), met to
        # 1e-9 of the target (solve tolerance 1e-13, reached in about one iteration per marker)
        err = np.abs(got - target[:, c])[ok]
        assert err.max() < 1e-9 * np.abs(target[:, c]).max(), (c, err.max())
        # the field changed by the spread of the solution only, node by node
        spread = np.zeros_like(fields[c])
        spread_component(spread, c, sc.IDX, sc.W, nx, scale * x[:, c])
        np.testing.assert_allclose(fields[c] - before[c], spread, rtol=0,
                                   atol=1e-12 * np.abs(spread).max())
    # the impulse is the markers' sum (rho_f sum x dV / dt)
    J = x * sc.mk_dv[:, None]
    np.testing.assert_allclose(force[0], sim.rho * J.sum(0) / 1e-3, rtol=1e-12)
    np.testing.assert_allclose(torque[0], sim.rho * np.cross(r, J).sum(0) / 1e-3, rtol=1e-12,
                               atol=1e-12 * np.abs(force).max())
    assert (beyond > 0) == (case == "wall")
    if case == "wrapped":
        assert sc.dims[1] == 16 and sc.B > 16


@pytest.mark.parametrize("kernel", ["roma3", "peskin4"])
@pytest.mark.parametrize("case", ["inside", "wrapped", "wall"])
def test_box_iterations_are_those_of_cg_on_the_field(case, kernel):
    """Twenty Jacobi-preconditioned CG iterations from zero, taken on the whole field in numpy,
    give the box's solution to 1e-9 (peskin4's system is too ill-conditioned to converge)."""
    sim, sc, before, fields, force, torque, target, r = solved(case, kernel, 20)
    nx = SUPPORT[kernel]
    scale = sc.mk_dv / sim.grid.cell_volume
    for c in range(3):
        apply, ok = global_ops(sc, c, nx, fields[c].shape, scale)
        b = np.empty(sc.mk_r.size)
        interp_component(before[c], c, sc.IDX, sc.W, nx, ok, b)
        b = np.where(ok, target[:, c] - b - sc.AFF[:, c], 0.0)
        if case == "wall" and kernel == "peskin4" and c == 0:  # the reflection meets u_w
            assert np.any(sc.AFF[:, c] != 0.0)
        diag = np.array([apply(np.eye(1, sc.mk_r.size, k)[0])[k] for k in range(sc.mk_r.size)])
        m = np.where(ok & (diag > 0), 1.0 / np.where(diag > 0, diag, 1.0), 0.0)
        x = np.zeros_like(b)
        res = b.copy()
        z = m * res
        d = z.copy()
        rz = res @ z
        for _ in range(20):
            q = apply(d)
            alpha = rz / (d @ q)
            x += alpha * d
            res -= alpha * q
            z = m * res
            rz, rz_old = res @ z, rz
            d = z + rz / rz_old * d
        np.testing.assert_allclose(sc._X[0][:, c], x, rtol=0, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("kernel", ["roma3", "peskin4"])
@pytest.mark.parametrize("case", ["inside", "wrapped", "wall"])
def test_spreading_in_boxes_is_the_spreading_on_the_field(case, kernel):
    """The implicit solve's spreading, particle by particle in its box (spread_boxes), against
    the marker by marker spreading on the field, to round-off."""
    from ibmflow.forcing.marker_solve import spread_boxes

    sim, sc, before, *_ = solved(case, kernel, 1)
    nx = SUPPORT[kernel]
    vals = np.random.default_rng(5).normal(size=sc.mk_r.size)
    for c in range(3):
        want = np.zeros_like(before[c])
        spread_component(want, c, sc.IDX, sc.W, nx, vals)
        got = np.zeros_like(before[c])
        spread_boxes(got, c, np.array([0]), sc.mk_start, sc.LOC, sc.W, sc.GMAP, sc.dims, nx,
                     vals, 2)
        assert np.abs(want).max() > 0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-14 * np.abs(want).max())

"""Laminar square duct against White's series (Viscous Fluid Flow, eqs. 3-48, 3-49, table 3-2)."""

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.fluid.analytic import rectangular_duct, rectangular_duct_figures
from ibmflow.simulation import Simulation


def test_series_matches_white_table():
    fig = rectangular_duct_figures(1.0, 1.0)
    # White, table 3-2, square duct: u_max/u_bulk = 2.09626 and f Re = 56.908 (5 digits given)
    assert fig["umax_over_ubulk"] == pytest.approx(2.09626, abs=1e-5)
    assert fig["f_re"] == pytest.approx(56.908, abs=1e-3)
    # the series satisfies the no-slip wall exactly
    assert abs(rectangular_duct(0.5, 0.5, 0.5, 0.2)) < 1e-12


def duct(example, n, *extra):
    scene = load_scene(example("square_duct.yaml"), [
        f"domain.cells=[2,{n},{n}]", f"domain.lengths.0={2 * 10e-6 / n}",
        "output.progress.every=0", *extra])
    sim = Simulation(scene)
    summary = sim.run()
    assert summary["stop_reason"] == "steady"
    return summary["diagnostics"]["reference"]


def test_square_duct_against_series(example):
    coarse, fine = duct(example, 16), duct(example, 32)
    # within 0.5 % at 32 cells per side (issue 2 acceptance), against the series
    assert fine["umax_over_ubulk_error"] < 5e-3
    assert fine["f_re_error"] < 5e-3
    # error shrinks with resolution (second order: by about 4x)
    assert fine["umax_over_ubulk_error"] < coarse["umax_over_ubulk_error"] / 3
    assert fine["f_re_error"] < coarse["f_re_error"] / 3


def test_pressure_gradient_driving_matches_bulk_driving(example):
    """Driving by the pressure gradient that the flow-rate run found gives the same bulk velocity."""
    n = 16
    bulk = load_scene(example("square_duct.yaml"), [
        f"domain.cells=[2,{n},{n}]", f"domain.lengths.0={2 * 10e-6 / n}", "output.progress.every=0"])
    s1 = Simulation(bulk)
    s1.run()
    grad = s1.mean_pressure_gradient
    pg = load_scene(example("square_duct.yaml"), [
        f"domain.cells=[2,{n},{n}]", f"domain.lengths.0={2 * 10e-6 / n}", "output.progress.every=0",
        f"driving={{kind: pressure_gradient, axis: x, value: {grad!r}}}"])
    s2 = Simulation(pg)
    s2.run()
    u_bulk = float(np.mean(s2.grid.interior(s2.fluid.u)))
    # same discrete steady state, so the bulk velocity agrees to the steady tolerance (1e-9 rate)
    assert u_bulk == pytest.approx(0.05, rel=1e-7)


def _sliding(example, u_wall, extra=()):
    """The square duct example with its four walls sliding at u_wall along x (a moving frame)."""
    sets = [f"domain.boundaries.{ax}.{side}.velocity=[{u_wall},0,0]"
            for ax in "yz" for side in ("low", "high")]
    return load_scene(example("square_duct.yaml"), sets + list(extra))


def test_duct_initial_field_in_a_moving_frame(example):
    """With the walls sliding alike at U the laminar profile is U plus the duct profile of the
    bulk velocity relative to the walls (Galilean invariance of White eq. 3-48): the flow rate is
    the scene's, the field at the walls is U, and it equals the resting-wall field shifted by the
    same bulk difference (the discrete flow rate of both is that of the sampled series)."""
    ub = load_scene(example("square_duct.yaml")).driving.value
    base = load_scene(example("square_duct.yaml"), ["initial.kind=duct", f"initial.bulk_velocity={ub}"])
    rest = Simulation(base, 1)
    moving = Simulation(_sliding(example, -0.7 * ub, [f"driving.value={0.3 * ub}",
                                                      "initial.kind=duct",
                                                      f"initial.bulk_velocity={0.3 * ub}"]), 1)
    u0, u1 = rest.grid.interior(rest.fluid.u), moving.grid.interior(moving.fluid.u)
    np.testing.assert_allclose(u1, u0 - 0.7 * ub, rtol=0, atol=1e-12 * ub)


def test_duct_initial_field_refuses_unlike_walls(example):
    from ibmflow.config.loader import ConfigError

    with pytest.raises(ConfigError, match=r"domain\.boundaries\.z\.high\.velocity"):
        load_scene(example("square_duct.yaml"), ["domain.boundaries.z.high.velocity=[0.1,0,0]",
                                                  "initial.kind=duct", "initial.bulk_velocity=0.05"])

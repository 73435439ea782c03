"""Exact answers a scene declares under ``reference.kind``; each reports its figures and an ``error``.

``evaluate`` returns a dict of figures; its ``error`` entry is the one ``ibmflow compare`` plots.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from ibmflow.config.base import Model
from ibmflow.fluid import analytic
from ibmflow.fluid.initial import ABCFlow, TaylorGreen



def _field_error(sim, exact) -> dict[str, float]:
    """Relative L2 and max errors of the velocity against ``exact`` (ghosted arrays per component)."""
    g = sim.grid
    num2 = den2 = 0.0
    linf = scale = 0.0
    for comp, ex in zip(sim.fluid.velocity, exact):
        d = g.interior(comp) - g.interior(ex)
        num2 += float(np.sum(d * d))
        den2 += float(np.sum(g.interior(ex) ** 2))
        linf = max(linf, float(np.max(np.abs(d))))
        scale = max(scale, float(np.max(np.abs(g.interior(ex)))))
    return {"error": (num2 / den2) ** 0.5, "error_l2": (num2 / den2) ** 0.5,
            "error_linf": linf / scale}


def _needs_fluid(scene) -> list[tuple[str, str]]:
    return [] if scene.fluid is not None else [("fluid", "this reference needs a fluid section")]


def nonzero(value, field: str, kind: str) -> list[tuple[str, str]]:
    """An error when the scale a reference's relative error divides by is zero."""
    if value != 0:
        return []
    return [(field, f"{kind} reports its error relative to {field}, which is 0 here (no flow to "
                    f"compare); give a non-zero value or drop the reference")]


def nonzero_driving(scene, kind: str) -> list[tuple[str, str]]:
    if scene.driving.kind == "none":
        return []
    return nonzero(scene.driving.value, "driving.value", kind)


class TaylorGreenReference:
    """Exact decay of the 2-D Taylor–Green vortex, exp(-2 nu k^2 t) (Taylor & Green 1937)."""

    class Params(Model):
        kind: Literal["taylor_green"] = "taylor_green"

    @staticmethod
    def check(params, scene):
        if scene.initial.kind != "taylor_green":
            return [("reference.kind", "taylor_green needs initial.kind: taylor_green")]
        return _needs_fluid(scene) + nonzero(scene.initial.amplitude, "initial.amplitude",
                                             "taylor_green")

    @staticmethod
    def evaluate(params, sim) -> dict[str, float]:
        exact = TaylorGreen.velocity(sim.scene.initial, sim.grid, sim.nu, sim.time)
        return _field_error(sim, exact)


class ABCReference:
    """Exact decay of the ABC (Beltrami) flow, exp(-nu k^2 t)."""

    class Params(Model):
        kind: Literal["abc"] = "abc"

    @staticmethod
    def check(params, scene):
        if scene.initial.kind != "abc":
            return [("reference.kind", "abc needs initial.kind: abc")]
        i = scene.initial
        return _needs_fluid(scene) + nonzero(abs(i.A) + abs(i.B) + abs(i.C), "initial.A", "abc")

    @staticmethod
    def evaluate(params, sim) -> dict[str, float]:
        exact = ABCFlow.velocity(sim.scene.initial, sim.grid, sim.nu, sim.time)
        return _field_error(sim, exact)


def _duct_axes(scene):
    per = scene.domain.periodic
    walls = [a for a in range(3) if not per[a]]
    flow = [a for a in range(3) if per[a]]
    return flow, walls


class SquareDuctReference:
    """Fully developed laminar flow in a rectangular duct: u_max/u_bulk and f Re against White's
    series solution (Viscous Fluid Flow, eqs. 3-48, 3-49), computed in ``fluid.analytic``."""

    class Params(Model):
        kind: Literal["square_duct"] = "square_duct"

    @staticmethod
    def check(params, scene):
        flow, walls = _duct_axes(scene)
        errs = _needs_fluid(scene)
        if len(walls) != 2:
            errs.append(("domain.boundaries", "square_duct needs walls on exactly two axes"))
        elif scene.driving.kind == "none" or scene.driving.axis != "xyz"[flow[0]]:
            errs.append(("driving", "square_duct needs driving along the periodic axis"))
        return errs + nonzero_driving(scene, "square_duct")

    @staticmethod
    def evaluate(params, sim) -> dict[str, float]:
        scene = sim.scene
        (fa,), (wa, wb) = _duct_axes(scene)
        g = sim.grid
        u = g.interior(sim.fluid.velocity[fa])
        # average along the flow, leaving the (wa, wb) cross-section
        cross = u.mean(axis=fa)
        na, nb = g.cells[wa], g.cells[wb]
        # fourth-order interpolation to the duct centre (-1, 9, 9, -1)/16 per axis
        wts = np.array([-1.0, 9.0, 9.0, -1.0]) / 16.0
        if na % 2 == 0 and nb % 2 == 0 and min(na, nb) >= 4:
            ma, mb = na // 2, nb // 2
            u_centre = float(wts @ cross[ma - 2:ma + 2, mb - 2:mb + 2] @ wts)
        else:
            u_centre = float(cross[na // 2, nb // 2])
        u_bulk = float(np.mean(u))
        La, Lb = g.lengths[wa], g.lengths[wb]
        d_h = 2 * La * Lb / (La + Lb)
        gradient = sim.mean_pressure_gradient  # dynamic, Pa/m
        mu = scene.fluid.viscosity
        f_re = 2.0 * gradient * d_h**2 / (mu * u_bulk)
        exact = analytic.rectangular_duct_figures(La, Lb)
        e_ratio = abs(u_centre / u_bulk / exact["umax_over_ubulk"] - 1)
        e_fre = abs(f_re / exact["f_re"] - 1)
        return {"umax_over_ubulk": u_centre / u_bulk, "umax_over_ubulk_exact": exact["umax_over_ubulk"],
                "umax_over_ubulk_error": e_ratio, "f_re": f_re, "f_re_exact": exact["f_re"],
                "f_re_error": e_fre, "error": max(e_ratio, e_fre), "u_bulk": u_bulk,
                "reynolds": scene.fluid.density * u_bulk * d_h / mu}


def _plane_axes(scene):
    walls = [a for a in range(3) if not scene.domain.periodic[a]]
    return walls


def _profile_error(sim, comp: int, wall_axis: int, exact_fn) -> dict[str, float]:
    g = sim.grid
    u = g.interior(sim.fluid.velocity[comp])
    z = g.centres(wall_axis)[1:-1]
    sh = [1, 1, 1]
    sh[wall_axis] = z.size
    ex = exact_fn(z).reshape(sh)
    err = float(np.max(np.abs(u - ex)) / np.max(np.abs(ex)))
    return {"error": err, "error_linf": err}


class PlaneCouetteReference:
    """Steady plane Couette flow: the linear profile between the moving walls."""

    class Params(Model):
        kind: Literal["plane_couette"] = "plane_couette"

    @staticmethod
    def check(params, scene):
        errs = _needs_fluid(scene)
        if len(_plane_axes(scene)) != 1:
            errs.append(("domain.boundaries", "plane_couette needs walls on exactly one axis"))
        return errs

    @staticmethod
    def evaluate(params, sim) -> dict[str, float]:
        (wa,) = _plane_axes(sim.scene)
        g = sim.grid
        vel = g.wall_velocity[wa]
        comp = int(np.argmax(np.abs(vel[1] - vel[0])))
        h = g.lengths[wa]
        out = _profile_error(sim, comp, wa,
                             lambda z: analytic.plane_couette(z, h, vel[0, comp], vel[1, comp]))
        out["shear_rate"] = float((vel[1, comp] - vel[0, comp]) / h)
        return out


class PlanePoiseuilleReference:
    """Steady plane Poiseuille flow, u = G z (h - z) / (2 mu), G = -dp/dx."""

    class Params(Model):
        kind: Literal["plane_poiseuille"] = "plane_poiseuille"

    @staticmethod
    def check(params, scene):
        errs = _needs_fluid(scene)
        if len(_plane_axes(scene)) != 1:
            errs.append(("domain.boundaries", "plane_poiseuille needs walls on exactly one axis"))
        if scene.driving.kind == "none":
            errs.append(("driving", "plane_poiseuille needs a pressure gradient or bulk velocity"))
        return errs + nonzero_driving(scene, "plane_poiseuille")

    @staticmethod
    def evaluate(params, sim) -> dict[str, float]:
        (wa,) = _plane_axes(sim.scene)
        comp = "xyz".index(sim.scene.driving.axis)
        h = sim.grid.lengths[wa]
        G = sim.mean_pressure_gradient
        mu = sim.scene.fluid.viscosity
        return _profile_error(sim, comp, wa, lambda z: analytic.plane_poiseuille(z, h, -G, mu))

"""Initial velocity fields, registered under ``initial.kind``."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ibmflow.config.base import Model, Velocity
from ibmflow.fluid import analytic

PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def component_mesh(grid, comp: int):
    """Broadcastable ghosted coordinates (X, Y, Z) of velocity component ``comp``."""
    x, y, z = grid.component_coords(comp)
    return x[:, None, None], y[None, :, None], z[None, None, :]


class Rest:
    class Params(Model):
        kind: Literal["rest"] = "rest"

    @staticmethod
    def check(params, scene) -> list[tuple[str, str]]:
        return []

    @staticmethod
    def velocity(params, grid, nu: float, t: float):
        return tuple(np.zeros(grid.shape) for _ in range(3))


class TaylorGreen:
    """The 2-D Taylor–Green vortex in one coordinate plane, wavenumber 2 pi / L of that plane."""

    class Params(Model):
        kind: Literal["taylor_green"] = "taylor_green"
        amplitude: Velocity = 1.0
        plane: Literal["xy", "xz", "yz"] = "xy"

    @staticmethod
    def check(params, scene) -> list[tuple[str, str]]:
        a, b = PLANES[params.plane]
        errors = []
        if not (scene.domain.periodic[a] and scene.domain.periodic[b]):
            errors.append(("initial.plane", f"the {params.plane} plane must be periodic on both axes"))
        La, Lb = scene.domain.lengths[a], scene.domain.lengths[b]
        if abs(La - Lb) > 1e-12 * La:
            errors.append(("domain.lengths", f"the {params.plane} plane must be square for a "
                                             f"Taylor–Green vortex ({La:g} != {Lb:g})"))
        return errors

    @staticmethod
    def velocity(params, grid, nu: float, t: float):
        a, b = PLANES[params.plane]
        k = 2 * np.pi / grid.lengths[a]
        out = [np.zeros(grid.shape) for _ in range(3)]
        for comp in (a, b):
            X = component_mesh(grid, comp)
            ua, ub = analytic.taylor_green_2d(X[a], X[b], t, nu, params.amplitude, k)
            out[comp][...] = ua if comp == a else ub
        return tuple(out)


class ABCFlow:
    """Arnold–Beltrami–Childress flow in a cubic periodic box (an exact 3-D solution)."""

    class Params(Model):
        kind: Literal["abc"] = "abc"
        A: Velocity = 1.0
        B: Velocity = Field(1.0)
        C: Velocity = 1.0

    @staticmethod
    def check(params, scene) -> list[tuple[str, str]]:
        L = scene.domain.lengths
        errors = []
        if not all(scene.domain.periodic):
            errors.append(("domain.boundaries", "the ABC flow needs a triply periodic box"))
        if max(L) - min(L) > 1e-12 * max(L):
            errors.append(("domain.lengths", "the ABC flow needs a cubic box"))
        return errors

    @staticmethod
    def velocity(params, grid, nu: float, t: float):
        k = 2 * np.pi / grid.lengths[0]
        out = []
        for comp in range(3):
            X = component_mesh(grid, comp)
            u = analytic.abc_flow(*X, t, nu, params.A, params.B, params.C, k)[comp]
            out.append(np.broadcast_to(u, grid.shape).copy())
        return tuple(out)


class LinearShear:
    """The steady plane Couette profile between the walls of the one wall-bounded axis."""

    class Params(Model):
        kind: Literal["couette"] = "couette"

    @staticmethod
    def check(params, scene) -> list[tuple[str, str]]:
        walls = [a for a, p in enumerate(scene.domain.periodic) if not p]
        if len(walls) != 1:
            return [("initial.kind", f"couette needs walls on exactly one axis "
                                     f"(this scene has {len(walls)})")]
        return []

    @staticmethod
    def velocity(params, grid, nu: float, t: float):
        (wa,) = [a for a in range(3) if not grid.periodic[a]]
        lo, hi = grid.wall_velocity[wa, 0], grid.wall_velocity[wa, 1]
        out = [np.zeros(grid.shape) for _ in range(3)]
        for comp in range(3):
            if comp == wa:
                continue
            s = component_mesh(grid, comp)[wa] / grid.lengths[wa]
            out[comp][...] = lo[comp] + (hi[comp] - lo[comp]) * s
        return tuple(out)


class LaminarDuct:
    """Fully developed laminar flow in a rectangular duct (White eq. 3-48) at a given bulk velocity,
    along the one periodic axis. The four walls may slide alike along the flow (a frame moving
    with a particle): the profile is then the walls' velocity plus the duct profile of the bulk
    velocity relative to them."""

    class Params(Model):
        kind: Literal["duct"] = "duct"
        bulk_velocity: Velocity = Field(..., description="mean velocity along the periodic axis "
                                        "(in the grid's frame)")

    @staticmethod
    def check(params, scene) -> list[tuple[str, str]]:
        per = scene.domain.periodic
        if sum(per) != 1:
            return [("initial.kind", "duct needs walls on exactly two axes and one periodic axis")]
        fa = per.index(True)
        names = "xyz"
        walls = [(names[a], side, getattr(getattr(scene.domain.boundaries, names[a]), side).velocity)
                 for a in range(3) if not per[a] for side in ("low", "high")]
        ref = walls[0][2]
        for ax, side, vel in walls:
            if any(vel[c] != (ref[fa] if c == fa else 0.0) for c in range(3)):
                return [(f"domain.boundaries.{ax}.{side}.velocity",
                         f"duct needs the four walls at rest or sliding alike along the flow axis "
                         f"{names[fa]} (got {list(vel)} here, {list(ref)} on "
                         f"{walls[0][0]}.{walls[0][1]})")]
        return []

    @staticmethod
    def velocity(params, grid, nu: float, t: float):
        (fa,) = [a for a in range(3) if grid.periodic[a]]
        wa, wb = [a for a in range(3) if a != fa]
        ha, hb = grid.lengths[wa] / 2, grid.lengths[wb] / 2
        u_wall = float(grid.wall_velocity[wa, 0, fa])
        X = component_mesh(grid, fa)
        u = analytic.rectangular_duct(ha, hb, X[wa] - ha, X[wb] - hb)
        q = analytic.rectangular_duct_flow_rate(ha, hb)
        out = [np.zeros(grid.shape) for _ in range(3)]
        out[fa][...] = u_wall + u * (params.bulk_velocity - u_wall) / (q / (4 * ha * hb))
        return tuple(out)

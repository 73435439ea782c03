"""Hertz-Mindlin contact (no-slip Mindlin tangential stiffness) as an ibmflow plugin.

With E* = E / (2 (1 - nu^2)), G* = G / (2 (2 - nu)), G = E / (2 (1 + nu)), overlap delta and
R = R_eff: S_n = 2 E* sqrt(R delta), S_t = 8 G* sqrt(R delta); F_n = 4/3 E* sqrt(R) delta^(3/2)
- 2 sqrt(5/6) beta sqrt(S_n m*) v_n with beta = -ln e / sqrt(ln^2 e + pi^2); tangential
increment F_t = -S_t delta_t - 2 sqrt(5/6) beta sqrt(S_t m*) v_t limited to mu |F_n| (Tsuji et al.
1992; Di Renzo & Di Maio 2004; the LIGGGHTS 'hertz' model). Spheres and walls share one material.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field

from ibmflow.config.base import Model, Velocity
from ibmflow.interactions.base import Interaction

__all__ = ["HertzMindlin"]


@njit(cache=True)
def hertz_mindlin_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    estar, gstar, beta, mu = p[0], p[1], p[2], p[3]
    if h >= 0.0:
        hist[k, c] = 0.0
        hist[k, c + 1] = 0.0
        hist[k, c + 2] = 0.0
        return 0.0, 0.0, 0.0
    d = -h
    a = math.sqrt(reff * d)
    sn = 2.0 * estar * a
    st = 8.0 * gstar * a
    vn = vx * nx + vy * ny + vz * nz
    fn = 4.0 / 3.0 * estar * a * d - 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(sn * meff) * vn
    vtx, vty, vtz = vx - vn * nx, vy - vn * ny, vz - vn * nz
    # project the stored displacement onto the current tangent plane
    sx, sy, sz = hist[k, c], hist[k, c + 1], hist[k, c + 2]
    s_n = sx * nx + sy * ny + sz * nz
    sx, sy, sz = sx - s_n * nx + vtx * dt, sy - s_n * ny + vty * dt, sz - s_n * nz + vtz * dt
    gt = 2.0 * math.sqrt(5.0 / 6.0) * beta * math.sqrt(st * meff)
    ftx, fty, ftz = -st * sx - gt * vtx, -st * sy - gt * vty, -st * sz - gt * vtz
    ft = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
    fmax = mu * abs(fn)
    if ft > fmax:  # Coulomb: scale the force and keep the spring consistent with it
        scale = fmax / ft
        ftx, fty, ftz = ftx * scale, fty * scale, ftz * scale
        if st > 0.0:
            sx, sy, sz = -(ftx + gt * vtx) / st, -(fty + gt * vty) / st, -(ftz + gt * vtz) / st
    hist[k, c], hist[k, c + 1], hist[k, c + 2] = sx, sy, sz
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz


class HertzMindlin(Interaction):
    """Hertz normal and Mindlin tangential contact with Coulomb friction."""

    class Params(Model):
        kind: Literal["hertz_mindlin"] = "hertz_mindlin"
        youngs_modulus: Annotated[float, Field(gt=0, description="E in Pa")]
        poisson_ratio: Annotated[float, Field(gt=-1, lt=0.5)] = 0.3
        restitution: Annotated[float, Field(gt=0, le=1)]
        friction: Annotated[float, Field(ge=0)] = 0.0
        impact_velocity: Annotated[Velocity, Field(gt=0, description="largest expected impact "
                                                   "speed; sizes the DEM step")] = 1.0

    pair = hertz_mindlin_pair
    history_size = 3
    # parameters the contract tests use (ibmflow tests/test_interactions_models.py)
    example = dict(youngs_modulus=1e6, poisson_ratio=0.3, restitution=0.9, friction=0.3)
    contact_repulsion = True
    attractive = False

    @staticmethod
    def pack(params) -> np.ndarray:
        e, nu = params.youngs_modulus, params.poisson_ratio
        estar = e / (2.0 * (1.0 - nu * nu))
        gstar = e / (2.0 * (1.0 + nu)) / (2.0 * (2.0 - nu))
        le = math.log(params.restitution)
        beta = -le / math.sqrt(le * le + math.pi**2)
        return np.array([estar, gstar, beta, params.friction], dtype=np.float64)

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        # Hertz contact time 2.87 (m*^2 / (R E*^2 v))^(1/5)
        estar = HertzMindlin.pack(params)[0]
        tc = 2.87 * (meff**2 / (reff * estar**2 * params.impact_velocity)) ** 0.2
        return tc / steps_per_contact

"""Linear spring-dashpot contact with tangential history and Coulomb slip (Cundall & Strack 1979).

Normal, seed eqs. (75)-(80): F_n = -k_n delta_n - eta_n v_n with
eta_n = -2 ln e sqrt(m* k_n / (pi^2 + ln^2 e)). Tangential, eqs. (81)-(86): the displacement
delta_t accumulates v_t dt over the contact (83); F_t = -k_t delta_t - eta_t v_t while
|F_t| <= mu |F_n|, otherwise slip F_t = -mu |F_n| t with t along v_t (84) and delta_t held (86).
The torque r_c x F_t (87) is added by the DEM loop. eta_t uses (79) with k_t.

Two details of the discrete form, both second-order corrections that vanish as dt -> 0:
the dashpot is weighted by the fraction of the kick window [t - dt/2, t + dt/2] spent in contact
(overlap taken linear in time), which removes the O(dt) error of a force that jumps at contact
onset and end; and delta_t is turned into the current tangent plane, keeping its length, when the
normal rotates. The tangential velocity is v1 - v2 - (r1 w1 + r2 w2) x n (eq. 85 with the sign
that makes it the sliding velocity of the contact point for n pointing from 2 to 1).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field

from ibmflow.config.base import Model, Stiffness
from ibmflow.interactions.base import Interaction, allowed_stiffness, bound_text, stiffness_dt


def damping_factor(restitution: float) -> float:
    """c in eta = c sqrt(m* k): c = -2 ln e / sqrt(pi^2 + ln^2 e), seed eq. (79)."""
    le = math.log(restitution)
    return -2.0 * le / math.sqrt(math.pi**2 + le * le)


# the packed parameters by name (``pack``); eta = c sqrt(m* k) (79) as c sqrt(k) sqrt(m*)
KN, KT, MU, CSQRT_KN, CSQRT_KT = range(5)


@njit(cache=True)
def spring_dashpot_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    kn = p[KN]
    kt = p[KT]
    mu = p[MU]
    vn = vx * nx + vy * ny + vz * nz
    d = -h  # overlap
    a = 0.5 * abs(vn) * dt
    if d <= 0.0:
        hist[k, c] = 0.0
        hist[k, c + 1] = 0.0
        hist[k, c + 2] = 0.0
        if d <= -a:
            return 0.0, 0.0, 0.0
    # in-contact fraction of the kick window
    phi = 1.0 if d >= a else (d + a) / (2.0 * a)
    sm = math.sqrt(meff) * phi
    fn = kn * max(d, 0.0) - p[CSQRT_KN] * sm * vn  # (75), (79): eta_n = c sqrt(m* k_n); > 0 repulsive
    if d <= 0.0:
        return fn * nx, fn * ny, fn * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    sx = hist[k, c]
    sy = hist[k, c + 1]
    sz = hist[k, c + 2]
    s0 = sx * sx + sy * sy + sz * sz
    if s0 > 0.0:  # turn delta_t into the current tangent plane, keeping its length
        sn = sx * nx + sy * ny + sz * nz
        sx -= sn * nx
        sy -= sn * ny
        sz -= sn * nz
        s1 = sx * sx + sy * sy + sz * sz
        if s1 > 0.0:
            g = math.sqrt(s0 / s1)
            sx *= g
            sy *= g
            sz *= g
    ux = sx + vtx * dt  # (83)
    uy = sy + vty * dt
    uz = sz + vtz * dt
    et = p[CSQRT_KT] * sm  # eta_t = c sqrt(m* k_t)
    ftx = -kt * ux - et * vtx  # (81), no slip
    fty = -kt * uy - et * vty
    ftz = -kt * uz - et * vtz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    fmax = mu * abs(fn)
    if ft2 > fmax * fmax:  # slip: -mu |F_n| t (81), (84); delta_t held (86)
        vt = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
        if vt > 0.0:
            tx, ty, tz = vtx / vt, vty / vt, vtz / vt
        elif s0 > 0.0:
            sm = math.sqrt(sx * sx + sy * sy + sz * sz)
            tx, ty, tz = sx / sm, sy / sm, sz / sm
        else:
            tx, ty, tz = 0.0, 0.0, 0.0
        ftx = -fmax * tx
        fty = -fmax * ty
        ftz = -fmax * tz
        ux, uy, uz = sx, sy, sz
    hist[k, c] = ux
    hist[k, c + 1] = uy
    hist[k, c + 2] = uz
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz


class SpringDashpot(Interaction):
    """Linear spring-dashpot contact, seed eqs. (74)-(87)."""

    class Params(Model):
        kind: Literal["spring_dashpot"] = "spring_dashpot"
        normal_stiffness: Annotated[Stiffness, Field(gt=0, description="k_n, seed eq. (75)")]
        tangential_stiffness: Annotated[Stiffness, Field(ge=0)] | None = Field(
            None, description="k_t, seed eq. (81); default k_n")
        restitution: Annotated[float, Field(gt=0, le=1, description="e in (0, 1], eq. (79)")]
        friction: Annotated[float, Field(ge=0, description="Coulomb coefficient mu, eq. (81)")] = 0.0

    pair = spring_dashpot_pair
    contact_repulsion = True
    attractive = False
    history_size = 3
    # parameters the contract tests use (tests/test_interactions_models.py)
    example = dict(normal_stiffness=1.0, restitution=0.9, friction=0.3)

    @staticmethod
    def pack(params: "SpringDashpot.Params") -> np.ndarray:
        kt = params.normal_stiffness if params.tangential_stiffness is None else params.tangential_stiffness
        c = damping_factor(params.restitution)
        p = np.empty(5)
        p[KN], p[KT], p[MU] = params.normal_stiffness, kt, params.friction
        p[CSQRT_KN], p[CSQRT_KT] = c * math.sqrt(params.normal_stiffness), c * math.sqrt(kt)
        return p

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        kt = params.tangential_stiffness or 0.0
        return stiffness_dt(max(params.normal_stiffness, kt), meff, steps_per_contact)

    @staticmethod
    def step_advice(params, meff, reff, steps_per_contact, dt):
        kt = params.tangential_stiffness or 0.0
        k = allowed_stiffness(meff, steps_per_contact, dt)
        field = "tangential_stiffness" if kt > params.normal_stiffness else "normal_stiffness"
        over = [f for f, v in (("normal_stiffness", params.normal_stiffness),
                               ("tangential_stiffness", kt)) if v > k]
        tc = math.pi * math.sqrt(meff / max(params.normal_stiffness, kt))
        return field, (f"the contact time pi sqrt(m*/k) is {tc:.3g} s (m* = {meff:.3g} kg); use "
                       f"{' and '.join(over)} <= {bound_text(k, True)} N/m")

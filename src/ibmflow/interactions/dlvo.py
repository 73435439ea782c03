"""DLVO: van der Waals attraction plus electric double-layer repulsion (Israelachvili, seed ch. 1).

Debye length 1/kappa with kappa^2 = sum_i rho_i e^2 z_i^2 / (eps0 eps k T) (seed eq. (27)), i.e.
kappa^2 = 2000 N_A e^2 I / (eps0 eps k T) for ionic strength I in mol/L; interaction constant
Z = 64 pi eps0 eps (kT/e)^2 tanh^2(z e psi0 / 4kT) (eq. (33)). With R = R1 R2/(R1 + R2)
(sphere-wall: R = R1), energy W = -A R/(6h) + R Z exp(-kappa h), force
F = -dW/dh = -A R/(6 h^2) + kappa R Z exp(-kappa h) (fig. 1-18, 1-21); h -> max(h, h0), zero
beyond the outer range.

The force is flat below h0, so its stiffness |dF/dh| is largest at h0: at most
A R/(3 h0^3) + kappa^2 R Z exp(-kappa h0), which is bounded in kappa (largest, 4 e^-2 R Z/h0^2,
at 1/kappa = h0/2). For 1/kappa << h0 the double layer is screened by the cutoff: relative to the
van der Waals force it is at most exp(g(h0)), g as in ``dlvo_barrier`` (docs/interactions.md).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator
from scipy.optimize import brentq
from scipy.special import lambertw

from ibmflow.config.base import Length
from ibmflow.interactions.base import allowed_stiffness, bound_text, stiffness_dt
from ibmflow.interactions.colloidal import Colloidal, ColloidalParams, check_ranges

EPS0 = 8.8541878128e-12  # F/m
KB = 1.380649e-23  # J/K
E_CHARGE = 1.602176634e-19  # C
N_A = 6.02214076e23  # 1/mol


def debye_length(ionic_strength: float, temperature: float = 298.15,
                 relative_permittivity: float = 78.4) -> float:
    """1/kappa (m) for an ionic strength in mol/L, seed eq. (27)."""
    kappa2 = 2000.0 * N_A * E_CHARGE**2 * ionic_strength / (EPS0 * relative_permittivity * KB * temperature)
    return 1.0 / math.sqrt(kappa2)


def interaction_constant(surface_potential: float, valence: int = 1, temperature: float = 298.15,
                         relative_permittivity: float = 78.4) -> float:
    """Z (J/m) = 64 pi eps0 eps (kT/e)^2 tanh^2(z e psi0 / 4kT), seed eq. (33)."""
    kt_e = KB * temperature / E_CHARGE
    g = math.tanh(valence * surface_potential / (4.0 * kt_e))
    return 64.0 * math.pi * EPS0 * relative_permittivity * kt_e**2 * g * g


@njit(cache=True)
def dlvo_force(hamaker, cutoff, outer, kappa, z, reff, h):
    """Signed normal force (> 0 repulsive), zero for h > outer; h -> max(h, h0)."""
    if h > outer:
        return 0.0
    he = max(h, cutoff)
    return -hamaker * reff / (6.0 * he * he) + kappa * reff * z * math.exp(-kappa * he)


# the packed parameters by name (``pack``)
HAMAKER, CUTOFF, OUTER, KAPPA, Z = range(5)


@njit(cache=True)
def dlvo_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    f = dlvo_force(p[HAMAKER], p[CUTOFF], p[OUTER], p[KAPPA], p[Z], reff, h)
    return f * nx, f * ny, f * nz


def dlvo_energy(params, reff: float, h):
    """W(h) = -A R/(6h) + R Z exp(-kappa h) (J), the analytic energy without cutoffs."""
    kappa, z = 1.0 / params.debye(), params.z()
    return -params.hamaker * reff / (6.0 * h) + reff * z * np.exp(-kappa * h)


def dlvo_barrier(params, r1: float, r2: float | None = None) -> dict[str, float]:
    """Energy barrier (maximum of W) and secondary minimum of the DLVO energy.

    F = 0 where 2 ln h - kappa h + ln(6 kappa Z / A) = 0, a concave function of h with its top at
    h = 2/kappa: the root below is the barrier, the root above the secondary minimum. Returns
    ``height`` (J) and ``position`` (m) of the barrier, ``secondary_minimum`` and its
    ``secondary_position``; ``nan`` where the energy has no barrier.
    """
    reff = r1 if r2 is None else r1 * r2 / (r1 + r2)
    kappa, z, a = 1.0 / params.debye(), params.z(), params.hamaker

    def g(h):
        return 2.0 * math.log(h) - kappa * h + math.log(6.0 * kappa * z / a)

    top = 2.0 / kappa
    nan = float("nan")
    if z <= 0.0 or g(top) <= 0.0:
        return {"height": nan, "position": nan, "secondary_minimum": nan, "secondary_position": nan}
    lo = top
    while g(lo) > 0.0:
        lo *= 0.5
    hi = top
    while g(hi) > 0.0:
        hi *= 2.0
    hb = brentq(g, lo, top, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    hs = brentq(g, top, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    return {"height": float(dlvo_energy(params, reff, hb)), "position": hb,
            "secondary_minimum": float(dlvo_energy(params, reff, hs)), "secondary_position": hs}


def double_layer_weight(params) -> float:
    """Largest ratio of the double-layer force to the van der Waals force over h >= h0.

    The ratio is exp(g(h)), g as in ``dlvo_barrier``, largest at h = 2/kappa; with the cutoff
    h -> max(h, h0) it is exp(g(max(h0, 2/kappa))). Far below 1, dlvo acts as van_der_waals with
    the same hamaker, cutoff and outer_range.
    """
    return math.exp(_log_weight(params))


def _log_weight(params) -> float:
    kappa, z, a = 1.0 / params.debye(), params.z(), params.hamaker
    if z <= 0.0:
        return -math.inf
    h = max(params.cutoff, 2.0 / kappa)
    return 2.0 * math.log(h) - kappa * h + math.log(6.0 * kappa * z / a)


def _weight_text(params) -> str:
    g = _log_weight(params)
    return f"{math.exp(g):.2g}" if g > -690.0 else f"exp({g:.4g})"


def screened_debye_length(params, weight: float = 1e-6) -> float:
    """The Debye length at and below which ``double_layer_weight`` is at most ``weight``.

    For kappa h0 >= 2 the weight is (6 Z h0/A) x e^-x with x = kappa h0 (eq. (33) and the force
    above); x e^-x = w A/(6 Z h0) has its large root x = -W_-1(-w A/(6 Z h0)) (Lambert W).
    """
    z, a, h0 = params.z(), params.hamaker, params.cutoff
    if z <= 0.0:
        return math.inf
    c = weight * a / (6.0 * z * h0)
    if c >= 2.0 * math.exp(-2.0):  # below weight already at kappa h0 = 2
        return h0 / 2.0
    return h0 / (-float(lambertw(-c, -1).real))


def _stiffness(hamaker, cutoff, kappa, z, reff) -> tuple[float, float]:
    """|dF/dh| bounds at the cutoff: A R/(3 h0^3) and kappa^2 R Z exp(-kappa h0)."""
    kd = reff * z * math.exp(2.0 * math.log(kappa) - kappa * cutoff) if z > 0.0 else 0.0
    return hamaker * reff / (3.0 * cutoff**3), kd


class DLVO(Colloidal):
    """van der Waals plus double-layer repulsion, sphere-sphere and sphere-wall (seed ch. 1)."""

    class Params(ColloidalParams):
        kind: Literal["dlvo"] = "dlvo"
        surface_potential: float = Field(..., description="psi0 in V, eq. (33)")
        debye_length: Annotated[Length, Field(gt=0)] | None = Field(
            None, description="1/kappa; or give ionic_strength")
        ionic_strength: Annotated[float, Field(gt=0)] | None = Field(
            None, description="I in mol/L, gives 1/kappa by eq. (27)")
        valence: Annotated[int, Field(ge=1)] = 1
        temperature: Annotated[float, Field(gt=0, description="K")] = 298.15
        relative_permittivity: Annotated[float, Field(gt=0)] = 78.4

        @model_validator(mode="after")
        def _ranges(self):  # replaces the base's check: the double layer's first
            if (self.debye_length is None) == (self.ionic_strength is None):
                raise ValueError("give exactly one of debye_length and ionic_strength")
            return check_ranges(self, "cutoff", "outer_range")

        def debye(self) -> float:
            if self.debye_length is not None:
                return self.debye_length
            return debye_length(self.ionic_strength, self.temperature, self.relative_permittivity)

        def z(self) -> float:
            return interaction_constant(self.surface_potential, self.valence, self.temperature,
                                        self.relative_permittivity)

    pair = dlvo_pair

    # parameters the contract tests use (tests/test_interactions_models.py)
    example = dict(hamaker=1e-20, cutoff=4e-10, outer_range=100e-9, surface_potential=0.05,
                   ionic_strength=1e-3)

    @staticmethod
    def pack(params) -> np.ndarray:
        p = np.empty(5)
        p[HAMAKER], p[CUTOFF], p[OUTER] = params.hamaker, params.cutoff, Colloidal.outer(params)
        p[KAPPA], p[Z] = 1.0 / params.debye(), params.z()
        return p

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        # the force is flat below h0: both terms' |dF/dh| are largest at the cutoff
        kv, kd = _stiffness(params.hamaker, params.cutoff, 1.0 / params.debye(), params.z(), reff)
        return stiffness_dt(kv + kd, meff, steps_per_contact)

    @staticmethod
    def step_advice(params, meff, reff, steps_per_contact, dt):
        k = allowed_stiffness(meff, steps_per_contact, dt)
        a, h0, z, lam = params.hamaker, params.cutoff, params.z(), params.debye()
        kv, kd = _stiffness(a, h0, 1.0 / lam, z, reff)
        scale = f"(R = {reff:.3g} m, m* = {meff:.3g} kg)"
        if kv < k and z > 0.0:
            # kappa^2 R Z exp(-kappa h0) <= k - kv: with x = kappa h0, x^2 e^-x <= c, whose two
            # roots are x = -2 W(-sqrt(c)/2) on the branches 0 and -1 (Lambert W)
            c = (k - kv) * h0 * h0 / (reff * z)
            w = max(-math.sqrt(c) / 2.0, -math.exp(-1.0))
            x_thick, x_thin = (-2.0 * float(lambertw(w, b).real) for b in (0, -1))
            thick, thin = h0 / x_thick, h0 / x_thin
            text = (f"the double-layer stiffness kappa^2 R Z exp(-kappa h0) at the cutoff h0 = "
                    f"{h0:.3g} m is {kd:.3g} N/m {scale}, at most {k - kv:.3g} N/m fits")
            if lam < h0:
                text += (f"; the double layer is thinner than the cutoff, which screens it once "
                         f"debye_length <= {bound_text(screened_debye_length(params), True)} m "
                         f"(below 1e-6 of the van der Waals force at every gap; now "
                         f"{_weight_text(params)} times it): dlvo then acts as "
                         f"van_der_waals with the same hamaker, cutoff and outer_range "
                         f"(docs/interactions.md)")
            if params.debye_length is not None:
                return "debye_length", (text + f"; use debye_length >= {bound_text(thick, False)} m"
                                        f" or <= {bound_text(thin, True)} m")
            i0 = params.ionic_strength  # I scales as kappa^2, eq. (27)
            return "ionic_strength", (text + f"; use ionic_strength <= "
                                      f"{bound_text(i0 * (lam / thick) ** 2, True)} mol/L or >= "
                                      f"{bound_text(i0 * (lam / thin) ** 2, False)} mol/L")
        # the van der Waals term alone is too stiff: both terms fall as h0 grows
        kappa = 1.0 / lam

        def excess(h):
            return sum(_stiffness(a, h, kappa, z, reff)) - k

        hi = h0
        while excess(hi) > 0.0:
            hi *= 2.0
        h = brentq(excess, h0, hi, rtol=1e-12)
        text = (f"the van der Waals stiffness A R/(3 h0^3) at the cutoff is {kv:.3g} N/m {scale}, "
                f"more than the {k:.3g} N/m that fits; use cutoff >= {bound_text(h, False)} m")
        if double_layer_weight(params) < 1e-6:
            text += (f" (the double layer, debye_length {lam:.3g} m, is screened by the cutoff, "
                     f"at most {_weight_text(params)} times the van der Waals force: dlvo acts as "
                     f"van_der_waals)")
        return "cutoff", text

"""van der Waals, double layer, DLVO and lubrication against their analytic forms.

References: Israelachvili, Intermolecular and Surface Forces (REFERENCES.md, 'van der Waals,
double layer, DLVO'); seed eqs. (27), (33), (95).
"""

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from ibmflow.interactions.dlvo import DLVO, debye_length, dlvo_barrier, dlvo_energy
from ibmflow.interactions.lubrication import Lubrication
from ibmflow.interactions.van_der_waals import VanDerWaals

A = 1e-22  # seed Hamaker constant 0.1 zJ
H0 = 4e-10  # seed cutoff 0.4 nm
R1, R2 = 0.5e-6, 0.8e-6
HIST = np.zeros((1, 1))


def force(cls, params, h, reff, vn=0.0):
    f = cls.pair(cls.pack(params), h, 0.0, 0.0, 1.0, 0.0, 0.0, vn, reff, 1e-15, 1e-9, HIST, 0, 0)
    assert f[0] == 0.0 and f[1] == 0.0
    return f[2]


GAPS = [-2e-9, 0.0, 1e-10, 3.999e-10, 4e-10, 4.001e-10, 1e-9, 7.3e-9, 2e-8, 4.9e-8]


@pytest.mark.parametrize("h", GAPS + [5.0001e-8, 1e-7])
@pytest.mark.parametrize("pair", ["sphere-sphere", "sphere-wall"])
def test_van_der_waals(h, pair):
    p = VanDerWaals.Params(hamaker=A, cutoff=H0, outer_range=5e-8)
    if pair == "sphere-sphere":  # F = -A R1R2/(6 h^2 (R1+R2))
        reff, exact = R1 * R2 / (R1 + R2), -A * R1 * R2 / (6 * max(h, H0) ** 2 * (R1 + R2))
    else:  # F = -A R/(6 h^2)
        reff, exact = R1, -A * R1 / (6 * max(h, H0) ** 2)
    if h > 5e-8:
        exact = 0.0
    # 1e-12 relative (issue 4), cutoff h -> h0 and outer range included
    assert force(VanDerWaals, p, h, reff) == pytest.approx(exact, rel=1e-12, abs=0)


def test_van_der_waals_seed_equal_spheres():
    # seed eq. (95): F = -A a/(24 h^2) for spheres of diameter a; 1e-12 relative
    a, h = 1e-6, 3e-9
    p = VanDerWaals.Params(hamaker=A, cutoff=H0)
    assert force(VanDerWaals, p, h, a / 4) == pytest.approx(-A * a / (24 * h * h), rel=1e-12)


def test_van_der_waals_default_range_is_the_radius():
    p = VanDerWaals.Params(hamaker=A, cutoff=H0)
    assert VanDerWaals.reach(p, R1) == R1
    assert force(VanDerWaals, p, 10 * R1, R1) == pytest.approx(-A * R1 / (600 * R1 * R1), rel=1e-12)


def test_debye_length_1to1_salt():
    # 1/kappa = 0.304 nm / sqrt(c / mol L^-1) in water at 25 C (REFERENCES.md); 0.304 is rounded
    # to 3 digits, so 0.2 % relative; 9.6 nm at 1 mM to 0.5 %
    for c in (1e-4, 1e-3, 0.1, 1.0):
        assert debye_length(c) == pytest.approx(0.304e-9 / math.sqrt(c), rel=2e-3)
    assert debye_length(1e-3) == pytest.approx(9.6e-9, rel=5e-3)


def _dlvo(**kw):
    base = dict(hamaker=1e-20, cutoff=H0, outer_range=1e-7, surface_potential=0.05,
                ionic_strength=1e-2)
    return DLVO.Params(**{**base, **kw})


@pytest.mark.parametrize("h", GAPS + [1.0001e-7])
@pytest.mark.parametrize("pair", ["sphere-sphere", "sphere-wall"])
def test_dlvo_force(h, pair):
    p = _dlvo()
    kappa = 1.0 / debye_length(1e-2)
    e0, kT_e = 8.8541878128e-12, 1.380649e-23 * 298.15 / 1.602176634e-19
    z = 64 * math.pi * e0 * 78.4 * kT_e**2 * math.tanh(0.05 / (4 * kT_e)) ** 2  # eq. (33)
    reff = R1 * R2 / (R1 + R2) if pair == "sphere-sphere" else R1
    he = max(h, H0)
    exact = -1e-20 * reff / (6 * he * he) + kappa * reff * z * math.exp(-kappa * he)
    if h > 1e-7:
        exact = 0.0
    # 1e-12 relative (issue 4): F = -A R/(6h^2) + kappa R Z exp(-kappa h), fig. 1-18 and 1-21
    assert force(DLVO, p, h, reff) == pytest.approx(exact, rel=1e-12, abs=0)


def test_dlvo_debye_length_given_directly():
    p1, p2 = _dlvo(), _dlvo(ionic_strength=None, debye_length=debye_length(1e-2))
    assert np.array_equal(DLVO.pack(p1), DLVO.pack(p2))


@pytest.mark.parametrize("ionic_strength", [1e-3, 1e-2, 3e-2])
def test_dlvo_barrier_is_the_energy_maximum(ionic_strength):
    p = _dlvo(ionic_strength=ionic_strength)
    reff = R1 / 2
    b = dlvo_barrier(p, R1, R1)
    # the analytic energy W(h) maximised numerically on a bracket around the root; 1e-6 relative
    res = minimize_scalar(lambda h: -dlvo_energy(p, reff, h * 1e-9),
                          bracket=(0.3 * b["position"] * 1e9, b["position"] * 1e9, 3 * b["position"] * 1e9),
                          tol=1e-12)
    assert b["position"] == pytest.approx(res.x * 1e-9, rel=1e-6)
    assert b["height"] == pytest.approx(-res.fun, rel=1e-6)
    # the force vanishes there and the barrier is a maximum
    assert abs(force(DLVO, p, b["position"], reff)) < 1e-10 * 1e-20 * reff / (6 * b["position"] ** 2)
    w = dlvo_energy(p, reff, np.array([0.99, 1.01]) * b["position"])
    assert np.all(w < b["height"])
    assert b["secondary_position"] > b["position"]


def test_dlvo_no_barrier_when_uncharged():
    b = dlvo_barrier(_dlvo(surface_potential=0.0), R1)
    assert math.isnan(b["height"])


@pytest.mark.parametrize("h", [-1e-9, 1e-9, 5e-9, 2e-8, 4.99e-8, 5.01e-8])
@pytest.mark.parametrize("pair", ["sphere-sphere", "sphere-wall"])
def test_lubrication(h, pair):
    mu, hin, hout, vn = 8.5e-3, 5e-9, 5e-8, -2e-3
    p = Lubrication.Params(viscosity=mu, inner_cutoff=hin, outer_range=hout)
    reff = R1 * R2 / (R1 + R2) if pair == "sphere-sphere" else R1
    he = max(h, hin)
    exact = -6 * math.pi * mu * reff**2 * vn * (1 / he - 1 / hout) if h <= hout else 0.0
    # -6 pi mu R^2 v_n (1/h - 1/h_out) (issue 4), 1e-12 relative
    assert force(Lubrication, p, h, reff, vn) == pytest.approx(exact, rel=1e-12, abs=0)

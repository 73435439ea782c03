"""Exact solutions used as initial conditions and references."""

from __future__ import annotations

import numpy as np


def rectangular_duct(a: float, b: float, y: np.ndarray, z: np.ndarray, dpdx: float = -1.0,
                     mu: float = 1.0, terms: int = 200) -> np.ndarray:
    """Laminar velocity in a rectangular duct -a<=y<=a, -b<=z<=b (White, Viscous Fluid Flow, eq. 3-48).

    u = (16 a^2 / (mu pi^3)) (-dp/dx) sum_{i=1,3,5..} (-1)^((i-1)/2)
        [1 - cosh(i pi z / 2a) / cosh(i pi b / 2a)] cos(i pi y / 2a) / i^3
    """
    y = np.asarray(y, dtype=float)
    z = np.asarray(z, dtype=float)
    total = np.zeros(np.broadcast(y, z).shape)
    for i in range(1, 2 * terms, 2):
        c = i * np.pi / (2 * a)
        # cosh(cz)/cosh(cb) written with exponentials that stay finite for large i
        ratio = np.exp(c * (np.abs(z) - b)) * (1 + np.exp(-2 * c * np.abs(z))) / (1 + np.exp(-2 * c * b))
        total += (-1) ** ((i - 1) // 2) * (1 - ratio) * np.cos(c * y) / i**3
    return 16 * a**2 / (mu * np.pi**3) * (-dpdx) * total


def rectangular_duct_flow_rate(a: float, b: float, dpdx: float = -1.0, mu: float = 1.0,
                               terms: int = 200) -> float:
    """Q = (4 b a^3 / 3 mu)(-dp/dx)[1 - (192 a / pi^5 b) sum_{i odd} tanh(i pi b / 2a) / i^5] (White 3-49)."""
    i = np.arange(1, 2 * terms, 2, dtype=float)
    s = np.sum(np.tanh(i * np.pi * b / (2 * a)) / i**5)
    return 4 * b * a**3 / (3 * mu) * (-dpdx) * (1 - 192 * a / (np.pi**5 * b) * s)


def square_duct_line(z_over_h: float, side: float, u_max: float) -> tuple[float, float]:
    """Undisturbed velocity and half the vorticity (the rotation rate of a free sphere, omega_y)
    at z/h on the line from the axis of a square duct of ``side`` to the middle of a wall."""
    a = side / 2
    zero = np.array([0.0])
    scale = u_max / float(rectangular_duct(a, a, zero, zero)[0])
    z, e = z_over_h * a, 1e-4 * a
    u = float(rectangular_duct(a, a, zero, np.array([z]))[0]) * scale
    up, um = (float(rectangular_duct(a, a, zero, np.array([z + s]))[0]) * scale for s in (e, -e))
    return u, 0.25 * (up - um) / e


def rectangular_duct_figures(width: float, height: float) -> dict[str, float]:
    """u_max/u_bulk and Darcy friction factor times Re (both on hydraulic diameter, bulk velocity).

    For the square duct these are 2.09626 and 56.908 (White, table 3-2).
    """
    a, b = max(width, height) / 2, min(width, height) / 2
    q = rectangular_duct_flow_rate(a, b)
    u_bulk = q / (4 * a * b)
    u_max = float(rectangular_duct(a, b, 0.0, 0.0))
    d_h = 4 * a * b / (a + b)
    # Darcy f = (-dp/dx) D_h / (rho u_b^2 / 2), Re = rho u_b D_h / mu  ->  f Re = 2 (-dp/dx) D_h^2 / (mu u_b)
    return {"umax_over_ubulk": u_max / u_bulk, "f_re": 2.0 * d_h**2 / u_bulk}


def taylor_green_2d(x, y, t, nu, amplitude=1.0, k=1.0):
    """u = A sin(kx) cos(ky) e^{-2 nu k^2 t}, v = -A cos(kx) sin(ky) e^{-2 nu k^2 t} (Taylor & Green 1937)."""
    decay = amplitude * np.exp(-2.0 * nu * k * k * t)
    return np.sin(k * x) * np.cos(k * y) * decay, -np.cos(k * x) * np.sin(k * y) * decay


def abc_flow(x, y, z, t, nu, A=1.0, B=1.0, C=1.0, k=1.0):
    """Arnold–Beltrami–Childress flow, an exact 3-D Navier–Stokes solution decaying as e^{-nu k^2 t}.

    u = (A sin kz + C cos ky, B sin kx + A cos kz, C sin ky + B cos kx); curl u = k u, so the
    advection term is the gradient of |u|^2/2 and is balanced by the pressure.
    """
    d = np.exp(-nu * k * k * t)
    return (d * (A * np.sin(k * z) + C * np.cos(k * y)),
            d * (B * np.sin(k * x) + A * np.cos(k * z)),
            d * (C * np.sin(k * y) + B * np.cos(k * x)))


def plane_couette(z, height, u_low, u_high):
    """Steady plane Couette flow between walls at z = 0 and z = height: a linear profile."""
    return u_low + (u_high - u_low) * np.asarray(z) / height


def plane_poiseuille(z, height, dpdx, mu):
    """Steady plane Poiseuille flow: u = (-dp/dx) z (h - z) / (2 mu)."""
    z = np.asarray(z)
    return -dpdx * z * (height - z) / (2.0 * mu)

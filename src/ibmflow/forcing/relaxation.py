"""The volume-fraction relaxation of partly solid nodes at a fixed rate (ibmflow.forcing
.volume_fraction): U -> u_s at the rate lambda = -ln(1 - alpha) / tau per node.

Two updates of a stage of length a dt, x = lambda a dt, u* the stage's projected velocity and
u_0 the velocity before the stage, both taken on the slip s = U - u_s:
- ``split`` relaxes after the stage's increment, s = e^-x s*. Its steady slip, R a dt e^-x / (1 -
  e^-x) for a stage increment R a dt, depends on dt (first order, and past tau the node turns
  solid).
- ``exponential`` integrates the relaxation and the stage's increment, held constant over the
  stage, together: s = e^-x s_0 + phi_1(x) (s* - s_0), phi_1(x) = (1 - e^-x) / x, the exponential
  Euler step (Cox & Matthews 2002, JCP 176, 430, ETD1). Its steady slip is R / lambda at any dt.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.solid import LEN, NODE, _first, _moment, _prefetch_run, run_rigid

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(**_JIT)
def open_rates(frac, ratio, out, logs):
    """out = (1 - alpha)^ratio - 1 per node (-1 where solid, 0 where open), as expm1 of
    y = ratio log(1 - alpha); y itself into ``logs`` unless it is empty (the exponential step's
    phi_1 takes it without a second logarithm)."""
    keep = logs.shape[0] > 0
    for n in prange(frac.shape[0]):
        a = frac[n]
        if a == 1.0:
            out[n] = -1.0
        elif a == 0.0:
            out[n] = 0.0
        else:
            y = ratio * math.log1p(-a)
            out[n] = math.expm1(y)
            if keep:
                logs[n] = y


@nb.njit(cache=True, nogil=True, inline="always")
def _expm1_times(e, n):
    """expm1(n x) from e = expm1(x), by E(a + b) = E(a) + E(b) + E(a) E(b) (binary powers; the
    relative precision of expm1 kept for small x)."""
    out = 0.0
    base = e
    while n > 0:
        if n & 1:
            out = out + base + out * base
        base = base * (base + 2.0)
        n >>= 1
    return out


@nb.njit(**_JIT)
def gather_runs(u, v, w, shape, count, rstart, runs, out):
    """out[node] = the field's value at every covered node of particles 0 .. count - 1."""
    for p in prange(count):
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            for q in range(rstart[3 * p + c], rstart[3 * p + c + 1]):
                run = runs[q]
                b = _first(run, shape)
                n0 = run[NODE]
                for t in range(run[LEN]):
                    out[n0 + t] = f[b + t]


# how ``relax_runs`` updates: after the increment, or the exponential step from the velocity at
# the stage's start, gathered per node or read from the start's own fields at the same index
SPLIT, FROM_GATHERED, FROM_FIELDS = 0, 1, 2


@nb.njit(**_JIT)
def relax_runs(u, v, w, shape, members, velocity, omega, position, origin, spacing, rstart, runs,
               rate, logs, power, mode, before, u0f, v0f, w0f, dV, force, torque):
    """U <- u_s + e^-x (U - u_s) (``SPLIT``) or the exponential Euler step from the velocity at
    the stage's start (module doc): ``before`` per node (``FROM_GATHERED``) or the fields u0f,
    v0f, w0f, shaped as u, v, w (``FROM_FIELDS``), on the covered nodes of ``members``, with e^-x
    = 1 + expm1(power y) from ``rate`` = expm1(y) and ``logs`` = y per node; writes sum dU dV
    and its moment (per unit density, times dt). Along a run u_s = a + b rz (seed eq. 60)."""
    hz = spacing[2]
    for m in prange(members.shape[0]):
        p = members[m]
        fs = np.zeros(3)
        ts = np.zeros(3)
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            f0 = u0f if c == 0 else (v0f if c == 1 else w0f)
            end = rstart[3 * p + c + 1]
            for q in range(rstart[3 * p + c], end):
                _prefetch_run(f, rate, runs, q, end, shape)
                if mode == FROM_FIELDS:
                    _prefetch_run(f0, logs, runs, q, end, shape)
                run = runs[q]
                rx, ry, rz0, a0, b0 = run_rigid(p, c, run, origin, position, spacing, velocity,
                                                omega)
                b = _first(run, shape)
                n0 = run[NODE]
                s0 = 0.0
                s1 = 0.0
                for t in range(run[LEN]):
                    e = rate[n0 + t]
                    if e == 0.0:
                        continue
                    rz = rz0 + t * hz
                    us = a0 + b0 * rz
                    if e == -1.0:
                        df = us - f[b + t]
                    else:
                        beta = -_expm1_times(e, power)  # 1 - e^-x
                        if mode == SPLIT:
                            df = beta * (us - f[b + t])
                        else:
                            ua = before[n0 + t] if mode == FROM_GATHERED else f0[b + t]
                            phi1 = beta / (-power * logs[n0 + t])
                            df = us + (1.0 - beta) * (ua - us) + phi1 * (f[b + t] - ua) \
                                - f[b + t]
                    f[b + t] += df
                    s0 += df
                    s1 += rz * df
                fs[c] += s0 * dV
                _moment(ts, c, rx, ry, s0 * dV, s1 * dV)
        for d in range(3):
            force[p, d] = fs[d]
            torque[p, d] = ts[d]

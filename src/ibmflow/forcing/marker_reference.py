"""``preconditioner: reference``: one particle's least-squares commutator as a dense matrix,
applied to every particle of the same size.

The per-particle preconditioner of the marker system inside the implicit viscous solve
(``marker_implicit.py``) solves each particle's marker system M_p = (dV/h^3) S_p S_p^T twice
per application, iteratively in its box; in a crowded suspension at a loose tolerance that is a
third of the step. Here the commutator M^+ (dV/h^3) S H S^T M^+ (Elman 1999; Elman et al. 2006)
is formed once for a sphere of the scene's radius at a fixed place in its cell, away from walls,
with H = 1 - cn L on the kernel nodes and M^+ the inverse of M with its eigenvalues held at or
above ``EIGEN_FLOOR`` of the largest (the near-null marker-to-marker oscillations, which the
iterative inner solve also leaves alone). Every particle then takes it as one matrix product.
It depends on the radius, the markers, the kernel and cn, the last taken on a grid of ratio
2^(1/4), so that a restart rebuilds the same matrix.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sps

from ibmflow.forcing.geometry import node_offset
from ibmflow.forcing.kernels import weights_1d

EIGEN_FLOOR = 1e-2
# the sphere's centre in its cell (cell units): no symmetric place, where more kernels coincide
PLACE = 0.3
BINS_PER_OCTAVE = 4


def binned(cn: float) -> float:
    """cn on the grid 2^(k / BINS_PER_OCTAVE)."""
    if cn <= 0.0:
        return 0.0
    return 2.0 ** (round(BINS_PER_OCTAVE * math.log2(cn)) / BINS_PER_OCTAVE)


def reference_matrices(mk_dir, mk_r, scale, spacing, kind: int, cn: float) -> list[np.ndarray]:
    """Per velocity component, the dense commutator of one sphere's markers (directions
    ``mk_dir``, radii ``mk_r``, dV/h^3 ``scale``); without cn, M^+ alone."""
    m0 = len(mk_r)
    idx, w = np.empty(4, np.int64), np.empty(4)
    span = 1 << 20
    mats = []
    for c in range(3):
        rows, keys, vals = [], [], []
        for l in range(m0):
            ax_idx, ax_w = [], []
            for a in range(3):
                x = (64 + PLACE) * spacing[a] + mk_r[l] * mk_dir[l, a]
                n = weights_1d(x, spacing[a], node_offset(c, a), kind, idx, w)
                ax_idx.append(idx[:n].copy())
                ax_w.append(w[:n].copy())
            I, J, K = np.meshgrid(*ax_idx, indexing="ij")
            wt = np.einsum("i,j,k->ijk", *ax_w)
            keys.append(((I * span + J) * span + K).ravel())
            vals.append(wt.ravel())
            rows.append(np.full(wt.size, l))
        key = np.concatenate(keys)
        nodes, col = np.unique(key, return_inverse=True)
        S = sps.csr_matrix((np.concatenate(vals), (np.concatenate(rows), col)),
                           shape=(m0, nodes.size))
        M = scale * (S @ S.T).toarray()
        lam, V = np.linalg.eigh(0.5 * (M + M.T))
        Mp = (V / np.maximum(lam, EIGEN_FLOOR * lam.max())) @ V.T
        if cn <= 0.0:
            mats.append(Mp)
            continue
        # H = 1 - cn L, the 7-point Laplacian on the kernel nodes (zero beyond them)
        coef = [cn / h**2 for h in spacing]
        hr, hc, hv = [np.arange(nodes.size)], [np.arange(nodes.size)], [
            np.full(nodes.size, 1.0 + 2.0 * sum(coef))]
        for a, stride in enumerate((span * span, span, 1)):
            for sign in (-1, 1):
                nb = nodes + sign * stride
                at = np.searchsorted(nodes, nb)
                hit = (at < nodes.size) & (nodes[np.minimum(at, nodes.size - 1)] == nb)
                hr.append(np.nonzero(hit)[0])
                hc.append(at[hit])
                hv.append(np.full(int(hit.sum()), -coef[a]))
        H = sps.csr_matrix((np.concatenate(hv), (np.concatenate(hr), np.concatenate(hc))),
                           shape=(nodes.size, nodes.size))
        B = scale * (S @ H @ S.T).toarray()
        mats.append(Mp @ B @ Mp)
    return mats


class ReferencePreconditioner:
    """The matrices for the scene's one marker layout, rebuilt when the binned cn changes."""

    def __init__(self):
        self._key = None
        self._mats: list[np.ndarray] = []

    @staticmethod
    def fits(mk_start, mk_r) -> bool:
        """Every particle has the same markers (one radius)."""
        counts = np.diff(mk_start)
        if counts.size == 0 or np.any(counts != counts[0]):
            return False
        return bool(np.all(mk_r.reshape(counts.size, -1) == mk_r[: counts[0]]))

    def matrices(self, df, cn: float, kind: int) -> list[np.ndarray]:
        m0 = int(df.mk_start[1] - df.mk_start[0])
        cb = binned(cn)
        key = (cb, m0, float(df.mk_r[0]), kind)
        if key != self._key:
            scale = float(df.mk_dv[0] / df.grid.cell_volume)
            self._mats = reference_matrices(df.mk_dir[:m0], df.mk_r[:m0], scale,
                                            df.grid.spacing, kind, cb)
            self._key = key
        return self._mats

    def apply(self, mats, rv, n: int, ok) -> np.ndarray:
        m0 = mats[0].shape[0]
        out = np.empty_like(rv)
        for c in range(3):
            out[:, c] = (rv[:, c].reshape(n, m0) @ mats[c].T).reshape(-1)
        return np.where(ok, out, 0.0)

"""Viridis as a 256-entry lookup table built from 9 of its control colours (no matplotlib)."""

from __future__ import annotations

import numpy as np

# viridis at 0, 1/8, ..., 1 (matplotlib's _viridis_data, sampled)
_VIRIDIS = np.array([
    [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
    [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37]], dtype=float)
_X = np.linspace(0.0, 1.0, len(_VIRIDIS))
LUT = np.stack([np.interp(np.linspace(0, 1, 256), _X, _VIRIDIS[:, c]) for c in range(3)],
               axis=1).round().astype(np.uint8)


def colorize(values: np.ndarray, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """uint8 RGB colours of ``values`` mapped linearly from [lo, hi] (default: their range);
    non-finite values are drawn magenta."""
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if lo is None:
        lo = float(np.min(v[finite])) if finite.any() else 0.0
    if hi is None:
        hi = float(np.max(v[finite])) if finite.any() else 1.0
    span = hi - lo if hi > lo else 1.0
    idx = np.clip(np.nan_to_num((v - lo) / span * 255.0, nan=0.0), 0, 255).astype(np.intp)
    rgb = LUT[idx]
    rgb[~finite] = (255, 0, 255)
    return rgb

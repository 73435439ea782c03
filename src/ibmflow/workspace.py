"""Buffers kept from step to step for per-step geometry."""

from __future__ import annotations

import numpy as np


class Workspace:
    """Arrays kept from step to step for the per-step geometry: a fresh array of many MB costs a
    page fault (and the kernel's zeroing) per 4 KiB on first touch, about as much as the
    kernel that fills it. ``take`` hands out a view of a kept buffer, grown by a quarter when too
    small; its content is whatever the last user left."""

    def __init__(self):
        self._kept: dict[str, np.ndarray] = {}

    def take(self, name: str, shape, dtype=np.float64) -> np.ndarray:
        shape = (shape,) if np.isscalar(shape) else tuple(shape)
        size = int(np.prod(shape))
        buf = self._kept.get(name)
        if buf is None or buf.size < size or buf.dtype != dtype:
            buf = np.empty(size + size // 4 + 1, dtype)
            self._kept[name] = buf
        return buf[:size].reshape(shape)

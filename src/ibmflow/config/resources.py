"""The memory a scene needs, estimated before anything is allocated, against the machine's.

Flow solver: about 165 bytes per cell (measured: velocity, pressure, RK3 and spectral work arrays).
Particles: about 1.5 kB each (measured about 1.3 kB for 125 000 spheres: state, the DEM's numbered
copies, Verlet list and contact history, and placement). Immersed boundary, per sphere: the
coupling's and the scheme's per-particle boxes of B^3 nodes, B = ceil(2 r / h) + 8 (forcing
margin), 48 bytes per node.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

__all__ = ["BYTES_PER_CELL", "BYTES_PER_PARTICLE", "available_memory", "scene_bytes",
           "memory_errors", "format_bytes", "format_count"]

BYTES_PER_CELL = 165
BYTES_PER_PARTICLE = 1500
BYTES_PER_BOX_NODE = 48


def available_memory() -> int | None:
    """Physical memory, or the control group's limit when lower (bytes; None if unknown)."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        total = None
    for f in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(f).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and (total is None or int(text) < total):
            total = int(text)
    return total


def format_count(n: int) -> str:
    """An integer of any size, to 4 digits (1.234e+21)."""
    digits = str(int(n))
    if len(digits) <= 9:
        return digits
    return f"{digits[0]}.{digits[1:4]}e+{len(digits) - 1}"


def format_bytes(n: int) -> str:
    n = int(n)
    if n >= 10**21:
        return f"{format_count(n)} bytes"
    for unit, size in (("EB", 10**18), ("PB", 10**15), ("TB", 10**12), ("GB", 10**9),
                       ("MB", 10**6), ("kB", 10**3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{n} bytes"


def _max_radius(particles) -> float:
    r = 0.0
    for g in particles.groups:
        items = getattr(g, "items", None)
        r = max([r] + ([it.radius for it in items] if items else [g.radius]))
    return r


def scene_bytes(scene) -> dict[str, int]:
    """Estimated bytes per part of the run: 'cells' (the flow solver), 'particles', 'forcing'."""
    from ibmflow.config.particles import particle_count

    out = {}
    dom = scene.domain
    if scene.fluid is not None:
        out["cells"] = BYTES_PER_CELL * math.prod(int(n) for n in dom.n)
    particles = getattr(scene, "particles", None)
    if particles is not None:
        count = particle_count(particles)
        out["particles"] = BYTES_PER_PARTICLE * count
        if scene.fluid is not None and getattr(scene, "forcing", None) is not None:
            h = min(L / n for L, n in zip(dom.lengths, dom.n))  # n is at most 1e9 per axis
            box = math.ceil(min(2.0 * _max_radius(particles) / h, 1e6)) + 8
            out["forcing"] = BYTES_PER_BOX_NODE * box**3 * count
    return out


def memory_errors(scene) -> list[tuple[str, str]]:
    """An error when the estimate exceeds the machine's memory, naming the largest part."""
    parts = scene_bytes(scene)
    need = sum(parts.values())
    have = available_memory()
    if have is None or need <= have:
        return []
    where = {"cells": "domain.cells", "particles": "particles", "forcing": "particles"}
    field = where[max(parts, key=parts.get)]
    dom = scene.domain
    terms = []
    if "cells" in parts:
        cells = math.prod(int(n) for n in dom.n)
        terms.append(f"{format_bytes(parts['cells'])} for {format_count(cells)} cells "
                     f"({'x'.join(map(str, dom.n))}, about {BYTES_PER_CELL} bytes each)")
    if "particles" in parts:
        count = parts["particles"] // BYTES_PER_PARTICLE
        terms.append(f"{format_bytes(parts['particles'])} for {format_count(count)} particles (about "
                     f"{BYTES_PER_PARTICLE} bytes each)")
    if "forcing" in parts:
        terms.append(f"{format_bytes(parts['forcing'])} for the immersed boundary of the particles")
    exact = f"{need:,} bytes" if need < 10**21 else "bytes"
    return [(field, f"the run needs about {format_bytes(need)} of memory ({exact}: "
                    + " + ".join(terms) + f"), more than this machine has ({format_bytes(have)}); "
                    f"use fewer cells or particles")]

"""Line profiles a scene declares under ``output.plot.figures``, with the exact solution when the
scene's reference has one; written at the end of the run to ``profiles/<name>.csv``
(coordinate, numerical, exact) for ``ibmflow plot``."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ibmflow.fluid import analytic
from ibmflow.output.atomic import atomic_path


def _line(sim, arrays, fig) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates and values of component ``fig.component`` along ``fig.along``."""
    g = sim.grid
    c, a = "xyz".index(fig.component), "xyz".index(fig.along)
    comp = g.interior(arrays[c])
    others = [b for b in range(3) if b != a]
    coords = (g.faces(a) if c == a else g.centres(a))[1:-1]
    idx: list = [slice(None)] * 3
    avg = []
    for b, frac in zip(others, fig.through):
        if fig.average and g.periodic[b]:
            avg.append(b)
        else:
            idx[b] = min(int(frac * g.cells[b]), g.cells[b] - 1)
    line = comp[tuple(idx)]
    kept = [b for b in range(3) if not isinstance(idx[b], int)]
    for b in sorted(avg, reverse=True):
        line = line.mean(axis=kept.index(b))
    return coords, np.asarray(line)


def exact_velocity(sim):
    """Ghosted exact velocity arrays for the scene's reference, or None."""
    ref = getattr(sim.scene, "reference", None)
    if ref is None:
        return None
    g = sim.grid
    kind = ref.kind
    if kind in ("taylor_green", "abc"):
        from ibmflow.registry import REGISTRIES

        init = REGISTRIES["initial"].get(sim.scene.initial.kind)
        return init.velocity(sim.scene.initial, g, sim.nu, sim.time)
    walls = [a for a in range(3) if not g.periodic[a]]
    out = [np.zeros(g.shape) for _ in range(3)]
    mu = sim.scene.fluid.viscosity
    if kind == "plane_couette" and len(walls) == 1:
        (wa,) = walls
        vel = g.wall_velocity[wa]
        z = g.centres(wa)
        for c in range(3):
            if c != wa:
                shape = [1, 1, 1]
                shape[wa] = z.size
                out[c][...] = analytic.plane_couette(z, g.lengths[wa], vel[0, c], vel[1, c]).reshape(shape)
        return out
    if kind in ("plane_poiseuille", "square_duct") and sim.scene.driving.kind != "none":
        c = "xyz".index(sim.scene.driving.axis)
        G = sim.mean_pressure_gradient
        if kind == "plane_poiseuille" and len(walls) == 1:
            (wa,) = walls
            z = g.centres(wa)
            shape = [1, 1, 1]
            shape[wa] = z.size
            out[c][...] = _at_bulk(sim, analytic.plane_poiseuille(z, g.lengths[wa], -G, mu)
                                   ).reshape(shape)
            return out
        if kind == "square_duct" and len(walls) == 2:
            wa, wb = walls
            ya = g.centres(wa) - g.lengths[wa] / 2
            yb = g.centres(wb) - g.lengths[wb] / 2
            A, B = np.meshgrid(ya, yb, indexing="ij")
            la, lb = g.lengths[wa] / 2, g.lengths[wb] / 2
            u = _at_bulk(sim, analytic.rectangular_duct(la, lb, A, B, -G, mu))
            shape = [1, 1, 1]
            shape[wa], shape[wb] = ya.size, yb.size
            out[c][...] = u.reshape(shape)
            return out
    return None


def _at_bulk(sim, u: np.ndarray) -> np.ndarray:
    """A steady profile (on ghosted cell centres) for the current pressure gradient; with
    bulk-velocity driving, scaled to that bulk velocity over the interior (the steady state of
    the run, whatever its gradient now)."""
    d = sim.scene.driving
    if d.kind == "bulk_velocity":
        return u * (d.value / np.mean(u[(slice(1, -1),) * u.ndim]))
    return u


def write_profiles(sim, figures, folder: Path) -> list[Path]:
    exact = exact_velocity(sim)
    written = []
    for fig in figures:
        x, num = _line(sim, sim.fluid.velocity, fig)
        ex = _line(sim, exact, fig)[1] if exact is not None else np.full_like(num, np.nan)
        buf = io.StringIO()
        buf.write(f"# {fig.name}: {fig.component}-velocity along {fig.along} (m/s) at t = {sim.time:.4g} s, "
                  f"reference {getattr(getattr(sim.scene, 'reference', None), 'kind', 'none')}\n")
        buf.write(f"{fig.along},numerical,exact\n")
        for row in zip(x, num, ex):
            buf.write(",".join(repr(float(v)) for v in row) + "\n")
        path = Path(folder) / f"{fig.name}.csv"
        with atomic_path(path) as tmp:
            tmp.write_text(buf.getvalue())
        written.append(path)
    return written

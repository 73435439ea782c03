"""Aggregates cut from a dry packing: the sources an ``aggregate`` group reads, the cut, figures.

``read_packing(path)`` takes sphere centres and radii from

- a scene file (``.yaml``/``.yml``): its run folder ``runs/<name>`` (relative to the current
  directory, as ``ibmflow run`` writes it), the newest checkpoint in its checkpoint folder, else
  the last record of its particle series;
- a folder: the newest ``ckpt_*.h5`` in it or in its ``checkpoints/``, else its ``particles.h5``;
- a checkpoint (``ibmflow.output.checkpoint``): ``dem/particles/position`` and ``.../radius``
  (``particles/...`` in a run without interactions); the box and its periodic axes come from the
  scene stored in it;
- a particle series (``ibmflow.output.particle_series``): the last record of ``position`` and
  ``radius``; the box from ``scene.json`` beside it, when there is one;
- any other HDF5 file: datasets ``position`` (N, 3) and ``radius`` (N,) or a scalar, in metres, at
  the root or under ``particles/``; optional root attributes ``lengths`` (3, m) and ``periodic``
  (3 booleans) give the box it was made in.

``cut_packing`` keeps the spheres whose centres lie within the outer sphere (``mode="whole"``: the
spheres wholly inside), less those of the hollow core, across the periodic images of the packing's
box where it had periodic axes. Errors raise ``PackingError`` naming the group field at fault.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Packing", "Cut", "PackingError", "read_packing", "cut_packing", "random_rotation"]


class PackingError(ValueError):
    """A packing that cannot be read or cut; ``field`` is the group field at fault."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True, eq=False)
class Packing:
    position: np.ndarray  # (N, 3) m
    radius: np.ndarray  # (N,) m
    lengths: np.ndarray | None  # the box it was made in, when known
    periodic: tuple[bool, bool, bool]
    source: str  # what was read

    def __len__(self) -> int:
        return len(self.radius)


@dataclass(frozen=True, eq=False)
class Cut:
    offset: np.ndarray  # (n, 3) centres relative to the cut centre, packing axes
    radius: np.ndarray  # (n,)
    index: np.ndarray  # (n,) rows of the packing
    centre: np.ndarray  # the cut centre in the packing's frame
    packing: Packing
    solid_fraction: float  # sum of sphere volumes / outer sphere volume
    contacts: int  # pairs with surface gap <= tolerance
    max_overlap: float  # largest overlap of two spheres of the cut (m), 0 if none
    worst: tuple[int, int] | None  # the pair with it
    over_tolerance: int  # pairs overlapping by more than the tolerance

    @property
    def coordination_number(self) -> float:
        return 2.0 * self.contacts / len(self.radius)


def _path(text: str) -> Path:
    return Path(text).expanduser()


def _box_of_scene(scene: dict) -> tuple[np.ndarray | None, tuple[bool, bool, bool]]:
    dom = scene.get("domain") if isinstance(scene, dict) else None
    if not isinstance(dom, dict) or "lengths" not in dom:
        return None, (False, False, False)
    bnd = dom.get("boundaries") or {}
    periodic = tuple(isinstance(bnd.get(ax), dict) and bnd[ax].get("kind") == "periodic"
                     for ax in "xyz")
    return np.asarray(dom["lengths"], float), periodic  # type: ignore[return-value]


def _locate(text: str) -> tuple[str, Path]:
    """(kind, file): kind one of checkpoint, series, hdf5."""
    from ibmflow.output.checkpoint import list_checkpoints

    p = _path(text)
    if p.suffix in (".yaml", ".yml"):
        from ibmflow.config.loader import ConfigError, read_yaml

        try:
            data = read_yaml(p)
        except (ConfigError, OSError) as exc:
            raise PackingError("packing", f"cannot read the scene {p}: {exc}") from None
        name = data.get("name")
        if not isinstance(name, str) or not name:
            raise PackingError("packing", f"the scene {p} has no name, so no run folder to read")
        out = data.get("output") if isinstance(data.get("output"), dict) else {}
        ck, ps = (out.get(k) if isinstance(out.get(k), dict) else {}
                  for k in ("checkpoint", "particle_series"))
        run = Path("runs") / name
        folder = run / str(ck.get("folder", "checkpoints"))
        found = list_checkpoints(folder)
        if found:
            return "checkpoint", found[-1][1]
        series = run / str(ps.get("file", "particles.h5"))
        if series.is_file():
            return "series", series
        raise PackingError("packing", f"the scene {p} has no output to cut from: no checkpoint "
                                      f"(ckpt_*.h5) in {folder} "
                                      f"and no particle series {series}; run it first, e.g. "
                                      f"`ibmflow run {p} --set 'output.checkpoint={{}}'`")
    if p.is_dir():
        found = list_checkpoints(p) or list_checkpoints(p / "checkpoints")
        if found:
            return "checkpoint", found[-1][1]
        if (p / "particles.h5").is_file():
            return "series", p / "particles.h5"
        raise PackingError("packing", f"the folder {p} holds no checkpoint (ckpt_*.h5, also under "
                                      f"checkpoints/) and no particles.h5")
    if not p.exists():
        raise PackingError("packing", f"{p} does not exist (a scene, a run or checkpoint folder, "
                                      f"a checkpoint, a particle series or an HDF5 file of "
                                      f"position and radius; relative to the current directory)")
    import h5py

    from ibmflow.output.checkpoint import FORMAT as CKPT
    from ibmflow.output.particle_series import FORMAT as SERIES

    try:
        with h5py.File(p, "r") as f:
            fmt = f.attrs.get("format")
    except OSError:
        size = p.stat().st_size
        raise PackingError("packing", f"{p} is not an HDF5 file ({size} bytes)") from None
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    return {CKPT: "checkpoint", SERIES: "series"}.get(fmt, "hdf5"), p


def _checked(pos, rad, source: str) -> tuple[np.ndarray, np.ndarray]:
    pos = np.asarray(pos, float)
    rad = np.asarray(rad, float)
    if pos.ndim != 2 or pos.shape[1] != 3 or len(pos) == 0:
        raise PackingError("packing", f"{source}: position has shape {pos.shape}, not (N, 3) with "
                                      f"N >= 1")
    if rad.ndim == 0:
        rad = np.full(len(pos), float(rad))
    if rad.shape != (len(pos),):
        raise PackingError("packing", f"{source}: radius has shape {rad.shape}, position "
                                      f"{pos.shape}: one radius per sphere (or one for all)")
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rad))) or np.any(rad <= 0):
        raise PackingError("packing", f"{source}: positions must be finite and radii finite and "
                                      f"> 0")
    return pos, rad


def _read(kind: str, p: Path) -> Packing:
    import h5py

    lengths, periodic = None, (False, False, False)
    if kind == "checkpoint":
        with h5py.File(p, "r") as f:
            for pre in ("dem/particles", "particles"):
                if f"{pre}/position" in f and f"{pre}/radius" in f:
                    pos, rad = f[f"{pre}/position"][()], f[f"{pre}/radius"][()]
                    break
            else:
                raise PackingError("packing", f"the checkpoint {p} holds no particles")
            scene = f.attrs.get("scene")
        if scene is not None:
            lengths, periodic = _box_of_scene(json.loads(scene))
        source = f"checkpoint {p}"
    elif kind == "series":
        from ibmflow.output.particle_series import read_particle_series

        s = read_particle_series(p)
        if "position" not in s:
            raise PackingError("packing", f"the particle series {p} does not record position")
        if len(s["step"]) == 0:
            raise PackingError("packing", f"the particle series {p} holds no record yet")
        pos, rad = s["position"][-1], s["radius"]
        scene_json = p.parent / "scene.json"
        if scene_json.is_file():
            try:
                lengths, periodic = _box_of_scene(json.loads(scene_json.read_text()))
            except (ValueError, OSError):
                pass
        source = f"particle series {p} (step {int(s['step'][-1])})"
    else:
        with h5py.File(p, "r") as f:
            for pre in ("", "particles/"):
                if f"{pre}position" in f and f"{pre}radius" in f:
                    pos, rad = f[f"{pre}position"][()], f[f"{pre}radius"][()]
                    break
            else:
                raise PackingError("packing", f"{p} has no datasets position (N, 3) and radius "
                                              f"(N,), at the root or under particles/")
            if "lengths" in f.attrs:
                lengths = np.asarray(f.attrs["lengths"], float).reshape(3)
                per = f.attrs.get("periodic", (False, False, False))
                periodic = tuple(bool(v) for v in np.asarray(per).reshape(3))
        source = f"HDF5 file {p}"
    pos, rad = _checked(pos, rad, source)
    if lengths is not None and not (np.all(np.isfinite(lengths)) and np.all(lengths > 0)):
        lengths, periodic = None, (False, False, False)
    if lengths is None:
        periodic = (False, False, False)
    return Packing(pos, rad, lengths, periodic, source)  # type: ignore[arg-type]


@functools.lru_cache(maxsize=16)
def _read_cached(kind: str, file: str, stamp: tuple) -> Packing:
    return _read(kind, Path(file))


def _stamp(p: Path) -> tuple | None:
    try:
        st = p.stat()
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def read_packing(path: str) -> Packing:
    """The spheres of a dry packing (see the module docstring for the sources); read again
    when the file (or a series' scene.json) changed."""
    kind, p = _locate(path)
    stamp = (_stamp(p), _stamp(p.parent / "scene.json") if kind == "series" else None)
    try:
        return _read_cached(kind, str(p.resolve()), stamp)
    except PackingError:
        raise
    except (OSError, KeyError, ValueError) as exc:
        raise PackingError("packing", f"cannot read {p}: {exc}") from None


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def cut_packing(pk: Packing, outer: float, inner: float | None = None, centre=None,
                mode: str = "centre", tolerance: float = 0.0) -> Cut:
    """The spheres of ``pk`` in the sphere of diameter ``outer`` about ``centre`` (default the
    packing's centre of mass at uniform density), less the core of diameter ``inner``."""
    R = 0.5 * outer
    Ri = 0.5 * inner if inner is not None else None
    pos, rad = pk.position.copy(), pk.radius
    per = [bool(pk.periodic[a]) and pk.lengths is not None for a in range(3)]
    for a in range(3):
        if per[a]:
            pos[:, a] %= pk.lengths[a]
    vol = rad**3
    c = (np.asarray(centre, float) if centre is not None
         else (vol[:, None] * pos).sum(axis=0) / vol.sum())
    slack = 1e-9 * outer
    for a, ax in enumerate("xyz"):
        if per[a]:
            L = float(pk.lengths[a])
            if outer > L + slack:
                raise PackingError("outer_diameter", (
                    f"{outer:g} m is larger than the packing's periodic box along {ax} ({L:g} m, "
                    f"{pk.source}): the aggregate would hold a sphere and its own periodic image; "
                    f"cut it from a wider packing"))
            continue
        lo, hi = float(np.min(pos[:, a] - rad)), float(np.max(pos[:, a] + rad))
        if c[a] - R < lo - slack or c[a] + R > hi + slack:
            raise PackingError("outer_diameter", (
                f"{outer:g} m is larger than the packing it is cut from ({pk.source}, "
                f"{len(pk)} spheres): about the centre {_fmt(c)} m the outer sphere spans "
                f"{c[a] - R:.4g} to {c[a] + R:.4g} m along {ax}, the packing {lo:.4g} to "
                f"{hi:.4g} m ({hi - lo:.4g} m); lower outer_diameter, move centre or cut from a "
                f"larger packing"))
    shifts = [np.array([0.0])] * 3
    for a in range(3):
        if per[a]:
            L = float(pk.lengths[a])
            shifts[a] = np.array([-L, 0.0, L])
    grid = np.array(np.meshgrid(*shifts, indexing="ij")).reshape(3, -1).T
    pts = (pos[None, :, :] + grid[:, None, :]).reshape(-1, 3)
    rr = np.tile(rad, len(grid))
    idx = np.tile(np.arange(len(rad)), len(grid))
    d = pts - c
    dist = np.sqrt((d * d).sum(axis=1))
    keep = dist <= R if mode == "centre" else dist + rr <= R
    n_outer = int(np.count_nonzero(keep))
    if Ri is not None:
        keep &= dist >= Ri if mode == "centre" else dist - rr >= Ri
    if not np.any(keep):
        what = (f"outer_diameter {outer:g} m" + (f" less the core of inner_diameter {inner:g} m"
                                                 f" ({n_outer} spheres before hollowing)"
                                                 if inner is not None else ""))
        field = "inner_diameter" if inner is not None and n_outer else "outer_diameter"
        raise PackingError(field, (
            f"the aggregate is empty: no sphere of the packing ({pk.source}, {len(pk)} spheres "
            f"of radius {rad.min():.4g} to {rad.max():.4g} m) has its "
            f"{'centre' if mode == 'centre' else 'whole body'} in the {what} about "
            f"{_fmt(c)} m"))
    off, r, ix = d[keep], rr[keep], idx[keep]
    solid = float(np.sum(4.0 / 3.0 * math.pi * r**3)) / (math.pi / 6.0 * outer**3)
    contacts, over, max_ov, worst = 0, 0, 0.0, None
    if len(r) > 1:
        from scipy.spatial import cKDTree

        pairs = cKDTree(off).query_pairs(2.0 * float(r.max()) + max(tolerance, 0.0),
                                         output_type="ndarray")
        if len(pairs):
            dd = off[pairs[:, 0]] - off[pairs[:, 1]]
            gap = np.sqrt((dd * dd).sum(axis=1)) - r[pairs[:, 0]] - r[pairs[:, 1]]
            contacts = int(np.count_nonzero(gap <= tolerance))
            over = int(np.count_nonzero(-gap > tolerance))
            q = int(np.argmin(gap))
            if gap[q] < 0:
                max_ov, worst = float(-gap[q]), (int(pairs[q, 0]), int(pairs[q, 1]))
    return Cut(off, r, ix, c, pk, solid, contacts, max_ov, worst, over)


def random_rotation(seed: int) -> np.ndarray:
    """A rotation matrix drawn uniformly on SO(3) (a normalised Gaussian quaternion), seeded."""
    q = np.random.default_rng(seed).normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

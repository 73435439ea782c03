"""Stream a run to Rerun (rerun-sdk 0.41, extra ``viz``): particles, field slices, time series.

Entities: ``domain`` (static box), ``particles`` (points or ellipsoids with their radii, coloured
by speed), ``particles/arrows/<quantity>`` (optional: velocity, hydro_force, contact_force),
``slices/<field>_<axis><percent>`` (a plane of a field as a float32 ``DepthImage`` with the
viridis colour map and a range fixed for the run, so colours compare across steps and the viewer
shows each cell's value), ``diagnostics/<name>`` (scalar time series named with their units,
e.g. ``kinetic_energy (m^2/s^2)``). Timelines: ``step`` (sequence) and ``sim_time``
(duration, in seconds; Rerun keeps nanoseconds). A ``.rrd`` file is recorded under a temporary
name and renamed when the run ends, so the file is either complete or absent. A viewer that
cannot be reached, or a stream that fails, costs a warning and the stream, never the run or its
other outputs.
"""

from __future__ import annotations

import os
import sys
import uuid
import warnings
from pathlib import Path

import numpy as np

from ibmflow.output.colormap import colorize
from ibmflow.output.particles import particle_state
from ibmflow.output.scalars import default_quantities, label
from ibmflow.output.slices import field_plane, plane_image

DEFAULT_CONNECT = "rerun+http://127.0.0.1:9876/proxy"
FLUSH_SECONDS = 5.0


class MissingExtra(ImportError):
    """An output section needs an optional package that is not installed."""


def parse_target(target: str) -> tuple[str, str | None]:
    """``spawn`` -> ('spawn', None); ``connect[=ADDR]`` -> ('connect', ADDR); else ('file', path)."""
    if target == "spawn":
        return "spawn", None
    if target == "connect" or target.startswith("connect="):
        addr = target.partition("=")[2] or DEFAULT_CONNECT
        return "connect", addr
    return "file", target


def _unreachable(url: str) -> str:
    """Why no viewer answers at ``url`` (empty: one does), from one TCP connect of 1 s."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(url.replace("rerun+", "", 1))
    try:
        socket.create_connection((parts.hostname or "127.0.0.1", parts.port or 9876),
                                 timeout=1.0).close()
    except OSError as exc:
        return f"no viewer answers there: {exc.strerror or exc}"
    return ""


_ARROW_COLOURS = {"velocity": (255, 255, 255), "hydro_force": (255, 140, 0),
                  "contact_force": (220, 40, 40)}


def _arrow_quantities(cfg, sim) -> list[str]:
    """The arrows asked for that the scene has (hydro_force: a fluid; contact_force: a DEM)."""
    have = {"velocity": True, "hydro_force": getattr(sim, "forcing", None) is not None,
            "contact_force": getattr(sim, "dem", None) is not None}
    need = {"hydro_force": "fluid", "contact_force": "interactions"}
    for q in cfg.arrows:
        if not have[q]:
            warnings.warn(f"output.rerun.arrows: {q} left out: the scene has no {need[q]}",
                          stacklevel=3)
    return [q for q in cfg.arrows if have[q]]


class RerunStream:
    def __init__(self, sim, cfg, target: str, out_dir: Path | None, cache, recording_id: str):
        try:
            import rerun as rr
        except ImportError as exc:
            raise MissingExtra(f"Rerun output needs rerun-sdk 0.41 (pip install 'ibmflow[viz]'): "
                               f"{exc}") from exc

        self.rr = rr
        self.cfg = cfg
        self.cache = cache
        self.scalars = default_quantities(cfg, "scalars", sim)
        self.ranges: dict[str, tuple[float, float]] = {}  # fixed colour range of each slice
        self.arrows = _arrow_quantities(cfg, sim)
        self.arrow_scale: dict[str, float] = {}
        self.rec = rr.RecordingStream("ibmflow", recording_id=recording_id)
        kind, arg = parse_target(target)
        self.kind = kind
        self.failed = False
        self.final_path: Path | None = None
        self.tmp_path: Path | None = None
        if kind == "spawn":
            self.rec.spawn()
        elif kind == "connect":
            reason = _unreachable(arg)
            if reason:
                self._give_up(f"to {arg}", RuntimeError(reason))
                self.last_step = -1
                return
            self.rec.connect_grpc(arg)
        else:
            p = Path(arg)
            if not p.is_absolute() and out_dir is not None:
                p = Path(out_dir) / p
            p.parent.mkdir(parents=True, exist_ok=True)
            self.final_path = p
            self.tmp_path = p.with_name(f".{p.name}.{uuid.uuid4().hex[:8]}.partial")
            self.rec.save(self.tmp_path)
        self._log_static(sim)
        self.last_step = -1

    def _log_static(self, sim) -> None:
        rr, rec = self.rr, self.rec
        L = np.array(sim.grid.lengths)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("domain", rr.Boxes3D(centers=[L / 2], half_sizes=[L / 2]), static=True)
        for name in self.scalars:
            rec.log(f"diagnostics/{name}", rr.SeriesLines(names=label(name)), static=True)

    def _give_up(self, what: str, exc: Exception) -> None:
        msg = f"Rerun stream {what} failed ({exc}); the run goes on without it"
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
        print(f"warning: {msg}", file=sys.stderr)
        self.failed = True

    def __call__(self, sim) -> None:
        if sim.step_count == self.last_step or self.failed:
            return
        try:
            self._log(sim)
        except Exception as exc:  # a viewer or sink failure is not the run's
            self._give_up("logging", exc)

    def _log(self, sim) -> None:
        rr, rec = self.rr, self.rec
        rec.set_time("step", sequence=sim.step_count)
        rec.set_time("sim_time", duration=sim.time)
        for name, value in self.cache.get(sim, self.scalars).items():
            if value is not None:
                rec.log(f"diagnostics/{name}", rr.Scalars(value))
        p = particle_state(sim)
        if p is not None:
            colours = colorize(np.linalg.norm(p.velocity, axis=1))
            if self.cfg.particles == "ellipsoids":
                rec.log("particles", rr.Ellipsoids3D(centers=p.position,
                                                     half_sizes=np.repeat(p.radius[:, None], 3, 1),
                                                     colors=colours, fill_mode="solid"))
            else:
                rec.log("particles", rr.Points3D(p.position, radii=p.radius, colors=colours))
            for q in self.arrows:
                self._log_arrows(sim, p, q)
        for s in self.cfg.slices:
            plane = field_plane(sim, s.field, "xyz".index(s.axis), s.position)
            if plane is None:
                continue
            name = f"slices/{s.field}_{s.axis}{round(100 * s.position)}"
            img = np.ascontiguousarray(plane_image(plane), dtype=np.float32)
            rec.log(name, rr.DepthImage(img, colormap="viridis",
                                        depth_range=self._range(name, s, img)))
        self.last_step = sim.step_count

    def _range(self, name: str, s, img: np.ndarray) -> tuple[float, float]:
        """The slice's colour range: ``range``, else its min and max at the first log that has a
        spread, kept for the rest of the run."""
        if s.range is not None:
            return tuple(s.range)
        if s.field == "solid_fraction":
            return (0.0, 1.0)
        if name in self.ranges:
            return self.ranges[name]
        finite = img[np.isfinite(img)]
        lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 0.0)
        if hi > lo:
            self.ranges[name] = (lo, hi)
            return lo, hi
        return lo, lo + (abs(lo) or 1.0)  # a uniform plane: not yet a range to keep

    def _log_arrows(self, sim, p, q: str) -> None:
        """Arrows of ``q`` at the particle centres; the longest at the first log with any is two
        largest diameters, and that scale (m per unit of ``q``) is kept and logged."""
        from ibmflow.output.particle_series import UNITS, _values

        vec = np.asarray(_values(sim, q), dtype=float)
        if q not in self.arrow_scale:
            top = float(np.max(np.linalg.norm(vec, axis=1))) if len(vec) else 0.0
            if not (top > 0 and np.isfinite(top)):
                return
            self.arrow_scale[q] = scale = 4.0 * float(np.max(p.radius)) / top
            self.rec.log(f"particles/arrows/{q}",
                         self.rr.AnyValues(arrow_scale=scale,
                                           arrow_scale_unit=f"m per {UNITS[q]}"), static=True)
        self.rec.log(f"particles/arrows/{q}",
                     self.rr.Arrows3D(origins=p.position, vectors=vec * self.arrow_scale[q],
                                      colors=_ARROW_COLOURS[q]))

    def close(self, sim, ok: bool) -> None:
        if ok:
            self(sim)
        if self.failed and self.kind == "connect" and self.tmp_path is None:
            return
        try:
            # a viewer that never answered gets FLUSH_SECONDS, not the sdk's endless wait
            self.rec.flush(timeout_sec=FLUSH_SECONDS if self.kind == "connect" else 1e38)
            self.rec.disconnect()
        except Exception as exc:
            if not self.failed:
                self._give_up("closing", exc)
        if self.tmp_path is not None and self.tmp_path.exists():
            os.replace(self.tmp_path, self.final_path)

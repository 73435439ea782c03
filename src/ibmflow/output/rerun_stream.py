"""Stream a run to Rerun (rerun-sdk 0.41, extra ``viz``): particles, field slices, time series.

Entities: ``domain`` (static box), ``particles`` (points or ellipsoids with their radii, coloured
by speed), ``slices/<field>_<axis><percent>`` (a colour-mapped image of a plane of a field),
``diagnostics/<name>`` (scalar time series). Timelines: ``step`` (sequence) and ``sim_time``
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
        for name in self.cfg.scalars:
            rec.log(f"diagnostics/{name}", rr.SeriesLines(names=name), static=True)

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
        for name, value in self.cache.get(sim, self.cfg.scalars).items():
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
        for s in self.cfg.slices:
            plane = field_plane(sim, s.field, "xyz".index(s.axis), s.position)
            if plane is None:
                continue
            lo, hi = s.range if s.range is not None else (None, None)
            img = colorize(plane_image(plane), lo, hi)
            rec.log(f"slices/{s.field}_{s.axis}{round(100 * s.position)}", rr.Image(img))
        self.last_step = sim.step_count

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

"""Checkpoints: the full state of a run in one HDF5 file, written atomically.

A checkpoint holds ``Simulation.state_dict()`` (fields on their native faces, time-stepper state,
particles, contact history, coupling and stage, step and time) as datasets whose names are the dict keys
(``fluid/u`` becomes group ``fluid``, dataset ``u``), plus attributes: the normalised scene
(JSON), the ibmflow version, the run id and the thread count. Values are stored exactly (float64
arrays, 0-d scalars), so a restart continues bitwise. The file is written to a temporary name and
renamed (``ibmflow.output.atomic``), so a crash never leaves half a checkpoint.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from ibmflow.output.atomic import atomic_path, ensure_space

FORMAT = "ibmflow-checkpoint-1"
_NAME = re.compile(r"^ckpt_(\d{9})\.h5$")


def checkpoint_name(step: int) -> str:
    return f"ckpt_{step:09d}.h5"


def write_checkpoint(path: str | Path, state: dict[str, Any], meta: dict[str, Any] | None = None) -> Path:
    """Write ``state`` (flat dict, '/'-separated keys) to ``path`` atomically; return the path."""
    import h5py

    path = Path(path)
    ensure_space(path.parent, sum(np.asarray(v).nbytes for v in state.values()
                                  if not isinstance(v, str)) + len(json.dumps(meta or {},
                                                                              default=str)))
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = FORMAT
            for k, v in (meta or {}).items():
                f.attrs[k] = v if isinstance(v, (str, int, float)) else json.dumps(v)
            for key, value in state.items():
                if isinstance(value, str):
                    f.create_dataset(key, data=value, dtype=h5py.string_dtype())
                else:
                    f.create_dataset(key, data=np.asarray(value))
            f.flush()  # a write error raises here, before the rename, not in a destructor
    return path


def _open(path: Path):
    import h5py

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        size = path.stat().st_size if path.exists() else 0
        raise ValueError(f"{path} is not a readable checkpoint ({size} bytes; HDF5 says: "
                         f"{str(exc).split('(', 1)[-1].rstrip(')')}): empty, cut short or not "
                         f"HDF5; give an earlier checkpoint") from None
    if f.attrs.get("format") != FORMAT:
        fmt = f.attrs.get("format")
        f.close()
        raise ValueError(f"{path} is not an ibmflow checkpoint (format {fmt!r})")
    return f


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Return (state, meta) of a checkpoint; 0-d datasets come back as numpy scalars."""
    import h5py

    path = resolve_checkpoint(path)
    state: dict[str, Any] = {}
    with _open(path) as f:
        meta = dict(f.attrs)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                if h5py.check_string_dtype(obj.dtype) is not None:
                    state[name] = obj.asstr()[()]
                else:
                    state[name] = obj[()]

        f.visititems(visit)
    return state, meta


# what a restart may change: when to stop, what to write, how to average (not the physics)
RESTART_MAY_CHANGE = ("name", "description", "output", "averaging", "time.end", "time.steps",
                      "time.steady_tolerance")


def scene_differences(stored: Any, current: Any, where: str = "") -> list[str]:
    """Dotted paths where two normalised scenes differ, with both values."""
    if where in RESTART_MAY_CHANGE:
        return []
    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for k in list(stored) + [k for k in current if k not in stored]:
            out += scene_differences(stored.get(k), current.get(k), f"{where}.{k}" if where else k)
        return out
    if stored != current:
        def short(v):
            t = json.dumps(v)
            return t if len(t) <= 60 else t[:57] + "..."
        return [f"{where}: checkpoint {short(stored)}, scene {short(current)}"]
    return []


def check_restart(path: str | Path, scene, allow_changes: bool = False) -> tuple[Path, list[str]]:
    """The checkpoint a restart reads, and the scene changes it accepts; refuses a file that is
    no checkpoint and, unless ``allow_changes``, one written by a different scene."""
    path = resolve_checkpoint(path)
    with _open(path) as f:
        stored = f.attrs.get("scene")
    diffs = []
    if stored is not None:
        diffs = scene_differences(json.loads(stored), json.loads(json.dumps(
            scene.model_dump(mode="json"))))
    if diffs and not allow_changes:
        listed = "; ".join(diffs[:8]) + (f"; and {len(diffs) - 8} more" if len(diffs) > 8 else "")
        raise ValueError(f"it was written by a different scene: {listed} (give "
                         f"--allow-scene-change to continue with the new values)")
    return path, diffs


def list_checkpoints(folder: str | Path) -> list[tuple[int, Path]]:
    """(step, path) of the numbered checkpoints in ``folder``, oldest first."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    found = [(int(m.group(1)), p) for p in folder.iterdir() if (m := _NAME.match(p.name))]
    return sorted(found)


def resolve_checkpoint(path: str | Path) -> Path:
    """A checkpoint file, or the newest numbered checkpoint in a folder (a run folder's
    ``checkpoints/`` is looked into too)."""
    p = Path(path)
    if p.is_dir():
        found = list_checkpoints(p) or list_checkpoints(p / "checkpoints")
        if not found:
            raise FileNotFoundError(f"no checkpoint (ckpt_*.h5) in {p}")
        return found[-1][1]
    if not p.exists():
        raise FileNotFoundError(f"checkpoint {p} does not exist")
    return p


class CheckpointWriter:
    """Scheduled checkpoints ``folder/ckpt_<step>.h5``, keeping the ``keep`` newest.

    Checkpoints past the run's starting step (left by an earlier or interrupted run) and
    half-written temporary files are removed first, so they are never mistaken for the newest."""

    def __init__(self, folder: Path, keep: int, meta: dict[str, Any], start_step: int = 0,
                 before=None):
        self.folder = Path(folder)
        self.before = before  # called first: the block writers write out what they hold
        self.keep = keep
        self.meta = meta
        self.last_step = -1
        for step, old in list_checkpoints(self.folder):
            if step > start_step:
                old.unlink(missing_ok=True)
        if self.folder.is_dir():
            for tmp in self.folder.glob(".ckpt_*.tmp"):  # a write a kill interrupted
                tmp.unlink(missing_ok=True)

    def __call__(self, sim) -> None:
        if sim.step_count == self.last_step:
            return
        if self.before is not None:
            self.before()
        write_checkpoint(self.folder / checkpoint_name(sim.step_count), sim.state_dict(), self.meta)
        self.last_step = sim.step_count
        for _, old in list_checkpoints(self.folder)[:-self.keep]:
            old.unlink(missing_ok=True)

    def close(self, sim, ok: bool) -> None:
        if ok:
            self(sim)  # the final state, so a finished run can be extended

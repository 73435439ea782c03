"""Checkpoints: the full state of a run in one HDF5 file, written atomically.

A checkpoint holds ``Simulation.state_dict()`` (fields on their native faces, time-stepper state,
particles, contact history, RNG state, step and time) as datasets whose names are the dict keys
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

from ibmflow.output.atomic import atomic_path

FORMAT = "ibmflow-checkpoint-1"
_NAME = re.compile(r"^ckpt_(\d{9})\.h5$")


def checkpoint_name(step: int) -> str:
    return f"ckpt_{step:09d}.h5"


def write_checkpoint(path: str | Path, state: dict[str, Any], meta: dict[str, Any] | None = None) -> Path:
    """Write ``state`` (flat dict, '/'-separated keys) to ``path`` atomically; return the path."""
    import h5py

    path = Path(path)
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
    return path


def read_checkpoint(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """Return (state, meta) of a checkpoint; 0-d datasets come back as numpy scalars."""
    import h5py

    path = resolve_checkpoint(path)
    state: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path} is not an ibmflow checkpoint (format {f.attrs.get('format')!r})")
        meta = dict(f.attrs)

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                if h5py.check_string_dtype(obj.dtype) is not None:
                    state[name] = obj.asstr()[()]
                else:
                    state[name] = obj[()]

        f.visititems(visit)
    return state, meta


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

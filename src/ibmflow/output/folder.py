"""The run folder: one run at a time, and no earlier results lost by accident.

``lock_folder`` holds an exclusive ``flock`` on ``DIR/.ibmflow.lock`` for the whole run (the
kernel drops it when the process ends, also on kill -9), so a second run given the same
``--out`` is refused instead of writing over the first. ``earlier_outputs`` lists what an
earlier run left; a fresh run (no ``--restart``) into such a folder is refused unless asked to
clear it (``--overwrite``), and then only those outputs are removed.
"""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from pathlib import Path

LOCK = ".ibmflow.lock"
_FILES = ("scene.json", "summary.json", "timeseries.csv", "timeseries.png", "particles.png",
          "recording.rrd")
_DIRS = ("checkpoints", "snapshots", "profiles")


class FolderInUse(RuntimeError):
    pass


@contextmanager
def lock_folder(folder: Path):
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
            raise FolderInUse(f"{folder} is in use by another run (pid {holder}); give another "
                              f"--out or wait for it to end") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


def earlier_outputs(folder: Path, scene) -> list[Path]:
    """What a run writes that is already in ``folder``."""
    if not folder.is_dir():
        return []
    out = getattr(scene, "output", None)
    names = set(_FILES) | set(_DIRS)
    for section in ("hdf5", "checkpoint"):
        sec = getattr(out, section, None)
        if sec is not None:
            names.add(sec.folder)
    ps = getattr(out, "particle_series", None)
    if ps is not None:
        names |= {ps.file, str(Path(ps.file).with_suffix(".xdmf"))}
    names |= {"particles.h5", "particles.xdmf"}
    return sorted(folder / n for n in names if (folder / n).exists())


def clear(paths: list[Path]) -> None:
    for p in paths:
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink(missing_ok=True)


def remove_temporaries(folder: Path) -> list[Path]:
    """Temporary files of atomic writes (``.<name>.<random>.tmp``) a killed run left in the run
    folder and its sub-folders; the caller holds the folder's lock, so no run is writing them."""
    gone = []
    for p in list(folder.glob(".*.tmp")) + list(folder.glob("*/.*.tmp")):
        if p.is_file():
            p.unlink(missing_ok=True)
            gone.append(p)
    return gone

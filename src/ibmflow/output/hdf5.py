"""HDF5 snapshots: one file per snapshot (written atomically) and the XDMF sidecar.

``folder/snap_<step>.h5`` holds, in SI units, ``velocity`` (nz, ny, nx, 3): the velocity
interpolated to cell centres; ``pressure`` (nz, ny, nx): the dynamic pressure in Pa at cell
centres; and, with particles, ``particles/{position, radius, velocity, angular_velocity}``.
The arrays are stored z-slowest (the transpose of the solver's (x, y, z) order) because that is
the order XDMF's ``3DCoRectMesh`` reads. Their dimensions carry HDF5 dimension scales: ``z``,
``y``, ``x`` (the cell-centre coordinates, m) and, for velocity, ``component``, so that xarray
(engine h5netcdf) and other readers find the coordinates. Attributes: step, time, cells, lengths.
``folder/snapshots.xdmf`` lists every snapshot in one temporal collection.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ibmflow.output.atomic import atomic_path, ensure_space
from ibmflow.output.particles import particle_state
from ibmflow.output.xdmf import SnapshotEntry, write_xdmf

_NAME = re.compile(r"^snap_(\d{9})\.h5$")


def _write_scales(f, grid) -> None:
    """Datasets ``x``, ``y``, ``z`` (cell centres, m) and ``component`` (0, 1, 2: x, y, z) as
    HDF5 dimension scales."""
    for a, ax in enumerate("xyz"):
        d = f.create_dataset(ax, data=grid.centres(a)[1:-1])
        d.attrs.update({"units": "m", "long_name": f"cell centre {ax}"})
        d.make_scale(ax)
    c = f.create_dataset("component", data=np.arange(3, dtype=np.int64))
    c.attrs["long_name"] = "velocity component: 0 x, 1 y, 2 z"
    c.make_scale("component")


def _attach(d, dims) -> None:
    for i, name in enumerate(dims):
        d.dims[i].attach_scale(d.file[name])
        d.dims[i].label = name


class Hdf5Writer:
    def __init__(self, folder: Path, fields, particles: bool, sim):
        self.folder = Path(folder)
        self.fields = tuple(fields) if sim.fluid is not None else ()
        self.particles = particles
        self.cells, self.spacing = sim.grid.cells, sim.grid.spacing
        self.xdmf = self.folder / "snapshots.xdmf"
        self.entries: list[SnapshotEntry] = self._existing(sim.step_count)

    def _existing(self, step: int) -> list[SnapshotEntry]:
        """Snapshots an interrupted run left up to ``step`` (a restart keeps them); later ones,
        and all of them for a run from step 0, are removed."""
        import h5py

        found = []
        if not self.folder.is_dir():
            return found
        for p in sorted(self.folder.iterdir()):
            m = _NAME.match(p.name)
            if not m:
                continue
            if step == 0 or int(m.group(1)) > step:
                p.unlink()
                continue
            with h5py.File(p, "r") as f:
                n = len(f["particles/radius"]) if "particles" in f else 0
                found.append(SnapshotEntry(int(f.attrs["step"]), float(f.attrs["time"]), p.name,
                                           tuple(k for k in ("velocity", "pressure") if k in f), n))
        return found

    def __call__(self, sim) -> None:
        import h5py

        if self.entries and self.entries[-1].step == sim.step_count:
            return
        name = f"snap_{sim.step_count:09d}.h5"
        p = particle_state(sim) if self.particles else None
        nbytes = 8 * sim.grid.ncells * (3 * ("velocity" in self.fields) + ("pressure" in self.fields))
        ensure_space(self.folder, nbytes + (0 if p is None else 80 * len(p.radius)))
        with atomic_path(self.folder / name) as tmp:
            with h5py.File(tmp, "w") as f:
                f.attrs.update({"step": sim.step_count, "time": sim.time, "cells": sim.grid.cells,
                                "lengths": sim.grid.lengths})
                if self.fields:
                    _write_scales(f, sim.grid)
                if "velocity" in self.fields:
                    u = sim.fluid.cell_centred_velocity()  # (3, nx, ny, nz)
                    f.create_dataset("velocity", data=np.ascontiguousarray(u.transpose(3, 2, 1, 0)))
                    f["velocity"].attrs["units"] = "m/s"
                    _attach(f["velocity"], ("z", "y", "x", "component"))
                if "pressure" in self.fields:
                    pr = sim.fluid.phi * sim.rho
                    f.create_dataset("pressure", data=np.ascontiguousarray(pr.transpose(2, 1, 0)))
                    f["pressure"].attrs["units"] = "Pa"
                    _attach(f["pressure"], ("z", "y", "x"))
                if p is not None:
                    g = f.create_group("particles")
                    for k in ("position", "radius", "velocity", "angular_velocity"):
                        g.create_dataset(k, data=getattr(p, k))
                f.flush()  # a write error raises here, before the rename, not in a destructor
        self.entries.append(SnapshotEntry(sim.step_count, sim.time, name, self.fields,
                                          0 if p is None else len(p.radius)))
        write_xdmf(self.xdmf, self.entries, self.cells, self.spacing)

    def close(self, sim, ok: bool) -> None:
        if ok:
            self(sim)  # the final state, whatever the schedule

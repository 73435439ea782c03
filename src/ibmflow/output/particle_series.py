"""Particle trajectories: one HDF5 file of extendable datasets, appended in blocks.

``particles.h5`` holds

- ``time`` (n,) in s and ``step`` (n,): the time axis (a dimension scale);
- ``particle_id`` (m,): the recorded particles' indices (a dimension scale), ``radius`` (m,) in m;
- one dataset per quantity, (n, m, 3) float64, with its ``units`` attribute: ``position`` (m),
  ``velocity`` (m/s), ``angular_velocity`` (rad/s), ``hydro_force`` (N), ``hydro_torque`` (N m),
  ``contact_force`` (N) and ``contact_torque`` (N m). The hydrodynamic force and torque are those
  of the step that ends at ``time`` (seed eqs. 70–71); the contact force and torque are the
  interaction models' total at the last DEM sub-step.

The file is open in HDF5's single-writer/multiple-reader mode while the run goes on, so
``read_particle_series`` (and ``h5py.File(path, "r", swmr=True)``) reads it at any time, also
after a crash. Blocks (``ibmflow.output.blocks``) are appended quantities first, then ``time``,
then ``step``, whose unwritten rows read -1: a reader keeps the rows whose step is set, so it
sees whole blocks. A restart rewrites the file once, atomically, with the rows up to its
checkpoint's step, and appends from there. ``particles.xdmf`` beside it lists every record as a
Polyvertex grid (hyperslabs of the datasets) for ParaView; it is rewritten at each checkpoint
and at the end of the run, and ``write_particle_xdmf`` rewrites it from the file.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ibmflow.output.atomic import atomic_path, ensure_space
from ibmflow.output.blocks import BlockBuffer

FORMAT = "ibmflow-particles-1"
UNITS = {"position": "m", "velocity": "m/s", "angular_velocity": "rad/s", "hydro_force": "N",
         "hydro_torque": "N m", "contact_force": "N", "contact_torque": "N m"}
_CHUNK_BYTES = 1 << 18  # about 256 KiB per chunk


def available_quantities(scene) -> list[str]:
    """The quantities a scene can record: motion always; hydrodynamics with a fluid; contact
    force and torque with interactions."""
    out = ["position", "velocity", "angular_velocity"]
    if scene.fluid is not None:
        out += ["hydro_force", "hydro_torque"]
    if getattr(scene, "interactions", None):
        out += ["contact_force", "contact_torque"]
    return out


def _values(sim, name: str) -> np.ndarray:
    st = sim.particles
    if name in ("position", "velocity", "angular_velocity"):
        return getattr(st, name)
    if name in ("hydro_force", "hydro_torque"):
        return getattr(sim.forcing, name)
    fc, tc = sim.dem.contact_force()
    return fc if name == "contact_force" else tc


def _valid_rows(f) -> int:
    """Rows a reader may use: set ``step`` entries (a block's last write), no more than any
    dataset holds."""
    step = f["step"][()]
    n = int(np.count_nonzero(step >= 0))
    for q in f.attrs["quantities"]:
        n = min(n, f[str(q)].shape[0])
    return min(n, f["time"].shape[0])


def read_particle_series(path: str | Path) -> dict[str, np.ndarray]:
    """``time``, ``step``, ``particle_id``, ``radius`` and each recorded quantity (n, m, 3) of a
    particle series, readable while the run writes it or after it crashed."""
    import h5py

    with h5py.File(path, "r", swmr=True) as f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path} is not an ibmflow particle series (format "
                             f"{f.attrs.get('format')!r})")
        n = _valid_rows(f)
        out = {"time": f["time"][:n], "step": f["step"][:n], "particle_id": f["particle_id"][()],
               "radius": f["radius"][()]}
        for q in f.attrs["quantities"]:
            out[str(q)] = f[str(q)][:n]
    return out


def _create(path: Path, ids, radius, quantities, rows: dict | None, meta: dict) -> None:
    """A new series file at ``path`` (atomically), holding ``rows`` (a read series) if given."""
    import h5py

    m = len(ids)
    n = 0 if rows is None else len(rows["step"])
    per_row = max(1, m * 3 * 8)
    chunk_rows = int(max(1, min(1024, _CHUNK_BYTES // per_row)))
    chunk_m = m if per_row <= _CHUNK_BYTES else max(1, _CHUNK_BYTES // 24)
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w", libver="latest") as f:
            f.attrs.update({"format": FORMAT, "quantities": list(quantities), **meta})
            t = f.create_dataset("time", shape=(n,), maxshape=(None,), chunks=(1024,),
                                 dtype="f8")
            t.attrs["units"] = "s"
            s = f.create_dataset("step", shape=(n,), maxshape=(None,), chunks=(1024,),
                                 dtype="i8", fillvalue=-1)
            pid = f.create_dataset("particle_id", data=np.asarray(ids, dtype=np.int64))
            r = f.create_dataset("radius", data=radius)
            r.attrs["units"] = "m"
            t.make_scale("time")
            pid.make_scale("particle_id")
            r.dims[0].attach_scale(pid)
            for q in quantities:
                d = f.create_dataset(q, shape=(n, m, 3), maxshape=(None, m, 3),
                                     chunks=(chunk_rows, chunk_m, 3), dtype="f8")
                d.attrs["units"] = UNITS[q]
                d.dims[0].attach_scale(t)
                d.dims[1].attach_scale(pid)
                d.dims[2].label = "xyz"
                if n:
                    d[...] = rows[q]
            if n:
                t[...] = rows["time"]
                s[...] = rows["step"]
            f.flush()  # a write error raises here, before the rename, not in a destructor


class ParticleSeriesWriter:
    def __init__(self, path: Path, section, sim):
        from ibmflow.config.loader import ConfigError

        self.path = Path(path)
        self.xdmf = self.path.with_suffix(".xdmf")
        st = sim.particles
        n = len(st.radius)
        self.ids = np.arange(n) if section.select == "all" else np.asarray(section.select)
        if len(self.ids) and self.ids.max() >= n:
            raise ConfigError([("output.particle_series.select",
                                f"particle {int(self.ids.max())} does not exist: the scene has "
                                f"{n} particles (0 to {n - 1})")])
        self.quantities = list(section.quantities or available_quantities(sim.scene))
        self.last_step: int | None = None
        rows = None
        start = sim.step_count
        if start > 0 and self.path.exists():  # a restart: keep what the run had written
            try:
                old = read_particle_series(self.path)
            except (OSError, ValueError, KeyError):
                old = None
            if old is not None and np.array_equal(old["particle_id"], self.ids) and \
                    all(q in old for q in self.quantities):
                keep = old["step"] <= start
                rows = {k: old[k][keep] for k in ["time", "step", *self.quantities]}
                if len(rows["step"]):
                    self.last_step = int(rows["step"][-1])
        _create(self.path, self.ids, st.radius[self.ids], self.quantities, rows,
                {"scene": sim.scene.name})
        import h5py

        self.file = h5py.File(self.path, "r+", libver="latest")
        self.file.swmr_mode = True
        self.blocks = BlockBuffer(self._append, section.block, section.flush_seconds)

    def __call__(self, sim) -> None:
        if self.last_step == sim.step_count or self.file is None:
            return
        vals = {q: np.array(_values(sim, q)[self.ids], dtype=np.float64) for q in self.quantities}
        self.blocks.add((sim.step_count, sim.time, vals))
        self.last_step = sim.step_count

    def _append(self, block: list) -> None:
        f = self.file
        n, k = f["step"].shape[0], len(block)
        ensure_space(self.path.parent, k * (16 + 24 * len(self.ids) * len(self.quantities)))
        for q in self.quantities:  # the data first, the step last: see the module docstring
            d = f[q]
            d.resize(n + k, axis=0)
            d[n:] = np.stack([b[2][q] for b in block])
        f["time"].resize((n + k,))
        f["time"][n:] = [b[1] for b in block]
        f["step"].resize((n + k,))
        f["step"][n:] = [b[0] for b in block]
        f.flush()
        os.fsync(f.id.get_vfd_handle())

    def flush(self) -> None:
        if self.file is None:
            return
        self.blocks.flush()
        write_particle_xdmf(self.path, self._open_rows())

    def _open_rows(self) -> dict:
        f = self.file
        n = f["step"].shape[0]
        return {"time": f["time"][:n], "m": len(self.ids), "quantities": self.quantities}

    def close(self, sim, ok: bool) -> None:
        if self.file is None:
            return
        if ok:
            self(sim)  # the last step, whatever the schedule
        try:
            self.flush()  # a failed run keeps the records up to its last good step
        finally:
            self.file.close()
            self.file = None


def write_particle_xdmf(path: str | Path, rows: dict | None = None) -> Path:
    """Write ``<series>.xdmf`` beside a particle series: one Polyvertex grid per record, its
    points and attributes hyperslabs of the series' datasets."""
    path = Path(path)
    if rows is None:
        s = read_particle_series(path)
        rows = {"time": s["time"], "m": len(s["particle_id"]),
                "quantities": [q for q in UNITS if q in s]}
    times, m, qs = rows["time"], rows["m"], rows["quantities"]
    n, name = len(times), path.name

    def slab(ds: str, t: int, i: str) -> str:
        return (f'{i}<DataItem ItemType="HyperSlab" Dimensions="1 {m} 3">\n'
                f'{i}  <DataItem Dimensions="3 3" Format="XML">{t} 0 0 1 1 1 1 {m} 3</DataItem>\n'
                f'{i}  <DataItem Format="HDF" NumberType="Float" Precision="8" '
                f'Dimensions="{n} {m} 3">{name}:/{ds}</DataItem>\n{i}</DataItem>\n')

    out = ['<?xml version="1.0" ?>\n', '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n',
           '<Xdmf Version="3.0">\n', "  <Domain>\n",
           '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n']
    ind = " " * 6
    for t in range(n):
        out.append(f'{ind}<Grid Name="record_{t}" GridType="Uniform">\n'
                   f'{ind}  <Time Value="{float(times[t])!r}"/>\n'
                   f'{ind}  <Topology TopologyType="Polyvertex" NumberOfElements="{m}" '
                   f'NodesPerElement="1"/>\n'
                   f'{ind}  <Geometry GeometryType="XYZ">\n')
        out.append(slab("position", t, ind + "    "))
        out.append(f"{ind}  </Geometry>\n")
        out.append(f'{ind}  <Attribute Name="radius" AttributeType="Scalar" Center="Node">\n'
                   f'{ind}    <DataItem Format="HDF" NumberType="Float" Precision="8" '
                   f'Dimensions="{m}">{name}:/radius</DataItem>\n{ind}  </Attribute>\n')
        for q in qs:
            if q == "position":
                continue
            out.append(f'{ind}  <Attribute Name="{q}" AttributeType="Vector" Center="Node">\n')
            out.append(slab(q, t, ind + "    "))
            out.append(f"{ind}  </Attribute>\n")
        out.append(f"{ind}</Grid>\n")
    out += ["    </Grid>\n", "  </Domain>\n", "</Xdmf>\n"]
    xdmf = path.with_suffix(".xdmf")
    with atomic_path(xdmf) as tmp:
        tmp.write_text("".join(out))
    return xdmf


def check_scene(scene) -> list[tuple[str, str]]:
    """Validation of ``output.particle_series`` against the scene (field path, message)."""
    ps = getattr(getattr(scene, "output", None), "particle_series", None)
    if ps is None:
        return []
    field = "output.particle_series"
    particles = getattr(scene, "particles", None)
    if particles is None:
        return [(field, "a particle series needs particles")]
    have = available_quantities(scene)
    errors = [(f"{field}.quantities[{i}]",
               f"{q} is not available in this scene (no "
               f"{'fluid' if q.startswith('hydro') else 'interactions'}); available: "
               + ", ".join(have)) for i, q in enumerate(ps.quantities or []) if q not in have]
    if isinstance(ps.select, list):
        from ibmflow.config.placement import scene_particles

        try:
            n = len(scene_particles(scene).radius)
        except ValueError:
            return errors  # the particles section reports its own error
        for i, k in enumerate(ps.select):
            if k >= n:
                errors.append((f"{field}.select[{i}]", f"particle {k} does not exist: the scene "
                                                       f"has {n} particles (0 to {n - 1})"))
    return errors

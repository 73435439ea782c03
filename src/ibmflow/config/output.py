"""The ``output`` section: what a run writes and shows while it runs.

Every sub-section is optional; one that is absent costs nothing and imports nothing (rerun and
matplotlib are imported only when ``rerun`` or ``plot`` is present). A writer runs on a schedule:
``every: N`` (steps) or ``interval: T`` (seconds of simulated time, due at the first step that
crosses a multiple of T). Guards are always on; ``guard`` only tunes them.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from ibmflow.config.base import Model, Time

Steps = Annotated[int, Field(ge=1)]
Fraction = Annotated[float, Field(ge=0.0, le=1.0)]
Axis = Literal["x", "y", "z"]

# scalar time series a run can record (ibmflow.output.scalars computes them)
Scalar = Literal["kinetic_energy", "max_divergence", "cfl", "dt", "mean_pressure_gradient",
                 "bulk_velocity", "wall_shear_stress", "lift_force", "particle_kinetic_energy",
                 "hydro_force_x", "hydro_force_y", "hydro_force_z", "hydro_torque_x",
                 "hydro_torque_y", "hydro_torque_z", "potential_energy", "max_particle_speed",
                 "contacts", "wall_contacts", "coordination_number", "packing_fraction",
                 "bed_height"]
DEFAULT_SCALARS: tuple = ("kinetic_energy", "max_divergence", "cfl", "dt",
                          "mean_pressure_gradient", "wall_shear_stress")
# the default of a scene without fluid (dry DEM)
DRY_DEFAULT_SCALARS: tuple = ("particle_kinetic_energy", "potential_energy", "max_particle_speed",
                              "contacts", "wall_contacts", "coordination_number",
                              "packing_fraction", "bed_height")


class Scheduled(Model):
    """A schedule: ``every`` N steps or every ``interval`` seconds of simulated time (not both)."""

    every: Steps | None = Field(None, description="run every N steps")
    interval: Annotated[Time, Field(gt=0)] | None = Field(
        None, description="run at the first step past every multiple of this simulated time")

    @model_validator(mode="after")
    def _one_schedule(self):
        if self.every is not None and self.interval is not None:
            raise ValueError("give every (steps) or interval (simulated seconds), not both")
        return self

    @property
    def steps(self) -> int | None:
        """The step period, or None for a time-interval schedule."""
        if self.interval is not None:
            return None
        return self.every if self.every is not None else self._default_every()

    @classmethod
    def _default_every(cls) -> int:
        """The step period when neither every nor interval is given (per section)."""
        return 100


class Progress(Model):
    every: Annotated[int, Field(ge=0)] | Literal["auto"] = Field(
        "auto", description="progress line every N steps (0: off); auto: every few seconds of "
                            "wall time from 3 s into the run (short runs stay quiet)")


class Blocked(Scheduled):
    """A record series written in blocks (``ibmflow.output.blocks``)."""

    block: Annotated[int, Field(ge=1)] = Field(
        100, description="records kept in memory before they are written out together")
    flush_seconds: Annotated[float, Field(ge=0, allow_inf_nan=False)] = Field(
        5.0, description="write out the kept records at the first record this many wall-clock "
                         "seconds after the last write (0: every record), so a reader sees a "
                         "slow run's records; checkpoints and the end of a run write them too")


class Diagnostics(Blocked):
    """Scalar time series written to ``timeseries.csv`` in the run folder (``ibmflow plot`` draws it)."""

    every: Steps | None = Field(None, description="run every N steps (default 10)")
    quantities: list[Scalar] = Field(
        list(DEFAULT_SCALARS), min_length=1,
        description="the columns; default: the fluid's, or for a scene without fluid "
                    f"{', '.join(DRY_DEFAULT_SCALARS)}")

    @classmethod
    def _default_every(cls) -> int:
        return 10


ParticleQuantity = Literal["position", "velocity", "angular_velocity", "hydro_force",
                           "hydro_torque", "contact_force", "contact_torque"]


class ParticleSeries(Blocked):
    """Particle trajectories in one HDF5 file of extendable datasets (``ibmflow.output.particle_series``):
    a time axis, a particle-id axis and one (time, particle, 3) dataset per quantity, in SI units,
    readable while the run goes on (HDF5 single-writer/multiple-reader), with an XDMF sidecar."""

    every: Steps | None = Field(None, description="run every N steps (default 10)")
    file: str = Field("particles.h5", description="file inside the run folder (.h5)")
    quantities: list[ParticleQuantity] | None = Field(
        None, min_length=1,
        description="what to record; default: position, velocity and angular_velocity, with "
                    "hydro_force and hydro_torque when the scene has a fluid and contact_force and "
                    "contact_torque when it has interactions")
    select: Literal["all"] | list[Annotated[int, Field(ge=0)]] = Field(
        "all", description="the particles to record: all, or a list of particle indices (the "
                           "order of particles.groups, items in order)")

    @model_validator(mode="after")
    def _distinct(self):
        if isinstance(self.select, list):
            if not self.select:
                raise ValueError("select: give at least one particle index, or all")
            if len(set(self.select)) != len(self.select):
                raise ValueError("select: a particle index is given twice")
        if self.quantities is not None and len(set(self.quantities)) != len(self.quantities):
            raise ValueError("quantities: a quantity is given twice")
        if not self.file.endswith(".h5") or "/" in self.file or "\\" in self.file:
            raise ValueError(f"file: a file name ending in .h5 in the run folder, got {self.file!r}")
        return self

    @classmethod
    def _default_every(cls) -> int:
        return 10


SliceField = Literal["speed", "u", "v", "w", "pressure", "solid_fraction"]


class Slice(Model):
    """A plane of a cell-centred field, normal to ``axis`` at ``position`` (fraction of the box)."""

    field: SliceField = "speed"
    axis: Axis = "z"
    position: Fraction = 0.5
    range: tuple[float, float] | None = Field(
        None, description="colour-map limits (SI), fixed for the run; default: the slice's min "
                          "and max at its first log that has a spread (solid_fraction: 0 and 1)")


class Rerun(Scheduled):
    """Stream to Rerun (extra ``viz``): particles, field slices as colour-mapped float images,
    scalar time series, optional particle arrows.

    ``target`` is a ``.rrd`` path (relative to the run folder), ``spawn`` (open a viewer) or
    ``connect`` / ``connect=ADDR`` (a running viewer, default ``rerun+http://127.0.0.1:9876/proxy``);
    ``ibmflow run --rerun`` overrides it.
    """

    every: Steps | None = Field(None, description="run every N steps (default 10)")
    target: str = Field("recording.rrd", description=".rrd path, spawn, or connect[=ADDR]")
    particles: Literal["points", "ellipsoids"] = "points"
    slices: list[Slice] = Field(default_factory=lambda: [Slice()])
    scalars: list[Scalar] = Field(
        list(DEFAULT_SCALARS),
        description="time series; default: the fluid's, or for a scene without fluid "
                    f"{', '.join(DRY_DEFAULT_SCALARS)}")
    arrows: list[Literal["velocity", "hydro_force", "contact_force"]] = Field(
        [], description="arrows at the particles (particles/arrows/<name>); hydro_force needs a "
                        "fluid and contact_force interactions, else they are left out")

    @classmethod
    def _default_every(cls) -> int:
        return 10


class Hdf5(Scheduled):
    """HDF5 snapshots (one file per snapshot) and an XDMF sidecar ParaView opens."""

    folder: str = Field("snapshots", description="folder inside the run folder")
    fields: list[Literal["velocity", "pressure"]] = Field(["velocity", "pressure"], min_length=1)
    particles: bool = Field(True, description="write particles (when the scene has any)")


class Checkpoint(Scheduled):
    """Full-state checkpoints for ``ibmflow run --restart``; written atomically."""

    every: Steps | None = Field(None, description="run every N steps (default 1000)")
    folder: str = Field("checkpoints", description="folder inside the run folder")
    keep: Annotated[int, Field(ge=1)] = Field(2, description="how many recent checkpoints to keep")

    @classmethod
    def _default_every(cls) -> int:
        return 1000


class Guard(Model):
    """Instability guards, checked after every step; a failure keeps the last good state."""

    cfl: Annotated[float, Field(gt=0)] | None = Field(
        None, description="largest advective CFL number (default: the RK3 bound sqrt(3))")
    divergence: Annotated[float, Field(gt=0)] | Literal["auto"] | None = Field(
        "auto", description="largest max|div u| in 1/s; auto: 1e-6 x sum(max|u_i|/h_i); null: off")
    keep_last_good: bool = Field(
        True, description="copy the state after each good step so a failure can checkpoint it")


class ProfileFigure(Model):
    """A line profile of a velocity component at the end of the run, against the scene's
    reference solution when it has one (plane_couette, plane_poiseuille, square_duct, taylor_green)."""

    kind: Literal["profile"] = "profile"
    name: str = "profile"
    component: Axis = "x"
    along: Axis = "z"
    through: tuple[Fraction, Fraction] = Field(
        (0.5, 0.5), description="position on the other two axes (in xyz order), fractions of the box")
    average: bool = Field(True, description="average over the periodic axes among the other two")


class Plot(Model):
    """Figures ``ibmflow plot DIR`` draws besides the time series (extra ``viz``)."""

    figures: list[ProfileFigure] = []


class Output(Model):
    progress: Progress = Progress()
    diagnostics: Diagnostics | None = None
    particle_series: ParticleSeries | None = None
    rerun: Rerun | None = None
    hdf5: Hdf5 | None = None
    checkpoint: Checkpoint | None = None
    guard: Guard = Guard()
    plot: Plot | None = None

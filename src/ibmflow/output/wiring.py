"""Install the writers a scene's ``output`` section asks for as scheduled callbacks.

Nothing is imported for a section that is absent: rerun only with ``rerun`` (or ``--rerun``),
matplotlib only for ``ibmflow plot``. A restart (``Simulation.restore``) loads its checkpoint before
the writers are installed, so they pick up the files the interrupted run left (time series rows,
snapshots) up to its step.
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path

from ibmflow.output.schedule import Scheduled


class Outputs:
    """The installed writers; ``close`` finishes them (final rows, final checkpoint, rename)."""

    def __init__(self):
        self.writers: list = []
        self.finishers: list = []

    def flush(self) -> None:
        """Write out what the block writers hold (before a checkpoint: a restart from it then
        finds every record up to its step on disk)."""
        for w in self.writers:
            if hasattr(w, "flush"):
                w.flush()

    def close(self, sim, ok: bool) -> None:
        errors = []
        for w in self.writers:
            try:
                w.close(sim, ok)
            except Exception as exc:  # close every writer even if one fails
                errors.append(exc)
        if ok:
            for f in self.finishers:
                f(sim)
        if errors:
            raise errors[0]


def checkpoint_meta(sim) -> dict:
    from ibmflow import __version__

    return {"scene": json.dumps(sim.scene.model_dump(mode="json")), "version": __version__,
            "run_id": getattr(sim, "run_id", ""), "threads": sim.threads}


def save_interrupt_checkpoint(sim, out_dir=None) -> Path:
    """The state of an interrupted run as a numbered checkpoint, for ``--restart``."""
    from ibmflow.output.checkpoint import checkpoint_name, write_checkpoint

    out = Path(out_dir) if out_dir is not None else Path("runs") / sim.scene.name
    cp = getattr(getattr(sim.scene, "output", None), "checkpoint", None)
    folder = out / (cp.folder if cp is not None else "checkpoints")
    return write_checkpoint(folder / checkpoint_name(sim.step_count), sim.state_dict(),
                            checkpoint_meta(sim))


def install_outputs(sim, cfg, out_dir=None, rerun: str | None = None) -> Outputs:
    outputs = Outputs()
    out = Path(out_dir) if out_dir is not None else Path("runs") / sim.scene.name
    if not sim.run_id:
        sim.run_id = uuid.uuid4().hex
    run_id = sim.run_id
    if out_dir is not None:
        folder = cfg.checkpoint.folder if cfg.checkpoint is not None else "checkpoints"
        sim.guard.failure_checkpoint = out / folder / "last_good.h5"
    if cfg.diagnostics is None and cfg.rerun is None and rerun is None and cfg.hdf5 is None \
            and cfg.checkpoint is None and cfg.plot is None and cfg.particle_series is None:
        return outputs

    from ibmflow.output.scalars import ScalarCache

    cache = ScalarCache()

    def add(section, writer, name, initial=True):
        outputs.writers.append(writer)
        sim.add_callback(Scheduled(section, writer, name), 1, name)
        if initial and sim.step_count == 0:
            writer(sim)  # the initial state

    if cfg.diagnostics is not None:
        from ibmflow.output.scalars import default_quantities
        from ibmflow.output.timeseries import TimeSeriesWriter

        quantities = default_quantities(cfg.diagnostics, "quantities", sim)
        series = TimeSeriesWriter(out / "timeseries.csv", quantities, cache,
                                  sim.step_count, cfg.diagnostics.block,
                                  cfg.diagnostics.flush_seconds)
        add(cfg.diagnostics, series, "diagnostics")
    if cfg.particle_series is not None and sim.particles is not None:
        from ibmflow.output.particle_series import ParticleSeriesWriter

        add(cfg.particle_series,
            ParticleSeriesWriter(out / cfg.particle_series.file, cfg.particle_series, sim),
            "particle_series")
    if cfg.hdf5 is not None:
        from ibmflow.output.hdf5 import Hdf5Writer

        add(cfg.hdf5, Hdf5Writer(out / cfg.hdf5.folder, cfg.hdf5.fields, cfg.hdf5.particles, sim),
            "hdf5")
    if cfg.rerun is not None or rerun is not None:
        from ibmflow.config.output import Rerun
        from ibmflow.output.rerun_stream import RerunStream

        section = cfg.rerun or Rerun()
        target = rerun or section.target
        add(section, RerunStream(sim, section, target, out, cache, run_id), "rerun")
    if cfg.checkpoint is not None:
        from ibmflow.output.checkpoint import CheckpointWriter

        meta = checkpoint_meta(sim)
        add(cfg.checkpoint, CheckpointWriter(out / cfg.checkpoint.folder, cfg.checkpoint.keep, meta,
                                             sim.step_count, before=outputs.flush),
            "checkpoint", initial=False)
    if cfg.plot is not None and cfg.plot.figures:
        from ibmflow.output.profiles import write_profiles

        outputs.finishers.append(lambda s: write_profiles(s, cfg.plot.figures, out / "profiles"))
    return outputs

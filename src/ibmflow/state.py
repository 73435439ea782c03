"""A run's state as a flat dict of arrays: what a bitwise restart needs. Each part gives its own
(``state_dict``/``load_state_dict``); here they are gathered under their part's prefix."""

from __future__ import annotations

import numpy as np


def state_views(sim) -> dict:
    """The state as live arrays where possible: fields, time-stepper state, particles, contact
    history, coupling, stage, step and time."""
    d = {"step": np.int64(sim.step_count), "time": np.float64(sim.time),
         "dt": np.float64(sim.dt), "steady_rate": np.float64(sim.steady_rate),
         "last_cfl": np.float64(sim.last_cfl)}
    if sim.fluid is not None:
        d.update({f"fluid/{k}": v for k, v in sim.fluid.state_dict().items()})
    if sim.dem is not None:  # the DEM's state includes the particles
        d.update({f"dem/{k}": v for k, v in sim.dem.state_dict().items()})
    elif sim.particles is not None:
        d.update({f"particles/{k}": v for k, v in sim.particles.state_dict().items()})
    if sim.forcing is not None:
        d.update({f"forcing/{k}": v for k, v in sim.forcing.state_dict().items()})
    if sim.history is not None:  # append-only: the last good state keeps only its length
        d["history/rows"] = sim.history.rows
    if sim.wall_history is not None:
        d["history/wall_rows"] = sim.wall_history.rows
    d.update(sim.stages.state_dict())
    return d


def load_state(sim, d: dict) -> None:
    for k, v in d.items():  # a state that is already broken is no state to continue from
        if isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.all(np.isfinite(v)):
            raise ValueError(f"checkpoint {k} holds {int(np.sum(~np.isfinite(v)))} non-finite "
                             f"values")
    parts = {k.partition("/")[0] for k in d if "/" in k} - {"history"}
    mine = {k.partition("/")[0] for k in state_views(sim) if "/" in k} - {"history"}
    if parts != mine:
        raise ValueError(f"checkpoint and scene disagree: the checkpoint holds "
                         f"{', '.join(sorted(parts)) or 'no parts'}, this scene "
                         f"{', '.join(sorted(mine)) or 'no parts'}")

    def sub(name):
        return {k[len(name) + 1:]: v for k, v in d.items() if k.startswith(name + "/")}

    if sim.fluid is not None:
        sim.fluid.load_state_dict(sub("fluid"))
    if sim.dem is not None:
        sim.dem.load_state_dict(sub("dem"))
    elif sim.particles is not None:
        p = sub("particles")
        n = len(np.atleast_1d(p["radius"]))
        if n != len(sim.particles):
            raise ValueError(f"checkpoint holds {n} particles, this scene {len(sim.particles)}")
        for k in sim.particles.ARRAYS:  # in place: the coupling holds the same arrays
            getattr(sim.particles, k)[...] = p[k]
    if sim.forcing is not None:
        sim.forcing.load_state_dict(sub("forcing"))
    if sim.history is not None and "history/rows" in d:
        sim.history.load_state_dict(sub("history"))
    if sim.wall_history is not None and "history/wall_rows" in d:
        sim.wall_history.load_state_dict(sub("history"))
    sim.step_count, sim.time = int(d["step"]), float(d["time"])
    sim.dt, sim.steady_rate = float(d["dt"]), float(d["steady_rate"])
    sim.last_cfl = float(d.get("last_cfl", 0.0))
    sim.stages.load_state_dict(d)


class LastGood:
    """The last state that passed the guard, in reused buffers (one memcpy per array).

    The RK3 stage terms (``fluid/hold_*``) are kept as zeros, not copied: the first stage weighs
    the previous step's term by zeta_1 = 0, so a restart from this state continues the run all
    the same. History rows are only appended: the good state keeps their count."""

    def __init__(self):
        self.state: dict | None = None

    def keep(self, views: dict) -> None:
        kept = self.state
        if kept is None:
            self.state = kept = {}
        for k, v in views.items():
            old = kept.get(k)
            if k.startswith("history/"):
                kept[k] = len(v)
            elif k.startswith("fluid/hold_"):
                if old is None:
                    kept[k] = np.zeros_like(v)
            elif isinstance(v, np.ndarray) and isinstance(old, np.ndarray) \
                    and old.shape == v.shape and old.dtype == v.dtype and v.ndim > 0:
                np.copyto(old, v)
            else:
                kept[k] = v.copy() if isinstance(v, np.ndarray) else v

    def full(self, sim) -> dict | None:
        """The kept state with its history rows (a checkpoint of it)."""
        good = self.state
        if good is not None and "history/rows" in good:
            good = dict(good, **{"history/rows": sim.history.rows[:good["history/rows"]].copy()})
        if good is not None and "history/wall_rows" in good:
            good = dict(good, **{"history/wall_rows":
                                 sim.wall_history.rows[:good["history/wall_rows"]].copy()})
        return good

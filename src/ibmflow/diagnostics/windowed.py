"""Time-windowed statistics of the particles' hydrodynamic force, torque and motion.

A measured quantity is a mean over a window with its spread, never one step's value. Every step
records, per particle (up to ``PER_PARTICLE_MAX`` particles) or else per group of the
``particles`` section (group means), the hydrodynamic force and torque and the velocity and
angular velocity. Means are weighted by the step's dt, so a step shortened to meet ``time.end``
counts for its duration only; the mean force is then the impulse over the window divided by its
length. ``drift`` is the mean over the second half of the window minus that over the first: a
window that is steady has a drift inside its spread.
"""

from __future__ import annotations

import math

import numpy as np

from ibmflow.config.scene import Averaging

PER_PARTICLE_MAX = 32
QUANTITIES = ("hydro_force", "hydro_torque", "velocity", "angular_velocity")


def group_slices(particles_cfg) -> list[tuple[str, slice]]:
    """(name, index range) of each group of the ``particles`` section, in build order."""
    out, i = [], 0
    for gi, g in enumerate(particles_cfg.groups):
        n = (len(g.items) if g.kind == "list" else
             int(np.prod(g.n)) if g.kind == "lattice" else int(getattr(g, "count", 0)))
        out.append((f"group{gi}", slice(i, i + n)))
        i += n
    return out


class _Rows:
    """An append-only table of per-step rows (t_end, dt, ...), grown by doubling."""

    width = 2

    def _init_rows(self) -> None:
        self._buf = np.zeros((256, self.width))
        self.count = 0

    def _next_row(self) -> np.ndarray:
        if self.count == len(self._buf):
            self._buf = np.concatenate([self._buf, np.zeros_like(self._buf)])
        self.count += 1
        return self._buf[self.count - 1]

    @property
    def rows(self) -> np.ndarray:
        return self._buf[:self.count]

    def window(self, averaging: Averaging) -> np.ndarray:
        return _window(self.rows, averaging)

    def _load_rows(self, rows) -> None:
        rows = np.asarray(rows, float).reshape(-1, self.width)
        self._buf = np.zeros((max(256, 2 * len(rows)), self.width))
        self._buf[:len(rows)] = rows
        self.count = len(rows)


class ParticleHistory(_Rows):
    """Per-step records of the tracks (particles, or group means) and their windowed statistics."""

    def __init__(self, n: int, groups: list[tuple[str, slice]]):
        self.per_particle = n <= PER_PARTICLE_MAX
        self.tracks = ([(f"particle{i}", slice(i, i + 1)) for i in range(n)] if self.per_particle
                       else list(groups))
        self.width = 2 + 12 * len(self.tracks)  # t_end, dt, then 4 vectors per track
        self._init_rows()

    def record(self, time: float, dt: float, state, force, torque) -> None:
        row = self._next_row()
        row[0], row[1] = time, dt
        per = np.stack([force, torque, state.velocity, state.angular_velocity], axis=1)  # (N, 4, 3)
        if self.per_particle:
            row[2:] = per.reshape(-1)
        else:
            for k, (_, sl) in enumerate(self.tracks):
                row[2 + 12 * k:14 + 12 * k] = per[sl].mean(axis=0).reshape(-1)

    def statistics(self, averaging: Averaging) -> dict:
        """Per track and quantity: mean, std, drift (3 components each), with the window."""
        r = self.rows
        mask = self.window(averaging)
        if not np.any(mask):
            return {"window": {"steps": 0}}
        w = r[mask]
        dt = w[:, 1]
        t_end = w[:, 0]
        t_begin = float(t_end[0] - dt[0])
        mid = 0.5 * (t_begin + float(t_end[-1]))
        first = (t_end - 0.5 * dt) < mid
        out: dict = {"window": {"start": t_begin, "end": float(t_end[-1]), "steps": int(len(w)),
                                "duration": float(t_end[-1]) - t_begin}}
        for k, (name, _) in enumerate(self.tracks):
            tr = {}
            for q, qn in enumerate(QUANTITIES):
                x = w[:, 2 + 12 * k + 3 * q:5 + 12 * k + 3 * q]
                mean = _wmean(x, dt)
                std = np.sqrt(_wmean((x - mean) ** 2, dt))
                drift = (_wmean(x[~first], dt[~first]) - _wmean(x[first], dt[first])
                         if np.any(first) and np.any(~first) else np.full(3, math.nan))
                tr[qn] = {"mean": mean.tolist(), "std": std.tolist(), "drift": drift.tolist()}
            out[name] = tr
        return out

    def state_dict(self) -> dict:
        return {"rows": self.rows.copy()}

    def load_state_dict(self, d) -> None:
        self._load_rows(d["rows"])


def _window(r: np.ndarray, averaging: Averaging) -> np.ndarray:
    """Boolean mask of the steps (rows t_end, dt, ...) that start inside the window (a fractional
    window holds at least the last step)."""
    if not len(r):
        return np.zeros(0, bool)
    t0 = r[:, 0] - r[:, 1]  # the time each step starts at
    if averaging.start is not None:
        begin = averaging.start
    else:
        begin = r[-1, 0] - averaging.fraction * (r[-1, 0] - t0[0])
    mask = t0 >= begin * (1 - 1e-12)
    if averaging.start is None and not mask.any():
        mask[-1] = True  # a fraction of a short run: at least its last step
    return mask


def _wmean(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    return np.sum(x * w[:, None], axis=0) / np.sum(w)


class WallHistory(_Rows):
    """Per-step wall shear stresses: for each wall-bounded axis a, at its low and high wall, the
    plane mean of mu du_c/dx_a at the wall for each component c (wall-normal: 0). With the
    reflected ghost u_g = 2 u_w - u_1 the wall gradient is 2 (u_1 - u_w) / h at the low wall and
    2 (u_w - u_N) / h at the high one, plus the share direct forcing's kernels reflected at the
    wall carry to it (``images``). Rows: t_end, dt, then 6 per wall axis (low c0..c2, high),
    then the energy budget's columns (``ibmflow.diagnostics.energy.COLUMNS``)."""

    def __init__(self, grid, mu: float):
        from ibmflow.diagnostics.energy import COLUMNS

        self.grid, self.mu = grid, mu
        self.axes = [a for a in range(3) if not grid.periodic[a]]
        self.energy_at = 2 + 6 * len(self.axes)  # first energy column
        self.width = self.energy_at + len(COLUMNS)
        self._energy: float | None = None  # kinetic energy at the last record (or the start)
        self._start: list | None = None  # the velocity the step starts from, and its theta
        self._theta = 0.5
        self._init_rows()

    def begin(self, sim) -> None:
        """Before a step: the velocity it starts from, and the kinetic energy the first step
        starts from."""
        from ibmflow.diagnostics.energy import energies, step_theta

        if self._energy is None:
            self._energy = float(sum(energies(sim)))
        if self._start is None:
            self._start = [c.copy() for c in sim.fluid.velocity]
        else:
            for mine, c in zip(self._start, sim.fluid.velocity):
                np.copyto(mine, c)
        self._theta = step_theta(sim.fluid)

    def stresses(self, velocity) -> np.ndarray:
        g = self.grid
        out = np.zeros(6 * len(self.axes))
        for k, a in enumerate(self.axes):
            h, n = g.spacing[a], g.cells[a]
            for c in range(3):
                if c == a:
                    continue
                comp = velocity[c]
                for side, first, sign in ((0, 1, 1.0), (1, n, -1.0)):
                    sl = [slice(1, -1)] * 3
                    sl[a] = first
                    u1 = float(np.mean(comp[tuple(sl)]))
                    out[6 * k + 3 * side + c] = sign * self.mu * 2.0 * (u1 - g.wall_velocity[a, side, c]) / h
        return out

    def images(self, sim, dt: float) -> np.ndarray:
        """The forcing's share of the wall stresses: the impulse direct forcing's reflected
        kernels gave the walls over the step (``DirectForcing.wall_impulse``) over dt and the
        wall's area, in the rows' sign (mu du/dx_a: the low wall's force on the fluid is minus
        it)."""
        out = np.zeros(6 * len(self.axes))
        imp = getattr(getattr(sim.forcing, "scheme", None), "wall_impulse", None)
        if imp is None or dt <= 0.0:
            return out
        from ibmflow.diagnostics.energy import wall_area

        for k, a in enumerate(self.axes):
            area = wall_area(self.grid, a)
            out[6 * k:6 * k + 3] = -imp[a, 0] / (dt * area)
            out[6 * k + 3:6 * k + 6] = imp[a, 1] / (dt * area)
        return out

    def record(self, time: float, dt: float, sim) -> None:
        from ibmflow.diagnostics.energy import step_columns

        if self._start is None:  # a record without begin: the step's end state only
            self.begin(sim)
            self._theta = 1.0
        row = self._next_row()
        row[0], row[1] = time, dt
        img = self.images(sim, dt)
        tau = self.stresses(sim.fluid.velocity) + img
        row[2:self.energy_at] = tau
        th = self._theta  # the state the viscous term's energy is exchanged at
        mid = [(1.0 - th) * a + th * b for a, b in zip(self._start, sim.fluid.velocity)]
        row[self.energy_at:] = step_columns(sim, self.stresses(mid) + img, mid, self.axes,
                                            self._energy)
        self._energy = float(row[self.energy_at + 4] + row[self.energy_at + 5])

    def state_dict(self) -> dict:
        return {"wall_rows": self.rows.copy()}

    def load_state_dict(self, d) -> None:
        rows = np.asarray(d["wall_rows"])
        if rows.ndim != 2 or rows.shape[1] != self.width:
            raise ValueError(f"checkpoint history/wall_rows has shape {rows.shape}; this scene "
                             f"records {self.width} columns per step (wall stresses and energy "
                             f"budget): a checkpoint from another version or scene")
        self._load_rows(rows)
        r = self.rows
        self._energy = (float(r[-1, self.energy_at + 4] + r[-1, self.energy_at + 5]) if len(r)
                        else None)


def windowed_series(x: np.ndarray, dt: np.ndarray, t_end: np.ndarray) -> dict:
    """dt-weighted mean, std and drift (second half minus first) of a per-step series."""
    mid = 0.5 * (float(t_end[0] - dt[0]) + float(t_end[-1]))
    first = (t_end - 0.5 * dt) < mid
    mean = float(np.sum(x * dt) / np.sum(dt))
    std = float(np.sqrt(np.sum((x - mean) ** 2 * dt) / np.sum(dt)))
    drift = (float(np.sum(x[~first] * dt[~first]) / np.sum(dt[~first])
                   - np.sum(x[first] * dt[first]) / np.sum(dt[first]))
             if np.any(first) and np.any(~first) else math.nan)
    return {"mean": mean, "std": std, "drift": drift}

"""``ibmflow plot DIR``: figures of a finished run (matplotlib, extra ``viz``).

Draws ``timeseries.png`` from ``timeseries.csv`` (one panel per quantity, logarithmic where the
values span decades; a quantity constant to rounding is drawn flat with its value, and a dry DEM
run records energies, contacts and packing by default), ``particles.png`` from a particle series ``*.h5`` in the run folder
(trajectories in the plane of their widest spread, position and velocity against time) and
``profiles/<name>.png`` from each ``profiles/<name>.csv`` (numerical points against the exact
line). Returns the files written (atomically).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ibmflow.output.atomic import atomic_path
from ibmflow.output.scalars import UNITS
from ibmflow.output.timeseries import read_timeseries


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    return path


NOISE = 1e-12  # relative spread below which a series is drawn as a constant
_COUNTS = {"contacts", "wall_contacts"}  # whole numbers: drawn as steps


def is_constant(values: np.ndarray) -> bool:
    """True when the values vary by less than NOISE relative (rounding, not a signal)."""
    lo, hi = float(np.min(values)), float(np.max(values))
    return hi - lo <= NOISE * max(abs(lo), abs(hi))


def timeseries_figure(header: list[str], rows: list[list[float]], plt):
    """One panel per quantity with values (columns that are all n/a are left out); a constant
    is drawn flat with its value in the label, never as a noise axis with an offset."""
    data = np.array(rows, dtype=float)
    t = data[:, 1]
    keep = [i for i in range(2, len(header)) if np.isfinite(data[:, i]).any()]  # drop n/a columns
    names = [header[i] for i in keep]
    if not names:
        return None
    data = np.concatenate([data[:, :2], data[:, keep]], axis=1)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.9 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name, col in zip(axes[:, 0], names, data[:, 2:].T):
        ok = np.isfinite(col)
        unit = UNITS.get(name, "")
        if is_constant(col[ok]):
            v = float(col[ok][0])
            ax.plot(t[ok], np.full(ok.sum(), v), lw=1.2)
            pad = abs(v) * 0.05 or 1.0
            ax.set_ylim(v - pad, v + pad)
            ax.set_yticks([v], [f"{v:.6g}"])
            ax.set_ylabel(f"{name}\n({unit})", fontsize=8)
            ax.set_title(f"{name} constant at {v:.6g} {unit}", fontsize=8, loc="left")
            ax.grid(alpha=0.3)
            continue
        ax.plot(t[ok], col[ok], lw=1.2, drawstyle="steps-post" if name in _COUNTS else "default")
        pos = col[ok & (col > 0)]
        if pos.size == ok.sum() and pos.size > 1 and pos.max() > 100 * pos.min():
            ax.set_yscale("log")
        else:
            ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_ylabel(f"{name}\n({unit})", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("simulated time (s)")
    fig.tight_layout()
    return fig


def plot_timeseries(csv: Path, plt) -> Path | None:
    header, rows = read_timeseries(csv)
    if not rows:
        return None
    fig = timeseries_figure(header, rows, plt)
    if fig is None:
        return None
    out = _save(fig, csv.with_suffix(".png"))
    plt.close(fig)
    return out


MAX_TRACKS = 20  # lines per panel; more particles would be a smear


def plot_particles(h5: Path, plt) -> Path | None:
    from ibmflow.output.particle_series import read_particle_series, write_particle_xdmf

    s = read_particle_series(h5)
    if len(s["time"]) == 0:
        return None
    write_particle_xdmf(h5)  # current also for a run that stopped between checkpoints
    t, x = s["time"], s["position"]
    m = min(MAX_TRACKS, x.shape[1])
    spread = np.ptp(x.reshape(-1, 3), axis=0)
    a, b = sorted(np.argsort(spread)[-2:])
    rows = 3 if "velocity" in s else 2
    fig = plt.figure(figsize=(10, 3.0 * rows))
    ax0 = fig.add_subplot(rows, 2, (1, 3))
    for i in range(m):
        ax0.plot(x[:, i, a], x[:, i, b], lw=1)
        ax0.plot(x[-1, i, a], x[-1, i, b], "o", ms=3, color=ax0.lines[-1].get_color())
    ax0.set_xlabel(f"{'xyz'[a]} (m)")
    ax0.set_ylabel(f"{'xyz'[b]} (m)")
    ax0.set_aspect("equal", adjustable="datalim")
    shown = f"particles {', '.join(str(int(k)) for k in s['particle_id'][:m])}" if m <= 5 else \
        f"{m} of {x.shape[1]} particles"
    ax0.set_title(f"trajectories ({shown}; dot: last record)", fontsize=8)
    panels = [("position", "m", 2), ("velocity", "m/s", 4)] if rows == 3 else [("position", "m", 2)]
    for name, unit, k in panels:
        ax = fig.add_subplot(rows, 2, k)
        for c, style in zip(range(3), ("-", "--", ":")):
            for i in range(m):
                ax.plot(t, s[name][:, i, c], style, lw=1, color=f"C{i % 10}",
                        label="xyz"[c] if i == 0 else None)
        ax.set_ylabel(f"{name} ({unit})", fontsize=8)
        ax.legend(fontsize=7, title="component", title_fontsize=7)
        ax.grid(alpha=0.3)
    ax = fig.add_subplot(rows, 2, (2 * rows - 1, 2 * rows))
    speed = np.linalg.norm(s["velocity"] if "velocity" in s else np.gradient(x, t, axis=0), axis=2)
    for i in range(m):
        ax.plot(t, speed[:, i], lw=1)
    ax.set_ylabel("speed (m/s)", fontsize=8)
    ax.set_xlabel("simulated time (s)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    out = _save(fig, h5.with_name("particles.png") if h5.name == "particles.h5"
                else h5.with_suffix(".png"))
    plt.close(fig)
    return out


def plot_profile(csv: Path, plt) -> Path:
    lines = csv.read_text().splitlines()
    title = lines[0].lstrip("# ")
    axis = lines[1].split(",")[0]
    data = np.array([[float(x) for x in ln.split(",")] for ln in lines[2:]])
    fig, ax = plt.subplots(figsize=(5, 4))
    if np.isfinite(data[:, 2]).any():
        ax.plot(data[:, 2], data[:, 0], "k-", lw=1, label="exact")
    ax.plot(data[:, 1], data[:, 0], "o", ms=3, label="numerical")
    ax.set_xlabel("velocity (m/s)")
    ax.set_ylabel(f"{axis} (m)")
    ax.set_title(title, fontsize=8)
    ax.legend()
    fig.tight_layout()
    out = _save(fig, csv.with_suffix(".png"))
    plt.close(fig)
    return out


def plot_run(folder: str | Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    written = []
    ts = folder / "timeseries.csv"
    if ts.exists():
        p = plot_timeseries(ts, plt)
        if p:
            written.append(p)
    for h5 in sorted(folder.glob("*.h5")):
        if _is_particle_series(h5):
            p = plot_particles(h5, plt)
            if p:
                written.append(p)
    for csv in sorted((folder / "profiles").glob("*.csv")):
        written.append(plot_profile(csv, plt))
    return written


def _is_particle_series(path: Path) -> bool:
    import h5py

    from ibmflow.output.particle_series import FORMAT

    try:
        with h5py.File(path, "r", swmr=True) as f:
            return f.attrs.get("format") == FORMAT
    except OSError:
        return False

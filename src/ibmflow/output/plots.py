"""``ibmflow plot DIR``: figures of a finished run (matplotlib, extra ``viz``).

Draws ``timeseries.png`` from ``timeseries.csv`` (one panel per quantity, logarithmic where the
values span decades) and ``profiles/<name>.png`` from each ``profiles/<name>.csv`` (numerical
points against the exact line). Returns the files written (atomically).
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


def plot_timeseries(csv: Path, plt) -> Path | None:
    header, rows = read_timeseries(csv)
    if not rows:
        return None
    data = np.array(rows, dtype=float)
    t = data[:, 1]
    keep = [i for i in range(2, len(header)) if np.isfinite(data[:, i]).any()]  # drop n/a columns
    names = [header[i] for i in keep]
    data = np.concatenate([data[:, :2], data[:, keep]], axis=1)
    fig, axes = plt.subplots(len(names), 1, figsize=(7, 1.9 * len(names) + 0.6), sharex=True,
                             squeeze=False)
    for ax, name, col in zip(axes[:, 0], names, data[:, 2:].T):
        ok = np.isfinite(col)
        ax.plot(t[ok], col[ok], lw=1.2)
        pos = col[ok & (col > 0)]
        if pos.size == ok.sum() and pos.size > 1 and pos.max() > 100 * pos.min():
            ax.set_yscale("log")
        ax.set_ylabel(f"{name}\n({UNITS.get(name, '')})", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("simulated time (s)")
    fig.tight_layout()
    out = _save(fig, csv.with_suffix(".png"))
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
    for csv in sorted((folder / "profiles").glob("*.csv")):
        written.append(plot_profile(csv, plt))
    return written

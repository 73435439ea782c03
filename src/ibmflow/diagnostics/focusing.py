"""Inertial focusing in a square duct (seed ch. 5, fig. 5-4): where the particles of a run gather
in the cross-section over time, and how tightly.

A run's particle series (``particles.h5``) is split into a few windows of time. The cross-section positions,
relative to the duct's centre and divided by the half-widths, are folded by the square's eight
symmetries into the triangle 0 <= b <= a <= 1, so the four face-centred focusing points of a
square duct become one point (a = z_eq/h, b = 0). The spread is the RMS distance of the folded
positions from their mean, in half-widths: 0.29-0.33 for particles spread evenly, 0 when
every particle sits on a focusing point. Focusing in a square duct goes in two stages (Zhou &
Papautsky 2013): the particles first gather on a ring near the walls, then drift along it to the
face centres, many times more slowly; the ring spread, the standard deviation of a alone,
measures the first stage. ``ibmflow focusing RUN [RUN ...]`` prints it per time,
writes ``focusing.json`` into each run folder and draws the histograms and spreads side by side.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def fold(yz: np.ndarray) -> np.ndarray:
    """(n, 2) positions in half-widths about the centre -> (n, 2) folded (a, b), 0 <= b <= a."""
    m = np.abs(yz)
    return np.stack([m.max(axis=1), m.min(axis=1)], axis=1)


def spread(folded: np.ndarray) -> tuple[float, np.ndarray]:
    """RMS distance of the folded positions from their mean, and the mean (the focusing point)."""
    centre = folded.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum((folded - centre) ** 2, axis=1)))), centre


def analyse(times: np.ndarray, position: np.ndarray, lengths, flow_axis: int, samples: int = 6,
            bins: int = 20) -> dict:
    """The records split into ``samples`` consecutive windows of equal length in records; per
    window the histogram of every record's cross-section positions (bins x bins over [-1, 1]^2,
    the particles' streams) and the spread of them all, with the window's last time."""
    cross = [a for a in range(3) if a != flow_axis]
    half = np.array([lengths[a] / 2 for a in cross])
    edges = np.unique(np.linspace(0, len(times), samples + 1).round().astype(int))
    out = {"cross_axes": ["xyz"[a] for a in cross], "times": [], "window_start": [],
           "spread": [], "ring_spread": [], "focus": [], "histograms": [], "bins": bins,
           "particles": int(position.shape[1])}
    for lo, hi in zip(edges[:-1], edges[1:]):
        yz = ((position[lo:hi][:, :, cross] - half) / half).reshape(-1, 2)
        folded = fold(yz)
        s, c = spread(folded)
        hist, _, _ = np.histogram2d(yz[:, 0], yz[:, 1], bins=bins, range=[[-1, 1], [-1, 1]])
        out["ring_spread"].append(float(folded[:, 0].std()))
        out["window_start"].append(float(times[lo]))
        out["times"].append(float(times[hi - 1]))
        out["spread"].append(s)
        out["focus"].append(c.tolist())
        out["histograms"].append(hist.astype(int).tolist())
    return out


def analyse_run(folder: Path, samples: int, bins: int) -> dict:
    """``analyse`` for a finished or running run folder; writes focusing.json into it."""
    import h5py

    from ibmflow.config.loader import load_scene

    scene = load_scene(folder / "scene.json")
    h5 = folder / (scene.output.particle_series.file if scene.output.particle_series else "")
    if scene.output.particle_series is None or not h5.is_file():
        raise FileNotFoundError(f"{folder}: no particle series (add output.particle_series)")
    with h5py.File(h5, "r", swmr=True) as f:
        times, position = f["time"][:], f["position"][:]
    if len(times) == 0:
        raise ValueError(f"{h5}: no records yet")
    axis = "xyz".index(scene.particles.flow_axis)
    out = {"run": str(folder), **analyse(times, position, scene.domain.lengths, axis, samples,
                                         bins)}
    (folder / "focusing.json").write_text(json.dumps(out, indent=1))
    return out


def figure(results: list[dict], path: Path, labels: list[str]) -> Path:
    """One row per run: the cross-section histograms of the windows; last, every run's spread."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(len(r["times"]) for r in results)
    fig, axes = plt.subplots(len(results), cols + 1, figsize=(2.2 * (cols + 1), 2.3 * len(results)),
                             squeeze=False)
    for row, (r, label) in enumerate(zip(results, labels)):
        for k, (t0, t, h) in enumerate(zip(r["window_start"], r["times"], r["histograms"])):
            ax = axes[row, k]
            ax.imshow(np.array(h).T, origin="lower", extent=(-1, 1, -1, 1), cmap="magma")
            span = f"t = {t0 * 1e6:.3g}-{t * 1e6:.3g} us"
            ax.set_title(f"{label}\n{span}" if k == 0 else span, fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        for k in range(len(r["times"]), cols):
            axes[row, k].axis("off")
        ax = axes[row, cols]
        for other, name in zip(results, labels):
            t = np.array(other["times"]) * 1e6
            ax.plot(t, other["spread"], "o-", label=f"{name} spread", lw=2.0 if other is r else 0.8)
            ax.plot(t, other["ring_spread"], "s--", label=f"{name} ring", lw=2.0 if other is r else 0.8)
        ax.set_xlabel("t (us)", fontsize=8)
        ax.set_ylabel("spread (half-widths)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def add_parser(sub) -> None:
    """``ibmflow focusing`` on the CLI's subcommands."""
    sp = sub.add_parser("focusing", help="cross-section histograms and spread of the particles of "
                                         "duct runs over time (ibmflow.diagnostics.focusing)")
    sp.add_argument("dirs", nargs="+", help="run folders with a particle series")
    sp.add_argument("--samples", type=int, default=6, help="windows of time (default 6)")
    sp.add_argument("--bins", type=int, default=20, help="histogram bins per axis (default 20)")
    sp.add_argument("--figure", help="write the figure to this PNG")
    sp.set_defaults(func=main)


def main(args) -> int:
    results, labels = [], []
    for d in args.dirs:
        try:
            r = analyse_run(Path(d), args.samples, args.bins)
        except (OSError, ValueError, KeyError) as exc:
            print(f"error: {exc}")
            return 2
        results.append(r)
        labels.append(Path(d).name)
        print(f"{d}: {r['particles']} particles")
        for t, s, q, c in zip(r["times"], r["spread"], r["ring_spread"], r["focus"]):
            print(f"  t to {t:.4g} s  spread {s:.4f}  ring spread {q:.4f}  focus (a, b) = "
                  f"({c[0]:.3f}, {c[1]:.3f})")
    if args.figure:
        print(figure(results, Path(args.figure), labels))
    return 0

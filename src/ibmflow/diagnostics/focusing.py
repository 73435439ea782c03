"""Inertial focusing in a square duct (seed ch. 5, fig. 5-4): where the particles of a run gather
in the cross-section over time, and how tightly.

A run's particle series (``particles.h5``) is read at a few times. The cross-section positions,
relative to the duct's centre and divided by the half-widths, are folded by the square's eight
symmetries into the triangle 0 <= b <= a <= 1, so the four face-centred focusing points of a
square duct become one point (a = z_eq/h, b = 0). The spread is the RMS distance of the folded
positions from their mean, in half-widths: 0.29-0.33 for particles spread evenly, 0 when
every particle sits on a focusing point. ``ibmflow focusing RUN [RUN ...]`` prints it per time,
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
    """Histograms (bins x bins over [-1, 1]^2 of the cross-section) and spreads at ``samples``
    record times spread evenly from the first record to the last."""
    cross = [a for a in range(3) if a != flow_axis]
    half = np.array([lengths[a] / 2 for a in cross])
    picks = np.unique(np.linspace(0, len(times) - 1, samples).round().astype(int))
    out = {"cross_axes": ["xyz"[a] for a in cross], "times": [], "spread": [], "focus": [],
           "histograms": [], "bins": bins, "particles": int(position.shape[1])}
    for k in picks:
        yz = (position[k][:, cross] - half) / half
        s, c = spread(fold(yz))
        hist, _, _ = np.histogram2d(yz[:, 0], yz[:, 1], bins=bins, range=[[-1, 1], [-1, 1]])
        out["times"].append(float(times[k]))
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
    """One row per run: the cross-section histograms at the sampled times, then the spread."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = max(len(r["times"]) for r in results)
    fig, axes = plt.subplots(len(results), cols + 1, figsize=(2.2 * (cols + 1), 2.3 * len(results)),
                             squeeze=False)
    for row, (r, label) in enumerate(zip(results, labels)):
        for k, (t, h) in enumerate(zip(r["times"], r["histograms"])):
            ax = axes[row, k]
            ax.imshow(np.array(h).T, origin="lower", extent=(-1, 1, -1, 1), cmap="viridis")
            ax.set_title(f"{label}\nt = {t * 1e6:.3g} us" if k == 0 else f"t = {t * 1e6:.3g} us",
                         fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
        for k in range(len(r["times"]), cols):
            axes[row, k].axis("off")
        ax = axes[row, cols]
        ax.plot(np.array(r["times"]) * 1e6, r["spread"], "o-")
        ax.set_xlabel("t (us)", fontsize=8)
        ax.set_ylabel("spread (half-widths)", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    tmp = path.with_name(path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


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
        for t, s, c in zip(r["times"], r["spread"], r["focus"]):
            print(f"  t = {t:.4g} s  spread {s:.4f}  focus (a, b) = ({c[0]:.3f}, {c[1]:.3f})")
    if args.figure:
        print(figure(results, Path(args.figure), labels))
    return 0

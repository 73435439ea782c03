"""The seed's aggregates sheared (ch. 6.3, fig. 6-9): the spheres of the dense and the hollow
aggregate at the start and the end of the shear stage, seen along the vorticity axis y, and the
walls' mean stress magnitude over mu gamma (the ``wall_shear_stress`` scalar: |tau| node by
node, a little above the windowed mu_r of the summary, which averages the stress along the flow)
and the coordination number against strain, from two runs with a particle
series and a diagnostics time series (``output.particle_series``, ``output.diagnostics`` with
wall_shear_stress and coordination_number).

    python docs/figures/aggregates.py RUN_DENSE RUN_HOLLOW docs/seed_aggregates.png \
        "2500 1/s, 5 cells per diameter"
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def _run(folder: str) -> dict:
    import h5py
    import numpy as np

    f = Path(folder)
    scene = json.loads((f / "scene.json").read_text())
    walls = scene["domain"]["boundaries"]["z"]
    lz = float(scene["domain"]["lengths"][2])
    rate = (walls["high"]["velocity"][0] - walls["low"]["velocity"][0]) / lz
    mu = float(scene["fluid"]["viscosity"])
    start = float(scene["stages"][0]["duration"])
    with h5py.File(f / "particles.h5", "r", swmr=True) as h5:
        keep = h5["step"][:] >= 0
        pos = h5["position"][keep]
        times = h5["time"][keep]
        radius = h5["radius"][:]
    series = {"strain": [], "mu_r": [], "coordination": []}
    with open(f / "timeseries.csv") as fh:
        for r in csv.DictReader(fh):
            t = float(r["time"])
            if t > start and r["wall_shear_stress"]:
                series["strain"].append(rate * (t - start))
                series["mu_r"].append(float(r["wall_shear_stress"]) / (mu * rate))
                series["coordination"].append(float(r["coordination_number"]))
    return {"pos": pos, "times": times, "radius": radius, "rate": rate, "start": start,
            "lengths": [float(v) for v in scene["domain"]["lengths"]],
            "series": {k: np.array(v) for k, v in series.items()}}


def main(dense: str, hollow: str, out: str, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    runs = {"dense": _run(dense), "hollow": _run(hollow)}
    fig = plt.figure(figsize=(9.6, 7.0))
    grid = fig.add_gridspec(2, 3, width_ratios=[1, 1, 1.3])
    for row, (name, r) in enumerate(runs.items()):
        first = int((r["times"] <= r["start"] + 1e-15).sum()) - 1
        for col, (k, label) in enumerate(((max(first, 0), "start of shear"), (-1, "end"))):
            ax = fig.add_subplot(grid[row, col])
            p = r["pos"][k] * 1e6
            strain = r["rate"] * max(r["times"][k] - r["start"], 0.0)
            order = p[:, 1].argsort()  # far spheres first
            circles = [Circle((p[i, 0], p[i, 2]), r["radius"][i] * 1e6) for i in order]
            pc = PatchCollection(circles, cmap="viridis", edgecolor="k", linewidth=0.2)
            pc.set_array(p[order, 1])
            ax.add_collection(pc)
            ax.set_xlim(0, r["lengths"][0] * 1e6)
            ax.set_ylim(0, r["lengths"][2] * 1e6)
            ax.set_aspect("equal")
            ax.set_title(f"{name}, {label} (strain {strain:.2f})", fontsize=9)
            ax.set_xlabel("x (µm), flow")
            ax.set_ylabel("z (µm), gradient")
        ax = fig.add_subplot(grid[row, 2])
        s = r["series"]
        ax.plot(s["strain"], s["mu_r"], color="C0")
        ax.set_xlabel("strain γ̇t")
        ax.set_ylabel("mean |τ_wall| / (μ γ̇)", color="C0")
        ax.grid(alpha=0.3)
        ax2 = ax.twinx()
        ax2.plot(s["strain"], s["coordination"], color="C3")
        ax2.set_ylabel("coordination number", color="C3")
        ax.set_title(name, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


if __name__ == "__main__":
    main(*sys.argv[1:5])

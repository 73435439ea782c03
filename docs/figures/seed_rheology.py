"""The seed's dispersed suspensions (ch. 6, fig. 6-5): mu_r against the shear rate from a study
table (``ibmflow study studies/seed_rheology.yaml``), beside Krieger–Dougherty at each
suspension's phi and the band of +-2.5 % the seed's suspensions met.

    python docs/figures/seed_rheology.py runs/seed_rheology/study.csv docs/seed_rheology.png \
        "8 cells per diameter"
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict


def main(table: str, out: str, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = defaultdict(list)
    with open(table) as fh:
        for r in csv.DictReader(fh):
            if r["status"] == "ok":
                lines[int(r["particles.groups.0.count"])].append(
                    (float(r["shear_rate"]), float(r["mu_r"]), float(r["mu_r_std"]),
                     float(r["mu_r_kd"]), float(r["phi"])))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for (count, pts), colour in zip(sorted(lines.items(), reverse=True), ("C0", "C1")):
        pts.sort()
        x = [p[0] for p in pts]
        kd, phi = pts[0][3], pts[0][4]
        ax.axhspan(kd * 0.975, kd * 1.025, color=colour, alpha=0.12, lw=0)
        ax.axhline(kd, color=colour, ls="--", lw=1,
                   label=f"Krieger–Dougherty, φ = {phi:.3f} (± 2.5 %)")
        ax.errorbar(x, [p[1] for p in pts], yerr=[p[2] for p in pts], color=colour, marker="o",
                    capsize=3, label=f"{count} spheres")
    ax.set_xscale("log")
    ax.set_xlabel("shear rate γ̇ (1/s)")
    ax.set_ylabel("relative viscosity μ_r")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main(*sys.argv[1:4])

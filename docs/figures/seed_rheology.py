"""The seed's suspensions (ch. 6, figs. 6-5 and 6-9): mu_r against the shear rate from a study
table (``ibmflow study studies/seed_rheology.yaml``), beside Krieger–Dougherty at each
suspension's phi and the band of +-2.5 % the seed's suspensions met; with a second table
(``studies/seed_rheology_aggregates.yaml``: shear_rate, particles.groups.0.inner_diameter,
mu_r, mu_r_std, mu_r_kd_envelope), the dense and the hollow aggregate beside the seed's values
(at 10 1/s Krieger–Dougherty for one solid sphere of 8.66 um, at 2500 1/s 20 % and 26 % below).

    python docs/figures/seed_rheology.py runs/seed_rheology/study.csv docs/seed_rheology.png \
        "8 cells per diameter" [runs/seed_rheology_aggregates/study.csv]
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict


SEED_THINNING = {"dense": 0.20, "hollow": 0.26}  # the seed's fall of mu_r from 10 to 2500 1/s


def _aggregates(ax, table: str) -> None:
    lines = defaultdict(list)
    with open(table) as fh:
        for r in csv.DictReader(fh):
            if r["status"] == "ok":
                kind = "hollow" if r["particles.groups.0.inner_diameter"] else "dense"
                lines[kind].append((float(r["shear_rate"]), float(r["mu_r"]),
                                    float(r["mu_r_std"]), float(r["mu_r_kd_envelope"])))
    for (kind, pts), colour in zip(sorted(lines.items()), ("C2", "C3")):
        pts.sort()
        ax.errorbar([p[0] for p in pts], [p[1] for p in pts], yerr=[p[2] for p in pts],
                    color=colour, marker="s", capsize=3, label=f"{kind} aggregate")
        solid = pts[0][3]
        ax.plot([10, 2500], [solid, solid * (1 - SEED_THINNING[kind])], color=colour, ls="",
                marker="*", ms=11, mfc="none", label=f"the seed, {kind} aggregate")


def main(table: str, out: str, title: str = "", aggregates: str = "") -> None:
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
    if aggregates:
        _aggregates(ax, aggregates)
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
    main(*sys.argv[1:5])

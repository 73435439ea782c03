"""The seed's case 1 (ch. 5, fig. 5-5 and table 5-2): the lift f_L against z/h from study
tables of ``studies/seed_lift.yaml`` and ``seed_lift_large.yaml`` (whole or cut), one panel per
Re, a line per scheme and diameter, the seed's z_eq/h marked on the axis.

    python docs/figures/seed_lift.py docs/seed_lift.png TABLE.csv [TABLE.csv ...]
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict

# table 5-2 of the seed: z_eq/h per (Re, d in um)
SEED = {(20, 1.25): 0.58, (20, 1.75): 0.54, (80, 1.25): 0.65, (80, 1.75): 0.55,
        (320, 1.25): 0.65, (320, 1.75): 0.59}
COLOURS = {"direct_forcing": "C0", "volume_fraction": "C1", "ghost_cell": "C2"}
STYLES = {1.25: ("-", "o"), 1.75: ("--", "s")}


def rows(tables: list[str]) -> dict:
    """(Re, d, scheme) -> {z/h: f_L}; the last table wins where two ran the same point."""
    out = defaultdict(dict)
    for table in tables:
        with open(table) as fh:
            for r in csv.DictReader(fh):
                if r["status"] != "ok":
                    continue
                d = round(2e6 * float(r["particles.groups.0.items.0.radius"]), 2)
                key = (round(float(r["Re"])), d, r["forcing.kind"])
                out[key][float(r["z_over_h"])] = float(r["f_L"])
    return out


def main(out: str, *tables: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lines = rows(list(tables))
    res = sorted({k[0] for k in lines})
    fig, axes = plt.subplots(1, len(res), figsize=(4.2 * len(res), 3.8), squeeze=False)
    for ax, re in zip(axes[0], res):
        for (r, d, kind), pts in sorted(lines.items()):
            if r != re:
                continue
            z = sorted(pts)
            ls, mk = STYLES.get(d, ("-.", "^"))
            ax.plot(z, [pts[v] for v in z], ls=ls, marker=mk, ms=4, color=COLOURS.get(kind, "k"),
                    label=f"{kind.replace('_', ' ')}, d = {d} µm")
        for (r, d), zeq in SEED.items():
            if r == re:
                ax.axvline(zeq, color="0.5", ls=STYLES[d][0], lw=0.8)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set_title(f"Re = {re} (u_max, D_h); grey: the seed's z_eq/h", fontsize=9)
        ax.set_xlabel("z/h")
        ax.set_ylabel("f_L = F_L D_h² / (ρ u_max² d⁴)")
        ax.set_xlim(0.15, 0.85)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    main(*sys.argv[1:])

"""A study's figures: a metric against a parameter, one line per value of the ``lines``
parameters (and of any other parameter that varies at a given x, so no line mixes runs). Drawn
from the finished rows; a figure with no point is not written (and an old one is removed), and says why.
matplotlib is the ``viz`` extra."""

from __future__ import annotations

import math
from pathlib import Path

from ibmflow.compare import _cell
from ibmflow.output.atomic import atomic_path

__all__ = ["draw", "series"]


def _number(v) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(v) else None


def series(fig, rows: list[dict], keys: list[str]) -> list[tuple[str, list[tuple]]]:
    """(label, [(x, y, err), ...]) per line, x sorted; rows without a finite y left out."""
    x_numeric = all(_number(r.get(fig.x)) is not None for r in rows if r.get(fig.x) is not None)
    lines: dict[str, list[tuple]] = {}
    for r in rows:
        y = _number(r.get(fig.y))
        x = r.get(fig.x)
        if y is None or x is None or (fig.logy and y <= 0):
            continue
        if x_numeric and fig.logx and x <= 0:
            continue
        err = _number(r.get(fig.error)) if fig.error else None
        label = ", ".join(f"{k}={_cell(r.get(k))}" for k in keys)
        lines.setdefault(label, []).append((x if x_numeric else _cell(x), y, err))
    if x_numeric:
        for pts in lines.values():
            pts.sort(key=lambda p: p[0])
    return list(lines.items())


def _line_keys(fig, rows: list[dict], params: list[str]) -> list[str]:
    """``lines``, and any other parameter that takes several values among rows with the same x
    and the same line values (so a parameter that x is derived from does not split lines)."""
    keys = list(fig.line_keys)
    for k in params:
        if k == fig.x or k in keys:
            continue
        seen: dict[tuple, set] = {}
        for r in rows:
            group = (_cell(r.get(fig.x)),) + tuple(_cell(r.get(c)) for c in keys)
            seen.setdefault(group, set()).add(_cell(r.get(k)))
        if any(len(v) > 1 for v in seen.values()):
            keys.append(k)
    return keys


def draw(out: Path, study, rows: list[dict], search_rows: list[dict], echo=print,
         title: str = "") -> list[Path]:
    figs = study.figures
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        echo("study: no figures: matplotlib is the viz extra (pip install 'ibmflow[viz]')")
        return []
    written = []
    for fig in figs:
        path = out / f"{fig.stem}.png"
        if fig.y == "root":
            data = [r for r in search_rows if r.get("status") == "ok"]
            params = [k for k in study.vary if k != study.search.along]
        else:
            data = [r for r in rows if r.get("status") == "ok"]
            params = list(study.vary) + ([study.search.along] if study.search else [])
        lines = series(fig, data, _line_keys(fig, data, params))
        if not lines:
            path.unlink(missing_ok=True)
            why = ("no run finished" if not data else f"no finished run has a number for {fig.y}"
                   + (" > 0 (logy)" if fig.logy else ""))
            echo(f"study: figure {path.name} not drawn: {why}")
            continue
        f, ax = plt.subplots(figsize=(6.4, 4.8))
        for label, pts in lines:
            xs, ys, es = zip(*pts)
            if any(e is not None for e in es):
                ax.errorbar(xs, ys, yerr=[e or 0.0 for e in es], fmt="o-", capsize=3,
                            label=label or None)
            else:
                ax.plot(xs, ys, "o-", label=label or None)
        if fig.logx:
            ax.set_xscale("log")
        if fig.logy:
            ax.set_yscale("log")
        ax.set_xlabel(fig.x)
        ylabel = f"{study.search.along} where {study.search.metric} = {study.search.target:g}" \
            if fig.y == "root" else fig.y
        ax.set_ylabel(ylabel + (f" (bars: {fig.error})" if fig.error else ""))
        ax.set_title(fig.title or title or study.name or "", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        if any(label for label, _ in lines):
            ax.legend(fontsize=8)
        with atomic_path(path) as tmp:
            f.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
        plt.close(f)
        written.append(path)
    return written

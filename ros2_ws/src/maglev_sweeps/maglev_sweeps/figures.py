"""The sweep's figures, ``fig_<metric>.png`` (matplotlib, Agg): a line over one varying
axis, a heat map over two (a failed point is a red x), lines per combination of the others
beyond two."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

from .metrics import HEADLINE, METRICS
from .points import canonical_json


def is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> float:
    return float(v) if is_number(v) and math.isfinite(v) else math.nan


def figure_metrics(rows: list[dict[str, Any]], which: str | Sequence[str]) -> list[str]:
    """The metrics to draw: numeric, finite somewhere, of 'headline', 'all', 'none' or a list."""
    if which == "none":
        return []
    names = list(HEADLINE) if which == "headline" else list(METRICS) if which == "all" else list(which)
    ok = [r for r in rows if r["status"] == "ok"]
    out = []
    for m in names:
        vals = {_finite(r.get(m)) for r in ok} - {math.nan}
        vals = {v for v in vals if math.isfinite(v)}
        if m in METRICS and vals and (which != "all" or len(vals) > 1 or len(ok) == 1):
            out.append(m)     # 'all' leaves out metrics that are the same at every point
    return out


def write_figures(rows: list[dict[str, Any]], axis_names: list[str], out: Path, metrics: list[str]) -> list[Path]:
    """fig_<metric>.png: a line over one varying axis, a heat map over two (lines per
    combination of the others beyond two; a scatter when two axes do not form a grid)."""
    if not metrics or not rows:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    varying = [n for n in axis_names if len({canonical_json(r.get(n)) for r in rows}) > 1]
    paths = []
    for m in metrics:
        unit, meaning = METRICS[m]
        label = f"{m} [{unit}]" if unit else m
        fig, ax = plt.subplots(figsize=(7, 4.5))
        if not varying:
            ax.bar([0], [_finite(ok[0].get(m)) if ok else math.nan])
            ax.set_xticks([0], ["the point"])
            ax.set_ylabel(label)
        elif len(varying) == 1 or len(varying) > 2:
            _lines(ax, ok, varying[0], varying[1:], m)
            ax.set_ylabel(label)
        else:
            _heat(fig, ax, rows, varying[0], varying[1], m, label)
        failed = len(rows) - len(ok)
        ax.set_title(f"{meaning}" + (f"  ({failed} failed point(s): {'x' if len(varying) == 2 else 'not shown'})"
                                      if failed else ""), fontsize=9)
        fig.tight_layout()
        path = out / f"fig_{m}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def _axis_positions(values: list) -> tuple[list[float], list[str] | None]:
    """Numeric axis: the values; otherwise category positions and their labels."""
    if all(is_number(v) for v in values):
        return [float(v) for v in values], None
    cats = []
    for v in values:
        if canonical_json(v) not in [canonical_json(c) for c in cats]:
            cats.append(v)
    return [float([canonical_json(c) for c in cats].index(canonical_json(v))) for v in values], [str(c) for c in cats]


def _lines(ax, ok: list[dict[str, Any]], x_name: str, others: list[str], metric: str, max_lines: int = 12) -> None:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in ok:
        groups.setdefault(canonical_json([r.get(o) for o in others]), []).append(r)
    for i, (g, rs) in enumerate(groups.items()):
        if i == max_lines:
            ax.text(0.01, 0.01, f"first {max_lines} of {len(groups)} combinations", transform=ax.transAxes,
                    fontsize=8)
            break
        xs, cats = _axis_positions([r.get(x_name) for r in rs])
        order = sorted(range(len(xs)), key=lambda k: xs[k])
        label = ", ".join(f"{o}={rs[0].get(o)}" for o in others) or None
        ax.plot([xs[k] for k in order], [_finite(rs[k].get(metric)) for k in order], "o-", ms=4, label=label)
        if cats:
            ax.set_xticks(range(len(cats)), cats)
    ax.set_xlabel(x_name)
    ax.grid(True, alpha=0.3)
    if others:
        ax.legend(fontsize=7)


def _heat(fig, ax, rows: list[dict[str, Any]], x_name: str, y_name: str, metric: str, label: str) -> None:
    """Cells of the x, y grid coloured by the metric; a failed point is an 'x'."""
    import numpy as np

    ok = [r for r in rows if r["status"] == "ok"]

    xs = sorted({canonical_json(r.get(x_name)): r.get(x_name) for r in rows}.values(), key=_sort_key)
    ys = sorted({canonical_json(r.get(y_name)): r.get(y_name) for r in rows}.values(), key=_sort_key)
    grid = np.full((len(ys), len(xs)), np.nan)
    cx = [canonical_json(v) for v in xs]
    cy = [canonical_json(v) for v in ys]
    for r in ok:
        grid[cy.index(canonical_json(r.get(y_name))), cx.index(canonical_json(r.get(x_name)))] = _finite(r.get(metric))
    mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, np.ma.masked_invalid(grid),
                         shading="flat", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    step_x = max(1, len(xs) // 12)
    step_y = max(1, len(ys) // 12)
    ax.set_xticks(range(0, len(xs), step_x), [f"{v:.4g}" if is_number(v) else str(v) for v in xs[::step_x]],
                  rotation=45 if len(xs) > 6 else 0, fontsize=8)
    ax.set_yticks(range(0, len(ys), step_y), [f"{v:.4g}" if is_number(v) else str(v) for v in ys[::step_y]],
                  fontsize=8)
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    for r in rows:
        if r["status"] != "ok":
            ax.plot(cx.index(canonical_json(r.get(x_name))), cy.index(canonical_json(r.get(y_name))), "x", color="r",
                    ms=8)
    if grid.size <= 64 and np.isfinite(grid).any():
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                light = hi > lo and (v - lo) / (hi - lo) > 0.6
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=7, color="k" if light else "w")


def _sort_key(v: Any) -> tuple:
    return (0, float(v), "") if is_number(v) else (1, 0.0, str(v))

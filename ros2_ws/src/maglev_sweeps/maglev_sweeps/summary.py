"""The sweep's outputs after the points: the table, the figures and ``summary.md`` (the
base run, axes, counts, failed points, each metric's range over the ok points, the figures,
the ROS 2 check, the headline table)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from maglev_bringup.graph_config import RunConfig
from maglev_sim import topics

from .figures import figure_metrics, is_number, write_figures
from .metrics import HEADLINE, METRICS
from .store import RESULTS_FILE
from .table import axis_names as table_axis_names
from .table import write_table

if TYPE_CHECKING:
    from .axes import Axis
    from .execution import SweepOutcome


def write_outputs(outcome: SweepOutcome, axes: Sequence[Axis], base: dict[str, Any] | None,
                  figures: str | Sequence[str], limit_curve: dict[str, Any] | None) -> dict[str, Path]:
    """results.parquet / .csv, fig_<metric>.png and summary.md of the outcome; their paths."""
    out = outcome.out
    files = write_table(outcome.rows, out)
    names = table_axis_names(outcome.points, axes)
    figs = write_figures(outcome.rows, names, out, figure_metrics(outcome.rows, figures))
    files["summary"] = write_summary(outcome, names, base, figs, limit_curve)
    for p in figs:
        files[p.stem] = p
    return files


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return "not settled" if v == math.inf else f"{v:.4g}"
    return str(v)


def write_summary(outcome: SweepOutcome, axis_names: list[str], base: dict[str, Any] | None, figures: list[Path],
                  limit_curve: dict[str, Any] | None) -> Path:
    """OUT/summary.md."""
    rows = outcome.rows
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"# Sweep `{outcome.out}`", ""]
    lines += _interrupted_lines(outcome)
    lines += _definition_lines(outcome, axis_names, base, limit_curve)
    lines += _failed_lines(rows, axis_names)
    shown = [m for m in METRICS if any(is_number(r.get(m)) for r in ok)]
    lines += _metric_lines(ok, axis_names, shown)
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    if outcome.verify:
        lines += _verify_lines(outcome.verify)
    if outcome.refine:
        lines += _refine_lines(outcome.refine)
    if rows and len(rows) <= 60:
        cols = ["point", *axis_names, "status", *[m for m in HEADLINE if m in shown]]
        lines += ["", "## Table (headline metrics)", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    path = outcome.out / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _refine_lines(ref: dict[str, Any]) -> list[str]:
    """--refine: each curve's extremum (OUT/refine.json has the same)."""
    axis, metric, sense = ref["axis"], ref["metric"], ref["sense"]
    lines = ["", f"## Refined: {metric} {sense} along `{axis}`", "",
             f"{ref['method']}, to {ref['tolerance']:g} on `{axis}`, at most {ref['max_points_per_curve']} points "
             "added a curve (refine.json).", ""]
    for c in ref["curves"]:
        fixed = ", ".join(f"{k} = {_fmt(v)}" for k, v in c.items() if k not in _REFINE_KEYS and not
                          k.endswith(f"_at_{sense}") and k != f"{metric}_{sense}") or "the one curve"
        if f"{axis}_at_{sense}" in c:
            lines.append(f"- {fixed}: **{metric} {sense} {c[f'{metric}_{sense}']:.6g} at {axis} = "
                         f"{c[f'{axis}_at_{sense}']:.6g}** (coarse best {c['coarse_best']:.6g}; bracket "
                         f"{c['bracket'][0]:g} … {c['bracket'][1]:g}, {c['points_added']} point(s) added; "
                         f"{c['status']})"
                         + (f"; the axis extended beyond the grid to {', '.join(f'{x:g}' for x in ext['extended'])} "
                            f"({ext['stopped']})" if (ext := c.get("extension") or {}).get("extended") else "")
                         + (f"; {c['note']}" if c.get("note") else ""))
        else:
            lines.append(f"- {fixed}: {c['status']}")
    return lines


_REFINE_KEYS = ("status", "bracket", "bracket_at_grid_edge", "points_added", "tolerance", "coarse_best", "note",
                "extension")


def _interrupted_lines(outcome: SweepOutcome) -> list[str]:
    """The mark of an interrupted sweep: which signal, how many points are done and that the
    rest is resumable."""
    if not outcome.interrupted:
        return []
    import signal

    distinct = len({p.key for p in outcome.points})
    done = len({r["key"] for r in outcome.rows})
    how = signal.Signals(outcome.signum).name if outcome.signum else "an interrupt"
    return [f"**Interrupted** by {how}: {done} of {distinct} point(s) done, the table and this summary hold those; "
            f"the other {distinct - done} are not run yet: run the same command again (same `--out`) to run them "
            f"(the points recorded in `{RESULTS_FILE}` are skipped).", ""]


def _definition_lines(outcome: SweepOutcome, axis_names: list[str], base: dict[str, Any] | None,
                      limit_curve: dict[str, Any] | None) -> list[str]:
    """The base run, the axes' values, the counts, this run, the code versions, the limit curve."""
    rows = outcome.rows
    distinct = len({p.key for p in outcome.points})
    ok = [r for r in rows if r["status"] == "ok"]
    defaults = RunConfig().as_dict()
    changed = {k: v for k, v in (base or {}).items() if k in defaults and v != defaults[k] and k != "duration"
               and k not in axis_names}
    lines = [f"- base run: {', '.join(f'{k} = {v}' for k, v in changed.items()) or 'the defaults'}"]
    for n in axis_names:
        vals = []
        for p in outcome.points:
            v = p.values.get(n)
            if v not in vals:
                vals.append(v)
        shown = ", ".join(_fmt(v) for v in vals[:12]) + (f", ... ({len(vals)} values)" if len(vals) > 12 else "")
        lines.append(f"- axis `{n}`: {shown}")
    pending = distinct - len({r['key'] for r in rows})
    lines.append(f"- points: {len(outcome.points)} ({distinct} distinct configs): {len(ok)} ok, "
                 f"{len(rows) - len(ok)} failed" + (f", {pending} not run yet" if pending else ""))
    lines.append(f"- this run: {outcome.ran} point(s) in {outcome.elapsed:.1f} s on {outcome.backend}, "
                 f"{outcome.skipped} skipped (already in {RESULTS_FILE})"
                 + (" — interrupted" if outcome.interrupted else ""))
    codes = sorted({str(outcome.records[r['key']].get('code')) for r in rows if outcome.records[r['key']].get('code')})
    if codes:
        lines.append(f"- code: {', '.join(codes)}" + (" (points from different code versions!)" if len(codes) > 1
                                                       else ""))
    if limit_curve:
        lines.append("- limit curve: " + ("the shipped EXAMPLE curve (maglev_sim/config/example_psd_limit.yaml), "
                                          "not a standard" if limit_curve.get("example") else
                                          f"{limit_curve.get('name')} ({limit_curve.get('source')})"))
    lines.append("- table: `results.parquet`, `results.csv` (one row per point; metric units in docs/sweeps.md)")
    return lines


def _failed_lines(rows: list[dict[str, Any]], axis_names: list[str]) -> list[str]:
    failed = [r for r in rows if r["status"] != "ok"]
    if not failed:
        return []
    lines = ["", "## Failed points", "", "| point | " + " | ".join(axis_names) + " | error |",
             "|---|" + "---|" * len(axis_names) + "---|"]
    for r in failed[:50]:
        err = str(r["error"]).replace("|", "/").replace("\n", " ")
        lines.append(f"| {r['point']} | " + " | ".join(_fmt(r.get(n)) for n in axis_names) + f" | {err[:300]} |")
    if len(failed) > 50:
        lines.append(f"| ... | {len(failed) - 50} more in the table |")
    return lines


def _metric_lines(ok: list[dict[str, Any]], axis_names: list[str], shown: list[str]) -> list[str]:
    """Each shown metric's min and max over the ok points, and where."""
    if not shown:
        return []
    lines = ["", "## Metrics over the ok points", "", "| metric | unit | min | at | max | at |",
             "|---|---|---|---|---|---|"]

    def at(r: dict[str, Any]) -> str:
        return ", ".join(f"{n}={_fmt(r.get(n))}" for n in axis_names) or f"point {r['point']}"
    for m in shown:
        vals = [(r[m], r) for r in ok if is_number(r.get(m)) and not math.isnan(r[m])]
        if not vals:
            continue
        lo = min(vals, key=lambda x: x[0])
        hi = max(vals, key=lambda x: x[0])
        lines.append(f"| {m} | {METRICS[m][0]} | {_fmt(lo[0])} | {at(lo[1])} | {_fmt(hi[0])} | {at(hi[1])} |")
    return lines


def _verify_lines(v: dict[str, Any]) -> list[str]:
    """The ROS 2 check's section (verify_points)."""
    lines = ["", "## Verify: the ROS 2 graph in lockstep against the numeric path", "",
             f"{len(v['points'])} random point(s) (seed {v['seed']}), "
             f"{'one process' if v['single_process'] else 'one process per node'}: largest |difference| "
             f"of the {topics.STATE} arrays {v['max_abs_difference']:.3g} -> "
             f"{'PASS (identical)' if v['max_abs_difference'] == 0 else 'PASS (round-off)' if v['passed'] else 'FAIL'}",
             "", "| point | key | steps | max abs diff | worst field | graph wall time [s] |",
             "|---|---|---|---|---|---|"]
    for e in v["points"]:
        lines.append(f"| {e['point']} | {e['key']} | {e.get('steps')} | {_fmt(e.get('max_abs_difference'))} | "
                     f"{e.get('worst_field') or e.get('error', '')} | {_fmt(e.get('graph_wall_time_s'))} |")
    return lines

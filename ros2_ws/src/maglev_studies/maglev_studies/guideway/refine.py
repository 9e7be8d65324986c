"""Figs. 5 and 7 refined: each curve's maximum found between the coarse grid's points.

After the grid, every Fig. 5 curve (layout x coupling: the steady max Y_g over v/v_c) and
every Fig. 7 curve (one car with N magnets: the max midspan sag over the speed [m/s]) is
refined with the sweep package's bounded Brent (``maglev_sweeps.refine.refine_curve``,
inside the coarse best's bracket) to ``StudyGrid.refine_tol_alpha`` in v/v_c (Fig. 5) and
``refine_tol_speed`` m/s (Fig. 7), adding at most ``refine_points`` a curve. A best point
at the grid's edge is first followed beyond it in grid steps (``extend_to_bracket``) up to
the curve's limits: Fig. 5 the full grid's v/v_c range (FIG5_LIMITS), Fig. 7 from the full
grid's lowest speed to ``StudyGrid.max_speed`` (default the critical speed v_c = 2 f_1 L of
Table 1's span, 249.25 m/s, at which a single moving load's passing frequency v / 2L is the
first mode's: ``fig7_limits``). Each added
point is a study point like the grid's (``two_dof_config`` / ``table1_config`` with the
same worker-side analysis), keyed by its config, run on the sweep's own Dask client (or in
process) as results come back (the curves at once, one thread each), recorded in
OUT/sweep/points.jsonl: a rerun asks for the same points (the search is deterministic) and
runs none of them. No rclpy.
"""
from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Callable

from maglev_sweeps.points import Point, config_point
from maglev_sweeps.refine import Curve, Refine, refine_curve

from .configs import FULL, StudyGrid, table1_config, two_dof_config
from .references import table1_beam
from .worker import STUDY_POINT_FN

FIG5_METRIC = "max_yg"          # two_dof_metrics' steady max Y_g (the last span; two-span: the larger of xi 0.5/1.5)
FIG7_METRIC = "max_sag_m"       # table1_metrics' max midspan sag [m]
FIG5_LIMITS = (FULL.alphas[0], FULL.alphas[-1])   # v/v_c an edge maximum is followed to: the full grid's range


def fig7_limits(grid: StudyGrid) -> tuple[float, float]:
    """[m/s] the speeds an edge maximum of Fig. 7 is followed to: the full grid's lowest speed
    and ``grid.max_speed`` (default v_c = 2 f_1 L of Table 1's span)."""
    return FULL.magnet_speeds[0], grid.max_speed or table1_beam().critical_speed


class Stopped(Exception):
    """A signal asked the sweep to stop: the curve's search ends."""


@dataclass
class StudyCurve:
    """One curve to refine: its figure, its name in the JSON, the axis, how a point at x is
    planned (key, config) and which number of the point's record is the curve's value."""

    figure: int
    name: str
    axis: str                                            # 'alpha' (v/v_c) or 'speed' [m/s]
    coarse_keys: list[tuple[float, str]]                 # (x, planned key) of the grid's points
    plan: Callable[[float], tuple[str, Any, dict[str, Any]]]   # x -> (planned key, config | (config, window), spec)
    value: Callable[[dict[str, Any]], float | None]     # a point's study numbers -> the curve's value
    tol: float
    max_points: int
    limits: tuple[float, float] | None = None          # the axis range an edge maximum is followed into


def _two_dof_value(extra: dict[str, Any]) -> float | None:
    return (extra.get("two_dof") or {}).get("steady", {}).get(FIG5_METRIC)


def _table1_value(extra: dict[str, Any]) -> float | None:
    return (extra.get("table1") or {}).get(FIG7_METRIC)


def study_curves(grid: StudyGrid, two: dict[str, Any], t1: dict[str, Any], sweep_key: Callable[..., str]
                 ) -> list[StudyCurve]:
    """The curves the grid refines (Fig. 5 and Fig. 7 where the grid runs them)."""
    g = grid
    out: list[StudyCurve] = []
    if g.wants(5):
        for layout in ("single_span", "two_span"):
            for coupling in ("uncoupled", "coupled"):
                def plan5(a: float, layout=layout, coupling=coupling):
                    return (f"2dof/refine/{layout}/{coupling}/{a:.9g}",
                            two_dof_config(layout, coupling, a, g.sweep_rate, g.settle_time, modes=g.modes),
                            {"history": False, **two})
                out.append(StudyCurve(5, f"{layout}/{coupling}", "alpha",
                                      [(a, sweep_key(layout, coupling, a)) for a in g.alphas], plan5,
                                      _two_dof_value, g.refine_tol_alpha, g.refine_points, FIG5_LIMITS))
    if g.wants(7):
        modes = g.modes if g.partial else None
        for n in g.magnets:
            def plan7(v: float, n=n):
                return (f"magnets/{n}/refine/{v:.9g}", table1_config(1, n, v, g.sweep_rate, spans=4, modes=modes),
                        {"arrays": False, "psd": False, **t1})
            out.append(StudyCurve(7, str(n), "speed", [(v, f"magnets/{n}/sweep/{v:.0f}") for v in g.magnet_speeds],
                                  plan7, _table1_value, g.refine_tol_speed, g.refine_points, fig7_limits(g)))
    return out


OTHER_FIG5 = ("max_yg_xi0.5", "max_yg_xi1.5", "max_yp_acc", "max_ys_acc")


def _at_peak(figure: int, extra: dict[str, Any]) -> dict[str, Any]:
    """The refined point's other numbers: Fig. 5 its steady maxima, Fig. 7 its sags."""
    if figure == 5:
        return dict(extra["two_dof"]["steady"])
    t = extra["table1"]
    return {k: t[k] for k in ("speed", "max_sag_m", "max_sag_ratio", "per_span_sag_m")}


def _other_maxima(extras: dict[float, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Fig. 5's other plotted maxima over the curve's points (coarse and added; not refined
    themselves): where on the points each is largest, and its value."""
    out = {}
    for k in OTHER_FIG5:
        xs = [(x, e["two_dof"]["steady"][k]) for x, e in extras.items() if k in e["two_dof"]["steady"]]
        if xs:
            x, y = max(xs, key=lambda xy: xy[1])
            out[k] = {"alpha": x, "value": y}
    return out


def study_point_of(key: str, cfg: Any, spec: dict[str, Any]) -> Point:
    """The sweep point of a planned study run (as ``Study.sweep_points`` makes them)."""
    cfg, window = cfg if isinstance(cfg, tuple) else (cfg, None)
    spec = dict(spec)
    if window is not None:
        spec["window"] = list(window)
    return config_point(0, cfg, {"study_point": key}, {"fn": STUDY_POINT_FN, "args": spec})


def refine_curves(curves: list[StudyCurve], sweep_keys: dict[str, str], records: dict[str, dict[str, Any]],
                  run: Callable[[Point], dict[str, Any]], parallel: bool, stopped: Callable[[], bool],
                  progress: Callable[[str], None] | None = None
                  ) -> tuple[list[Point], list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Refine every curve (one thread each when ``parallel``: ``run`` submits to the sweep's
    Dask client). ``sweep_keys``: planned key -> sweep key of the grid's points; ``records``:
    the sweep's records by sweep key (a point found there is reused, not run). Returns (the
    added points in the order asked for, each curve's result, planned key -> the record of
    every added point)."""
    added: list[Point] = []
    planned: dict[str, dict[str, Any]] = {}
    lock = threading.Lock()

    def one(c: StudyCurve) -> dict[str, Any]:
        coarse = []
        extras: dict[float, dict[str, Any]] = {}       # x -> the point's study numbers (coarse and added)
        for x, key in c.coarse_keys:
            rec = records.get(sweep_keys.get(key, ""))
            y = c.value(rec.get("extra") or {}) if rec and rec.get("status") == "ok" else None
            if isinstance(y, (int, float)) and math.isfinite(y):
                coarse.append((float(x), float(y)))
                extras[float(x)] = rec["extra"]
        curve = Curve({"figure": c.figure, "curve": c.name}, coarse)
        spec = Refine(FIG5_METRIC if c.figure == 5 else FIG7_METRIC, "max", c.axis, c.tol, c.max_points, c.limits)

        def evaluate(x: float) -> float | None:
            if stopped():
                raise Stopped
            key, cfg, args = c.plan(x)
            p = study_point_of(key, cfg, args)
            with lock:
                added.append(p)
            rec = records.get(p.key)
            reused = rec is not None and rec.get("status") == "ok"
            if not reused:
                rec = run(p)
            with lock:
                planned[key] = rec
            y = c.value(rec.get("extra") or {}) if rec.get("status") == "ok" else None
            if y is not None:
                extras[float(x)] = rec["extra"]
            if progress:
                progress(f"[guideway_study] refine Fig. {c.figure} {c.name} {c.axis}={x:.6g} -> "
                         + (f"{y:.6g}" if isinstance(y, (int, float)) else str(rec.get("status")))
                         + (" (reused)" if reused else ""))
            return float(y) if isinstance(y, (int, float)) else None

        try:
            res = refine_curve(curve, spec, evaluate)
        except Stopped:
            res = {**curve.fixed, "status": "interrupted", "points_added": len(curve.added)}
        res["tolerance_met"] = res.get("status") == "refined"
        res["axis"], res["metric"] = c.axis, spec.metric
        res["position"], res["value"] = res.get(f"{c.axis}_at_max"), res.get(f"{spec.metric}_max")
        if res["position"] is not None:
            res["at_peak"] = _at_peak(c.figure, extras[res["position"]])
            if c.figure == 5:
                res["other_maxima_on_the_points"] = _other_maxima(extras)
        res["added"] = [[x, y] for x, y in curve.added]
        return res

    if parallel and len(curves) > 1:
        with ThreadPoolExecutor(max_workers=len(curves), thread_name_prefix="study-refine") as pool:
            results = list(pool.map(one, curves))
    else:
        results = [one(c) for c in curves]
    return added, results, planned


def refinement_section(st: Any) -> dict[str, Any]:
    """guideway_study.json's ``refinement``: the method, tolerances and each curve's result
    (Fig. 5 by 'layout/coupling', Fig. 7 by magnet count); ``enabled: False`` without one."""
    g = st.grid
    out: dict[str, Any] = {"enabled": g.refine_points > 0 or bool(st.refined),
                           "max_points_per_curve": g.refine_points,
                           "method": "bounded Brent (maglev_sweeps.refine.refine_curve: scipy minimize_scalar "
                                     "'bounded') inside the coarse best's bracket; a best point at the grid's edge "
                                     "first followed beyond it in grid steps up to the limits (extend_to_bracket)",
                           "fig5": {"metric": f"steady {FIG5_METRIC} (Y_g)", "axis": "v/v_c",
                                    "tolerance": g.refine_tol_alpha, "limits": list(FIG5_LIMITS), "curves": {}},
                           "fig7": {"metric": f"{FIG7_METRIC} (max midspan sag, m)", "axis": "speed [m/s]",
                                    "tolerance": g.refine_tol_speed, "limits": list(fig7_limits(g)),
                                    "limits_why": "up to the max speed (--max-speed; default the critical speed "
                                                  "v_c = 2 f_1 L of Table 1's span)", "curves": {}},
                           "points_added": len(st.refine_records), "time_s": st.refine_time}
    for r in st.refined:
        out[f"fig{r['figure']}"]["curves"][r["curve"]] = r
    return out

"""Sweeps that find their extremes: ``--refine METRIC:max|min --along AXIS [--tol X]``.

After the coarse grid, every curve (one per combination of the other axes' values) is
refined along AXIS: the coarse points' best value and its neighbours bracket the
extremum, and bounded Brent (``scipy.optimize.minimize_scalar(method="bounded")``:
golden section with parabolic steps) adds points inside the bracket until the extremum's
position is known to ``tol`` on that axis or ``max_points`` were added. The curves run at
once, one thread each: a thread's evaluation is one point submitted to the sweep's Dask
client (or run in this process), recorded in OUT/points.jsonl the moment it comes back, so
a rerun reuses every point (the searches are deterministic: the same points are asked for
again). The result per curve (the extremum's position and value, the bracket, the points
added, whether the tolerance was met) goes to ``OUT/refine.json`` and summary.md.
"""
from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from .axes import Axis, check_axis_name
from .errors import SweepError
from .metrics import METRICS
from .points import Point, build_points

SENSES = ("max", "min")
MAX_ADDED = 20          # points a curve may add (the "about 20")


@dataclass(frozen=True)
class Refine:
    """What to refine: ``metric`` to its ``sense`` (max / min) along ``axis`` to ``tol``
    (the axis's unit), adding at most ``max_points`` a curve."""

    metric: str
    sense: str
    axis: str
    tol: float
    max_points: int = MAX_ADDED


def parse_refine(spec: str, along: str | None, tol: float | None, axes: Sequence[Axis],
                 max_points: int = MAX_ADDED) -> Refine:
    """``METRIC:max|min`` with ``--along AXIS`` (an axis of the grid with numbers) and
    ``--tol X`` (default: 1e-3 of the axis's coarse span). Raises SweepError naming what is wrong."""
    from maglev_sim.parameters import did_you_mean

    metric, _, sense = spec.partition(":")
    metric, sense = metric.strip(), sense.strip().lower()
    if metric not in METRICS:
        raise SweepError(f"--refine {spec!r}: {metric!r} is not a metric" + did_you_mean(metric, list(METRICS))
                         + f"; expected METRIC:max or METRIC:min with one of {', '.join(METRICS)}")
    if sense not in SENSES:
        raise SweepError(f"--refine {spec!r}: expected METRIC:max or METRIC:min, not {sense or 'nothing'!r} after "
                         "the colon")
    if not along:
        raise SweepError(f"--refine {spec!r} without --along: expected --along AXIS, the --grid axis to refine on")
    grid = {a.name: a for a in axes}
    try:
        name = check_axis_name(along)
    except SweepError:
        name = along.strip().replace("-", "_")
    if name not in grid:
        raise SweepError(f"--along {along!r}: not a --grid axis" + did_you_mean(name, list(grid))
                         + f"; expected one of {', '.join(grid) or '(no --grid axes)'}")
    values = grid[name].values
    if len(values) < 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                  for v in values):
        raise SweepError(f"--along {name}: values {list(values)}: expected at least two finite numbers (a numeric "
                         "axis the extremum lies on)")
    if any(isinstance(v, int) for v in values) and all(isinstance(v, int) for v in values):
        raise SweepError(f"--along {name}: an integer axis ({list(values)}): expected an axis of real numbers "
                         "(refinement adds points between the grid's)")
    span = max(values) - min(values)
    if tol is None:
        tol = 1e-3 * span
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise SweepError(f"--tol {tol!r}: expected a finite number > 0 in the unit of {name}")
    return Refine(metric, sense, name, float(tol), max_points)


@dataclass
class Curve:
    """One curve: the other axes' values and its points along the axis."""

    fixed: dict[str, Any]
    coarse: list[tuple[float, float]] = field(default_factory=list)   # (x, metric) of the ok coarse points
    added: list[tuple[float, float | None]] = field(default_factory=list)
    result: dict[str, Any] = field(default_factory=dict)


def curves(points: Sequence[Point], records: dict[str, dict[str, Any]], spec: Refine) -> list[Curve]:
    """The coarse grid's curves along ``spec.axis`` (in sweep order of their first point)."""
    out: dict[str, Curve] = {}
    for p in points:
        fixed = {k: v for k, v in p.values.items() if k != spec.axis}
        key = repr(sorted(fixed.items(), key=lambda kv: kv[0]))
        c = out.setdefault(key, Curve(fixed))
        rec = records.get(p.key) or {}
        y = (rec.get("metrics") or {}).get(spec.metric)
        x = p.values.get(spec.axis)
        if rec.get("status") == "ok" and isinstance(y, (int, float)) and math.isfinite(y) and x is not None:
            c.coarse.append((float(x), float(y)))
    return list(out.values())


def bracket(coarse: list[tuple[float, float]], sense: str) -> tuple[float, float, bool] | None:
    """(low, high, at_edge) around the coarse best: its two neighbours along the axis (at
    the grid's edge, the edge and its neighbour, flagged); None with fewer than two points."""
    pts = sorted(coarse)
    if len(pts) < 2:
        return None
    ys = [y for _, y in pts]
    i = ys.index(max(ys) if sense == "max" else min(ys))
    lo, hi = max(0, i - 1), min(len(pts) - 1, i + 1)
    return pts[lo][0], pts[hi][0], i in (0, len(pts) - 1)


class _Stopped(Exception):
    """The sweep was asked to stop: a curve's search ends."""


class _Budget(Exception):
    """A curve added its ``max_points``: its search ends with the best point so far."""


def refine_curve(curve: Curve, spec: Refine, evaluate: Callable[[float], float | None]) -> dict[str, Any]:
    """Bounded Brent on one curve; ``evaluate(x)`` runs the point at x and returns its metric
    (None: failed, treated as the worst value). The curve's result as a mapping."""
    from scipy.optimize import minimize_scalar

    b = bracket(curve.coarse, spec.sense)
    if b is None:
        curve.result = {**curve.fixed, "status": "not refined: fewer than two finished coarse points"}
        return curve.result
    lo, hi, edge = b
    sign = -1.0 if spec.sense == "max" else 1.0
    seen: dict[float, float | None] = {}

    def f(x: float) -> float:
        if len(seen) >= spec.max_points:
            raise _Budget
        y = evaluate(float(x))
        seen[float(x)] = y
        curve.added.append((float(x), y))
        return sign * y if y is not None and math.isfinite(y) else math.inf

    converged = False
    try:
        r = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                            options={"xatol": spec.tol, "maxiter": spec.max_points})
        converged = bool(r.success)
    except _Budget:
        pass
    candidates = [(x, y) for x, y in curve.coarse + curve.added if y is not None and math.isfinite(y)]
    best = (max if spec.sense == "max" else min)(candidates, key=lambda xy: xy[1])
    curve.result = {**curve.fixed, "status": "refined" if converged else
                    f"not converged to {spec.tol:g} in {spec.max_points} added points",
                    f"{spec.axis}_at_{spec.sense}": best[0], f"{spec.metric}_{spec.sense}": best[1],
                    "bracket": [lo, hi], "bracket_at_grid_edge": edge, "points_added": len(curve.added),
                    "tolerance": spec.tol, "coarse_best": (max if spec.sense == "max" else min)(
                        curve.coarse, key=lambda xy: xy[1])[1]}
    if edge:
        curve.result["note"] = (f"the coarse {spec.sense} is at the grid's edge: the extremum may lie outside "
                                f"[{min(x for x, _ in curve.coarse):g}, {max(x for x, _ in curve.coarse):g}]")
    return curve.result


def run_refinement(points: list[Point], records: dict[str, dict[str, Any]], spec: Refine,
                   base: dict[str, Any], run: Callable[[Point], dict[str, Any]],
                   parallel: bool, stopped: Callable[[], bool]) -> tuple[list[Point], list[dict[str, Any]]]:
    """Refine every curve. ``run(point)`` returns the point's record (already stored: a point
    in ``records`` is not run again); ``parallel``: one thread per curve (the runs go to a
    Dask client), else one curve after the other in this thread. Returns (the added points,
    in the order they were asked for, with sweep indices after ``points``; each curve's result)."""
    added: list[Point] = []
    lock = threading.Lock()

    def evaluate_for(curve: Curve) -> Callable[[float], float | None]:
        def evaluate(x: float) -> float | None:
            if stopped():
                raise _Stopped
            (p,) = build_points(base, [Axis(k, (v,)) for k, v in {**curve.fixed, spec.axis: x}.items()])
            with lock:
                p.index = len(points) + len(added)
                added.append(p)
            rec = records.get(p.key)
            if rec is None and p.config is not None:
                rec = run(p)
            if not rec or rec.get("status") != "ok":
                return None
            y = (rec.get("metrics") or {}).get(spec.metric)
            return float(y) if isinstance(y, (int, float)) else None
        return evaluate

    todo = curves(points, records, spec)

    def one(curve: Curve) -> dict[str, Any]:
        try:
            return refine_curve(curve, spec, evaluate_for(curve))
        except _Stopped:
            curve.result = {**curve.fixed, "status": "interrupted", "points_added": len(curve.added)}
            return curve.result

    if parallel and len(todo) > 1:
        with ThreadPoolExecutor(max_workers=len(todo), thread_name_prefix="refine") as pool:
            results = list(pool.map(one, todo))
    else:
        results = [one(c) for c in todo]
    return added, results

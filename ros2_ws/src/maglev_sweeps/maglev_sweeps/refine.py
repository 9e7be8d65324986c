"""Sweeps that find their extremes: ``--refine METRIC:max|min --along AXIS [--tol X]``.

After the coarse grid, every curve (one per combination of the other axes' values) is
refined along AXIS: the coarse points' best value and its neighbours bracket the
extremum (when the best is at the grid's edge and the refinement has ``limits``, --limits
LOW:HIGH, the axis is first extended beyond that edge in grid steps, clipped at the limit,
until the best is bracketed or the limit is reached: ``extend_to_bracket``), and bounded
Brent (``scipy.optimize.minimize_scalar(method="bounded")``: golden section with parabolic
steps) adds points inside the bracket until the extremum's position is known to ``tol`` on
that axis or ``max_points`` were added (the extension's points among them). The curves run at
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
    (the axis's unit), adding at most ``max_points`` a curve (the extension's among them).
    ``limits``: the (low, high) range of the axis an extremum at the grid's edge is followed
    into (``extend_to_bracket``); None: the grid's range only (the extremum flagged)."""

    metric: str
    sense: str
    axis: str
    tol: float
    max_points: int = MAX_ADDED
    limits: tuple[float, float] | None = None


def parse_refine(spec: str, along: str | None, tol: float | None, axes: Sequence[Axis],
                 max_points: int = MAX_ADDED, limits: str | None = None) -> Refine:
    """``METRIC:max|min`` with ``--along AXIS`` (an axis of the grid with numbers),
    ``--tol X`` (default: 1e-3 of the axis's coarse span) and ``--limits LOW:HIGH`` (the
    range an extremum at the grid's edge is followed into; None: the grid's range only).
    Raises SweepError naming what is wrong."""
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
    return Refine(metric, sense, name, float(tol), max_points, _parse_limits(limits, name, values))


def _parse_limits(text: str | None, axis: str, values: Sequence[float]) -> tuple[float, float] | None:
    """``LOW:HIGH`` around the grid's values of ``axis`` (either side may be empty: the grid's
    own edge there), or None."""
    if text is None:
        return None
    low_s, sep, high_s = text.partition(":")
    try:
        low = float(low_s) if low_s.strip() else float(min(values))
        high = float(high_s) if high_s.strip() else float(max(values))
    except ValueError:
        low = high = math.nan
    if not sep or not (math.isfinite(low) and math.isfinite(high)):
        raise SweepError(f"--limits {text!r}: expected LOW:HIGH, two numbers in the unit of {axis} (either may be "
                         "empty: the grid's edge)")
    if low > min(values) or high < max(values):
        raise SweepError(f"--limits {text!r}: the range {low:g} ... {high:g} does not hold the grid's {axis} "
                         f"{min(values):g} ... {max(values):g}; expected LOW <= {min(values):g} and "
                         f"HIGH >= {max(values):g}")
    return low, high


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


def _ok(y: float | None) -> bool:
    return y is not None and math.isfinite(y)


def extend_to_bracket(curve: Curve, spec: Refine, evaluate: Callable[[float], float | None]) -> dict[str, Any]:
    """While the best of the curve's points (coarse and added) is at an edge of them and short
    of ``spec.limits`` on that side, add the point one grid step beyond that edge (the step of
    the edge's last interval; clipped at the limit). Stops when the best is bracketed (a point
    on each side), at the limit, at the budget (``spec.max_points`` added in all) or when a point
    beyond fails. Returns what it did: the points it added (x), why it stopped."""
    low, high = spec.limits
    added: list[float] = []
    why = "bracketed"
    while True:
        pts = sorted([(x, y) for x, y in curve.coarse + curve.added if _ok(y)])
        if len(pts) < 2:
            why = "fewer than two points"
            break
        ys = [y for _, y in pts]
        i = ys.index(max(ys) if spec.sense == "max" else min(ys))
        if 0 < i < len(pts) - 1:
            break
        edge, inner = (pts[-1][0], pts[-2][0]) if i == len(pts) - 1 else (pts[0][0], pts[1][0])
        limit = high if edge > inner else low
        direction = 1.0 if edge > inner else -1.0
        if (limit - edge) * direction <= 1e-12 * max(1.0, abs(limit)):
            why = "limit reached"
            break
        if len(curve.added) >= spec.max_points:
            why = "budget spent"
            break
        x = float(f"{edge + direction * abs(edge - inner):.12g}")   # 0.5 + 0.1 is 0.6, not 0.6000000000000001
        x = min(x, limit) if direction > 0 else max(x, limit)
        y = evaluate(float(x))
        curve.added.append((float(x), y))
        added.append(float(x))
        if not _ok(y):
            why = "a point beyond the edge failed"
            break
    return {"extended": added, "stopped": why, "limits": [low, high]}


class _Stopped(Exception):
    """The sweep was asked to stop: a curve's search ends."""


class _Budget(Exception):
    """A curve added its ``max_points``: its search ends with the best point so far."""


def refine_curve(curve: Curve, spec: Refine, evaluate: Callable[[float], float | None]) -> dict[str, Any]:
    """Bounded Brent on one curve; ``evaluate(x)`` runs the point at x and returns its metric
    (None: failed, treated as the worst value). The curve's result as a mapping."""
    from scipy.optimize import minimize_scalar

    if bracket(curve.coarse, spec.sense) is None:
        curve.result = {**curve.fixed, "status": "not refined: fewer than two finished coarse points"}
        return curve.result
    extension = extend_to_bracket(curve, spec, evaluate) if spec.limits is not None else None
    lo, hi, edge = bracket([(x, y) for x, y in curve.coarse + curve.added if _ok(y)], spec.sense)
    sign = -1.0 if spec.sense == "max" else 1.0

    def f(x: float) -> float:
        if len(curve.added) >= spec.max_points:
            raise _Budget
        y = evaluate(float(x))
        curve.added.append((float(x), y))
        return sign * y if _ok(y) else math.inf

    converged = False
    try:
        r = minimize_scalar(f, bounds=(lo, hi), method="bounded",
                            options={"xatol": spec.tol, "maxiter": max(1, spec.max_points - len(curve.added))})
        converged = bool(r.success)
    except _Budget:
        pass
    candidates = [(x, y) for x, y in curve.coarse + curve.added if _ok(y)]
    best = (max if spec.sense == "max" else min)(candidates, key=lambda xy: xy[1])
    at_bound = edge and converged and min(abs(best[0] - lo), abs(best[0] - hi)) <= spec.tol
    if not converged:
        status = f"not converged to {spec.tol:g} in {spec.max_points} added points"
    elif not at_bound:
        status = "refined"
    elif extension is not None and extension["stopped"] == "limit reached":
        status = (f"limit reached: the {spec.sense} is at the limit {best[0]:g} of {spec.axis} (not bracketed: "
                  "the extremum may lie beyond)")
    else:
        status = f"not bracketed: the {spec.sense} is at the bound {best[0]:g}"
    curve.result = {**curve.fixed, "status": status,
                    f"{spec.axis}_at_{spec.sense}": best[0], f"{spec.metric}_{spec.sense}": best[1],
                    "bracket": [lo, hi], "bracket_at_grid_edge": edge, "points_added": len(curve.added),
                    "tolerance": spec.tol, "coarse_best": (max if spec.sense == "max" else min)(
                        curve.coarse, key=lambda xy: xy[1])[1]}
    if extension is not None:
        curve.result["extension"] = extension
    if edge and extension is None:
        curve.result["note"] = (f"the coarse {spec.sense} is at the grid's edge: the extremum may lie outside "
                                f"[{min(x for x, _ in curve.coarse):g}, {max(x for x, _ in curve.coarse):g}]")
    elif edge:
        xs = [x for x, y in curve.coarse + curve.added if _ok(y)]
        curve.result["note"] = (f"the {spec.sense} is at the edge of the points, the axis extended to "
                                f"[{min(xs):g}, {max(xs):g}] ({extension['stopped']}; limits {spec.limits[0]:g}, "
                                f"{spec.limits[1]:g}): the extremum may lie outside")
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

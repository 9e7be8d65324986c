"""``sweep.py --refine METRIC:max|min --along AXIS [--tol X] [--limits LOW:HIGH]`` (maglev_sweeps.refine).

The known answer: the moving-force amplification of a simply supported span, one mode,
undamped, normalised by P L^3/48EI (Fryba), peaks at 1.7429 at v/v_c = 0.617. Its closed
form is written out here: q(theta) = (sin theta - a sin(theta/a)) / (1 - a^2) for the
load on the span (theta = pi v t / L in [0, pi]), times 96/pi^4 (one mode's static value
over P L^3/48EI); the maximum over a is found here on a fine grid, independently of the
module. A coarse grid of six speeds (v/v_c 0.4 ... 0.9, step 0.1) misses it by 7e-4 in
value; refinement through the numeric loop (uncoupled crossing of one Table 1 span by a 2 t
load, 1 mode, zeta_n = 0, 4 kHz) must find it to 1e-4 in value and 1e-3 in v/v_c.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import maglev_sweeps as sw
from maglev_sweeps.axes import Axis
from maglev_sweeps.points import build_points
from maglev_sweeps.refine import parse_refine, run_refinement
from fryba import fryba, fryba_peak   # tests/helpers/fryba.py: the closed-form reference

L, EI, MASS = 25.0, 7.16e9, 1.82e3
V_C = 2.0 * (math.pi / L) ** 2 * math.sqrt(EI / MASS) / (2.0 * math.pi) * L      # 249.2 m/s
LIGHT = {"primary_mass": 500.0, "secondary_mass": 1500.0, "secondary_stiffness": 1.0e4, "secondary_damping": 1.0e3}


def test_the_closed_form_is_the_known_one() -> None:
    alpha, peak = fryba_peak()
    assert peak == pytest.approx(1.7429, abs=1e-4) and alpha == pytest.approx(0.617, abs=1e-3)


BASE = {"design": "tr06_passive", "scenario": "crossing", "guideway": "single_span", "coupling": "uncoupled",
        "spans": 1, "beam_modes": 1, "modal_damping": 0.0, "vehicle_parameters": LIGHT, "control_rate": 4000.0,
        "touchdown": "continue", "record": False}


def test_refinement_finds_frybas_maximum_through_the_numeric_loop(tmp_path) -> None:
    speeds = [round(a * V_C, 6) for a in (0.4, 0.5, 0.6, 0.7, 0.8, 0.9)]
    axes = [Axis("speed", tuple(speeds))]
    spec = parse_refine("guideway_amplification:max", "speed", 2e-4 * V_C, axes)
    out = sw.sweep(BASE, axes, tmp_path / "sweep", workers=0, progress=False, refine=spec, figures="none")
    (curve,) = out.refine["curves"]
    alpha, peak = fryba_peak()
    coarse = max(r["guideway_amplification"] for r in out.rows[:6])
    assert peak - coarse > 5e-4                                  # the grid alone misses it
    assert curve["status"] == "refined" and curve["points_added"] <= 20
    assert curve["guideway_amplification_max"] == pytest.approx(peak, abs=1e-4)
    assert curve["speed_at_max"] / V_C == pytest.approx(alpha, abs=1e-3)
    # the added points are in the table, the result in refine.json and summary.md
    assert len(out.rows) == 6 + curve["points_added"]
    assert json.loads((tmp_path / "sweep" / "refine.json").read_text())["curves"][0]["speed_at_max"] == \
        curve["speed_at_max"]
    assert "Refined: guideway_amplification max along `speed`" in (tmp_path / "sweep" / "summary.md").read_text()
    # a rerun asks for the same points and runs none of them
    again = sw.sweep(BASE, axes, tmp_path / "sweep", workers=0, progress=False, refine=spec, figures="none")
    assert again.ran == 0 and again.refine["curves"][0]["speed_at_max"] == curve["speed_at_max"]


def test_every_curve_is_refined_at_once() -> None:
    """Two curves (another axis with two values) searched in parallel threads, each to its own
    extremum; the metric is a known function of the point's values (no simulation)."""
    axes = [Axis("speed", (40.0, 60.0, 80.0, 100.0, 120.0)), Axis("control_rate", (500.0, 1000.0))]
    base = {"design": "tr06_passive"}
    spec = parse_refine("guideway_amplification:min", "speed", 1e-3, axes)
    where = {500.0: 71.234, 1000.0: 96.5}
    records = {}

    def metric(speed: float, rate: float) -> float:
        return 1.0 + ((speed - where[rate]) / 50.0) ** 2

    points = build_points(base, axes)
    for p in points:
        records[p.key] = {"status": "ok", "metrics": {"guideway_amplification": metric(p.values["speed"],
                                                                                        p.values["control_rate"])}}

    def run(p):
        return {"status": "ok", "metrics": {"guideway_amplification": metric(p.values["speed"],
                                                                              p.values["control_rate"])}}
    added, results = run_refinement(points, records, spec, base, run, True, lambda: False)
    assert len(results) == 2
    for r in results:
        assert r["speed_at_min"] == pytest.approx(where[r["control_rate"]], abs=1e-3)
        assert r["points_added"] <= 20 and r["status"] == "refined"
    assert len(added) == sum(r["points_added"] for r in results)


@pytest.mark.parametrize("spec, along, tol, words", [
    ("guideway_amplificaton:max", "speed", None, "'guideway_amplificaton' is not a metric (did you mean "
                                                 "'guideway_amplification'?)"),
    ("guideway_amplification:top", "speed", None, "expected METRIC:max or METRIC:min, not 'top'"),
    ("guideway_amplification:max", None, None, "without --along"),
    ("guideway_amplification:max", "sped", None, "--along 'sped': not a --grid axis (did you mean 'speed'?)"),
    ("guideway_amplification:max", "cars", None, "an integer axis"),
    ("guideway_amplification:max", "speed", -1.0, "--tol -1.0: expected a finite number > 0"),
])
def test_bad_refine_settings_are_named(spec, along, tol, words) -> None:
    axes = [Axis("speed", (50.0, 100.0)), Axis("cars", (1, 2))]
    with pytest.raises(sw.SweepError, match=__import__("re").escape(words)):
        parse_refine(spec, along, tol, axes)


def test_an_edge_maximum_is_followed_beyond_the_grid_then_refined() -> None:
    """Fryba's closed form (peak 1.7429 at v/v_c 0.617) on a grid that stops before it
    (0.2 ... 0.5, the best at the last point): with limits the axis is extended in the grid's
    step (0.6, 0.7: bracketed), then refined to the known peak; without limits the edge is only
    flagged (the search stays in [0.4, 0.5] and ends on its bound: not bracketed); with a limit
    before the peak (0.55) the extension stops there and says so ("limit reached"), the maximum
    not bracketed."""
    from maglev_sweeps.refine import Curve, Refine, refine_curve

    alpha, peak = fryba_peak()
    coarse = [(a, fryba(a)) for a in (0.2, 0.3, 0.4, 0.5)]

    def run(limits):
        curve = Curve({"curve": "fryba"}, list(coarse))
        res = refine_curve(curve, Refine("amplification", "max", "alpha", 5e-4, 20, limits), fryba)
        return curve, res

    curve, res = run((0.1, 1.0))
    assert res["extension"]["extended"] == pytest.approx([0.6, 0.7]) and res["extension"]["stopped"] == "bracketed"
    assert res["bracket"] == pytest.approx([0.5, 0.7]) and not res["bracket_at_grid_edge"]
    assert res["status"] == "refined" and res["points_added"] <= 20 and "note" not in res
    assert res["alpha_at_max"] == pytest.approx(alpha, abs=1e-3)
    assert res["amplification_max"] == pytest.approx(peak, abs=1e-4)
    assert curve.added[:2] == [(pytest.approx(0.6), fryba(0.6)), (pytest.approx(0.7), fryba(0.7))]
    # no limits: the grid's range only, the edge flagged
    _, res = run(None)
    assert "extension" not in res and res["bracket"] == [0.4, 0.5] and res["bracket_at_grid_edge"]
    assert res["alpha_at_max"] == 0.5 and "grid's edge" in res["note"] and "not bracketed" in res["status"]
    # a limit short of the peak: one clipped step to it, then stop; the maximum is at the bound
    _, res = run((0.1, 0.55))
    assert res["extension"]["extended"] == pytest.approx([0.55]) and res["extension"]["stopped"] == "limit reached"
    assert res["bracket_at_grid_edge"] and res["bracket"] == pytest.approx([0.5, 0.55])
    assert res["alpha_at_max"] == pytest.approx(0.55, abs=5e-4) and "not bracketed" in res["status"]
    assert res["status"].startswith("limit reached: the max is at the limit 0.55") and "limit reached" in res["note"]
    assert res["amplification_max"] == pytest.approx(fryba(0.55), abs=1e-12)
    # the grid's edge already at the limit: nothing added beyond, "limit reached" at once
    _, res = run((0.2, 0.5))
    assert res["extension"] == {"extended": [], "stopped": "limit reached", "limits": [0.2, 0.5]}
    assert res["status"].startswith("limit reached") and res["alpha_at_max"] == 0.5


def test_an_edge_maximum_below_the_grid_is_followed_down() -> None:
    """The same peak from the other side: a grid 0.7 ... 0.9 has its best at its first point;
    the extension steps down (0.6 is better still, 0.5 is not: bracketed in [0.5, 0.7]) and
    Brent finds Fryba's peak; a budget of 4 is spent by the 2 extension points and 2 of Brent's."""
    from maglev_sweeps.refine import Curve, Refine, refine_curve

    alpha, peak = fryba_peak()
    curve = Curve({}, [(a, fryba(a)) for a in (0.7, 0.8, 0.9)])
    res = refine_curve(curve, Refine("amplification", "max", "alpha", 5e-4, 20, (0.05, 1.0)), fryba)
    assert res["extension"]["extended"] == [0.6, 0.5] and res["extension"]["stopped"] == "bracketed"
    assert res["bracket"] == [0.5, 0.7] and res["status"] == "refined" and res["points_added"] <= 20
    assert res["alpha_at_max"] == pytest.approx(alpha, abs=1e-3)
    assert res["amplification_max"] == pytest.approx(peak, abs=1e-4)
    small = Curve({}, [(a, fryba(a)) for a in (0.7, 0.8, 0.9)])
    res = refine_curve(small, Refine("amplification", "max", "alpha", 5e-4, 4, (0.05, 1.0)), fryba)
    assert res["points_added"] == 4 and len(small.added) == 4 and "not converged" in res["status"]
    assert [x for x, _ in small.added[:2]] == [0.6, 0.5]


def test_sweep_limits_follow_an_edge_maximum_on_every_curve() -> None:
    """The sweep's own path (parse_refine with --limits, run_refinement): the metric Fryba's
    closed form of v/v_c = speed / 100 on a grid of speeds 20 ... 50 (the peak at 61.7 beyond
    it), two curves (another axis); with --limits :100 both are extended (60, 70) and refined
    to the peak; without --limits both stay at the edge, flagged."""
    axes = [Axis("speed", (20.0, 30.0, 40.0, 50.0)), Axis("control_rate", (500.0, 1000.0))]
    base = {"design": "tr06_passive"}
    alpha, peak = fryba_peak()

    def run(p):
        return {"status": "ok", "metrics": {"guideway_amplification": fryba(p.values["speed"] / 100.0)}}
    points = build_points(base, axes)
    for limits in (":100", None):
        spec = parse_refine("guideway_amplification:max", "speed", 0.05, axes, limits=limits)
        records = {p.key: run(p) for p in points}
        added, results = run_refinement(points, records, spec, base, run, True, lambda: False)
        assert len(results) == 2 and len(added) == sum(r["points_added"] for r in results)
        for r in results:
            assert r["points_added"] <= 20
            if limits is None:
                assert spec.limits is None and r["bracket_at_grid_edge"] and r["speed_at_max"] == 50.0
                assert "grid's edge" in r["note"] and "extension" not in r
            else:
                assert spec.limits == (20.0, 100.0)
                assert r["extension"]["extended"] == [60.0, 70.0] and r["status"] == "refined"
                assert r["speed_at_max"] / 100.0 == pytest.approx(alpha, abs=1e-3)
                assert r["guideway_amplification_max"] == pytest.approx(peak, abs=1e-4)


@pytest.mark.parametrize("limits, words", [
    ("100", "--limits '100': expected LOW:HIGH"),
    ("a:100", "--limits 'a:100': expected LOW:HIGH"),
    ("0:nan", "--limits '0:nan': expected LOW:HIGH"),
    ("60:200", "does not hold the grid's speed 50 ... 100; expected LOW <= 50 and HIGH >= 100"),
    (":90", "does not hold the grid's speed 50 ... 100"),
])
def test_bad_limits_are_named(limits, words) -> None:
    axes = [Axis("speed", (50.0, 100.0))]
    with pytest.raises(sw.SweepError, match=__import__("re").escape(words)):
        parse_refine("guideway_amplification:max", "speed", None, axes, limits=limits)


def test_the_extension_keeps_to_the_budget() -> None:
    """A best point running away (a metric rising without end) is followed one grid step at a
    time until the budget is spent: exactly max_points added, nothing more."""
    from maglev_sweeps.refine import Curve, Refine, refine_curve

    curve = Curve({}, [(1.0, 1.0), (2.0, 2.0)])
    res = refine_curve(curve, Refine("m", "max", "x", 1e-3, 5, (0.0, 100.0)), lambda x: x)
    assert [x for x, _ in curve.added] == [3.0, 4.0, 5.0, 6.0, 7.0]
    assert res["extension"]["stopped"] == "budget spent" and res["points_added"] == 5
    assert "not converged" in res["status"]

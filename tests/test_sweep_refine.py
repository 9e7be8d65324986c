"""``sweep.py --refine METRIC:max|min --along AXIS [--tol X]`` (maglev_sweeps.refine).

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

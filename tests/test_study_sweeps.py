"""The study scripts' sweeps go through maglev_sweeps (issue 10).

- scripts/design.py's gain sweeps in the time domain (maglev_studies.design_sweeps): the
  points are sweep points (Figs. 48-53's gains x step / roughness); a point's row equals a
  direct simulate() of its config; the numeric loop agrees with the LTI sweep of
  maglev_control.design_report within design_sweeps.TOLERANCE; a rerun skips every point.
- the dynamic amplification's static reference (one function for the bag analysis, the
  sweep metrics and the study): the influence-line maximum of the weights as they sit.

The guideway study's resume (a second --quick run reuses every point) is in
tests/test_guideway_study.py.
"""
from __future__ import annotations


import numpy as np
import pytest

import maglev_sweeps as sw
from maglev_analysis.guideway_analysis import dynamic_amplification, static_max_midspan
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate
from maglev_studies import design_sweeps as ds
from maglev_sweeps.metrics import point_metrics

L, EI = 25.0, 7.16e9


def test_design_points_are_the_study_gains_on_both_scenarios():
    points, axes = ds.build_design_points(ds.base_run())
    assert len(points) == 16 and len({p.key for p in points}) == 16
    k = sorted({p.values["primary_gain"] for p in points if "primary_gain" in p.values})
    c = sorted({p.values["skyhook_damping"] for p in points if "skyhook_damping" in p.values})
    assert k == [1.3e8, 2.0e8, 2.7e8, 3.7e8] and c == [3.0e4, 6.0e4, 8.8e4, 1.5e5]
    step = [p for p in points if p.values["scenario"] == "step"]
    assert all(p.config["duration"] == ds.STEP_DURATION for p in step)
    assert all(p.config["design"] == ds.DESIGN for p in points)
    rough = [p for p in points if p.values["scenario"] == "roughness"]
    assert all(p.config["duration"] == 30.0 for p in rough)       # the scenario's default


def test_time_domain_gain_sweep_equals_direct_runs_and_the_lti_sweep(tmp_path):
    base = ds.base_run()
    values = {"primary_gain": (1.3e8, 3.7e8)}
    points, axes = ds.build_design_points(base, parameters=("primary_gain",), scenarios=("step",), values=values)
    more, _ = ds.build_design_points(base, parameters=("primary_gain",), scenarios=("roughness",),
                                     values={"primary_gain": (2.7e8,)})
    for p in more:
        p.index = len(points)
        points.append(p)
    out = sw.run_sweep(points, tmp_path / "td", workers=0, progress=False, axes=axes, base=base, figures="none")
    assert out.ran == 3 and not out.failed
    # one row against a direct simulate() of its config, metric by metric
    p = points[1]
    direct = point_metrics(RunConfig.from_mapping(p.config), simulate(RunConfig.from_mapping(p.config)))
    row = next(r for r in out.rows if r["key"] == p.key)
    for m in ("step_y_p_overshoot", "step_y_s_overshoot", "step_y_s_settling_time", "step_y_p_peak_time"):
        assert row[m] == direct[m], m
    # the numeric loop against the LTI loop (python-control) of the same gains
    cmp = ds.compare(out)
    rows = {e["primary_gain"]: e for e in cmp["sweeps"]["primary_gain"]}
    assert sorted(rows) == [1.3e8, 2.7e8, 3.7e8]
    for k in (1.3e8, 3.7e8):
        e = rows[k]
        assert e["agree"], e["checks"]
        assert abs(e["time_domain"]["y_s"]["overshoot"] - e["lti"]["y_s"]["overshoot"]) < ds.TOLERANCE["overshoot_pp"]
        assert abs(e["time_domain"]["y_s"]["settling_time"] - e["lti"]["y_s"]["settling_time"]) < 0.003
    # the study's trend is in both: a larger K lowers the body overshoot and slows y_p
    assert rows[3.7e8]["time_domain"]["y_s"]["overshoot"] < rows[1.3e8]["time_domain"]["y_s"]["overshoot"]
    assert rows[3.7e8]["lti"]["y_p"]["settling_time"] > rows[1.3e8]["lti"]["y_p"]["settling_time"]
    r = rows[2.7e8]
    assert r["checks"]["band_rms_rel"]["ok"] and r["checks"]["a_w_rel"]["ok"]
    assert r["time_domain"]["band_rms_g"] == pytest.approx(r["lti"]["band_rms_g"], rel=ds.TOLERANCE["band_rms_rel"])
    assert 0.015 < r["lti"]["band_rms_g"] < 0.035                   # 23 mg at K = 2.7e8 (the design)
    assert "K = 1.3e+08 N/m" in ds.format_comparison(cmp)
    # a rerun into the same directory skips every point and gives the same rows
    again = sw.run_sweep(points, tmp_path / "td", workers=0, progress=False, axes=axes, base=base, figures="none")
    assert again.ran == 0 and again.skipped == 3
    assert [r["step_y_s_overshoot"] for r in again.rows] == [r["step_y_s_overshoot"] for r in out.rows]


def test_dynamic_amplification_reference_is_the_influence_line_maximum():
    point = L ** 3 / (48 * EI)
    assert static_max_midspan("single_span", L, EI, [0.0], [1.0])[0] == pytest.approx(point, rel=1e-9)
    # two-span beam: the largest midspan sag is with the load a little off midspan (0.25 % above
    # 23 P L^3 / 1536 EI, the load at midspan)
    two_span = static_max_midspan("two_span", L, EI, [0.0], [1.0])[0] / (23 * L ** 3 / (1536 * EI))
    assert 1.0 < two_span < 1.004
    # one 25 m car on 8 evenly spread magnets (1/8 N each): 161/256 of the point load's sag
    offs = (np.arange(8) + 0.5) * L / 8
    offs -= offs[0]
    one_car = static_max_midspan("single_span", L, EI, offs, np.full(8, 1 / 8))[0]
    assert one_car / point == pytest.approx(161 / 256, rel=1e-6)
    # two such cars (car length = span): the span never carries more than one car's worth
    two = np.concatenate([offs, offs + L])
    assert static_max_midspan("single_span", L, EI, two, np.full(16, 1 / 8))[0] == pytest.approx(one_car, rel=1e-6)
    assert dynamic_amplification(2 * one_car, "single_span", L, EI, two, np.full(16, 1 / 8)) == pytest.approx(2.0)


def test_sweep_amplification_of_a_train_is_per_car_not_per_train():
    """A slow uncoupled crossing of 2 Table 1 cars x 2 magnets: the amplification is about 1
    (quasi-static), not the 1/2 the whole train's weight at midspan would give."""
    cfg = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                    vehicle="table1", cars=2, magnets_per_car=2, speed=5.0, spans=1, modal_damping=0.2,
                    control_rate=250.0, record=False, touchdown="continue")
    m = point_metrics(cfg, simulate(cfg))
    assert m["guideway_amplification"] == pytest.approx(1.0, abs=0.01)
    assert m["guideway_amplification_ym"] < 0.75          # against the whole weight's y_m: reads low

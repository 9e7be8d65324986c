"""Ensembles (maglev_numeric.ensemble): points of one structure stepped as lanes of one loop
give, lane by lane, exactly what the point's own numeric run gives (held against
``simulate``, itself held against the study's tables and the graph); what cannot be a lane,
and every point of an ensemble that was not clean, runs alone."""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_numeric.ensemble import build_lane, group_lanes, run_lanes, simulate_ensemble
from maglev_numeric.simulate import simulate
from maglev_sweeps.metrics import point_metrics

#: different speeds, seeds, gains and laws (passive, active, semi-active clip) in one structure
LANES = [RunConfig(scenario="roughness", duration=1.5, speed=60.0),
         RunConfig(scenario="roughness", duration=1.5, speed=140.0, seed=3),
         RunConfig(scenario="roughness", duration=1.5, speed=100.0, primary_gain=2.0e5),
         RunConfig(scenario="step", duration=1.5, design="tr06_passive"),
         RunConfig(scenario="step", duration=1.5, design="active_primary_semiactive_secondary"),
         RunConfig(scenario="bump", duration=1.5, design="active_primary")]


def _same(a, b) -> None:
    assert a.state.keys() == b.state.keys() and a.sensors.keys() == b.sensors.keys()
    for name in a.state:
        assert np.array_equal(a.state[name], b.state[name]), name
    for name in a.sensors:
        assert np.array_equal(a.sensors[name], b.sensors[name]), name
    assert a.exit_code == b.exit_code


def _metrics(cfg: RunConfig, result) -> dict:
    return point_metrics(cfg, result)


def test_every_lane_is_its_single_run_bit_for_bit() -> None:
    lanes = [build_lane(c) for c in LANES]
    groups, alone = group_lanes(lanes)
    assert groups == [list(range(len(LANES)))] and alone == []
    results = run_lanes(lanes)
    assert results is not None, "a clean ensemble was judged not clean"
    for cfg, lane_result in zip(LANES, results):
        single = simulate(cfg)
        _same(lane_result, single)
        assert lane_result.summary["ensemble"]["lanes"] == len(LANES)
        for key in ("min", "steps_below_limit", "touchdown_steps"):
            assert lane_result.summary["air_gap"][key] == single.summary["air_gap"][key], key
        assert lane_result.summary["commands"] == single.summary["commands"]
        m_lane, m_single = _metrics(cfg, lane_result), _metrics(cfg, single)
        assert m_lane == m_single


def test_a_lane_below_the_gap_limit_counts_its_own_steps() -> None:
    """Air-gap violations are statistics of the lane that has them, counted from its samples."""
    cfgs = [RunConfig(scenario="step", duration=1.0, design="tr06_passive", amplitude=0.009, min_air_gap=0.004),
            RunConfig(scenario="step", duration=1.0, design="tr06_passive", amplitude=0.001, min_air_gap=0.004)]
    singles = [simulate(c) for c in cfgs]
    assert singles[0].summary["air_gap"]["steps_below_limit"] > 0 == singles[1].summary["air_gap"]["steps_below_limit"]
    results = run_lanes([build_lane(c) for c in cfgs])
    assert results is not None
    for r, s in zip(results, singles):
        _same(r, s)
        assert r.summary["air_gap"]["steps_below_limit"] == s.summary["air_gap"]["steps_below_limit"]
        assert r.summary["air_gap"]["min"] == s.summary["air_gap"]["min"]


def test_an_ensemble_with_a_diverging_lane_runs_its_points_alone() -> None:
    cfgs = [RunConfig(scenario="step", duration=1.0, design="active_primary"),
            RunConfig(scenario="step", duration=1.0, design="active_primary", primary_gain=1.0e12, allow_unstable=True)]
    assert run_lanes([build_lane(c) for c in cfgs]) is None          # the loop stopped: not clean
    results = simulate_ensemble(cfgs)
    singles = [simulate(c) for c in cfgs]
    assert singles[1].exit_code != 0 and singles[0].exit_code == 0
    for r, s in zip(results, singles):
        _same(r, s)
        assert "ensemble" not in r.summary


@pytest.mark.parametrize("cfg", [RunConfig(scenario="step", duration=0.3, cars=2, magnets_per_car=2),
                                 RunConfig(scenario="step", duration=0.3, sensors={"air_gap_noise": 1e-5}),
                                 RunConfig(scenario="step", duration=0.5, faults=[
                                     {"kind": "command_drop", "controller": "primary", "start": 100, "end": 200}])],
                         ids=["consist", "sensor-noise", "faults"])
def test_points_that_cannot_be_lanes_run_alone(cfg: RunConfig) -> None:
    cfgs = [cfg, RunConfig(scenario="step", duration=0.3)]
    groups, alone = group_lanes([build_lane(c) for c in cfgs])
    assert groups == [] and alone == [0, 1]     # the other one is left without a partner
    (r, _), s = simulate_ensemble(cfgs), simulate(cfg)
    _same(r, s)


def test_lanes_of_different_lengths_are_different_ensembles() -> None:
    cfgs = [RunConfig(scenario="step", duration=d) for d in (0.2, 0.3, 0.2, 0.3)]
    groups, alone = group_lanes([build_lane(c) for c in cfgs])
    assert sorted(groups) == [[0, 2], [1, 3]] and alone == []
    for r, c in zip(simulate_ensemble(cfgs), cfgs):
        assert r.summary["steps"] == round(c.duration * c.control_rate)
        assert math.isfinite(r.summary["air_gap"]["min"])


def test_a_sweep_runs_its_points_as_lanes_and_records_their_single_run_metrics(tmp_path) -> None:
    """run_sweep (in process) groups the points of one structure into ensemble tasks; every
    record's metrics are those of ``run_point`` (the point alone)."""
    from maglev_sweeps.axes import Axis
    from maglev_sweeps.execution import run_sweep, tasks
    from maglev_sweeps.points import build_points
    from maglev_sweeps.worker import run_point

    base = {"scenario": "roughness", "duration": 1.0}
    points = build_points(base, [Axis("speed", (60.0, 80.0, 100.0, 120.0, 140.0)),
                                 Axis("primary_gain", (1.5e5, 2.5e5))])
    assert [len(t) for t in tasks(points, 1)] == [5, 5]
    out = run_sweep(points, tmp_path / "sweep", workers=0, progress=False, figures="none")
    assert len(out.rows) == 10 and not out.failed
    for p in points[::3]:
        alone = run_point(p.config, p.key)
        rec = out.records[p.key]
        assert rec["ensemble_lanes"] == 5 and "ensemble_lanes" not in alone
        assert rec["metrics"] == alone["metrics"]


def test_a_lane_that_touches_down_runs_alone_and_the_others_stay_an_ensemble() -> None:
    cfgs = [RunConfig(scenario="step", duration=0.5, design="tr06_passive", amplitude=a) for a in
            (0.001, 0.002, 0.02, 0.003, 0.004)]   # 20 mm: more than the air gap
    singles = [simulate(c) for c in cfgs]
    assert [s.exit_code != 0 for s in singles] == [False, False, True, False, False]
    results = simulate_ensemble(cfgs)
    for k, (r, s) in enumerate(zip(results, singles)):
        _same(r, s)
        assert ("ensemble" in r.summary) == (k != 2)
        if k != 2:
            assert r.summary["ensemble"]["lanes"] == 4

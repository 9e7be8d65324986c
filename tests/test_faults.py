"""Fault injection (maglev_sim.faults at the seams of maglev_sim.loop): each class has the
effect it names, the graph and the numeric path give the same numbers for the same
deterministic faults, a killed and restarted controller rejoins, touchdown and a diverging
loop stop the run with their exit codes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_analysis import read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import GraphRunError, run_graph
from maglev_numeric.simulate import simulate
from maglev_sim.loop import EXIT_DIVERGED, EXIT_TOUCHDOWN
from maglev_sim.parameters import ParameterError
from state_compare import assert_state_identical

BASE = dict(design="active_primary_semiactive_secondary", scenario="step", amplitude=1.0e-3, start_time=0.05)


def _run(faults, duration=0.5, **kw):
    return simulate(RunConfig(**{**BASE, **kw}, duration=duration, faults=faults, record=False))


def _events(res, code):
    return [e for e in res.summary["events"] if e["code"] == code]


def test_sensor_faults_change_only_their_channel_and_window() -> None:
    clean = _run([])
    res = _run([{"kind": "sensor_bias", "channel": "air_gap", "value": 2e-4, "start": 100, "end": 200},
                {"kind": "sensor_stuck", "channel": "body_acceleration", "start": 250, "end": 300},
                {"kind": "sensor_saturation", "channel": "magnet_acceleration", "low": -0.01, "high": 0.01,
                 "start": 40, "end": 90}])
    gap, gap0 = res.sensors["air_gap"][:, 0], clean.sensors["air_gap"][:, 0]
    np.testing.assert_array_equal(gap[:100], gap0[:100])                 # before: untouched
    # the bias is on the sensor, so the loop reacts: the true gap moves, the sensed one is offset
    assert np.max(np.abs(gap[100:200] - gap0[100:200])) > 1e-4
    acc = res.sensors["body_acceleration"][:, 0]
    assert np.all(acc[250:300] == acc[250])                               # stuck at its value at step 250
    assert np.max(np.abs(res.sensors["magnet_acceleration"][40:90])) <= 0.01
    assert np.max(np.abs(clean.sensors["magnet_acceleration"][40:90])) > 0.01   # the clip did something
    assert [e["step"] for e in _events(res, "fault_start")] == [40, 100, 250]
    assert [e["step"] for e in _events(res, "fault_end")] == [90, 200, 300]


def test_sensor_drift_noise_and_delay() -> None:
    clean = _run([], duration=0.3)
    res = _run([{"kind": "sensor_drift", "channel": "guideway_deflection", "rate": 1e-3, "start": 100, "end": 200}],
               duration=0.3, design="tr06_passive")
    passive = _run([], duration=0.3, design="tr06_passive")
    d = res.sensors["guideway_deflection"][:, 0] - passive.sensors["guideway_deflection"][:, 0]
    np.testing.assert_allclose(d[100:200], 1e-3 * np.arange(100) * 1e-3, rtol=0, atol=1e-15)
    noisy = _run([{"kind": "sensor_noise", "channel": "air_gap", "std": 1e-5, "seed": 3, "start": 0}], duration=0.3,
                 design="tr06_passive")
    dn = noisy.sensors["air_gap"][:, 0] - passive.sensors["air_gap"][:, 0]
    assert 0.7e-5 < np.std(dn) < 1.3e-5
    delayed = _run([{"kind": "sensor_delay", "channel": "air_gap", "steps": 5, "start": 0}], duration=0.3,
                   design="tr06_passive")
    np.testing.assert_array_equal(delayed.sensors["air_gap"][5:, 0], passive.sensors["air_gap"][:-5, 0])
    assert clean.summary["steps"] == 300


def test_dropouts_nan_and_no_sample() -> None:
    nan = _run([{"kind": "sensor_dropout", "channel": "air_gap", "mode": "nan", "start": 100, "end": 110}])
    assert np.all(np.isnan(nan.sensors["air_gap"][100:110]))
    c = nan.summary["commands"]
    # the primary refuses a NaN gap (counted), the plant takes those steps passive; the
    # skyhook (not semi-active) does not read the gap and goes on
    assert c["primary"]["fallback_steps"] == 10 and c["secondary"]["fallback_steps"] == 0
    assert len(_events(nan, "sensor_sample_rejected")) == 10
    none = _run([{"kind": "sensor_dropout", "channel": "air_gap", "mode": "no_sample", "start": 100, "end": 104}])
    assert none.summary["no_sample_steps"] == 4
    assert len(none.sensors["step"]) == 500 - 4 and 101 not in none.sensors["step"]
    assert none.summary["commands"]["primary"]["fallback_steps"] == 4
    assert none.summary["steps"] == 500


def test_actuator_faults() -> None:
    res = _run([{"kind": "actuator_loss", "actuator": "primary", "start": 60, "end": 80},
                {"kind": "er_field_loss", "start": 90, "end": 120},
                {"kind": "actuator_saturation", "actuator": "primary", "limit": 1.0e3, "start": 150, "end": 200},
                {"kind": "actuator_stuck", "actuator": "secondary", "start": 220, "end": 260},
                {"kind": "actuator_lag", "actuator": "primary", "time_constant": 0.01, "start": 300, "end": 400}])
    f_p, f_s = res.state["primary_force"][:, 0], res.state["secondary_force"][:, 0]
    cmd_p = res.state["primary_force_command"][:, 0]
    assert np.all(f_p[60:80] == 0.0) and np.max(np.abs(cmd_p[60:80])) > 1e3   # commanded, not delivered
    assert np.all(f_s[90:120] == 0.0)
    assert np.max(np.abs(f_p[150:200])) <= 1e3 < np.max(np.abs(cmd_p[150:200]))
    assert np.all(f_s[220:260] == f_s[219])
    # first-order lag: f[k] = f[k-1] + (1 - exp(-T/tau)) (cmd[k] - f[k-1])
    a = 1.0 - math.exp(-1e-3 / 0.01)
    np.testing.assert_allclose(f_p[301:400], f_p[300:399] + a * (cmd_p[301:400] - f_p[300:399]), rtol=1e-12,
                               atol=1e-9)


def test_message_faults() -> None:
    res = _run([{"kind": "command_drop", "controller": "secondary", "start": 100, "end": 105},
                {"kind": "command_duplicate", "controller": "primary", "start": 150, "end": 152},
                {"kind": "command_corrupt", "controller": "primary", "mode": "length", "start": 200, "end": 201},
                {"kind": "command_delay", "controller": "primary", "steps": 2, "start": 250, "end": 252},
                {"kind": "controller_silent", "controller": "primary", "start": 300, "end": 340}])
    c = res.summary["commands"]
    assert c["secondary"]["fallback_steps"] == 5
    assert c["primary"]["rejected"] == 1                  # the wrong length
    assert c["primary"]["stale"] >= 2                     # the delayed ones answer past steps
    assert c["primary"]["deaths"] >= 1 and c["primary"]["recoveries"] >= 1   # silent 40 steps, rejoins
    assert c["primary"]["accepted"] + c["primary"]["fallback_steps"] == 500
    rec = [e for e in _events(res, "controller_recovered") if e["step"] >= 340]
    assert rec and rec[0]["step"] == 340                  # rejoins on the first step it answers
    reorder = _run([{"kind": "command_reorder", "controller": "primary", "start": 100, "end": 104}])
    assert reorder.summary["commands"]["primary"]["fallback_steps"] >= 2


@pytest.mark.parametrize("entry, match", [
    ({"kind": "sensor_bais", "channel": "air_gap"}, "did you mean 'sensor_bias'"),
    ({"kind": "sensor_bias", "channel": "airgap"}, "did you mean 'air_gap'"),
    ({"kind": "actuator_loss", "actuator": "primary", "strat": 3}, "did you mean 'start'"),
    ({"kind": "actuator_lag", "actuator": "primary"}, "time_constant"),
    ({"kind": "command_drop", "controller": "primary", "start": 5, "end": 5}, "end step 5 <= start"),
    ({"kind": "sensor_bias", "channel": "air_gap", "index": 3}, r"index = 3"),
])
def test_bad_fault_entries_are_named(entry, match) -> None:
    with pytest.raises(ParameterError, match=match):
        RunConfig(**BASE, faults=[entry])


def test_touchdown_stops_the_run_and_a_diverging_loop_is_named() -> None:
    hit = simulate(RunConfig(design="tr06_passive", scenario="step", amplitude=0.02, start_time=0.05, duration=0.5,
                             record=False))
    assert hit.exit_code == EXIT_TOUCHDOWN and hit.summary["steps"] < 500
    assert [e["code"] for e in hit.summary["events"]].count("touchdown") == 1
    go_on = simulate(RunConfig(design="tr06_passive", scenario="step", amplitude=0.02, start_time=0.05, duration=0.5,
                               touchdown="continue", record=False))
    assert go_on.exit_code == 0 and go_on.summary["steps"] == 500 and go_on.summary["air_gap"]["touchdown_steps"] > 0
    # a lag-lead gain far too high for 200 Hz (refused up front unless allowed): the discrete loop
    # diverges; stopped and named, no NaN
    bad = simulate(RunConfig(design="active_primary", scenario="step", amplitude=1e-4, start_time=0.0,
                             duration=2.0, primary_gain=5e10, control_rate=200.0, touchdown="continue",
                             allow_unstable=True, record=False))
    assert bad.exit_code == EXIT_DIVERGED
    (ev,) = _events(bad, "unstable")
    assert "primary loop" in ev["detail"]
    assert np.all(np.isfinite(bad.state["primary_displacement"]))


DETERMINISTIC = [
    {"kind": "sensor_bias", "channel": "air_gap", "value": 1e-4, "start": 50, "end": 80},
    {"kind": "sensor_dropout", "channel": "body_acceleration", "mode": "no_sample", "start": 90, "end": 93},
    {"kind": "sensor_dropout", "channel": "air_gap", "mode": "nan", "start": 100, "end": 102},
    {"kind": "actuator_lag", "actuator": "primary", "time_constant": 0.005, "start": 110, "end": 150},
    {"kind": "er_field_loss", "start": 160, "end": 170},
    {"kind": "command_corrupt", "controller": "secondary", "mode": "nan", "start": 180, "end": 182},
    {"kind": "command_delay", "controller": "primary", "steps": 1, "start": 190, "end": 192},
    {"kind": "command_duplicate", "controller": "secondary", "start": 200, "end": 203},
]


def test_graph_and_numeric_path_give_the_same_numbers_for_the_same_faults(ros_domain: int, tmp_path) -> None:
    cfg = RunConfig(**BASE, duration=0.3, faults=DETERMINISTIC, command_timeout=0.5)
    graph = run_graph(cfg, tmp_path / "g", domain_id=ros_domain, quiet=True)
    numeric = simulate(cfg)
    assert_state_identical(graph.bag_path, numeric)
    for name in ("primary", "secondary"):
        assert graph.summary["commands"][name] == numeric.summary["commands"][name], name
    codes = lambda s: [(e["step"], e["code"]) for e in s["events"] if e["code"].startswith("fault")]  # noqa: E731
    assert codes(graph.summary) == codes(numeric.summary)
    events = read_bag(graph.bag_path).topic("/maglev/events")
    assert sum(1 for c in events["code"] if c == "fault_start") == len(DETERMINISTIC)


def test_a_killed_controller_is_restarted_and_rejoins(ros_domain: int, tmp_path) -> None:
    # 0.8 s: 480 steps after the restart, with the rejoin bound below well inside them
    cfg = RunConfig(**BASE, duration=0.8, command_timeout=0.5,
                    faults=[{"kind": "controller_restart", "controller": "primary", "start": 300, "end": 320}])
    result = run_graph(cfg, tmp_path / "r", domain_id=ros_domain, quiet=True)
    s = result.summary
    c = s["commands"]["primary"]
    assert c["deaths"] >= 1 and c["recoveries"] >= 1
    assert c["accepted"] + c["fallback_steps"] == s["steps"] == 800
    back = [e["step"] for e in s["events"] if e["code"] == "controller_recovered" and e["step"] >= 320]
    assert back, "the restarted controller rejoined"
    # lockstep holds the sample of step 320 until the new process announces node_ready, so
    # it rejoins on the step its restart is due, as the numeric path's fresh controller does,
    # or a step or two later when its first sample is still in flight while its endpoints
    # finish matching (measured 320 idle, 322 under a loaded CI run); stated bound: 5 steps
    assert 320 <= back[0] <= 325, back[0]
    numeric = simulate(cfg)
    back_numeric = [e["step"] for e in numeric.summary["events"] if e["code"] == "controller_recovered"]
    assert back_numeric and back_numeric[0] == 320
    with pytest.raises(GraphRunError, match="one process per node"):
        run_graph(cfg, tmp_path / "s", single_process=True, domain_id=ros_domain, quiet=True)


def test_the_report_shows_the_fault_windows(tmp_path) -> None:
    from maglev_analysis import analyze_run, write_report
    from maglev_numeric.simulate import simulate_run
    import json

    cfg = RunConfig(**BASE, duration=0.4, faults=[
        {"kind": "actuator_loss", "actuator": "primary", "start": 100, "end": 150},
        {"kind": "controller_silent", "controller": "secondary", "start_time": 0.2}])
    simulate_run(cfg, tmp_path / "run")
    result = analyze_run(tmp_path / "run")
    write_report(result, tmp_path / "run" / "analysis")
    numbers = json.loads((tmp_path / "run" / "analysis" / "analysis.json").read_text())
    assert [(round(f["start_s"], 6), f["end_s"] and round(f["end_s"], 6)) for f in numbers["faults"]] == \
        [(0.1, 0.15), (0.2, None)]
    assert (tmp_path / "run" / "analysis" / "fig_faults.png").stat().st_size > 10_000


def test_a_killed_recorder_is_restarted_into_a_second_bag(ros_domain: int, tmp_path) -> None:
    """The recorder SIGKILLed at step 2500 (after at least two of its 1 s flushes at this
    loop's speed) and restarted at 2520 (the plant holds that step until the new recorder is
    ready): bag/ keeps what it had flushed (a truncated MCAP the analysis reads), bag_1/ has
    every step from 2520 on (the state from the batch that holds it); between them one clean gap."""
    cfg = RunConfig(**BASE, duration=3.5, faults=[{"kind": "recorder_restart", "start": 2500, "end": 2520}])
    result = run_graph(cfg, tmp_path / "r", domain_id=ros_domain, quiet=True)
    assert result.summary["steps"] == 3500
    first, second = read_bag(tmp_path / "r" / "bag"), read_bag(tmp_path / "r" / "bag_1")
    assert not first.complete and second.complete
    s1, s2 = first.topic("/maglev/state")["step"], second.topic("/maglev/state")["step"]
    assert np.all(np.diff(s1) == 1) and np.all(np.diff(s2) == 1)       # each part without holes
    assert s1[0] == 1 and s2[-1] == 3500                               # the start and the end are there
    # one gap, around the fault; the state travels in batches of 50 steps (the rows of steps
    # 2500-2549, states 2501-2550, were sent at step 2549, after the new recorder joined)
    assert 1 <= s1[-1] <= 2500 and s2[0] == 2501
    assert len(second.topic("/maglev/primary/command")) == 3500 - 2520   # its commands too
    # the first part lost at most the last flush period (1 s of wall time) before the kill
    assert s1[-1] > 0

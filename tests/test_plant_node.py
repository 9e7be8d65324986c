"""PlantNode alone: the test node plays both controllers with real ActuatorCommands.

- zero force + guideway step: the recorded y_p, y_s, air gap and accelerometers equal the
  passive 2-DOF step response of the model library (maglev_sim.vehicle
  passive_transfer_functions, python-control step_response) at the sample times;
- malformed commands are rejected, counted and reported, the run goes on;
- a controller that stops answering is declared dead, its actuator falls back to
  passive, and the plant stops waiting for it (its statuses and events, and its record of
  each cycle, say at which steps it waited out command_timeout; no test bounds how long a
  run takes);
- bad parameters stop the node with exit code 2 and a message naming the parameter.
"""
from __future__ import annotations

import json
from pathlib import Path

import control
import numpy as np
import pytest

from maglev_msgs.msg import LoopStatus, RunEvent
from maglev_sim import topics
from maglev_sim.parameters import load_study_parameters
from maglev_sim.plant_node import PlantNode
from maglev_sim.vehicle import passive_transfer_functions
from node_harness import (FakeControllers, RosSession, check_bad_parameters, parameter_error, stamp_s,
                          zero_answer)

MODULE = "maglev_sim.plant_node"
OK, LATE, REJECTED, FALLBACK = (LoopStatus.COMMAND_OK, LoopStatus.COMMAND_LATE,
                                LoopStatus.COMMAND_REJECTED, LoopStatus.COMMAND_FALLBACK)


def plant_params(tmp_path: Path, **extra) -> dict:
    """A plant the test node alone can drive (one sensor subscriber, no recorder)."""
    params = {"required_sensor_subscribers": 1, "required_subscribers_all_topics": 0,
              "startup_timeout": 20.0, "summary_path": str(tmp_path / "summary.json"),
              "executor": "single"}
    params.update(extra)
    return params


def run_plant(params: dict, answer=zero_answer, timeout: float = 60.0, on_sensors=None):
    """Run one plant to the end against FakeControllers; returns (probe, summary).

    Waits for the plant's result and then for every state and status row and the
    run_finished event; ``timeout`` [s] only guards each wait against a hang.
    ``on_sensors(probe, msg)``, if given, runs before each answer (e.g. to leave the graph).
    """
    with RosSession(params) as s:
        plant = PlantNode()
        probe = FakeControllers(answer if on_sensors is None else
                                (lambda msg: (on_sensors(probe, msg), answer(msg))[1]))
        probe.listen_rows(topics.STATE)
        probe.listen_rows(topics.LOOP_STATUS)
        probe.listen(topics.EVENTS, RunEvent)
        s.add(probe)
        s.add(plant)
        assert s.spin_until(plant.done.done, timeout=timeout), \
            f"waited {timeout} s for the plant's result: step {plant.plant.step_index}/{plant.n_steps}"
        assert plant.done.result() == 0
        n = plant.n_steps
        # the last state / status / run_finished event are on their way
        assert s.spin_until(lambda: len(probe.received[topics.STATE]) >= n
                            and len(probe.received[topics.LOOP_STATUS]) >= n
                            and any(e.code == "run_finished" for e in probe.received[topics.EVENTS]),
                            timeout=timeout), \
            (f"waited {timeout} s for {n} state and status rows and run_finished: got "
             f"{len(probe.received[topics.STATE])} / {len(probe.received[topics.LOOP_STATUS])} rows, events "
             f"{[e.code for e in probe.received[topics.EVENTS]]}")
    summary = json.loads(Path(params["summary_path"]).read_text(encoding="utf-8"))
    return probe, summary


def by_step(messages) -> dict[int, object]:
    return {int(m.step): m for m in messages}


def test_zero_force_step_matches_passive_model(ros_domain: int, tmp_path: Path) -> None:
    period, start, amp, duration, g0 = 1.0e-3, 0.1, 1.0e-3, 0.5, 0.010
    probe, summary = run_plant(plant_params(
        tmp_path, duration=duration, control_period=period, substeps=10, nominal_air_gap=g0, batch_steps=7,
        **{"scenario.kind": "step", "scenario.amplitude": amp, "scenario.start_time": start,
           "sensors.accelerometer": "mean"}))
    n = int(round(duration / period))

    # model library: continuous-time passive responses, sampled at tau = t - start
    vehicle = load_study_parameters().vehicle
    gp, gs = passive_transfer_functions(vehicle)
    s = control.tf("s")
    tau = np.arange(n + 1) * period
    resp = {name: np.asarray(control.step_response(g, T=tau).outputs).ravel()
            for name, g in (("y_p", gp), ("y_s", gs), ("v_p", s * gp), ("v_s", s * gs))}
    k0 = int(round(start / period))

    def model(name: str, k: np.ndarray) -> np.ndarray:
        """The response at t_k = k T to the step of height amp at t = start (0 before)."""
        return np.where(k >= k0, amp * resp[name][np.clip(k - k0, 0, n)], 0.0)

    # ground truth /maglev/state: step j carries the state at t_j = j T, j = 1..n
    states = by_step(probe.received[topics.STATE])
    assert sorted(states) == list(range(1, n + 1))
    k = np.arange(1, n + 1)
    y_p = np.array([states[j].primary_displacement[0] for j in k])
    y_s = np.array([states[j].secondary_displacement[0] for j in k])
    y_i = np.array([states[j].guideway_displacement[0] for j in k])
    tol = 1e-6 * amp
    np.testing.assert_allclose(y_i, np.where(k >= k0, amp, 0.0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(y_p, model("y_p", k), rtol=0, atol=tol)
    np.testing.assert_allclose(y_s, model("y_s", k), rtol=0, atol=tol)
    assert all(abs(stamp_s(states[j].header.stamp) - j * period) < 1e-9 for j in k)
    assert all(list(states[j].primary_force) == [0.0] and list(states[j].secondary_force) == [0.0] for j in k)
    # the comparison is not vacuous: the responses moved by a good part of the step
    assert np.max(np.abs(y_p)) > 0.5 * amp and np.max(np.abs(y_s)) > 0.1 * amp

    # sensors the plant published: steps 0..n-1, sampled at t_k before step k's forces
    sens = by_step(probe.sensor_log)
    assert sorted(sens) == list(range(n))
    k = np.arange(n)
    gap = np.array([sens[j].air_gap[0] for j in k])
    guide = np.array([sens[j].guideway_deflection[0] for j in k])
    y_i = np.where(k >= k0, amp, 0.0)
    np.testing.assert_allclose(guide, y_i, rtol=0, atol=1e-15)
    np.testing.assert_allclose(gap, g0 + model("y_p", k) - y_i, rtol=0, atol=tol)
    # mean accelerometers: (v(t_k) - v(t_{k-1})) / T, the velocity step responses differenced
    for channel, name in (("magnet_acceleration", "v_p"), ("body_acceleration", "v_s")):
        acc = np.array([getattr(sens[j], channel)[0] for j in k])
        v = model(name, k)
        want = np.diff(np.concatenate([[0.0], v])) / period
        scale = np.max(np.abs(want))
        np.testing.assert_allclose(acc, want, rtol=0, atol=1e-6 * scale, err_msg=channel)

    # loop health and the summary agree: every command accepted, nothing fell back
    status = probe.received[topics.LOOP_STATUS]
    assert sorted(m.step for m in status) == list(range(n))
    assert all(m.primary_status == OK and m.secondary_status == OK for m in status)
    assert summary["steps"] == n and summary["exit_code"] == 0
    for name in ("primary", "secondary"):
        c = summary["commands"][name]
        assert c["accepted"] == n and c["rejected"] == 0 and c["fallback_steps"] == 0 and c["deaths"] == 0
    assert summary["published"][topics.SENSORS] == n and summary["published"][topics.STATE_BATCH] == -(-n // 7)
    assert summary["published"][topics.LOOP_STATUS_BATCH] == -(-n // 7)   # 71 of 7 rows, the last of 3


def test_malformed_commands_are_rejected_counted_and_the_run_goes_on(ros_domain: int, tmp_path: Path) -> None:
    P, S = topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND
    nan, inf = float("nan"), float("inf")

    def answer(msg):
        k = int(msg.step)
        if k == 10:
            return [(P, k, [nan]), (P, k, [0.0]), (S, k, [0.0])]         # NaN, then a good one
        if k == 20:
            return [(P, k, [0.0, 0.0]), (P, k, [0.0]), (S, k, [0.0])]    # 2 forces for 1 magnet
        if k == 30:
            return [(P, k, [0.0]), (S, k + 5, [0.0]), (S, k, [0.0])]     # answers a future step
        if k == 40:
            return [(P, k, [inf]), (S, k, [0.0])]                        # Inf and nothing else
        return zero_answer(msg)

    # command_timeout: step 40 waits it out; any other step must never reach it, even when a loaded
    # machine (a CI run) holds this process's answer for a while: 0.2 s once saw one more fallback
    n, timeout = 80, 2.0
    probe, summary = run_plant(plant_params(tmp_path, duration=n * 1e-3, command_timeout=timeout), answer)

    assert summary["steps"] == n and summary["exit_code"] == 0          # it kept running
    prim, sec = summary["commands"]["primary"], summary["commands"]["secondary"]
    assert prim["rejected"] == 3 and sec["rejected"] == 1
    assert prim["accepted"] == n - 1 and sec["accepted"] == n
    assert prim["fallback_steps"] == 1 and prim["deaths"] == 0 and sec["fallback_steps"] == 0

    events = probe.received[topics.EVENTS]
    rejected = [e for e in events if e.code == "command_rejected"]
    assert [(e.step, e.level) for e in rejected] == [(10, RunEvent.WARN), (20, RunEvent.WARN),
                                                       (30, RunEvent.WARN), (40, RunEvent.WARN)]
    assert "NaN" in rejected[0].detail and "2 force" in rejected[1].detail
    assert "35" in rejected[2].detail and "secondary" in rejected[2].detail and "Inf" in rejected[3].detail
    assert [e.step for e in events if e.code == "command_late"] == [40]
    assert [e["code"] for e in summary["events"]].count("command_rejected") == 4

    status = by_step(probe.received[topics.LOOP_STATUS])
    assert status[40].primary_status == REJECTED and status[40].secondary_status == OK
    assert all(status[j].primary_status == OK for j in range(n) if j != 40)
    assert all(status[j].secondary_status == OK for j in range(n))
    # one command_timeout, at step 40 (its Inf is no answer: the plant waited it out), not more:
    # the only late command is step 40's (above), and the plant's own record of that cycle
    assert status[40].step_wall_time > timeout, status[40].step_wall_time


def test_silent_controller_falls_back_to_passive_and_the_run_completes(ros_domain: int, tmp_path: Path) -> None:
    quiet_from, n, timeout, dead_after, active = 50, 150, 0.2, 3, 1000.0

    def answer(msg):
        k = int(msg.step)
        out = [(topics.SECONDARY_COMMAND, k, [0.0])]
        if k < quiet_from:
            out.insert(0, (topics.PRIMARY_COMMAND, k, [active]))
        return out

    probe, summary = run_plant(plant_params(
        tmp_path, duration=n * 1e-3, command_timeout=timeout, dead_after=dead_after), answer)

    assert summary["steps"] == n and summary["exit_code"] == 0
    status = by_step(probe.received[topics.LOOP_STATUS])
    # it waited command_timeout for each of the dead_after missed steps (the plant's record of
    # those cycles), then no more: late, late, dead, and fallback without waiting from there (below)
    waited = [status[j].step_wall_time for j in range(quiet_from, quiet_from + dead_after)]
    assert all(w > timeout for w in waited), waited
    assert sorted(status) == list(range(n))
    prim = [status[j].primary_status for j in range(n)]
    dead_at = quiet_from + dead_after - 1
    assert prim[:quiet_from] == [OK] * quiet_from
    assert prim[quiet_from:dead_at] == [LATE] * (dead_after - 1)
    assert prim[dead_at:] == [FALLBACK] * (n - dead_at)
    assert all(status[j].secondary_status == OK for j in range(n))
    assert all(np.isnan(status[j].primary_round_trip) for j in range(quiet_from, n))

    fallback = [e for e in probe.received[topics.EVENTS] if e.code == "fallback_passive"]
    assert [(e.step, e.level) for e in fallback] == [(dead_at, RunEvent.ERROR)]
    c = summary["commands"]["primary"]
    assert c["accepted"] == quiet_from and c["late"] == dead_after - 1 and c["deaths"] == 1
    assert c["fallback_steps"] == n - quiet_from
    assert summary["commands"]["secondary"]["accepted"] == n
    finished = [e for e in probe.received[topics.EVENTS] if e.code == "run_finished"]
    assert len(finished) == 1
    detail = json.loads(finished[0].detail)
    assert detail["fallback_steps"] == {"primary": n - quiet_from} and detail["steps"] == n
    # passive fallback means zero active force on the primary from the first missed step on
    states = by_step(probe.received[topics.STATE])
    assert all(list(states[j + 1].primary_force) == [active] for j in range(quiet_from))
    assert all(list(states[j + 1].primary_force) == [0.0] for j in range(quiet_from, n))


def test_controller_that_leaves_the_graph_is_declared_lost_without_waiting(ros_domain: int,
                                                                          tmp_path: Path) -> None:
    """A controller process that dies takes its publisher with it: the plant notices on the
    graph (no command_timeout wait), falls back to passive and finishes the run. The timeout
    is long so that only the graph can have told it, however slow the machine."""
    leave_at, n, timeout = 30, 100, 20.0

    def on_sensors(probe, msg):
        if int(msg.step) == leave_at:
            probe.leave(topics.PRIMARY_COMMAND)

    probe, summary = run_plant(plant_params(tmp_path, duration=n * 1e-3, command_timeout=timeout),
                               on_sensors=on_sensors)
    assert summary["steps"] == n and summary["exit_code"] == 0
    # it never waited out a command_timeout: no command was late, nobody was declared dead by timeouts
    codes = [e.code for e in probe.received[topics.EVENTS]]
    assert "command_late" not in codes and "fallback_passive" not in codes, codes
    lost = [e for e in probe.received[topics.EVENTS] if e.code == "controller_lost"]
    assert len(lost) == 1 and lost[0].level == RunEvent.ERROR and "primary" in lost[0].detail
    assert leave_at <= lost[0].step <= leave_at + 1
    status = by_step(probe.received[topics.LOOP_STATUS])
    prim = [status[j].primary_status for j in range(n)]
    assert prim[:leave_at] == [OK] * leave_at and set(prim[lost[0].step:]) == {FALLBACK}
    assert all(status[j].secondary_status == OK for j in range(n))
    c = summary["commands"]["primary"]
    assert c["deaths"] == 1 and c["late"] == 0 and c["accepted"] + c["fallback_steps"] == n


def test_bad_parameters_exit_2_naming_the_parameter(ros_domain: int) -> None:
    failures = check_bad_parameters(MODULE, {
        "negative primary mass": ({"vehicle.primary_mass": -1.0}, ["primary_mass"]),
        "NaN control_period": ({"control_period": float("nan")}, ["control_period"]),
        "two positions, one magnet": ({"consist.magnet_positions": [0.0, 1.0]}, ["magnet_positions"]),
        "unknown scenario": ({"scenario.kind": "ramp"}, ["scenario.kind", "ramp"]),
    })
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("params, word", [
    ({"mode": "turbo"}, "mode"),
    ({"dead_after": -1}, "dead_after"),
    ({"vehicle.secondary_damping": float("nan")}, "secondary_damping"),
    ({"control_period": -1.0e-3}, "control_period"),
    ({"substeps": 0}, "substeps"),
    ({"primary_actuator.model": "magic"}, "primary_actuator.model"),
    ({"sensors.air_gap_noise": -1.0}, "air_gap_noise"),
    ({"duration": 1}, ""),          # an int for a float parameter is fine: no error at all
])
def test_more_bad_parameters_raise_naming_the_parameter(ros_domain: int, params: dict, word: str) -> None:
    """Same validation in-process (the exit-code path is covered above)."""
    text = parameter_error(PlantNode, params)
    assert (word in text and text) if word else text == ""

"""Replay recorded runs into a live graph, and re-run a controller on a recorded sensor stream.

``play``: republish recorded topics (raw CDR, not re-serialised) with their recorded
timing scaled by ``rate`` (or as fast as reliable delivery allows, ``rate=None``), in a
loop if asked.

``rerun_controller``: start a controller node (primary or secondary) with the recorded
parameters, optionally changed, feed it the recorded /maglev/sensors one sample at a time
(lockstep on the step index), collect its commands and compare them with the recorded
commands: max and r.m.s. difference per actuator. With unchanged parameters the
difference is zero: the controller is deterministic and sees the same bytes. The secondary
of a run with pitch also gets each step's recorded /maglev/pitch_sensors (its gyro and end
accelerometers), published before the step's sample, as the plant does.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message

from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
from maglev_sim import topics
from maglev_sim.constants import NOMINAL_AIR_GAP
from maglev_analysis import read_bag
from maglev_analysis.bag_reader import raw_messages
from maglev_analysis.errors import BagError
from maglev_sim.ros_common import ensure_localhost_discovery, message_class, qos_for

CONTROLLERS = ("primary", "secondary")


class ReplayError(RuntimeError):
    """The replay cannot run (bag lacks the topics, controller did not answer, bad override)."""


def play(bag: str | Path, rate: float | None = 1.0, topic_filter: list[str] | None = None, loop: bool = False,
         wait_for_subscribers: float = 5.0, max_loops: int | None = None, progress=None) -> dict[str, int]:
    """Republish a bag's topics into the live graph. Returns messages published per topic."""
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise ReplayError(f"rate = {rate!r}: expected a finite value > 0 (or None for as fast as possible)")
    messages, warnings = raw_messages(bag, topic_filter)
    for w in warnings:
        print(f"[replay] warning: {w}")
    ensure_localhost_discovery()
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("maglev_replay", context=context)
    counts: dict[str, int] = {}
    try:
        pubs = {t: node.create_publisher(message_class(msgtype), t, qos_for(t))
                for t, msgtype in {m.topic: m.msgtype for m in messages}.items()}
        deadline = time.monotonic() + wait_for_subscribers
        while time.monotonic() < deadline and not any(p.get_subscription_count() for p in pubs.values()):
            time.sleep(0.05)
        n_loop = 0
        while True:
            t_bag0, t_wall0 = messages[0].log_time, time.monotonic()
            for i, m in enumerate(messages):
                if rate is not None:
                    due = t_wall0 + (m.log_time - t_bag0) * 1e-9 / rate
                    delay = due - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                pubs[m.topic].publish(m.data)
                counts[m.topic] = counts.get(m.topic, 0) + 1
                if progress is not None and i % 5000 == 0:
                    progress(i, len(messages))
            n_loop += 1
            if not loop or (max_loops is not None and n_loop >= max_loops):
                break
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    return counts


@dataclass
class RerunResult:
    controller: str
    parameters: dict[str, Any]
    steps: int
    answered: int
    max_abs_difference: list[float]       # [N] per actuator
    rms_difference: list[float]           # [N] per actuator
    recorded_rms: list[float]             # [N] per actuator, for scale
    forces: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    recorded: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))

    def as_dict(self) -> dict[str, Any]:
        return {"controller": self.controller, "parameters": self.parameters, "steps": self.steps,
                "answered": self.answered, "max_abs_difference_N": self.max_abs_difference,
                "rms_difference_N": self.rms_difference, "recorded_rms_N": self.recorded_rms}


def recorded_controller_parameters(run_config: dict[str, Any], which: str) -> dict[str, Any]:
    """The parameters the controller had in the recorded run (from /maglev/run_config)."""
    cfg = run_config or {}
    common = {"control_period": float(cfg["control_period"]),
              "nominal_air_gap": float(cfg.get("nominal_air_gap", NOMINAL_AIR_GAP))}
    entry = (cfg.get("controllers") or {}).get(which) or {}
    if entry.get("kind") == "external":
        raise ReplayError(f"the {which} controller of this run was external (a node outside the project on "
                          f"{entry.get('topic')}): there is no controller of the project to re-run; expected a run "
                          "of the project's law or of a plug-in law")
    if entry.get("kind") == "plugin":   # the plug-in law, with the parameters it ran with (law_params.NAME)
        return {**common, "law": entry["law"], "law_path": entry.get("law_path", ""),
                "n_magnets": int(cfg.get("n_magnets", 1)), "n_cars": int(cfg.get("n_cars", 1)),
                **{f"law_params.{k}": v for k, v in (entry.get("parameters") or {}).items()}}
    if isinstance(cfg.get("run"), dict):   # the run's own settings: the node's parameters exactly as the graph gave them
        return _node_parameters_of_run(cfg["run"], which)
    # (a bag recorded before the run config carried the run's settings: the 1 x 1 laws' parameters)
    if which == "primary":
        law = cfg.get("primary_control") or {"gain": 0.0, "zero": 5.0, "pole": 120.0}
        return {**common, "gain": float(law["gain"]), "zero": float(law["zero"]), "pole": float(law["pole"]),
                "estimator": cfg.get("estimator", "gap_guideway"),
                "discretisation": cfg.get("discretisation", "tustin")}
    law = cfg.get("secondary_control") or {"skyhook_damping": 0.0}
    return {**common, "skyhook_damping": float(law["skyhook_damping"]),
            "semi_active": bool(cfg.get("semi_active", False)),
            "integrator": cfg.get("integrator", "rectangular")}


def _node_parameters_of_run(run: dict[str, Any], which: str) -> dict[str, Any]:
    """The ``which`` controller node's parameters of the recorded run (``/maglev/run_config``'s
    ``run``: its RunConfig), from the mapping the graph runner uses (graph_config.node_parameters):
    every consist's per-magnet gains, links, pitch skyhook and levers as the node had them."""
    from maglev_sim.parameters import ParameterError
    from maglev_sim.topics import NODE_NAMES

    from .graph_config import RunConfig, node_parameters

    try:
        cfg = RunConfig.from_mapping(dict(run), where="the bag's /maglev/run_config")
    except ParameterError as err:
        raise ReplayError(f"the recorded run's settings cannot be read back: {err}") from None
    params = dict(node_parameters(cfg, expect_recorder=False)[NODE_NAMES[which]]["ros__parameters"])
    params["required_command_subscribers"] = 1   # the replay's feeder reads the commands
    return params


def _coerce(value: str, like: Any) -> Any:
    if isinstance(like, bool):
        if value.lower() in ("true", "1", "yes"):
            return True
        if value.lower() in ("false", "0", "no"):
            return False
        raise ReplayError(f"expected true/false, got {value!r}")
    if isinstance(like, float):
        return float(value)
    if isinstance(like, int):
        return int(value)
    return value


def rerun_controller(bag: str | Path, which: str, overrides: dict[str, str] | None = None,
                     timeout_per_step: float = 2.0, progress=None) -> RerunResult:
    """Feed the recorded sensor stream to a fresh controller and compare its commands."""
    if which not in CONTROLLERS:
        raise ReplayError(f"controller {which!r}: expected one of {CONTROLLERS}")
    recorded = read_bag(bag, topics=[topics.SENSORS, topics.RUN_CONFIG, topics.PRIMARY_COMMAND,
                                     topics.SECONDARY_COMMAND])
    if recorded.run_config is None or "control_period" not in recorded.run_config:
        raise ReplayError(f"{bag}: no /maglev/run_config with the controller settings in this bag")
    cmd_topic = topics.PRIMARY_COMMAND if which == "primary" else topics.SECONDARY_COMMAND
    commands = recorded.topic(cmd_topic)
    if commands is None or not len(commands):
        raise ReplayError(f"{bag}: no recorded {cmd_topic} to compare with")
    params = recorded_controller_parameters(recorded.run_config, which)
    for key, value in (overrides or {}).items():
        if key not in params and f"law_params.{key}" in params:   # a plug-in's parameter by its own name
            key = f"law_params.{key}"
        if key not in params:
            raise ReplayError(f"--set {key}: not a {which} controller parameter; expected one of {sorted(params)}")
        params[key] = _coerce(value, params[key])
    sensors_raw, _ = raw_messages(bag, [topics.SENSORS])
    # a secondary that pairs the gyro and the end accelerometers (a run with pitch) gets the recorded
    # BodyPitchSensors of each step too, before its SuspensionSensors (it pairs them by step)
    pitch_raw: dict[int, bytes] = {}
    if which == "secondary" and params.get("pitch"):
        pitch_msgs, _ = raw_messages(bag, [topics.PITCH_SENSORS])
        if not pitch_msgs:
            raise ReplayError(f"{bag}: the secondary controller of this run pairs {topics.PITCH_SENSORS} (pitch: "
                              f"true), but the bag has none of it to replay")
        from maglev_msgs.msg import BodyPitchSensors
        pitch_raw = {int(deserialize_message(m.data, BodyPitchSensors).step): m.data for m in pitch_msgs}

    ensure_localhost_discovery()
    context = Context()
    rclpy.init(context=context)
    from maglev_control.primary_controller_node import PrimaryControllerNode
    from maglev_control.secondary_controller_node import SecondaryControllerNode
    cls = PrimaryControllerNode if which == "primary" else SecondaryControllerNode
    overrides_p = [Parameter(k, value=v) for k, v in params.items()]
    controller = cls(context=context, parameter_overrides=overrides_p)
    feeder = rclpy.create_node("maglev_replay_feeder", context=context)
    answers: dict[int, list[float]] = {}
    arrived = threading.Event()

    def on_command(msg: ActuatorCommand) -> None:
        answers[int(msg.step)] = list(msg.force)
        arrived.set()

    feeder.create_subscription(ActuatorCommand, cmd_topic, on_command, qos_for(cmd_topic))
    pub = feeder.create_publisher(SuspensionSensors, topics.SENSORS, qos_for(topics.SENSORS))
    pitch_pub = None
    if pitch_raw:
        from maglev_msgs.msg import BodyPitchSensors
        pitch_pub = feeder.create_publisher(BodyPitchSensors, topics.PITCH_SENSORS, qos_for(topics.PITCH_SENSORS))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(controller)
    executor.add_node(feeder)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 1 or feeder.count_publishers(cmd_topic) < 1 \
                or (pitch_pub is not None and pitch_pub.get_subscription_count() < 1):
            if time.monotonic() > deadline:
                raise ReplayError("the controller under test did not connect within 10 s")
            time.sleep(0.02)
        for i, m in enumerate(sensors_raw):
            step = int(deserialize_message(m.data, SuspensionSensors).step)
            arrived.clear()
            if pitch_pub is not None and step in pitch_raw:
                pitch_pub.publish(pitch_raw[step])
            pub.publish(m.data)
            t_end = time.monotonic() + timeout_per_step
            while step not in answers and time.monotonic() < t_end:
                arrived.wait(0.05)
                arrived.clear()
            if progress is not None and i % 2000 == 0:
                progress(i, len(sensors_raw))
    finally:
        executor.shutdown(timeout_sec=1.0)
        controller.destroy_node()
        feeder.destroy_node()
        rclpy.shutdown(context=context)
    rec_steps = commands["step"].astype(np.int64)
    rec_force = np.asarray(commands["force"], dtype=float)
    common = [k for k, s in enumerate(rec_steps) if int(s) in answers]
    if not common:
        raise ReplayError("the controller under test answered none of the recorded steps")
    new = np.array([answers[int(rec_steps[k])] for k in common], dtype=float)
    old = rec_force[common]
    diff = new - old
    return RerunResult(
        controller=which, parameters=params, steps=len(sensors_raw), answered=len(answers),
        max_abs_difference=np.max(np.abs(diff), axis=0).tolist(),
        rms_difference=np.sqrt(np.mean(diff**2, axis=0)).tolist(),
        recorded_rms=np.sqrt(np.mean(old**2, axis=0)).tolist(), forces=new, recorded=old)


__all__ = ["BagError", "ReplayError", "RerunResult", "play", "recorded_controller_parameters",
           "rerun_controller"]

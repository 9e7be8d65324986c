#!/usr/bin/env python3
"""An external primary controller: a PD law on the air gap, speaking docs/controller-protocol.md.

Written against rclpy and the maglev_msgs messages only (nothing of the project's Python
packages), as a controller from outside the project is: the topic names, QoS and protocol
version below are the protocol's, copied from the document (tests/test_external_controller.py
holds them equal to the project's). Per magnet j, on the sample of step k:

    e_j(k) = air_gap_j(k) - nominal_air_gap                       [m]
    f_j(k) = -(kp e_j(k) + kd (e_j(k) - e_j(k-1)) / T)              [N], e_j(-1) = e_j(0)

It waits for the run config (/maglev/run_config: protocol version, magnets, period, nominal
gap), then subscribes the samples and publishes the commands, so the plant, which waits until
both have matched, starts as soon as it is there. Each sample is answered once with a
command carrying its step and stamp.

    python3 scripts/dev.py run --external primary --scenario step          # terminal 1
    python3 scripts/dev.py exec python examples/external_pd_controller.py  # terminal 2
        [--ros-args -p kp:=2.0e8 -p kd:=2.0e6 -p exit_on_run_finished:=true]

DDS discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) unless you set
another range, as everywhere in the project; a controller on another machine needs SUBNET
on both sides and the same ROS_DOMAIN_ID. Exit codes: 0, 2 (a run config of another
protocol version or without the fields it needs).
"""
from __future__ import annotations

import json
import math
import os
import sys

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from maglev_msgs.msg import ActuatorCommand, RunEvent, SuspensionSensors

PROTOCOL = "maglev_controller_protocol/1"
SENSORS = "/maglev/sensors"
COMMAND = "/maglev/primary/command"
RUN_CONFIG = "/maglev/run_config"
EVENTS = "/maglev/events"
DATA_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)
LATCHED_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ExternalPDController(Node):
    """The PD law above, wired to the protocol's topics."""

    def __init__(self) -> None:
        super().__init__("external_pd_controller")
        self.kp = float(self.declare_parameter("kp", 2.0e8).value)     # [N/m] per magnet
        self.kd = float(self.declare_parameter("kd", 2.0e6).value)     # [N s/m] per magnet
        self.exit_on_run_finished = bool(self.declare_parameter("exit_on_run_finished", False).value)
        self.exit_code: int | None = None
        self.n = 0
        self.period = self.gap0 = math.nan
        self.previous: list[float] | None = None
        self.last_step: int | None = None
        self.pub = self.sub = None
        self.create_subscription(String, RUN_CONFIG, self.on_run_config, LATCHED_QOS)
        self.create_subscription(RunEvent, EVENTS, self.on_event, LATCHED_QOS)
        self.get_logger().info(f"waiting for {RUN_CONFIG} (kp={self.kp:.3g} N/m, kd={self.kd:.3g} N s/m)")

    def on_run_config(self, msg: String) -> None:
        """A run's settings: check the protocol, take the sizes, then join the loop."""
        try:
            cfg = json.loads(msg.data)
            protocol = cfg.get("controller_protocol")
            n, period, gap0 = int(cfg["n_magnets"]), float(cfg["control_period"]), float(cfg["nominal_air_gap"])
        except (ValueError, KeyError, TypeError, AttributeError) as err:
            self.get_logger().error(f"{RUN_CONFIG}: not a run config this controller can read ({err!r})")
            self.exit_code = 2
            return
        if protocol != PROTOCOL:
            self.get_logger().error(f"{RUN_CONFIG}: controller_protocol {protocol!r}, this controller speaks "
                                    f"{PROTOCOL!r}")
            self.exit_code = 2
            return
        self.n, self.period, self.gap0 = n, period, gap0
        if self.sub is None:   # now the plant may match us: its first sample can be answered
            self.pub = self.create_publisher(ActuatorCommand, COMMAND, DATA_QOS)
            self.sub = self.create_subscription(SuspensionSensors, SENSORS, self.on_sample, DATA_QOS)
        self.get_logger().info(f"run config: {n} magnet(s), T = {period} s, nominal air gap {gap0} m")

    def on_sample(self, msg: SuspensionSensors) -> None:
        """Answer sample k once with the command for step k (a new run restarts at step 0)."""
        step = int(msg.step)
        if self.last_step is not None and step <= self.last_step:
            if step != 0:
                return                      # a copy or an old sample: answered already
            self.previous = None            # a new run: the law starts again
        gap = list(msg.air_gap)
        if len(gap) != self.n or not all(math.isfinite(g) for g in gap):
            self.get_logger().error(f"sample {step}: air_gap {gap} is not {self.n} finite value(s): no answer")
            return                          # the plant counts the step as late and applies it passive
        self.last_step = step
        e = [g - self.gap0 for g in gap]
        prev = self.previous if self.previous is not None else e
        force = [-(self.kp * ej + self.kd * (ej - pj) / self.period) for ej, pj in zip(e, prev)]
        self.previous = e
        cmd = ActuatorCommand()
        cmd.header.stamp = msg.header.stamp   # the stamp of the sample answered
        cmd.header.frame_id = self.get_name()
        cmd.step = step
        cmd.force = force
        self.pub.publish(cmd)

    def on_event(self, msg: RunEvent) -> None:
        if msg.code == "run_finished" and self.exit_on_run_finished and self.sub is not None:
            self.get_logger().info("run finished")
            self.exit_code = 0


def main(args: list[str] | None = None) -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")   # as every entry point of the project
    rclpy.init(args=args)
    node = ExternalPDController()
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and node.exit_code is None:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node.pub is not None:   # the recorder may not have the last command yet: leave once it is acknowledged
            node.pub.wait_for_all_acked(Duration(seconds=5.0))
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return node.exit_code or 0


if __name__ == "__main__":
    sys.exit(main())

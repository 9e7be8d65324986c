"""The benchmark floor: the least a lockstep loop with this project's messages can cost.

Not part of the product: ``scripts/bench_loop.py`` runs it beside the project's graph, in
the same run, so each of the graph's rates can be read as a fraction of what rclpy allows
here. A plant publishes ``SuspensionSensors`` (one value per channel); two controllers
answer each sample with an ``ActuatorCommand`` of the same step from their subscription
callback; the plant publishes step k+1 from the callback that completes step k. Everything
is callback driven under ``EventsExecutor`` (the project's executor), the project's QoS
(reliable, keep all), no physics, no other topics, no recorder: the floor of the project's
hot path (a sample out, two commands back).

Usage (same ROS_DOMAIN_ID for every process)::

    python -m maglev_bench.floor_loop controller --name primary --steps N
    python -m maglev_bench.floor_loop controller --name secondary --steps N
    python -m maglev_bench.floor_loop plant --steps N --out result.json
    python -m maglev_bench.floor_loop all --steps N --out result.json     # the three nodes in one process

The plant waits until both controllers are matched, runs ``--warmup`` steps, then times
``--steps`` steps and writes ``{"steps", "wall_time", "steps_per_second", "processes"}``.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
from maglev_sim.constants import NOMINAL_AIR_GAP

SENSORS = "/floor/sensors"
COMMAND = {"primary": "/floor/primary/command", "secondary": "/floor/secondary/command"}
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class FloorController(Node):
    def __init__(self, name: str, last_step: int) -> None:
        super().__init__(f"floor_{name}")
        self.last_step = last_step
        self.done = False
        self.pub = self.create_publisher(ActuatorCommand, COMMAND[name], QOS)
        self.create_subscription(SuspensionSensors, SENSORS, self._on_sensors, QOS)

    def _on_sensors(self, msg: SuspensionSensors) -> None:
        out = ActuatorCommand(step=msg.step, force=[-1.0e5 * (msg.air_gap[0] - NOMINAL_AIR_GAP)])
        out.header.stamp = msg.header.stamp
        self.pub.publish(out)
        if msg.step >= self.last_step:
            self.done = True


class FloorPlant(Node):
    def __init__(self, steps: int, warmup: int) -> None:
        super().__init__("floor_plant")
        self.steps, self.warmup, self.total = steps, warmup, warmup + steps
        self.pub = self.create_publisher(SuspensionSensors, SENSORS, QOS)
        self.got = {"primary": -1, "secondary": -1}
        self.subs = [self.create_subscription(ActuatorCommand, COMMAND[n], self._cb(n), QOS) for n in COMMAND]
        self.k = -1
        self.t_start = self.t_end = 0.0
        self.done = False

    def connected(self) -> bool:
        return self.pub.get_subscription_count() >= 2 and all(s.get_publisher_count() >= 1 for s in self.subs)

    def _cb(self, name: str):
        def cb(msg: ActuatorCommand) -> None:
            self.got[name] = int(msg.step)
            if self.got["primary"] >= self.k and self.got["secondary"] >= self.k:
                self.send_next()
        return cb

    def send_next(self) -> None:
        self.k += 1
        if self.k == self.warmup:
            self.t_start = time.perf_counter()
        if self.k >= self.total:
            self.t_end = time.perf_counter()
            self.done = True
            return
        msg = SuspensionSensors(step=self.k)
        msg.header.stamp.sec, msg.header.stamp.nanosec = self.k // 1000, (self.k % 1000) * 1_000_000
        msg.air_gap = [NOMINAL_AIR_GAP]
        msg.magnet_acceleration = [0.0]
        msg.body_acceleration = [0.0]
        msg.guideway_deflection = [0.0]
        self.pub.publish(msg)

    def result(self, processes: int) -> dict:
        wall = self.t_end - self.t_start
        return {"steps": self.steps, "wall_time": wall, "steps_per_second": self.steps / wall,
                "processes": processes, "executor": "EventsExecutor", "qos": "reliable, keep all"}


def _spin_until(executor, cond, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("role", choices=("plant", "controller", "all"))
    ap.add_argument("--name", choices=tuple(COMMAND), default="primary")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--out", default=None)
    ap.add_argument("--timeout", type=float, default=120.0)
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    rclpy.init()
    executor = EventsExecutor()
    last = args.warmup + args.steps - 1
    try:
        nodes: list[Node] = []
        if args.role == "controller":
            node = FloorController(args.name, last)
            executor.add_node(node)
            _spin_until(executor, lambda: node.done, args.timeout + 60)
            _spin_until(executor, lambda: False, 0.5)   # let the last answer leave
            return 0
        plant = FloorPlant(args.steps, args.warmup)
        nodes.append(plant)
        if args.role == "all":
            nodes += [FloorController(n, last) for n in COMMAND]
        for n in nodes:
            executor.add_node(n)
        if not _spin_until(executor, plant.connected, 30.0):
            print("floor plant: controllers did not connect", file=sys.stderr)
            return 3
        _spin_until(executor, lambda: False, 0.5)   # discovery settles on both sides
        plant.send_next()
        if not _spin_until(executor, lambda: plant.done, args.timeout):
            print(f"floor plant: stuck at step {plant.k}", file=sys.stderr)
            return 4
        result = plant.result(1 if args.role == "all" else 3)
        text = json.dumps(result)
        print(text, flush=True)
        if args.out:
            with open(args.out, "w", encoding="utf-8") as f:
                f.write(text)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        executor.shutdown()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())

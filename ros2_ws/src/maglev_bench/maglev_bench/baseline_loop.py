"""The benchmark baseline: a three-process lockstep loop written the obvious way.

Not part of the product: ``scripts/bench_loop.py`` runs it beside the project's graph so
that the project's lockstep rate has a reference measured on the same machine, in the same
run. What "the obvious way" means here:

- one plant process publishes ``SuspensionSensors`` (step index + one value per channel)
  and, per step, spins a ``SingleThreadedExecutor`` with ``spin_once`` until both answers
  for that step have arrived, then publishes the next step;
- two controller processes each subscribe to the sensors and answer every sample with one
  ``ActuatorCommand`` carrying the same step (a trivial law: a gain on the air gap), each
  spinning its own ``SingleThreadedExecutor`` with ``spin_once``;
- default QoS (reliable, keep last 10), no physics, no recorder, no extra topics.

Usage (each role its own process, same ROS_DOMAIN_ID)::

    python -m maglev_bench.baseline_loop controller --name primary --steps N
    python -m maglev_bench.baseline_loop controller --name secondary --steps N
    python -m maglev_bench.baseline_loop plant --steps N --out result.json

The plant waits until both controllers are connected, runs ``--warmup`` steps, then times
``--steps`` steps and writes ``{"steps": N, "wall_time": s, "steps_per_second": r,
"round_trip_s": {p50, p99, max}}`` to ``--out`` (and stdout).
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor

from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
from maglev_sim.constants import NOMINAL_AIR_GAP

SENSORS = "/baseline/sensors"
COMMAND = {"primary": "/baseline/primary/command", "secondary": "/baseline/secondary/command"}


def run_controller(name: str, last_step: int) -> int:
    node = rclpy.create_node(f"baseline_{name}")
    pub = node.create_publisher(ActuatorCommand, COMMAND[name], 10)
    state = {"done": False}

    def on_sensors(msg: SuspensionSensors) -> None:
        out = ActuatorCommand(step=msg.step, force=[-1.0e5 * (msg.air_gap[0] - NOMINAL_AIR_GAP)])
        out.header.stamp = msg.header.stamp
        pub.publish(out)
        if msg.step >= last_step:
            state["done"] = True

    node.create_subscription(SuspensionSensors, SENSORS, on_sensors, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not state["done"]:
            executor.spin_once(timeout_sec=0.5)
        # let the last answer leave before the process goes
        end = time.monotonic() + 0.5
        while rclpy.ok() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    executor.shutdown()
    node.destroy_node()
    return 0


def run_plant(steps: int, warmup: int, out_path: str | None, connect_timeout: float) -> int:
    node = rclpy.create_node("baseline_plant")
    pub = node.create_publisher(SuspensionSensors, SENSORS, 10)
    got = {"primary": -1, "secondary": -1}
    arrival: dict[str, float] = {}

    def make_cb(name: str):
        def cb(msg: ActuatorCommand) -> None:
            got[name] = int(msg.step)
            arrival[name] = time.perf_counter()
        return cb

    subs = {n: node.create_subscription(ActuatorCommand, COMMAND[n], make_cb(n), 10) for n in COMMAND}
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + connect_timeout
    while pub.get_subscription_count() < 2 or any(s.get_publisher_count() < 1 for s in subs.values()):
        if time.monotonic() > deadline:
            print("baseline plant: controllers did not connect", file=sys.stderr)
            return 3
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)  # discovery settles on both sides

    total = warmup + steps
    trips: list[float] = []
    t_start = 0.0
    for k in range(total):
        if k == warmup:
            t_start = time.perf_counter()
        msg = SuspensionSensors(step=k)
        msg.header.stamp.sec = k // 1000
        msg.header.stamp.nanosec = (k % 1000) * 1_000_000
        msg.air_gap = [NOMINAL_AIR_GAP]
        msg.magnet_acceleration = [0.0]
        msg.body_acceleration = [0.0]
        msg.guideway_deflection = [0.0]
        t_pub = time.perf_counter()
        pub.publish(msg)
        resend = time.monotonic() + 1.0
        while got["primary"] < k or got["secondary"] < k:
            executor.spin_once(timeout_sec=0.1)
            if time.monotonic() > resend:  # a sample lost during start-up: send it again
                pub.publish(msg)
                resend = time.monotonic() + 1.0
        if k >= warmup:
            trips.append(max(arrival["primary"], arrival["secondary"]) - t_pub)
    wall = time.perf_counter() - t_start
    trips.sort()

    def pct(q: float) -> float:
        return trips[min(len(trips) - 1, int(q * len(trips)))]

    result = {"steps": steps, "wall_time": wall, "steps_per_second": steps / wall,
              "round_trip_s": {"p50": pct(0.50), "p99": pct(0.99), "max": trips[-1]},
              "executor": "SingleThreadedExecutor.spin_once", "qos": "reliable, keep last 10",
              "rmw": os.environ.get("RMW_IMPLEMENTATION", "default")}
    text = json.dumps(result)
    print(text, flush=True)
    if out_path:
        with open(out_path, "w", encoding="utf-8") as f:
            f.write(text)
    executor.shutdown()
    node.destroy_node()
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("role", choices=("plant", "controller"))
    ap.add_argument("--name", choices=tuple(COMMAND), default="primary")
    ap.add_argument("--steps", type=int, default=10000)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--out", default=None)
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    args = ap.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    rclpy.init()
    try:
        if args.role == "plant":
            return run_plant(args.steps, args.warmup, args.out, args.connect_timeout)
        return run_controller(args.name, args.warmup + args.steps - 1)
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())

"""Shared helpers of the node-level tests (tests/test_*_node.py).

Real rclpy, real messages, real DDS: nothing here stands in for ROS. Two ways to run a
node under test:

- in-process: ``RosSession(params)`` calls ``rclpy.init`` with ``--ros-args -p`` overrides
  (they reach every node created in the process, the node classes take no arguments),
  spins a SingleThreadedExecutor in bounded slices and shuts everything down at the end;
- as a child process: ``node_command(module, params)`` / ``NodeProcess`` / ``run_all``
  (``python -m <module> --ros-args -p ...``), for exit codes, signals and stderr.

Every test that uses these must request the ``ros_domain`` fixture first (the domain id
is read from the environment at ``rclpy.init`` and inherited by child processes).
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable

import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
from maglev_sim import topics
from maglev_sim.ros_common import qos_for

# ---------------------------------------------------------------------------- parameters


def format_value(value: Any) -> str:
    """A Python value as the YAML text ``-p name:=value`` expects (floats stay floats)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return ".nan"
        if math.isinf(value):
            return ".inf" if value > 0 else "-.inf"
        return f"{value:.17e}"          # always has a '.', never parsed as int or string
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return str(value)


def ros_args(params: dict[str, Any] | None) -> list[str]:
    """``['--ros-args', '-p', 'k:=v', ...]`` (empty list for no parameters)."""
    if not params:
        return []
    out = ["--ros-args"]
    for name, value in params.items():
        out += ["-p", f"{name}:={format_value(value)}"]
    return out


def stamp(t: float) -> Time:
    """builtin_interfaces/Time of t [s] (t >= 0)."""
    sec = math.floor(t)
    return Time(sec=int(sec), nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000)


def stamp_s(msg_stamp: Time) -> float:
    return msg_stamp.sec + msg_stamp.nanosec * 1e-9


def sensors(step: int, t: float, air_gap: Iterable[float], magnet_acceleration: Iterable[float],
            body_acceleration: Iterable[float], guideway_deflection: Iterable[float]) -> SuspensionSensors:
    msg = SuspensionSensors(step=step, air_gap=[float(v) for v in air_gap],
                            magnet_acceleration=[float(v) for v in magnet_acceleration],
                            body_acceleration=[float(v) for v in body_acceleration],
                            guideway_deflection=[float(v) for v in guideway_deflection])
    msg.header.stamp = stamp(t)
    return msg


# ---------------------------------------------------------------------------- in-process


class RosSession:
    """rclpy initialised with parameter overrides, one executor, bounded spinning.

    Use as a context manager; nodes added with :meth:`add` are destroyed at the end.
    """

    def __init__(self, params: dict[str, Any] | None = None) -> None:
        self.params = params or {}
        self.nodes: list[Node] = []
        self.executor: SingleThreadedExecutor | None = None

    def __enter__(self) -> "RosSession":
        assert "ROS_DOMAIN_ID" in os.environ, "request the ros_domain fixture before RosSession"
        rclpy.init(args=["node_test"] + ros_args(self.params))
        self.executor = SingleThreadedExecutor()
        return self

    def __exit__(self, *exc: Any) -> None:
        assert self.executor is not None
        for node in reversed(self.nodes):
            self.executor.remove_node(node)
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown()

    def add(self, node: Node) -> Node:
        assert self.executor is not None
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout: float, slice_s: float = 0.01) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` [s] passed; returns predicate()."""
        assert self.executor is not None
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return predicate()
            self.executor.spin_once(timeout_sec=slice_s)
        return True

    def spin_for(self, seconds: float) -> None:
        assert self.executor is not None
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))


class Probe(Node):
    """The test's own node: publishers and recording subscriptions with the project's QoS."""

    def __init__(self, name: str = "node_test_probe") -> None:
        super().__init__(name)
        self.received: dict[str, list[Any]] = {}
        self.pubs: dict[str, Any] = {}
        self.subs: dict[str, Any] = {}

    def listen(self, topic: str, msg_type: Any, callback: Callable[[Any], None] | None = None) -> list[Any]:
        box = self.received.setdefault(topic, [])

        def on_message(msg: Any) -> None:
            box.append(msg)
            if callback is not None:
                callback(msg)

        self.subs[topic] = self.create_subscription(msg_type, topic, on_message, qos_for(topic))
        return box

    def listen_rows(self, per_step_topic: str) -> list[Any]:
        """Subscribe to the batch topic that carries ``per_step_topic``'s rows (topics.BATCHED)
        and collect each row as an object with that per-step message's attributes
        (``step``, ``header.stamp.sec/nanosec``, the fields), in arrival order."""
        from types import SimpleNamespace

        from maglev_msgs.msg import LoopStatusBatch, PlantStateBatch
        from maglev_sim.step_batch import rows_reader

        batch = next(b for b, p in topics.BATCHED.items() if p == per_step_topic)
        rows_of = rows_reader(batch)
        msg_type = PlantStateBatch if batch == topics.STATE_BATCH else LoopStatusBatch
        box = self.received.setdefault(per_step_topic, [])

        def on_message(msg: Any) -> None:
            cols = rows_of(msg)
            for r in range(len(cols["step"])):
                stamp = SimpleNamespace(sec=int(cols["header.stamp.sec"][r]), nanosec=int(cols["header.stamp.nanosec"][r]))
                fields = {n: (v[r] if isinstance(v, list) else v[r].tolist()) for n, v in cols.items()
                          if not n.startswith("header.")}
                box.append(SimpleNamespace(header=SimpleNamespace(stamp=stamp), **fields))

        self.subs[per_step_topic] = self.create_subscription(msg_type, batch, on_message, qos_for(batch))
        return box

    def publisher(self, topic: str, msg_type: Any, depth: int | None = None):
        pub = self.create_publisher(msg_type, topic, qos_for(topic, depth))
        self.pubs[topic] = pub
        return pub

    def matched(self, pubs: Iterable[str] = (), subs: Iterable[str] = (), n: int = 1) -> bool:
        return all(self.pubs[t].get_subscription_count() >= n for t in pubs) and \
            all(self.subs[t].get_publisher_count() >= n for t in subs)


Answer = Callable[[SuspensionSensors], list[tuple[str, int, list[float]]]]


def zero_answer(msg: SuspensionSensors) -> list[tuple[str, int, list[float]]]:
    """What an ideal passive controller pair sends: zero force on both command topics."""
    k = int(msg.step)
    return [(topics.PRIMARY_COMMAND, k, [0.0]), (topics.SECONDARY_COMMAND, k, [0.0])]


class FakeControllers(Probe):
    """Plays both controllers for a plant under test, with real messages.

    ``answer(sensor_msg)`` returns the commands to send, as (topic, step, forces), in order.
    Answers are held back until this node's command publishers have matched the plant's
    subscriptions (so step 0's answer is not lost to discovery) and then sent in order.
    """

    def __init__(self, answer: Answer = zero_answer, name: str = "node_test_controllers") -> None:
        super().__init__(name)
        self.answer = answer
        self.publisher(topics.PRIMARY_COMMAND, ActuatorCommand)
        self.publisher(topics.SECONDARY_COMMAND, ActuatorCommand)
        self.sensor_log = self.listen(topics.SENSORS, SuspensionSensors, self._on_sensors)
        self._pending: list[tuple[str, ActuatorCommand]] = []
        self._timer = self.create_timer(0.005, self._flush)

    def _on_sensors(self, msg: SuspensionSensors) -> None:
        for topic, step, force in self.answer(msg):
            out = ActuatorCommand(step=int(step), force=[float(f) for f in force])
            out.header.stamp = msg.header.stamp
            self._pending.append((topic, out))
        self._flush()

    def _flush(self) -> None:
        if not self._pending or not self.matched(pubs=list(self.pubs)):
            return
        pending, self._pending = self._pending, []
        for topic, out in pending:
            if topic in self.pubs:
                self.pubs[topic].publish(out)

    def leave(self, topic: str) -> None:
        """Destroy the command publisher of ``topic``: the controller left the graph."""
        self.destroy_publisher(self.pubs.pop(topic))


# ---------------------------------------------------------------------------- processes


def node_command(module: str, params: dict[str, Any] | None = None) -> list[str]:
    """``python -m module --ros-args -p ...`` with this interpreter."""
    return [sys.executable, "-m", module] + ros_args(params)


@dataclass
class Finished:
    returncode: int
    stdout: str
    stderr: str
    wall: float


def run_all(commands: dict[str, list[str]], timeout: float = 60.0) -> dict[str, Finished]:
    """Start every command at once (they are independent), wait for all; kill on timeout."""
    t0 = time.monotonic()
    procs = {key: subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                   start_new_session=True)
             for key, cmd in commands.items()}
    out: dict[str, Finished] = {}
    try:
        for key, proc in procs.items():
            remaining = max(1.0, timeout - (time.monotonic() - t0))
            try:
                so, se = proc.communicate(timeout=remaining)
            except subprocess.TimeoutExpired:
                proc.kill()
                so, se = proc.communicate()
                se += f"\n[node_harness] killed after {timeout} s"
            out[key] = Finished(proc.returncode, so, se, time.monotonic() - t0)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    return out


class NodeProcess:
    """A node in a child process; killed at the end of the ``with`` block if still running.

    Its output goes to files (``log_dir``) so a chatty node never blocks on a full pipe.
    """

    def __init__(self, module: str, params: dict[str, Any], log_dir) -> None:
        self.cmd = node_command(module, params)
        self.log_dir = log_dir
        self.proc: subprocess.Popen | None = None
        name = module.rsplit(".", 1)[-1]
        self._out_path = log_dir / f"{name}.stdout"
        self._err_path = log_dir / f"{name}.stderr"

    def __enter__(self) -> "NodeProcess":
        self._out = open(self._out_path, "w", encoding="utf-8")
        self._err = open(self._err_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen(self.cmd, stdout=self._out, stderr=self._err, start_new_session=True)
        return self

    def __exit__(self, *exc: Any) -> None:
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        self._out.close()
        self._err.close()

    @property
    def pid(self) -> int:
        assert self.proc is not None
        return self.proc.pid

    def poll(self) -> int | None:
        assert self.proc is not None
        return self.proc.poll()

    def send_signal(self, sig: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(sig)

    def wait(self, timeout: float) -> int:
        assert self.proc is not None
        return self.proc.wait(timeout=timeout)

    def stderr(self) -> str:
        self._err.flush()
        return self._err_path.read_text(encoding="utf-8", errors="replace")

    def stdout(self) -> str:
        self._out.flush()
        return self._out_path.read_text(encoding="utf-8", errors="replace")


def check_bad_parameters(module: str, cases: dict[str, tuple[dict[str, Any], Iterable[str]]],
                         timeout: float = 60.0) -> list[str]:
    """Start ``module`` once per case (all at once); each must exit 2 with every expected
    word in its stderr. Returns the list of failures (empty: all good)."""
    results = run_all({key: node_command(module, params) for key, (params, _) in cases.items()}, timeout)
    failures = []
    for key, (params, words) in cases.items():
        r = results[key]
        tail = "\n".join(r.stderr.strip().splitlines()[-6:])
        if r.returncode != 2:
            failures.append(f"{key} {params}: exit code {r.returncode}, expected 2; stderr tail:\n{tail}")
            continue
        missing = [w for w in words if w not in r.stderr]
        if missing:
            failures.append(f"{key} {params}: stderr does not name {missing}; stderr tail:\n{tail}")
    return failures


def parameter_error(factory: Callable[[], Node], params: dict[str, Any]) -> str:
    """In-process twin of :func:`check_bad_parameters` for the cases that need no exit code:
    build the node with ``params`` and return the ParameterError text ('' if none raised)."""
    from maglev_sim.parameters import ParameterError

    with RosSession(params):
        try:
            node = factory()
        except ParameterError as err:
            return str(err)
        node.destroy_node()
    return ""


__all__ = ["FakeControllers", "Finished", "NodeProcess", "Probe", "RosSession", "check_bad_parameters",
           "format_value", "node_command", "parameter_error", "ros_args", "run_all", "sensors", "stamp", "stamp_s",
           "zero_answer"]

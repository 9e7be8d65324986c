"""Plant node: the guideway/vehicle with its sensors and actuator hardware, on DDS.

Wiring only. The loop (read / update / write, command gates, statistics) is
maglev_sim.loop, what happens between steps (lockstep or real time, watchdog, restarts,
the end of the run) maglev_sim.runner, what goes out when maglev_sim.loop_output, the
physics maglev_sim.plant built by maglev_sim.plant_setup. This node is the runner's port
over DDS: it publishes the bytes LoopOutput makes (/maglev/sensors every step, with pitch
/maglev/pitch_sensors and /maglev/pitch_state too, the state
and loop-status batches, /maglev/guideway, /maglev/events, /maglev/run_config, /clock),
hands the commands it reads from /maglev/primary/command and /maglev/secondary/command
(straight from their CDR bytes, maglev_sim.cdr_wire) and the controllers' node_ready /
sensor_sample_rejected events to the runner, and starts the run once the graph is
connected.
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future

from maglev_msgs.msg import ActuatorCommand, RunEvent

from . import topics
from .cdr_wire import WireFormatError, read_command
from .exit_codes import STOP_REQUEST_CODES, STOP_REQUESTED_EVENT, ExitCode
from .graph_readiness import GraphCounts, Requirements, why_not_connected
from .loop import ERROR, WARN, Event, SensorSample, StepRecord, write_summary
from .loop_messages import LoopMessages
from .pacing import Lockstep, make_pacing
from .parameters import ParameterError
from .plant_setup import build_loop, build_output, make_setup
from .plant_setup import parameter_spec as physics_spec
from .diagnostics import LoopHealth
from .ros_common import RECORDER_DEPTH, declare, message_class, qos_for, run_node, start_diagnostics
from .runner import LoopRunner

#: the nodes whose RunEvents the runner acts on, and which of its names each is
NODE_ROLES = {topics.NODE_NAMES[role]: role for role in ("primary", "secondary", "recorder")}
#: a controller's RunEvent codes that say "no command is coming for this step" (the plant need not wait)
NO_ANSWER_CODES = ("sensor_sample_rejected", "law_failed")


def parameter_spec() -> list[tuple[str, Any, str]]:
    """(name, default, description) of every plant parameter; defaults from the study file."""
    return physics_spec() + [
        ("startup_timeout", 30.0, "wait this long for the graph to connect before step 0 [s]"),
        ("settle_time", 0.3, "wait this long after the graph is connected before step 0 [s]"),
        ("required_sensor_subscribers", 2, "sensor subscribers (controllers) needed before step 0"),
        ("required_ready_nodes", [""], "nodes whose RunEvent 'node_ready' must arrive before step 0"),
        ("external_controllers", [""], "channels (primary, secondary) whose controller the project does not start: "
                                       "waited for by matched endpoints, not node_ready (docs/controller-protocol.md)"),
        ("required_subscribers_all_topics", 0, "subscribers needed on every published topic (recorder: 1)"),
        ("required_pitch_subscribers", 0, "with pitch: readers of /maglev/pitch_sensors needed before step 0 "
                                          "(the secondary controller, the recorder)"),
        ("publish_state", True, "publish the ground truth (/maglev/state_batch)"),
        ("summary_path", "", "write the run summary JSON here at the end ('' = don't)"),
        ("requests_path", "", "append the process restarts a restart fault needs here, one JSON line each "
                              "({step, action: kill | start, node}); the orchestrator acts on them ('' = none)"),
    ]


class PlantNode(Node):
    """The runner's LoopPort over DDS (see the module docstring)."""

    synchronous = False

    def __init__(self) -> None:
        super().__init__(topics.NODE_NAMES["plant"])
        p = declare(self, parameter_spec())
        if not (math.isfinite(p["startup_timeout"]) and p["startup_timeout"] > 0):
            raise ParameterError(f"parameter 'startup_timeout' = {p['startup_timeout']!r}: expected a finite value > 0")
        self.p = p
        self.executor_kind = p["executor"]
        self.setup = make_setup(p)
        self.loop = build_loop(self.setup)
        self.plant = self.loop.plant
        self.n_steps = self.setup.n_steps
        self.output = build_output(self.setup, self._send, LoopMessages(), self.get_name(),
                                   publish_state=p["publish_state"])
        self.loop.published = self.output.published
        self.pacing = make_pacing(p["mode"], p["control_period"], p["command_timeout"])
        n = self.setup.n_steps
        self.runner = LoopRunner(self.loop, self, self.pacing, restart_timeout=p["startup_timeout"],
                                 progress=self._progress, progress_every=max(1, n // 10))
        # every run has every publisher (the recorder waits for one on every topic); the
        # guideway's publishes only with a flexible guideway
        # (with pitch the pitch topics too: maglev_sim.topics.run_topic_types)
        self._pubs = {t: self.create_publisher(message_class(typename), t, qos_for(t, RECORDER_DEPTH))
                      for t, typename in topics.run_topic_types(self.setup.consist.pitch).items()
                      if t not in topics.COMMAND_TOPICS.values()}
        self._command_subs = {
            name: self.create_subscription(ActuatorCommand, topic, self._command_callback(name), qos_for(topic),
                                           raw=True)
            for name, topic in topics.COMMAND_TOPICS.items()}
        self._ready: set[str] = set()
        self._external = [name for name in p["external_controllers"] if name]
        self._requirements = Requirements(p["required_sensor_subscribers"], p["required_subscribers_all_topics"],
                                          frozenset(name for name in p["required_ready_nodes"] if name),
                                          tuple(self._external), p["required_pitch_subscribers"])
        unknown = [name for name in self._external if name not in topics.COMMAND_TOPICS]
        if unknown:
            raise ParameterError(f"parameter 'external_controllers' = {p['external_controllers']!r}: expected some of "
                                 f"{list(topics.COMMAND_TOPICS)}")
        self.sub_events = self.create_subscription(RunEvent, topics.EVENTS, self._on_event, qos_for(topics.EVENTS))
        self._health = LoopHealth(self.loop, self.pacing, external=self._external)
        self._diagnostics = start_diagnostics(self, lambda: self._health.status(self.runner.started),
                                              publisher=self._pubs[topics.DIAGNOSTICS])
        self.done = Future()
        self.output.run_config(self.setup.run_config_document())
        self._startup_deadline = time.monotonic() + p["startup_timeout"]
        self._connected_at: float | None = None
        self._connect_timer = self.create_timer(0.02, self._wait_for_graph)
        self._watchdog = None
        c = self.setup.consist
        self.get_logger().info(
            f"plant ready: design={self.setup.design or '-'} mode={p['mode']} scenario={self.setup.scenario.kind} "
            f"consist={c.n_cars}x{c.magnets_per_car} T={p['control_period']} s x {n} steps, "
            f"substeps={p['substeps']}")
        for name in self._external:
            self.get_logger().info(
                f"waiting up to {p['startup_timeout']:g} s for an external {name} controller: a node that subscribes "
                f"{topics.SENSORS} and answers each sample on {topics.COMMAND_TOPICS[name]} "
                f"({topics.CONTROLLER_PROTOCOL}, docs/controller-protocol.md)")

    # ------------------------------------------------------------------ the port
    def _send(self, topic: str, _t_ns: int, data: bytes) -> None:
        self._pubs[topic].publish(data)

    def send_sample(self, sample: SensorSample) -> None:
        self.output.sample(sample)

    def send_record(self, record: StepRecord) -> None:
        self.output.record(record)

    def flush_records(self) -> None:
        self.output.flush()

    def send_event(self, ev: Event) -> None:
        self.output.event(ev)
        # rclpy refuses one call site logging at several severities: one call per level
        text = f"[{ev.code}] {ev.detail}"
        if ev.level == ERROR:
            self.get_logger().error(text)
        elif ev.level == WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def restart(self, action: str, name: str) -> bool:
        """Ask the orchestrator to kill or start ``name``'s process; the runner then waits for its node_ready."""
        if self.p["requests_path"]:
            line = json.dumps({"step": self.loop.step, "action": action, "node": name})
            with open(self.p["requests_path"], "a", encoding="utf-8") as out:
                out.write(line + "\n")
        return False

    def restart_matched(self) -> bool:
        """Our side of the restarted node's endpoints is matched too: the sensor writer sees
        every reader it needs, and each command reader a writer. A restarted node announces
        node_ready when *it* sees our endpoints; discovery is not symmetric, and a reliable
        sample written before our writer matched its reader never reaches it (measured: a
        CI run under load lost samples 320-322 that way and the controller rejoined at 1059)."""
        return (self._pubs[topics.SENSORS].get_subscription_count() >= self.p["required_sensor_subscribers"]
                and all(sub.get_publisher_count() >= 1 for sub in self._command_subs.values()))

    def command_publishers(self) -> dict[str, int]:
        return {name: sub.get_publisher_count() for name, sub in self._command_subs.items()}

    def finished(self, exit_code: int, summary: dict[str, Any]) -> None:
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self.p["summary_path"]:
            write_summary(Path(self.p["summary_path"]), summary)
        fallbacks = {n: c for n, c in summary["fallback_steps"].items() if c}
        self.get_logger().info(
            f"run finished: {summary['steps']} steps in {summary['wall_time']:.2f} s wall "
            f"({summary['steps_per_second'] or 0:.0f} steps/s); fallbacks {fallbacks or 'none'}")
        if not self.done.done():
            self.done.set_result(exit_code)

    def _progress(self, k: int, n: int) -> None:
        self.get_logger().info(f"progress {100 * k // n:3d} % (t = {k * self.loop.plant.period:.3f} s of "
                               f"{self.p['duration']} s)")

    # ------------------------------------------------------------------ what comes in
    def _command_callback(self, channel: str):
        runner = self.runner

        def on_command(data: bytes) -> None:
            arrival = time.monotonic()
            try:
                cmd = read_command(data)
            except WireFormatError as err:
                runner.on_unreadable_command(channel, str(err))
                return
            runner.on_command(channel, cmd.step, cmd.force, arrival)
        return on_command

    def _on_event(self, msg: RunEvent) -> None:
        role = NODE_ROLES.get(msg.source)
        if msg.code == "node_ready":
            self._ready.add(msg.source)
            if role is not None:
                self.runner.on_node_ready(role)
        elif msg.code in NO_ANSWER_CODES and role in topics.COMMAND_TOPICS:
            self.runner.on_sample_rejected(role, int(msg.step), msg.code)
        elif msg.code in STOP_REQUEST_CODES and role == "recorder":
            if self.runner.request_stop(STOP_REQUEST_CODES[msg.code], STOP_REQUESTED_EVENT,
                                        f"{msg.source} asked to stop the run ({msg.code}: {msg.detail})"):
                self.get_logger().error(f"stopping the run: {msg.source} reported {msg.code}: {msg.detail}")

    # ------------------------------------------------------------------ start-up
    def _graph_counts(self) -> GraphCounts:
        subs = self._command_subs
        return GraphCounts(
            sensor_readers=self._pubs[topics.SENSORS].get_subscription_count(),
            command_writers={n: sub.get_publisher_count() for n, sub in subs.items()},
            command_writers_any={n: self.count_publishers(topics.COMMAND_TOPICS[n]) for n in subs},
            topic_readers={t: pub.get_subscription_count() for t, pub in self._pubs.items()},
            command_topic_readers={t: self.count_subscribers(t) for t in topics.COMMAND_TOPICS.values()},
            ready=frozenset(self._ready))

    def _wait_for_graph(self) -> None:
        why = why_not_connected(self._graph_counts(), self._requirements)
        if why:
            if time.monotonic() > self._startup_deadline:
                self._connect_timer.cancel()
                self.get_logger().error(f"graph not connected after {self.p['startup_timeout']} s: {why}")
                self.runner.startup_failed(why)
            return
        # discovery is done; give the endpoints that discovered each other a moment to match
        if self._connected_at is None:
            self._connected_at = time.monotonic()
        if time.monotonic() - self._connected_at < self.p["settle_time"]:
            return
        self._connect_timer.cancel()
        if isinstance(self.pacing, Lockstep):
            self._watchdog = self.create_timer(self.pacing.watchdog_period, self.runner.tick)
        else:
            sys.setswitchinterval(2e-4)  # let the executor thread take the GIL within 0.2 ms
        self.runner.begin()

    # ------------------------------------------------------------------ end of run
    def summary(self) -> dict[str, Any]:
        return self.loop.summary()

    def exit_code_pending(self) -> bool:
        """The run started and has not finished (the process is being stopped mid-run)."""
        return self.runner.exit_code is None

    def close(self) -> None:
        """Before the process leaves: wait until every subscriber (the recorder) acknowledged
        what we published, or a reliable message still in flight is lost with the process
        (seen: the last state, loop status and run_finished of a run)."""
        if self.runner.started and self.exit_code_pending():   # stopped from outside (Ctrl-C, SIGTERM)
            self.runner.finish(ExitCode.INTERRUPTED)
        self.pacing.stop()
        for pub in self._pubs.values():
            if pub.get_subscription_count() and pub.qos_profile.reliability.name == "RELIABLE" \
                    and not pub.wait_for_all_acked(Duration(seconds=10.0)):
                self.get_logger().error(f"{pub.topic_name}: not all messages acknowledged within 10 s")


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

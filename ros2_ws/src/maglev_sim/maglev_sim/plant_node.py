"""Plant node: the guideway/vehicle with its sensors and actuator hardware, on DDS.

Publishes /maglev/sensors every control step, the ground truth and the loop status in
batches of ``batch_steps`` steps (/maglev/state_batch, /maglev/loop_status_batch:
maglev_sim.step_batch), /maglev/events, /maglev/run_config and /clock (every
``clock_every`` steps); subscribes to
/maglev/primary/command and /maglev/secondary/command. The loop (read / update / write,
command gates, statistics, summary) is maglev_sim.loop; its pacing maglev_sim.pacing;
the physics maglev_sim.plant, built by maglev_sim.plant_setup. This file wires them to
topics: parameters in, messages out, commands in, and the start-up handshake.

Modes:
  lockstep  publish step k, advance only when both commands for step k are there (or a
            controller timed out / is dead: passive fallback), then publish k+1.
  realtime  a loop thread paced by absolute deadlines on the monotonic clock; at each
            deadline it applies the commands answering the previous sample (zero-order
            hold of the last valid one when late), advances one period, publishes the next
            sample: the controllers get one period for the round trip.
"""
from __future__ import annotations

import json
import math
import sys
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.task import Future
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from maglev_msgs.msg import (ActuatorCommand, GuidewayState, LoopStatusBatch, PlantStateBatch, RunEvent,
                             SuspensionSensors)

from . import topics
from .loop import ERROR, EXIT_STARTUP_TIMEOUT, INFO, WARN, Event, SensorSample, StepRecord, write_summary
from .pacing import DeadlinePacer, LockstepPolicy
from .parameters import ParameterError
from .plant_setup import build_loop, make_setup
from .plant_setup import parameter_spec as physics_spec
from .ros_common import declare, qos_for, run_node
from .cdr_wire import WireFormatError, read_command
from .step_batch import StepBatcher, as_arrays, stamp_parts


CONTROLLER_NODES = {"maglev_primary_controller": "primary", "maglev_secondary_controller": "secondary"}


def parameter_spec() -> list[tuple[str, Any, str]]:
    """(name, default, description) of every plant parameter; defaults from the study file."""
    return physics_spec() + [
        ("startup_timeout", 30.0, "wait this long for the graph to connect before step 0 [s]"),
        ("settle_time", 0.3, "wait this long after the graph is connected before step 0 [s]"),
        ("required_sensor_subscribers", 2, "sensor subscribers (controllers) needed before step 0"),
        ("required_ready_nodes", [""], "nodes whose RunEvent 'node_ready' must arrive before step 0"),
        ("required_subscribers_all_topics", 0, "subscribers needed on every published topic (recorder: 1)"),
        ("publish_state", True, "publish the ground truth (/maglev/state_batch)"),
        ("summary_path", "", "write the run summary JSON here at the end ('' = don't)"),
        ("run_config", "", "JSON of the orchestrator's run configuration, published on /maglev/run_config"),
        ("executor", "events", "events | single"),
    ]


def stamp_of(t: float) -> Time:
    """builtin_interfaces/Time of t [s]."""
    sec, nanosec = stamp_parts(t)
    return Time(sec=sec, nanosec=nanosec)


def set_stamp(stamp: Time, t: float) -> None:
    """Set a Time in place to t [s] (the same value as ``stamp_of``; no new message object)."""
    stamp.sec, stamp.nanosec = stamp_parts(t)


def fill_batch(msg: Any, fields: dict[str, list]) -> None:
    """Set a batch message's sequence fields from StepBatcher lists."""
    for name, values in as_arrays(fields).items():
        setattr(msg, name, values)


class PlantNode(Node):
    """Wires maglev_sim.loop.ControlLoop to the sensor/command topics."""

    def __init__(self) -> None:
        super().__init__("maglev_plant")
        p = declare(self, parameter_spec())
        if not (math.isfinite(p["startup_timeout"]) and p["startup_timeout"] > 0):
            raise ParameterError(f"parameter 'startup_timeout' = {p['startup_timeout']!r}: expected a finite value > 0")
        self.p = p
        self.executor_kind = p["executor"]
        self.setup = make_setup(p)
        self.loop = build_loop(self.setup, on_event=self._publish_event)
        self.plant = self.loop.plant
        self.n_steps = self.setup.n_steps
        self.lockstep = LockstepPolicy(p["command_timeout"])
        self._progress_every = max(1, self.n_steps // 10)
        self._clock_every = int(p["clock_every"])
        # the per-step messages are built once and refilled each step (publish serialises at
        # once): constructing a message with its Header and Time costs more than filling it
        self._m_sensors, self._m_clock = SuspensionSensors(), Clock()
        self._m_status, self._m_state = LoopStatusBatch(), PlantStateBatch()
        c = self.setup.consist
        self.batcher = StepBatcher(p["batch_steps"], self.plant.period, c.n_magnets, c.n_cars,
                                   self.setup.guideway.flexible)
        for name, value in self.batcher.widths.items():
            setattr(self._m_state, name, value)
        self.loop.before_finish = self._send_batches   # the last, partial batch before run_finished

        self.pub_sensors = self.create_publisher(SuspensionSensors, topics.SENSORS, qos_for(topics.SENSORS))
        self.pub_state = self.create_publisher(PlantStateBatch, topics.STATE_BATCH, qos_for(topics.STATE_BATCH))
        self.pub_status = self.create_publisher(LoopStatusBatch, topics.LOOP_STATUS_BATCH,
                                                qos_for(topics.LOOP_STATUS_BATCH))
        self.pub_events = self.create_publisher(RunEvent, topics.EVENTS, qos_for(topics.EVENTS))
        self.pub_config = self.create_publisher(String, topics.RUN_CONFIG, qos_for(topics.RUN_CONFIG))
        self.pub_clock = self.create_publisher(Clock, topics.CLOCK, qos_for(topics.CLOCK))
        # every run has the publisher (the recorder waits for a publisher on every topic);
        # it publishes only with a flexible guideway
        self.pub_guideway = self.create_publisher(GuidewayState, topics.GUIDEWAY, qos_for(topics.GUIDEWAY))
        # raw: the commands are read from their CDR bytes (maglev_sim.cdr_wire), no message objects
        self.sub_primary = self.create_subscription(
            ActuatorCommand, topics.PRIMARY_COMMAND, lambda data: self._on_command("primary", data),
            qos_for(topics.PRIMARY_COMMAND), raw=True)
        self.sub_secondary = self.create_subscription(
            ActuatorCommand, topics.SECONDARY_COMMAND, lambda data: self._on_command("secondary", data),
            qos_for(topics.SECONDARY_COMMAND), raw=True)
        self._command_subs = {"primary": self.sub_primary, "secondary": self.sub_secondary}
        self._required_ready = {n for n in p["required_ready_nodes"] if n}
        self._ready: set[str] = set()
        self.sub_events = self.create_subscription(RunEvent, topics.EVENTS, self._on_event, qos_for(topics.EVENTS))

        self.done = Future()
        self._lock = threading.RLock()
        self._started = False
        self._published = self.loop.published
        self._published.update({t: 0 for t in (topics.SENSORS, topics.STATE_BATCH, topics.LOOP_STATUS_BATCH)})
        if self.setup.guideway.flexible:
            self._published[topics.GUIDEWAY] = 0
        self._publish_config()
        self._startup_deadline = time.monotonic() + p["startup_timeout"]
        self._connected_at: float | None = None
        self._connect_timer = self.create_timer(0.02, self._wait_for_graph)
        self._watchdog = None
        self._pacer: DeadlinePacer | None = None
        self._unsent = False
        self._restarting: set[str] = set()   # controllers killed by a controller_restart fault
        self._held = False                    # the current step's sample waits for one of them
        self._held_since = 0.0
        self._held_sample: SensorSample | None = None
        c = self.setup.consist
        self.get_logger().info(
            f"plant ready: design={p['design']} mode={p['mode']} scenario={self.setup.scenario.kind} "
            f"consist={c.n_cars}x{c.magnets_per_car} T={p['control_period']} s x {self.n_steps} steps, "
            f"substeps={p['substeps']}")

    # ------------------------------------------------------------------ start-up
    def _publish_config(self) -> None:
        cfg = json.loads(self.p["run_config"]) if self.p["run_config"] else {}
        if not isinstance(cfg, dict):
            raise ParameterError("parameter 'run_config': expected a JSON object")
        cfg.setdefault("format", topics.RUN_CONFIG_FORMAT)
        cfg.update(self.setup.run_config_fields())
        cfg.setdefault("primary_control", None)
        cfg.setdefault("secondary_control", None)
        self.run_config = cfg
        self.pub_config.publish(String(data=json.dumps(cfg)))

    def _on_event(self, msg: RunEvent) -> None:
        if msg.code == "node_ready":
            self._ready.add(msg.source)
            name = CONTROLLER_NODES.get(msg.source, "recorder" if msg.source == "maglev_recorder" else None)
            with self._lock:
                if name is not None and name in self._restarting:   # a restarted node is back
                    self._restarting.discard(name)
                    if name in self.loop.channels:   # wait for its answers again (its old timeouts do not count)
                        self.loop.channels[name].rejoin()
                    if self._held and not self._restarting and self._restart_matched():
                        self._release_held()   # else the watchdog releases it once matched
        elif msg.code == "sensor_sample_rejected" and msg.source in CONTROLLER_NODES:
            with self._lock:   # it will not answer this step: no need to wait for it
                if self._started and not self.loop.finished:
                    self.loop.hear(CONTROLLER_NODES[msg.source], int(msg.step))
                    if self.p["mode"] == "lockstep":
                        self._pump()

    def _graph_connected(self) -> tuple[bool, str]:
        missing = self._required_ready - self._ready
        if missing:
            return False, f"waiting for 'node_ready' of {sorted(missing)}"
        need = self.p["required_sensor_subscribers"]
        have = self.pub_sensors.get_subscription_count()
        if have < need:
            return False, f"{have}/{need} sensor subscribers"
        for name, sub in self._command_subs.items():
            if need > 0 and sub.get_publisher_count() < 1:
                return False, f"no {name} command publisher"
        all_need = self.p["required_subscribers_all_topics"]
        for pub in (self.pub_sensors, self.pub_state, self.pub_status, self.pub_events, self.pub_config,
                    self.pub_guideway):
            if pub.get_subscription_count() < all_need:
                return False, f"{pub.topic_name}: {pub.get_subscription_count()}/{all_need} subscribers"
        # the recorder must also see the controllers' commands: plant + recorder subscribe there
        for topic in (topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND):
            if all_need and self.count_subscribers(topic) < 1 + all_need:
                return False, f"{topic}: {self.count_subscribers(topic)}/{1 + all_need} subscribers"
        return True, "connected"

    def _wait_for_graph(self) -> None:
        ok, why = self._graph_connected()
        if not ok:
            if time.monotonic() > self._startup_deadline:
                self._connect_timer.cancel()
                self.get_logger().error(f"graph not connected after {self.p['startup_timeout']} s: {why}")
                self.loop.event(ERROR, "startup_timeout", f"graph not connected: {why}")
                self._finish(exit_code=EXIT_STARTUP_TIMEOUT)
            return
        # discovery is done; give the endpoints that discovered each other a moment to match
        if self._connected_at is None:
            self._connected_at = time.monotonic()
        if time.monotonic() - self._connected_at < self.p["settle_time"]:
            return
        self._connect_timer.cancel()
        self._started = True
        self.loop.start()
        if self.p["mode"] == "lockstep":
            self._watchdog = self.create_timer(min(0.05, self.p["command_timeout"] / 4), self._on_watchdog)
            with self._lock:
                self._publish_sample()
                self._pump()
        else:
            sys.setswitchinterval(2e-4)  # let the executor thread take the GIL within 0.2 ms
            threading.Thread(target=self._realtime_loop, name="plant_rt", daemon=True).start()

    # ------------------------------------------------------------------ messages
    def _publish_event(self, ev: Event) -> None:
        msg = RunEvent(step=ev.step, level=ev.level, source=self.get_name(), code=ev.code, detail=ev.detail)
        msg.header.stamp = stamp_of(ev.time)
        self.pub_events.publish(msg)
        # rclpy refuses one call site logging at several severities: one call per level
        text = f"[{ev.code}] {ev.detail}"
        if ev.level == ERROR:
            self.get_logger().error(text)
        elif ev.level == WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish_sample(self) -> None:
        """read: sense and publish the sensor sample of the current step (lock held).

        Lockstep, at the end of a controller_restart or recorder_restart fault: the sample
        waits until the new process announces node_ready (or startup_timeout), so that a
        controller rejoins on that step, as the numeric path's fresh controller does, and a
        recorder records from that step on.

        When no sample goes out (a no-sample sensor dropout, or the run stopped at a
        touchdown) the step is marked unsent: lockstep then completes it in fallback at
        once instead of waiting for the command timeout."""
        restart_due = False
        if self.p["mode"] == "lockstep" and self.loop.faults:
            for action, name in self.loop.faults.restarts(self.plant.step_index):
                if action == "kill":
                    self._restarting.add(name)
                elif name in self._restarting:
                    restart_due = True
        s: SensorSample | None = self.loop.read()   # (emits fault_end: the runner restarts the process)
        if s is None:
            self._unsent = True
            if self.loop.finished:
                self._finish(self.loop.exit_code or 0)
            return
        if restart_due and self._restarting:
            self._held, self._held_sample, self._held_since = True, s, time.monotonic()
            return
        self._send(s)

    def _send(self, s: SensorSample) -> None:
        msg = self._m_sensors
        msg.step = s.step
        set_stamp(msg.header.stamp, s.time)
        msg.air_gap = s.air_gap.tolist()
        msg.magnet_acceleration = s.magnet_acceleration.tolist()
        msg.body_acceleration = s.body_acceleration.tolist()
        msg.guideway_deflection = s.guideway_deflection.tolist()
        self.lockstep.sample_sent()
        self.pub_sensors.publish(msg)
        self._published[topics.SENSORS] += 1
        if s.step % self._clock_every == 0:
            clock = self._m_clock
            clock.clock.sec, clock.clock.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
            self.pub_clock.publish(clock)

    def _restart_matched(self) -> bool:
        """Our side of the restarted node's endpoints is matched too: the sensor writer sees
        every reader it needs, and each command reader a writer. A restarted node announces
        node_ready when *it* sees our endpoints; discovery is not symmetric, and a reliable
        sample written before our writer matched its reader never reaches it (measured: a
        CI run under load lost samples 320-322 that way and the controller rejoined at 1059)."""
        return (self.pub_sensors.get_subscription_count() >= self.p["required_sensor_subscribers"]
                and all(sub.get_publisher_count() >= 1 for sub in self._command_subs.values()))

    def _release_held(self) -> None:
        """Send the sample held for a restarted controller, and go on (lock held)."""
        self._held = False
        s, self._held_sample = self._held_sample, None
        if s is not None and not self.loop.finished:
            self._send(s)
            self._pump()

    def _publish_record(self, rec: StepRecord) -> None:
        """Loop status of step k and the state after step k's forces were applied: a row of
        the current batch (sent when full); a flexible guideway's state every step."""
        if self.batcher.add(rec):
            self._send_batches()
        g = rec.guideway
        if g is not None:
            gm = GuidewayState(step=rec.step + 1, n_spans=g.midspan.size, n_modes=self.plant.beam.n_modes,
                               span_length=self.setup.guideway.beam.span_length, front_position=g.front_position)
            set_stamp(gm.header.stamp, (rec.step + 1) * self.plant.period)
            gm.loaded_spans = g.spans.tolist()
            gm.midspan_deflection = g.midspan.tolist()
            gm.modal_beams = g.beams.tolist()
            gm.modal_amplitude = g.modal.ravel().tolist()
            self.pub_guideway.publish(gm)
            self._published[topics.GUIDEWAY] += 1

    def _send_batches(self) -> None:
        """Publish the rows waiting in the batcher (loop status; state unless publish_state
        is false) and start a new batch. Nothing to send: nothing published."""
        if not len(self.batcher):
            return
        state, status = self.batcher.take()
        st = self._m_status
        fill_batch(st, status)
        st.header.stamp.sec, st.header.stamp.nanosec = status["stamp_sec"][-1], status["stamp_nanosec"][-1]
        self.pub_status.publish(st)
        self._published[topics.LOOP_STATUS_BATCH] += 1
        if self.p["publish_state"]:
            msg = self._m_state
            fill_batch(msg, state)
            msg.header.stamp.sec, msg.header.stamp.nanosec = state["stamp_sec"][-1], state["stamp_nanosec"][-1]
            self.pub_state.publish(msg)
            self._published[topics.STATE_BATCH] += 1

    def _on_command(self, channel: str, data: bytes) -> None:
        arrival = time.monotonic()
        try:
            cmd = read_command(data)
        except WireFormatError as err:
            with self._lock:
                if self._started and not self.loop.finished:
                    self.loop.reject_unreadable(channel, str(err))
            return
        with self._lock:
            if not self._started or self.loop.finished:
                return
            self.loop.offer(channel, cmd.step, cmd.force, arrival)
            if self.p["mode"] == "lockstep":
                self._pump()

    def _check_publishers(self) -> None:
        for name, sub in self._command_subs.items():
            channel = self.loop.channels[name]
            count = sub.get_publisher_count()
            if not channel.gone and count == 0:
                self.loop.declare_dead(name, "its command publisher left the graph")
            elif channel.gone and count > 0 and channel.present():
                self.loop.event(INFO, "controller_present", f"a {name} command publisher is back: waiting for "
                                                            "its commands again")

    # ------------------------------------------------------------------ lockstep
    def _on_watchdog(self) -> None:
        """Lockstep: a controller that does not answer in time gets its step in fallback."""
        with self._lock:
            if self.loop.finished or not self._started:
                return
            self._check_publishers()
            if self._held:
                if not self._restarting and self._restart_matched():
                    self._release_held()
                    return
                if time.monotonic() - self._held_since < self.p["startup_timeout"]:
                    return
                self.loop.event(WARN, "controller_restart_timeout",
                                f"{sorted(self._restarting)} not ready {self.p['startup_timeout']} s after the "
                                "restart: going on without them")
                self._restarting.clear()
                self._release_held()
                return
            if self.lockstep.timed_out():
                self._advance(timed_out=True)
                self._pump()
            elif self.loop.ready():
                self._pump()

    def _pump(self) -> None:
        """Lockstep: advance as long as both commands for the current step are there (or
        the step's sample was never sent: then nothing can answer it)."""
        while not self.loop.finished and not self._held:
            if self._unsent:
                self._unsent = False
                self._advance(timed_out=True, why="its step (no sensor sample was sent)")
            elif self.loop.ready():
                self._advance()
            else:
                break

    def _advance(self, timed_out: bool = False, hold_last: bool = False, missed: bool = False,
                 why: str = "") -> None:
        """write: apply the commands of the current step, integrate one period, publish."""
        rec = self.loop.write(hold_last=hold_last, timed_out=timed_out, missed=missed,
                              timeout_text=why or self.lockstep.timeout_text)
        if rec is None:  # the plant diverged: the loop finished with its exit code
            self._finish(self.loop.exit_code or 0)
            return
        last = self.loop.done
        if self.p["mode"] == "lockstep" and not last:
            self._publish_sample()  # the critical path first: the controllers work on k+1 ...
        self._publish_record(rec)  # ... while the plant records step k
        k = self.plant.step_index
        if k % self._progress_every == 0:
            self.get_logger().info(f"progress {100 * k // self.n_steps:3d} % "
                                   f"(t = {self.plant.time:.3f} s of {self.p['duration']} s)")
        if last:
            self._finish()

    # ------------------------------------------------------------------ real time
    def _realtime_loop(self) -> None:
        """Cycles on absolute deadlines (maglev_sim.pacing.DeadlinePacer): read, update, write."""
        pacer = self._pacer = DeadlinePacer(self.p["control_period"])
        pacer.start()
        with self._lock:
            self._publish_sample()
        while True:
            pacer.wait_next()
            with self._lock:
                if self.loop.finished:
                    break
                if self.plant.step_index % 100 == 0:
                    self._check_publishers()
                self._unsent = False
                self._advance(hold_last=True, missed=pacer.behind())
                if self.loop.finished:
                    break
                self._publish_sample()
            pacer.overran()

    # ------------------------------------------------------------------ end of run
    def summary(self) -> dict[str, Any]:
        return self.loop.summary()

    def close(self) -> None:
        """Before the process leaves: wait until every subscriber (the recorder) acknowledged
        what we published, or a reliable message still in flight is lost with the process
        (seen: the last state, loop status and run_finished of a run)."""
        for pub in (self.pub_sensors, self.pub_state, self.pub_status, self.pub_events, self.pub_config,
                    self.pub_guideway):
            if pub.get_subscription_count() and not pub.wait_for_all_acked(Duration(seconds=10.0)):
                self.get_logger().error(f"{pub.topic_name}: not all messages acknowledged within 10 s")

    def _finish(self, exit_code: int = 0) -> None:
        if self.done.done():
            return
        if self._watchdog is not None:
            self._watchdog.cancel()
        if self._pacer is not None:
            self.loop.deadline_misses, self.loop.late_starts = self._pacer.misses, self._pacer.late_starts
        self.loop.finish(exit_code)
        summary = self.loop.summary()
        if self.p["summary_path"]:
            write_summary(Path(self.p["summary_path"]), summary)
        fallbacks = {n: c for n, c in summary["fallback_steps"].items() if c}
        self.get_logger().info(
            f"run finished: {summary['steps']} steps in {summary['wall_time']:.2f} s wall "
            f"({summary['steps_per_second'] or 0:.0f} steps/s); fallbacks {fallbacks or 'none'}")
        self.done.set_result(self.loop.exit_code)


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

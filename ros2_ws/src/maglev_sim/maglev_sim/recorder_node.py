"""Recorder node: every topic of a run, raw (no deserialisation), into a rosbag2/MCAP bag.

Messages are stamped with their simulated time (the header stamp inside the CDR bytes),
so the bag's time axis is the simulation's; messages without a stamp (run config) get the
latest seen. With ``bag_layout`` "per_step" (the default run's) each state / loop-status
batch is written as the per-step PlantState / LoopStatus messages of its rows, each at its
own stamp (maglev_sim.loop_messages.batch_rows, encoded in bulk): the file holds
/maglev/state and /maglev/loop_status instead of the batches; "batched" writes the batches
as they arrive. SIGINT/SIGTERM close the bag cleanly, after taking what the subscriptions
still hold (samples DDS has acknowledged but the executor had not yet taken: each taken
until none is left, for at most ``STOP_DRAIN_MAX``); SIGKILL loses at most the last
``flush_period`` seconds (maglev_sim.recording).

The data topics are reliable, keep last 1000 (maglev_sim.ros_common.qos_for); the
recorder's subscriptions keep ``history_depth`` (default ros_common.RECORDER_DEPTH, 20,000:
20 s of a 1 kHz topic), so a recorder below a real-time loop that runs flat out to catch up
after an overrun takes the backlog afterwards. One that lags more than that behind on a topic
loses the oldest (DDS memory stays bounded); the drain after ``run_finished`` counts them against the plant's publish counts,
names them in the log and exits 5 (RECORDING_INCOMPLETE).

When the plant announces ``run_finished`` with its publish counts, the recorder waits
until it has that many messages of each data topic (or ``drain_timeout``), and for the
commands answering the last step (they come from the controllers, which the plant does not
count: at most ``LAST_COMMAND_WAIT``; a controller in fallback at the end sends none), closes
the bag and exits: the orchestrator knows the bag is complete when this process has ended.

The disk guard: from run_started on, every ``disk_check_period`` the free space where the
bag is written (``shutil.disk_usage``) is held against ``min_free_disk_mb``; below it the
recorder publishes an ERROR event ``disk_low`` naming both, and the plant stops the run
(exit 7, maglev_sim.exit_codes.REQUESTED_STOPS); the bag is then closed as after any run.
"""
from __future__ import annotations

import json
import math
import struct
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.task import Future

from maglev_msgs.msg import RunEvent

from . import topics
from .cdr_wire import WireFormatError, read_command
from .loop_messages import LoopMessages
from .msg_types import maglev_typestore
from .diagnostics import ERROR, OK, Status, text
from .recording import DISK_CHECK_PERIOD, SafeBagWriter, free_disk_mb
from .ros_common import RECORDER_DEPTH, declare, message_class, qos_for, run_node, start_diagnostics
from .exit_codes import ExitCode

STAMPED_TYPES = {t for t in topics.run_topic_types(pitch=True).values() if t.startswith(("maglev_msgs/", "rosgraph_msgs/"))}
LAST_COMMAND_WAIT = 1.0   # [s] after run_finished, for the commands of the last step (another writer than the plant's)
#: [s] on SIGINT / SIGTERM, the longest the recorder takes the messages its subscriptions hold
#: before it closes the bag (run_graph's stop allows a node 5 s after SIGINT)
STOP_DRAIN_MAX = 2.0


def stamp_ns(data: bytes) -> int:
    """Stamp [ns] of a CDR message whose first field is a Header or a builtin Time."""
    sec, nsec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nsec


class RecorderNode(Node):
    def __init__(self) -> None:
        super().__init__(topics.NODE_NAMES["recorder"])
        p = declare(self, [
            ("bag_path", "", "bag directory to create (required; must not exist)"),
            ("flush_period", 1.0, "close the MCAP chunk and flush at least this often [s]"),
            ("drain_timeout", 20.0, "after run_finished, wait this long for missing messages [s]"),
            ("exit_on_run_finished", True, "close the bag and exit when the plant finishes"),
            ("joins_late", False, "started mid-run (a recorder_restart fault): it cannot have every message "
                                  "the plant published; close 1 s after run_finished"),
            ("executor", "events", "events | single"),
            ("pitch", False, "the run's car bodies pitch: record the pitch topics too (maglev_sim.topics."
                             "PITCH_TOPIC_TYPES)"),
            ("bag_layout", topics.DEFAULT_BAG_LAYOUT, "per_step: the state / loop-status batches written as one "
                                                      "message per step; batched: as they arrive"),
            ("max_bag_size", 0, "split: a file ends once it holds this many bytes [B] (0: one file; run parameter "
                                "max_bag_size)"),
            ("max_bag_duration", 0.0, "split: a message this long after its file's first starts the next file [s] "
                                      "(0: one file; run parameter max_bag_duration)"),
            ("min_free_disk_mb", 200.0, "disk guard: below this much free space [MB] ask the plant to stop the run "
                                        "(event disk_low; 0: no guard; run parameter min_free_disk_mb)"),
            ("history_depth", RECORDER_DEPTH, "messages each data topic's subscription holds before the oldest "
                                              "is lost: how far the recorder may lag behind [messages]"),
            ("disk_check_period", DISK_CHECK_PERIOD, "how often the disk guard checks the free space during a run [s]"),
        ])
        from .parameters import ParameterError
        if not p["bag_path"]:
            raise ParameterError("parameter 'bag_path' is required: the bag directory to create")
        if Path(p["bag_path"]).exists():
            raise ParameterError(f"parameter 'bag_path' = {p['bag_path']!r} exists already: not overwriting")
        for name in ("flush_period", "drain_timeout", "disk_check_period"):
            if not (math.isfinite(p[name]) and p[name] > 0):
                raise ParameterError(f"parameter '{name}' = {p[name]!r}: expected a finite value > 0 s")
        if not (math.isfinite(p["min_free_disk_mb"]) and p["min_free_disk_mb"] >= 0):
            raise ParameterError(f"parameter 'min_free_disk_mb' = {p['min_free_disk_mb']!r}: expected a finite value "
                                 ">= 0 MB (0: no disk guard)")
        if p["max_bag_size"] < 0:
            raise ParameterError(f"parameter 'max_bag_size' = {p['max_bag_size']!r}: expected an integer >= 0 bytes "
                                 "(0: one file)")
        if not (math.isfinite(p["max_bag_duration"]) and p["max_bag_duration"] >= 0):
            raise ParameterError(f"parameter 'max_bag_duration' = {p['max_bag_duration']!r}: expected a finite value "
                                 ">= 0 s (0: one file)")
        if p["history_depth"] < 1:
            raise ParameterError(f"parameter 'history_depth' = {p['history_depth']!r}: expected an integer >= 1 "
                                 "(messages)")
        if p["bag_layout"] not in topics.BAG_LAYOUTS:
            raise ParameterError(f"parameter 'bag_layout' = {p['bag_layout']!r}: expected one of "
                                 f"{list(topics.BAG_LAYOUTS)}")
        self.executor_kind = p["executor"]
        self.p = p
        store = maglev_typestore()
        self.writer = SafeBagWriter(p["bag_path"], topics.recorded_topic_types(p["bag_layout"], p["pitch"]), store,
                                    p["flush_period"], max_bytes=p["max_bag_size"],
                                    max_duration=p["max_bag_duration"])
        self._messages = LoopMessages(store) if p["bag_layout"] == "per_step" else None
        #: messages received per topic (what the drain after run_finished counts)
        run_topics = topics.run_topic_types(p["pitch"])
        self.received = {topic: 0 for topic in run_topics}
        self._last_stamp = 0
        self._expected: dict[str, int] | None = None
        self._drain_deadline = 0.0
        self._last_step = -1                      # the run's last step (run_finished), -1 before
        self._command_step = {t: -1 for t in topics.COMMAND_TOPICS.values()}   # the last step answered, per topic
        self._command_deadline = 0.0
        self.done = Future()
        self._subs = []
        for topic, typename in run_topics.items():
            stamped = typename in STAMPED_TYPES
            self._subs.append(self.create_subscription(
                message_class(typename), topic, self._make_callback(topic, stamped), qos_for(topic, p["history_depth"]),
                raw=True))
        self._timer = self.create_timer(0.1, self._check_drained)
        self.pub_events = self.create_publisher(RunEvent, topics.EVENTS, qos_for(topics.EVENTS))
        self._ready_timer = self.create_timer(0.05, self._announce_ready)
        # bound what a SIGKILL loses even when messages stop coming (write() flushes only on a message)
        self._flush_timer = self.create_timer(min(0.1, p["flush_period"] / 2), self.writer.flush_if_due)
        #: the disk guard: checked from run_started on, every disk_check_period (None: not yet / no guard)
        self._disk_timer = None
        self.disk_low = False
        self.free_disk_mb = float("nan")
        self._diagnostics = start_diagnostics(self, self._diagnostic_status)
        self.get_logger().info(f"recording {len(self._subs)} topics to {p['bag_path']}")

    def _announce_ready(self) -> None:
        """RunEvent 'node_ready' once every topic's subscription has a matched publisher."""
        if any(sub.get_publisher_count() < 1 for sub in self._subs):
            return
        self._ready_timer.cancel()
        self.pub_events.publish(RunEvent(step=0, level=RunEvent.INFO, source=self.get_name(), code="node_ready",
                                         detail=f"all {len(self._subs)} topics matched"))

    def _make_callback(self, topic: str, stamped: bool):
        write, received = self.writer.write, self.received
        if self._messages is not None and topic in topics.BATCHED:
            return self._make_expanding_callback(topic)

        commands = self._command_step

        def on_message(data: bytes) -> None:
            if stamped:
                self._last_stamp = stamp_ns(data)
            write(topic, self._last_stamp, data)
            received[topic] += 1
            if topic == topics.EVENTS:
                self._on_event(data)
            elif topic in commands:
                try:
                    commands[topic] = max(commands[topic], read_command(data).step)
                except WireFormatError:   # recorded as it came; the plant rejects it
                    pass
        return on_message

    def _make_expanding_callback(self, topic: str):
        """A batch topic of the per-step layout: the batch's rows as per-step messages."""
        rows, write_many, received = self._messages.batch_rows, self.writer.write_many, self.received

        def on_batch(data: bytes) -> None:
            self._last_stamp = stamp_ns(data)
            received[topic] += 1
            try:
                per_step, times, messages = rows(topic, data)
            except ValueError as err:   # not the plant's batch: say so, keep recording
                self.get_logger().error(f"{topic}: a batch whose rows cannot be written ({err}); its steps are "
                                        "missing from the bag")
                return
            write_many(per_step, times, messages)
        return on_batch

    def _on_event(self, data: bytes) -> None:
        event = deserialize_message(data, RunEvent)
        if event.code == "run_started" and self.p["min_free_disk_mb"] > 0 and self._disk_timer is None:
            self._disk_timer = self.create_timer(self.p["disk_check_period"], self._check_disk)
        if event.code == "run_finished" and self.p["exit_on_run_finished"]:
            if self.p["joins_late"]:   # the counts include what was published before it started
                self._expected = {}
                self._drain_deadline = time.monotonic() + min(1.0, self.p["drain_timeout"])
                return
            try:
                detail = json.loads(event.detail)
                self._expected = detail.get("published", {})
                self._last_step = int(detail.get("steps", 0)) - 1
            except (json.JSONDecodeError, TypeError, ValueError, AttributeError):
                self._expected = {}
            self._drain_deadline = time.monotonic() + self.p["drain_timeout"]
            self._command_deadline = time.monotonic() + min(LAST_COMMAND_WAIT, self.p["drain_timeout"])

    def _diagnostic_status(self) -> Status:
        """/diagnostics: the bag's size and files, the messages recorded, the free disk (ERROR below
        min_free_disk_mb)."""
        free, threshold = free_disk_mb(self.writer.path), self.p["min_free_disk_mb"]
        if self.writer.closed:
            return Status("recorder", OK, "bag closed", {"bag_files": str(len(self.writer.files)),
                                                         "free_disk_mb": text(free)})
        values = {"bag_mb": text(self.writer.size() / 1e6), "bag_files": str(len(self.writer.files)),
                  "messages": str(sum(self.writer.counts.values())), "free_disk_mb": text(free),
                  "min_free_disk_mb": text(threshold), "bag_path": str(self.writer.path)}
        if threshold > 0 and free < threshold:
            return Status("recorder", ERROR, f"free disk {free:.0f} MB below min_free_disk_mb {threshold:g} MB", values)
        return Status("recorder", OK, f"recording, {self.writer.size() / 1e6:.1f} MB in "
                                      f"{len(self.writer.files)} file(s)", values)

    def _check_disk(self) -> None:
        """The disk guard: below min_free_disk_mb free, an ERROR event disk_low (once) naming the
        free space and the threshold; the plant stops the run on it (exit 7) and the recorder
        closes the bag as after any run_finished."""
        self.free_disk_mb = free_disk_mb(self.writer.path)
        threshold = self.p["min_free_disk_mb"]
        if self.disk_low or self.free_disk_mb >= threshold:
            return
        self.disk_low = True
        detail = (f"free disk space {self.free_disk_mb:.1f} MB at {self.writer.path} is below min_free_disk_mb = "
                  f"{threshold:g} MB (the bag holds {self.writer.size() / 1e6:.1f} MB): the run is stopped before "
                  f"the disk fills (exit {int(ExitCode.DISK_LOW)})")
        self.get_logger().error(detail)
        msg = RunEvent(step=max(0, max(self._command_step.values())), level=RunEvent.ERROR, source=self.get_name(),
                       code="disk_low", detail=detail)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(self._last_stamp, 1_000_000_000)
        self.pub_events.publish(msg)

    def _check_drained(self) -> None:
        if self._expected is None or self.done.done():
            return
        missing = {t: n - self.received.get(t, 0) for t, n in self._expected.items()
                   if self.received.get(t, 0) < n}
        if (missing or self.p["joins_late"]) and time.monotonic() < self._drain_deadline:
            return
        if any(step < self._last_step for step in self._command_step.values()) \
                and time.monotonic() < self._command_deadline:
            return   # a controller's answer to the last step may still be on its way
        if missing:
            self.get_logger().error(f"closing the bag with messages missing after the drain timeout: {missing}")
        self._close_bag()
        self.done.set_result(ExitCode.OK if not missing else ExitCode.RECORDING_INCOMPLETE)

    def take_pending(self, budget: float = STOP_DRAIN_MAX) -> int:
        """Take and record every message the subscriptions hold (DDS acknowledged it, the
        executor has not taken it: a stop by a signal ends the spinning between two callbacks),
        subscription by subscription until a pass over all takes none, for at most ``budget``
        [s]. Returns how many were taken."""
        deadline = time.monotonic() + budget
        taken = 0
        while time.monotonic() < deadline:
            before = taken
            for sub in self._subs:
                with sub.handle:
                    while time.monotonic() < deadline:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                        if got is None:
                            break
                        sub.callback(got[0])
                        taken += 1
            if taken == before:
                break
        return taken

    def close(self) -> None:
        """The way out of a stop (SIGINT, SIGTERM, an error): what the subscriptions hold taken
        (:meth:`take_pending`), then the bag closed. After run_finished the bag is closed already."""
        writer = getattr(self, "writer", None)
        if writer is None or writer.closed:
            return
        try:
            n = self.take_pending()
        except Exception as err:  # noqa: BLE001 - a stop must still close the bag
            self.get_logger().error(f"could not take the messages still held before closing the bag: {err}")
        else:
            if n:
                self.get_logger().info(f"stopped: took the {n} message(s) the subscriptions still held")
        self._close_bag()

    def _close_bag(self) -> None:
        writer = getattr(self, "writer", None)
        if writer is not None and not writer.closed:
            writer.close()
            self.get_logger().info(f"bag closed: {sum(self.writer.counts.values())} messages "
                                   f"({self.writer.counts})")


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

"""Foxglove bridge node: every topic of a run, raw (no deserialisation), to a Foxglove
WebSocket server (``maglev_analysis.foxglove_bridge``) on 127.0.0.1:8765 by default.

Started by ``run_graph.py --foxglove [--foxglove-port N] [--foxglove-host ADDR]`` (its own
process, or beside the other nodes with ``--single-process``); alone:
``ros2 run maglev_analysis foxglove_bridge_node --ros-args -p port:=8765``.

It never holds the loop back: the data topics are subscribed best effort (the plant's
reliable writers never wait for this reader's acknowledgements, and the plant's start-up
does not wait for it), each callback only hands the CDR bytes to the SDK (non-blocking;
the SDK drops the oldest queued message of a client that reads too slowly). What it
could not forward is counted: gaps in the step index of the stepped topics while the run
goes, and at the end the plant's own publish counts (its ``run_finished`` event) against
what arrived; the slow-client drops the SDK reports. The batch topics (ground truth and
loop status, K steps per message) are forwarded as they are and, while a client
subscribes to them, also as their rows: per-step ``/maglev/state`` and
``/maglev/loop_status`` messages, so the layout's plots work live. The counts go to the log, to the
connected clients as a status message, and to ``stats_path`` (JSON) when the node stops.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from maglev_msgs.msg import RunEvent
from maglev_sim import topics
from maglev_sim.parameters import ParameterError
from maglev_sim.recorder_node import STAMPED_TYPES, stamp_ns
from maglev_sim.diagnostics import OK, WARN, Status, text
from maglev_sim.ros_common import declare, message_class, qos_for, run_node, start_diagnostics

from .foxglove_bridge import (DEFAULT_BACKLOG, DEFAULT_HOST, DEFAULT_PORT, STEPPED_TOPICS, BridgeError,
                              FoxgloveServer, StepRows, message_step, project_schemas)

NODE_NAME = topics.NODE_NAMES["foxglove"]
READER_DEPTH = 1000


def bridge_qos(topic: str) -> QoSProfile:
    """Latched topics (run config, events) as the recorder takes them, so a late bridge still
    gets them; every other topic best effort: the writer never waits for the bridge."""
    if topic in topics.LATCHED_TOPICS or topic in topics.BEST_EFFORT_TOPICS:
        return qos_for(topic)
    return QoSProfile(depth=READER_DEPTH, reliability=ReliabilityPolicy.BEST_EFFORT,
                      history=HistoryPolicy.KEEP_LAST)


class FoxgloveBridgeNode(Node):
    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        p = declare(self, [
            ("host", DEFAULT_HOST, "address to listen on (127.0.0.1: this machine only; 0.0.0.0: every interface)"),
            ("port", DEFAULT_PORT, "TCP port of the Foxglove WebSocket server (0: any free port)"),
            ("backlog", DEFAULT_BACKLOG, "messages queued per client before the oldest is dropped"),
            ("stats_path", "", "write the forwarding counts (JSON) here when the node stops ('' = none)"),
            ("executor", "events", "events | single"),
        ])
        if p["backlog"] < 1:
            raise ParameterError(f"parameter 'backlog' = {p['backlog']!r}: expected an integer >= 1")
        self.executor_kind = p["executor"]
        self.p = p
        try:
            self.server = FoxgloveServer(project_schemas(), p["host"], p["port"], backlog=p["backlog"])
        except BridgeError as err:
            raise ParameterError(str(err)) from None
        self._last_stamp = 0
        self._rows: StepRows | None = None   # made when a client first plots a batch's rows
        self._last_step: dict[str, int] = {}
        self.gaps = {t: 0 for t in STEPPED_TOPICS}
        self.published: dict[str, int] | None = None
        self._reported_lost = 0
        self._t0 = time.monotonic()
        self._subs = [self.create_subscription(message_class(typename), topic,
                                               self._make_callback(topic, typename in STAMPED_TYPES),
                                               bridge_qos(topic), raw=True)
                      for topic, typename in topics.run_topic_types(pitch=True).items()]   # (no pitch: silent)
        self._timer = self.create_timer(1.0, self._report)
        self._lost_diagnosed = self._slow_diagnosed = 0
        self._diagnostics = start_diagnostics(self, self._diagnostic_status)
        self.get_logger().info(f"foxglove bridge listening on {self.server.url} ({len(self._subs)} topics); "
                               f"in Foxglove: Open connection -> Foxglove WebSocket -> {self.server.url}")

    def _make_callback(self, topic: str, stamped: bool):
        log = self.server.log
        stepped = topic in STEPPED_TOPICS
        last = self._last_step
        gaps = self.gaps
        per_step = topics.BATCHED.get(topic)
        rows_channel = self.server.channels.get(per_step) if per_step else None

        def on_message(data: bytes) -> None:
            if stamped:
                self._last_stamp = stamp_ns(data)
            log(topic, data, self._last_stamp)
            if rows_channel is not None and rows_channel.has_sinks():   # only for a client that plots them
                self._log_rows(topic, per_step, data)
            if stepped:
                k = message_step(data)
                prev = last.get(topic)
                if prev is None or k > prev:
                    if prev is not None and k > prev + 1:
                        gaps[topic] += k - prev - 1
                    last[topic] = k
            elif topic == topics.EVENTS:
                self._on_event(data)
        return on_message

    def _log_rows(self, topic: str, per_step: str, data: bytes) -> None:
        """The rows of a batch as per-step messages on their own channel."""
        if self._rows is None:
            self._rows = StepRows()
        try:
            for t, row in self._rows.rows(topic, data):
                self.server.log(per_step, row, t)
        except ValueError as err:
            self.get_logger().warning(f"{err}: its rows are not shown")

    def _on_event(self, data: bytes) -> None:
        event = deserialize_message(data, RunEvent)   # a few per run: the only message decoded here
        if event.code == "run_finished":
            try:
                self.published = {t: int(n) for t, n in json.loads(event.detail).get("published", {}).items()}
            except (json.JSONDecodeError, AttributeError, TypeError, ValueError):
                self.published = None

    def lost(self) -> dict[str, int]:
        """Per topic: messages the plant published that did not reach the bridge (its counts
        after run_finished; before that the step gaps seen so far)."""
        received = self.server.received
        out = {t: n for t, n in self.gaps.items() if n}
        for t, n in (self.published or {}).items():   # the plant's own topics: its exact counts
            if t in received:
                out.pop(t, None)
                if n > received[t]:
                    out[t] = n - received[t]
        return out

    def _report(self) -> None:
        lost = sum(self.lost().values())
        st = self.server.stats()
        if lost > self._reported_lost or st.slow_client_reports:
            text = (f"maglev bridge: {lost} message(s) did not reach the bridge (DDS, best effort)"
                    + (f"; the server dropped messages for a slow client {st.slow_client_reports} time(s)"
                       if st.slow_client_reports else ""))
            self.server.status(text, "warning", "maglev_bridge_losses")
            if lost > self._reported_lost:
                self.get_logger().warning(text)
            self._reported_lost = lost

    def _diagnostic_status(self) -> Status:
        """/diagnostics: clients, messages received and forwarded, what did not reach the
        bridge (WARN for an interval with losses or a slow client's drops)."""
        st = self.server.stats()
        lost = sum(self.lost().values())
        new, self._lost_diagnosed = lost - self._lost_diagnosed, lost
        slow, self._slow_diagnosed = st.slow_client_reports - self._slow_diagnosed, st.slow_client_reports
        values = {"clients_seen": text(st.clients_seen), "subscriptions": text(st.subscriptions),
                  "received_total": text(sum(st.received.values())), "forwarded_total": text(sum(st.forwarded.values())),
                  "lost_total": text(lost), "lost_last_interval": text(new),
                  "slow_client_dropped": text(st.slow_client_dropped), "url": self.server.url}
        if new > 0 or slow > 0:
            return Status("bridge", WARN, f"{new} message(s) did not reach the bridge and {slow} slow-client drop "
                                          "report(s) in the last interval", values)
        return Status("bridge", OK, f"{st.clients_seen} client(s) seen, {sum(st.forwarded.values())} message(s) "
                                    "forwarded", values)

    def summary(self) -> dict:
        st = self.server.stats()
        received = {t: n for t, n in st.received.items()}
        lost = self.lost()
        return {"url": self.server.url, "host": st.host, "port": st.port,
                "wall_time_s": time.monotonic() - self._t0,
                "received": received, "forwarded_to_clients": st.forwarded,
                "received_total": sum(received.values()),
                "forwarded_total": sum(st.forwarded.values()),
                "published_by_plant": self.published, "lost": lost, "lost_total": sum(lost.values()),
                "step_gaps": {t: n for t, n in self.gaps.items() if n},
                "clients_seen": st.clients_seen, "subscriptions": st.subscriptions,
                "slow_client_reports": st.slow_client_reports, "slow_client_dropped": st.slow_client_dropped}

    def close(self) -> None:
        server = getattr(self, "server", None)
        if server is None or getattr(self, "_closed", False):
            return
        self._closed = True
        s = self.summary()
        server.stop()
        self.get_logger().info(
            f"foxglove bridge closed: {s['received_total']} message(s) received, {s['forwarded_total']} forwarded "
            f"to clients, {s['lost_total']} lost before the bridge, {s['clients_seen']} client(s), "
            f"{s['slow_client_reports']} slow-client drop report(s)")
        if self.p["stats_path"]:
            Path(self.p["stats_path"]).write_text(json.dumps(s, indent=2), encoding="utf-8")


def main(args: list[str] | None = None) -> int:
    return run_node(FoxgloveBridgeNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

"""Foxglove WebSocket server for the project's topics (foxglove-sdk; no rclpy).

One server (:class:`FoxgloveServer`) for both uses: the live bridge node
(``maglev_analysis.foxglove_bridge_node``, started by ``run_graph.py --foxglove``) hands it
each message's CDR bytes as DDS delivered them, and :func:`play_bag` (``scripts/view_bag.py``)
hands it a recorded bag's messages at their recorded rate. Every topic is a channel with
message encoding ``cdr`` and a ``ros2msg`` schema: for the live graph the text the bag
embeds (``maglev_sim.recording.ros2msg_schema``), for a bag the schema stored in it. Each
message carries its own time (the header stamp, i.e. simulated time, as the recorder
stamps the bag), so a live view and a replay of the same run share one time axis.

The server speaks the Foxglove WebSocket protocol (subprotocol ``foxglove.sdk.v1`` in
foxglove-sdk 0.30, message for message the former ``foxglove.websocket.v1``). It listens on
127.0.0.1 unless another address is named. ``Channel.log`` never blocks: the SDK (Rust)
queues at most ``message_backlog_size`` data messages per client and drops the oldest for a
client that reads too slowly; those drops are counted here from the SDK's own reports.
"""
from __future__ import annotations

import ipaddress
import json
import logging
import re
import socket
import struct
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from maglev_sim import topics

from .step_rows import StepRows

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
DEFAULT_BACKLOG = 1024
SERVER_NAME = "maglev-sim"
#: topics whose messages carry a step index that goes up by one per message (gaps = lost)
STEPPED_TOPICS = (topics.SENSORS, topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND, topics.GUIDEWAY)
#: the channels a client sees: every topic of a run (the pitch topics too: a run without pitch
#: sends nothing on them), and the rows of the batch topics as the per-step /maglev/state and
#: /maglev/loop_status (one message per step: what a plot needs)
VIEW_TOPIC_TYPES = {**topics.run_topic_types(pitch=True), **topics.PER_STEP_TOPIC_TYPES}


class BridgeError(RuntimeError):
    """The server cannot start (bad address, port in use): the message says what was expected."""


def check_address(host: str, port: int) -> None:
    """BridgeError for a port outside 0..65535 or an empty host (0: any free port)."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise BridgeError(f"foxglove_port = {port!r}: expected a TCP port 0..65535 (0: any free port)")
    if not isinstance(host, str) or not host.strip():
        raise BridgeError(f"foxglove_host = {host!r}: expected an address to listen on, e.g. 127.0.0.1")


def probe_address(host: str, port: int) -> None:
    """Refuse an address the server could not listen on, before anything starts: BridgeError
    naming it (in use, not an address of this machine, not resolvable)."""
    check_address(host, port)
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as err:
        raise BridgeError(f"foxglove_host = {host!r}: cannot be resolved ({err.strerror}): expected an "
                          "address of this machine, e.g. 127.0.0.1 (the default) or 0.0.0.0 for every "
                          "interface") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)   # as the server does (TIME_WAIT is free)
        try:
            s.bind(addr)
        except OSError as err:
            raise BridgeError(_bind_error(host, port, err.strerror or str(err))) from None


def _bind_error(host: str, port: int, why: str) -> str:
    if "in use" in why.lower():
        return (f"foxglove: {host}:{port} is in use (another bridge, a second graph or another program "
                f"listens there): expected a free port; choose one with --foxglove-port N "
                f"(foxglove_port: N), or 0 for any free port")
    return (f"foxglove: cannot listen on {host}:{port} ({why}): expected an address of this machine "
            f"(default 127.0.0.1) and a free port")


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def message_step(data: bytes | memoryview) -> int:
    """The ``step`` of a maglev_msgs message (CDR: Header{stamp, frame_id}, then uint64 step)."""
    (n,) = struct.unpack_from("<I", data, 12)          # 4 encapsulation + 8 stamp
    pos = 16 + n - 4                                    # body offset after frame_id
    pos = (pos + 7) & ~7                                # uint64 aligned to 8 within the body
    return struct.unpack_from("<Q", data, 4 + pos)[0]


class _DropCounter(logging.Handler):
    """Counts the SDK's reports of a full per-client outbox (a slow client lost messages)."""

    _N = re.compile(r"(\d+) dropped")

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.reports = 0
        self.dropped_reported = 0

    def emit(self, record: logging.LogRecord) -> None:
        text = record.getMessage()
        if "full" in text or "dropp" in text.lower():
            self.reports += 1
            m = self._N.search(text)
            if m:
                self.dropped_reported += int(m.group(1))


_drop_counter: _DropCounter | None = None
_drop_lock = threading.Lock()


def _sdk_drop_counter() -> _DropCounter:
    """One handler on the SDK's per-client send logger (the SDK logs into Python logging)."""
    global _drop_counter
    import foxglove

    with _drop_lock:
        if _drop_counter is None:
            _drop_counter = _DropCounter()
            log = logging.getLogger("foxglove.websocket.connected_client")
            log.addHandler(_drop_counter)
            log.setLevel(logging.INFO)
            log.propagate = False         # counted here, not printed for every client
            try:
                foxglove.set_log_level("INFO")   # forward the SDK's logs (INFO: "outbox ... full") to Python logging
                logging.getLogger("foxglove.websocket.connected_client").setLevel(logging.INFO)
            except Exception:  # noqa: BLE001 - counting is an aid, never the reason a bridge fails
                pass
        return _drop_counter


class _Listener:
    """ServerListener: counts clients and subscriptions per topic (called from the SDK's thread)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subscriptions: dict[str, int] = {}
        self.clients: set[int] = set()
        self.subscribed_total = 0

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.subscriptions[channel.topic] = self.subscriptions.get(channel.topic, 0) + 1
            self.clients.add(client.id)
            self.subscribed_total += 1

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.subscriptions[channel.topic] = max(0, self.subscriptions.get(channel.topic, 0) - 1)


@dataclass
class Schema:
    name: str          # e.g. maglev_msgs/msg/SuspensionSensors
    encoding: str      # ros2msg
    data: bytes        # the .msg text with its dependencies


def project_schemas(topic_types: dict[str, str] | None = None) -> dict[str, Schema]:
    """topic -> the ros2msg schema the recorder's bag embeds for it."""
    from maglev_sim.msg_types import maglev_typestore
    from maglev_sim.recording import ros2msg_schema

    store = maglev_typestore()
    return {topic: Schema(msgtype, "ros2msg", ros2msg_schema(msgtype, store).encode())
            for topic, msgtype in (topic_types or VIEW_TOPIC_TYPES).items()}


@dataclass
class ServerStats:
    host: str
    port: int
    received: dict[str, int] = field(default_factory=dict)     # handed to the server per topic
    forwarded: dict[str, int] = field(default_factory=dict)    # ... while a client was subscribed
    clients_seen: int = 0
    subscriptions: int = 0
    slow_client_reports: int = 0                               # SDK: a client's outbox was full
    slow_client_dropped: int = 0                               # ... messages it said it dropped


class FoxgloveServer:
    """A Foxglove WebSocket server with one ``cdr`` channel per topic.

    Args:
        schemas: topic -> Schema (``project_schemas()`` for the live graph, a bag's own for replay).
        host, port: where to listen (default 127.0.0.1:8765; port 0 = any free port).
        backlog: data messages queued per client before the SDK drops the oldest.
        playback_time_range: (start, end) [ns] for a replay (clients show a time bar).

    Raises:
        BridgeError: bad address or port in use (the message names it and what was expected).
    """

    def __init__(self, schemas: dict[str, Schema], host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 backlog: int = DEFAULT_BACKLOG, name: str = SERVER_NAME) -> None:
        import foxglove

        check_address(host, port)
        self._drops = _sdk_drop_counter()
        self._drops_at_start = (self._drops.reports, self._drops.dropped_reported)
        self.context = foxglove.Context()       # its own: two servers in one process never mix
        self.listener = _Listener()
        try:
            self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context,
                                                server_listener=self.listener, message_backlog_size=backlog)
        except (RuntimeError, OverflowError, ValueError) as err:
            text = str(err)
            raise BridgeError(_bind_error(host, port, text.split(":", 2)[-1].strip() or text)) from None
        self.host = host
        self.port = int(self.server.port)
        self.channels = {}
        for topic, s in schemas.items():
            self.channels[topic] = foxglove.Channel(
                topic, schema=foxglove.Schema(name=s.name, encoding=s.encoding, data=s.data),
                message_encoding="cdr", context=self.context)
        self.received = {t: 0 for t in schemas}
        self.forwarded = {t: 0 for t in schemas}
        self._stopped = False

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Hand one message to the server (never blocks; no client: ~0.4 us)."""
        ch = self.channels[topic]
        if ch.has_sinks():
            self.forwarded[topic] += 1
        ch.log(data, log_time=log_time_ns)
        self.received[topic] += 1

    def status(self, message: str, level: str = "warning", status_id: str = "maglev") -> None:
        """A status message every client shows (Foxglove: the problems list)."""
        import foxglove

        lvl = {"info": foxglove.StatusLevel.Info, "warning": foxglove.StatusLevel.Warning,
               "error": foxglove.StatusLevel.Error}[level]
        if not self._stopped:
            self.server.publish_status(message, lvl, status_id)

    def clear_session(self) -> None:
        """Tell the clients to drop what they have (a replay starting over)."""
        if not self._stopped:
            self.server.clear_session()

    def active_subscriptions(self) -> int:
        """Subscriptions held now (a client that disconnects drops its own)."""
        with self.listener.lock:
            return sum(self.listener.subscriptions.values())

    def stats(self) -> ServerStats:
        with self.listener.lock:
            clients, subs = len(self.listener.clients), self.listener.subscribed_total
        return ServerStats(self.host, self.port, dict(self.received), dict(self.forwarded), clients, subs,
                           self._drops.reports - self._drops_at_start[0],
                           self._drops.dropped_reported - self._drops_at_start[1])

    def stop(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        for ch in self.channels.values():
            ch.close()
        self.server.stop()


# ---------------------------------------------------------------- replay of a recorded bag
#: [s] after a replay's last message, how long the server stays up for a subscribed client
LINGER = 5.0

@dataclass
class PlayResult:
    messages: int
    loops: int
    wall_time: float
    stats: ServerStats


def bag_messages(path: str | Path) -> tuple[dict[str, Schema], list[tuple[int, str, bytes]], list[str]]:
    """(topic -> schema stored in the bag, [(log_time, topic, CDR bytes)] in time order, warnings).
    Truncated bags (a killed recorder) give every complete message. Raises BagError."""
    from .bag_reader import _bag_files
    from .errors import BagError
    from .mcap_scan import scan_mcap

    path = Path(path)
    files, _, warnings = _bag_files(path)
    schemas: dict[str, Schema] = {}
    out: list[tuple[int, str, bytes]] = []
    unbatch = None
    for f in files:
        scan = scan_mcap(f)
        warnings.extend(scan.warnings)
        for cid, ch in scan.channels.items():
            s = scan.schemas.get(ch.schema_id)
            if ch.message_encoding != "cdr" or s is None:
                warnings.append(f"{f}: topic {ch.topic} is not CDR with a schema ({ch.message_encoding}); skipped")
                continue
            schemas.setdefault(ch.topic, Schema(s.name, s.encoding, bytes(s.data)))
            times = scan.log_times.get(cid)
            batched = topics.BATCHED.get(ch.topic) if s.name == topics.TOPIC_TYPES.get(ch.topic) else None
            if batched is not None and unbatch is None:
                unbatch = StepRows()
                schemas.update(project_schemas(topics.PER_STEP_TOPIC_TYPES))
            for i in range(len(scan.positions.get(cid, []))):
                data = bytes(scan.payload(cid, i))
                out.append((int(times[i]), ch.topic, data))
                if batched is not None:   # its rows, one message per step, for the plots
                    try:
                        out.extend((t, batched, row) for t, row in unbatch.rows(ch.topic, data))
                    except ValueError as err:
                        warnings.append(f"{f}: message {i}: {err}; its rows are not shown")
    if not out:
        raise BagError(f"{path}: no CDR messages in this bag")
    out.sort(key=lambda m: m[0])
    return schemas, out, warnings


def play_bag(path: str | Path, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, rate: float = 1.0,
             loop: bool = False, wait_for_client: float = 0.0, stop: threading.Event | None = None,
             on_start: Callable[[FoxgloveServer], None] | None = None,
             backlog: int = DEFAULT_BACKLOG, wait_subscriptions: int = 1, loaded: tuple[dict[str, Schema], list] | None = None,
             linger: float = LINGER) -> PlayResult:
    """Serve a bag's messages at ``rate`` x their recorded rate (``loop``: again and again,
    each pass a new session so clients start over). ``wait_for_client``: hold the first
    message up to that many seconds until clients made ``wait_subscriptions`` subscriptions.
    ``linger``: after the last message, keep serving up to that many seconds while a client
    is still subscribed (the SDK sends from its own queue: stopping at once cut a client off
    before it had the last messages). Returns when done or ``stop``."""
    if not (rate > 0 and rate < float("inf")):
        raise BridgeError(f"--rate {rate!r}: expected a finite number > 0 (1 = the recorded rate)")
    if not (linger >= 0 and linger < float("inf")):
        raise BridgeError(f"--linger {linger!r}: expected a finite number of seconds >= 0")
    schemas, msgs = loaded if loaded is not None else bag_messages(path)[:2]
    server = FoxgloveServer(schemas, host, port, backlog=backlog)
    stop = stop or threading.Event()
    if on_start is not None:
        on_start(server)
    t_start = time.monotonic()
    sent = loops = 0
    try:
        deadline = time.monotonic() + wait_for_client
        while wait_for_client > 0 and server.stats().subscriptions < wait_subscriptions and time.monotonic() < deadline \
                and not stop.is_set():
            stop.wait(0.05)
        while not stop.is_set():
            loops += 1
            if loops > 1:
                server.clear_session()
            t0_log, t0_wall = msgs[0][0], time.monotonic()
            for log_time, topic, data in msgs:
                due = t0_wall + (log_time - t0_log) * 1e-9 / rate
                delay = due - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    break
                server.log(topic, data, log_time)
                sent += 1
            if not loop:
                break
        end = time.monotonic() + linger
        while server.active_subscriptions() and time.monotonic() < end and not stop.is_set():
            stop.wait(0.02)
    finally:
        result = PlayResult(sent, loops, time.monotonic() - t_start, server.stats())
        server.stop()
    return result


def stats_json(stats: ServerStats, **extra: Any) -> str:
    from dataclasses import asdict

    return json.dumps({**asdict(stats), **extra}, indent=2)

"""The Foxglove WebSocket bridge (issue 13): a graph run with ``--foxglove`` watched by a
WebSocket client written here (the ``websockets`` package, the protocol's documented
messages: serverInfo, advertise, subscribe {id, channelId}, binary MessageData frames
opcode 0x01 | subscription id u32 LE | log time u64 LE | payload), decoded with rosbags'
CDR deserializer from the schema the server advertised, and compared with the run's bag.

No fixed sleeps and no timing assertions: every wait is on a condition with a deadline.
"""
from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

from maglev_analysis.bag_reader import raw_messages  # noqa: E402
from maglev_analysis.foxglove_bridge import (BridgeError, FoxgloveServer, bag_messages, message_step,  # noqa: E402
                                             StepRows, VIEW_TOPIC_TYPES, play_bag, probe_address,
                                             project_schemas)
from maglev_analysis.viewer_layouts import foxglove_layout, foxglove_paths, foxglove_x_paths  # noqa: E402
from maglev_bringup.graph_config import RunConfig  # noqa: E402
from maglev_sim import topics  # noqa: E402
from maglev_sim.parameters import ParameterError  # noqa: E402

#: the protocol's name in the Foxglove docs, and the name foxglove-sdk 0.30 servers accept
#: (the same messages: github.com/orgs/foxglove/discussions/1131)
SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
OP_MESSAGE_DATA = 0x01
WATCHED = (topics.SENSORS, topics.STATE)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def next_domain() -> int:
    try:
        from conftest import _domains  # the session's counter of distinct domain ids
        d = next(_domains)
        return 20 + d % 100 if d > 200 else d
    except ImportError:  # pragma: no cover
        return 20 + (os.getpid() * 7) % 100


# ------------------------------------------------------------------ the test's own client
class Client:
    """A minimal Foxglove WebSocket client (protocol messages as documented)."""

    def __init__(self, url: str) -> None:
        self.url = url
        self.ws: Any = None
        self.server_info: dict | None = None
        self.channels: dict[int, dict] = {}          # channel id -> advertised channel
        self.subs: dict[int, str] = {}               # subscription id -> topic
        self.frames: list[tuple[str, int, bytes]] = []  # (topic, log time, payload)
        self.statuses: list[dict] = []

    async def connect(self, deadline: float, sock: socket.socket | None = None) -> None:
        while True:
            try:
                kw = {"sock": sock} if sock is not None else {}
                self.ws = await websockets.connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None,
                                                   open_timeout=5, **kw)
                return
            except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
                if time.monotonic() > deadline or sock is not None:
                    raise
                await asyncio.sleep(0.05)

    async def handle(self, msg: Any) -> None:
        if isinstance(msg, bytes):
            assert msg[0] == OP_MESSAGE_DATA, msg[:1]
            sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
            self.frames.append((self.subs[sub_id], log_time, msg[13:]))
            return
        m = json.loads(msg)
        if m["op"] == "serverInfo":
            self.server_info = m
        elif m["op"] == "advertise":
            for ch in m["channels"]:
                self.channels[ch["id"]] = ch
        elif m["op"] == "status":
            self.statuses.append(m)

    async def until(self, cond, deadline: float) -> None:
        while not cond():
            left = deadline - time.monotonic()
            assert left > 0, "condition not met before the deadline"
            try:
                await self.handle(await asyncio.wait_for(self.ws.recv(), timeout=min(left, 1.0)))
            except asyncio.TimeoutError:
                continue

    async def subscribe(self, wanted: tuple[str, ...]) -> None:
        by_topic = {ch["topic"]: cid for cid, ch in self.channels.items()}
        subs = []
        for i, topic in enumerate(wanted, start=1):
            self.subs[i] = topic
            subs.append({"id": i, "channelId": by_topic[topic]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def topics(self) -> set[str]:
        return {ch["topic"] for ch in self.channels.values()}


def typestore_from_advertised(channels: dict[int, dict]):
    """A rosbags typestore built only from the schemas the server advertised."""
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    for ch in channels.values():
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
        store.register(get_types_from_msg(ch["schema"], ch["schemaName"]))
    return store


def values(msg: Any, fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    return {f: np.asarray(getattr(msg, f), dtype=float) for f in fields}


SENSOR_FIELDS = ("air_gap", "magnet_acceleration", "body_acceleration", "guideway_deflection")
STATE_FIELDS = ("primary_displacement", "secondary_displacement", "primary_force", "secondary_force",
                "guideway_displacement")


# ------------------------------------------------------------------ unit level
def test_schema_is_the_one_the_bag_embeds_and_the_step_parser(tmp_path: Path) -> None:
    """The live channels' schemas are the bag's (one call: maglev_sim.recording.ros2msg_schema),
    and message_step reads the step of real CDR messages (any frame_id length)."""
    from rclpy.serialization import serialize_message

    from maglev_numeric.simulate import simulate_run
    from maglev_msgs.msg import ActuatorCommand, SuspensionSensors

    run = simulate_run(RunConfig(duration=0.05, cars=2, magnets_per_car=2), tmp_path / "run")
    bag_schemas, _, _ = bag_messages(run.bag_path)
    live = project_schemas()
    for topic, s in bag_schemas.items():
        assert (live[topic].name, live[topic].encoding, live[topic].data) == (s.name, s.encoding, s.data), topic
    for frame in ("", "x", "maglev_plant", "abcdefg"):
        m = SuspensionSensors(step=123456789)
        m.header.frame_id = frame
        m.air_gap = [0.01, 0.011]
        assert message_step(serialize_message(m)) == 123456789
        assert message_step(serialize_message(ActuatorCommand(step=7, force=[1.0]))) == 7


def test_bad_address_and_port_in_use_are_named() -> None:
    for bad in (-1, 70000):
        with pytest.raises(ParameterError, match="foxglove_port.*expected"):
            RunConfig(foxglove=True, foxglove_port=bad)
    with pytest.raises(ParameterError, match="foxglove_host.*expected"):
        RunConfig(foxglove_host=" ")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(BridgeError, match=rf"127.0.0.1:{port} is in use.*expected a free port"):
            probe_address("127.0.0.1", port)
        with pytest.raises(BridgeError, match="in use"):
            FoxgloveServer(project_schemas(), "127.0.0.1", port)
    with pytest.raises(BridgeError, match="cannot be resolved.*expected an address"):
        probe_address("no-such-host.invalid", 8765)
    with pytest.raises(BridgeError, match="cannot listen on 192.0.2.1"):
        probe_address("192.0.2.1", 0)   # TEST-NET: not an address of this machine


def test_simulate_refuses_foxglove_and_run_graph_refuses_a_port_in_use(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), "--foxglove", "--no-report",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "foxglove = true" in r.stderr and "run_graph.py" in r.stderr, r.stderr
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_graph.py"), "--foxglove", "--foxglove-port",
                            str(port), "--no-report", "--out", str(tmp_path)], capture_output=True, text=True,
                           timeout=120)
    assert r.returncode == 2 and f"127.0.0.1:{port} is in use" in r.stderr, r.stderr
    assert not list(tmp_path.glob("*/step")), "nothing is started or written for bad input"


def test_layout_topics_and_fields_are_advertised() -> None:
    """Every message path of the shipped layout names a topic the bridge advertises and a
    field of its schema (so the one layout fits live, replay and every M x N consist)."""
    layout = json.loads((ROOT / "viewers" / "foxglove_layout.json").read_text(encoding="utf-8"))
    assert layout == foxglove_layout()
    schemas = project_schemas()
    for path in foxglove_paths(layout) + foxglove_x_paths(layout) + ["/maglev/run_config.data"]:
        topic, rest = path.split(".", 1)
        assert topic in schemas, path
        field = rest.split("[")[0].split(".")[0]
        body = schemas[topic].data.decode().split("=" * 80)[0]
        assert any(line.split()[1:2] == [field] for line in body.splitlines() if line.strip()), path


def test_a_slow_client_loses_messages_not_the_server() -> None:
    """A client that reads nothing: the SDK drops the oldest of its queue (counted from the
    SDK's reports), ``log`` keeps returning, and a second client is served meanwhile."""
    server = FoxgloveServer(project_schemas(), "127.0.0.1", 0, backlog=16)
    try:
        async def run() -> Client:
            deadline = time.monotonic() + 60
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect(("127.0.0.1", server.port))
            slow = Client(f"ws://127.0.0.1:{server.port}")
            await slow.connect(deadline, sock=s)
            await slow.until(lambda: topics.SENSORS in slow.topics(), deadline)
            await slow.subscribe((topics.SENSORS,))
            await slow.ws.ping()   # the subscription has been read by the server
            payload = bytes(4) + bytes(4000)
            n = 0
            while server.stats().slow_client_reports == 0:
                assert time.monotonic() < deadline, "the SDK never reported the slow client's full queue"
                for _ in range(2000):
                    server.log(topics.SENSORS, payload, n)
                    n += 1
                await asyncio.sleep(0)
            fast = Client(slow.url)
            await fast.connect(deadline)
            await fast.until(lambda: topics.SENSORS in fast.topics(), deadline)
            await fast.subscribe((topics.SENSORS,))
            while not any(p.endswith(b"last") for _, _, p in fast.frames):   # served while the slow one lags
                assert time.monotonic() < deadline, "the second client got nothing"
                server.log(topics.SENSORS, b"\0\1\0\0last", n)
                n += 1
                try:
                    await fast.handle(await asyncio.wait_for(fast.ws.recv(), timeout=0.2))
                except asyncio.TimeoutError:
                    pass
            await fast.ws.close()
            slow.ws.transport.abort()
            return fast
        fast = asyncio.run(run())
        assert fast.frames and server.stats().slow_client_reports >= 1
    finally:
        server.stop()


# ------------------------------------------------------------------ the graph, watched live
def _start_graph(tmp_path: Path, name: str, port: int, domain: int, extra: list[str]) -> subprocess.Popen:
    out = tmp_path / name
    log = open(tmp_path / f"{name}.log", "w", encoding="utf-8")
    return subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_graph.py"), "--scenario", "step",
                             "--foxglove", "--foxglove-port", str(port), "--domain-id", str(domain),
                             "--no-report", "--out", str(out), *extra],
                            stdout=log, stderr=subprocess.STDOUT, start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.killpg(p.pid, 2)
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, 9)
            p.wait(timeout=10)


def _run_dir(tmp_path: Path, name: str) -> Path:
    (run,) = list((tmp_path / name).glob("*/step"))
    return run


def test_live_graph_to_a_websocket_client_matches_the_bag(tmp_path: Path) -> None:
    """A 2 x 2 graph with --foxglove on a free port; beside it a second graph with its own
    bridge on another port and no client at all. Three clients on the first: one that
    subscribes to /maglev/sensors and /maglev/state and reads (decoded values = the bag's),
    one that connects, subscribes and vanishes, one that subscribes to everything and reads
    nothing through a tiny socket buffer (slow). Both runs complete; both bags are whole."""
    port_a, port_b = free_port(), free_port()
    while port_b == port_a:
        port_b = free_port()
    graph_a = _start_graph(tmp_path, "a", port_a, next_domain(),
                           ["--cars", "2", "--magnets-per-car", "2", "--duration", "2", "--bag-layout", "batched"])
    graph_b = _start_graph(tmp_path, "b", port_b, next_domain(), ["--duration", "1"])
    seen: dict[str, Any] = {}
    try:
        async def watch() -> None:
            deadline = time.monotonic() + 90
            good = Client(f"ws://127.0.0.1:{port_a}")
            await good.connect(deadline)
            expected = set(topics.TOPIC_TYPES)
            await good.until(lambda: good.server_info is not None and expected <= good.topics(), deadline)
            seen["server_info"], seen["channels"] = good.server_info, dict(good.channels)
            seen["subprotocol"] = good.ws.subprotocol
            await good.subscribe(WATCHED)
            # a client that connects, subscribes and vanishes without a close handshake
            gone = Client(good.url)
            await gone.connect(deadline)
            await gone.until(lambda: expected <= gone.topics(), deadline)
            await gone.subscribe(WATCHED)
            gone.ws.transport.abort()
            # a slow client: everything subscribed, a 4 kB receive buffer, never read during the run
            s = socket.socket()
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            s.connect(("127.0.0.1", port_a))
            slow = Client(good.url)
            await slow.connect(deadline, sock=s)
            await slow.until(lambda: expected <= slow.topics(), deadline)
            await slow.subscribe(tuple(sorted(expected)))
            # the good client reads until the graph is done and its bridge gone
            try:
                while graph_a.poll() is None and time.monotonic() < deadline:
                    try:
                        await good.handle(await asyncio.wait_for(good.ws.recv(), timeout=0.5))
                    except asyncio.TimeoutError:
                        continue
                while True:
                    await good.handle(await asyncio.wait_for(good.ws.recv(), timeout=5))
            except (websockets.exceptions.ConnectionClosed, asyncio.TimeoutError):
                pass
            seen["frames"], seen["statuses"] = good.frames, good.statuses
            try:
                await slow.ws.close()
            except Exception:  # noqa: BLE001 - the server may have dropped it: that is allowed
                pass
        asyncio.run(watch())
        assert graph_a.wait(timeout=120) == 0, (tmp_path / "a.log").read_text()
        assert graph_b.wait(timeout=120) == 0, (tmp_path / "b.log").read_text()
    finally:
        _stop(graph_a)
        _stop(graph_b)

    # what the client saw: the server info, every topic with its schema
    info = seen["server_info"]
    assert info["op"] == "serverInfo" and info["name"] == "maglev-sim"
    assert seen["subprotocol"] in SUBPROTOCOLS
    chans = seen["channels"]
    assert {c["topic"]: c["schemaName"] for c in chans.values()} == VIEW_TOPIC_TYPES   # + the batches' rows
    store = typestore_from_advertised(chans)
    frames = seen["frames"]
    assert {t for t, _, _ in frames} == set(WATCHED), "only the subscribed topics arrive"

    # decoded with rosbags from the advertised schemas: equal to the bag of the same run
    run_a = _run_dir(tmp_path, "a")
    bag = {}
    rows = StepRows()
    for m in raw_messages(run_a / "bag", topics=[topics.SENSORS, topics.STATE_BATCH])[0]:
        if m.topic == topics.STATE_BATCH:   # the bag has the batches; the client got their rows
            for t, data in rows.rows(m.topic, m.data):
                bag[(topics.STATE, store.deserialize_cdr(data, "maglev_msgs/msg/PlantState").step)] = (t, data)
        else:
            bag[(m.topic, store.deserialize_cdr(m.data, m.msgtype).step)] = (m.log_time, m.data)
    got = {t: 0 for t in WATCHED}
    for topic, log_time, payload in frames:
        msg = store.deserialize_cdr(payload, VIEW_TOPIC_TYPES[topic])
        bag_time, bag_data = bag[(topic, msg.step)]
        assert log_time == bag_time, "the message's own time (header stamp), as in the bag"
        ref = store.deserialize_cdr(bag_data, VIEW_TOPIC_TYPES[topic])
        for f, v in values(msg, SENSOR_FIELDS if topic == topics.SENSORS else STATE_FIELDS).items():
            np.testing.assert_array_equal(v, np.asarray(getattr(ref, f), dtype=float), err_msg=f"{topic}.{f}")
        assert len(msg.primary_displacement if topic == topics.STATE else msg.air_gap) == 4   # 2 x 2
        got[topic] += 1
    assert all(n > 0 for n in got.values()), got

    # the bridges' own counts; the second graph's bridge served nobody and was not in the way
    fx_a = json.loads((run_a / "foxglove_bridge.json").read_text())
    fx_b = json.loads((_run_dir(tmp_path, "b") / "foxglove_bridge.json").read_text())
    assert fx_a["port"] == port_a and fx_b["port"] == port_b
    assert fx_a["clients_seen"] >= 2 and fx_b["clients_seen"] == 0 and fx_b["forwarded_total"] == 0
    assert fx_a["received"][topics.SENSORS] + fx_a["lost"].get(topics.SENSORS, 0) == 2000
    assert fx_b["received"][topics.SENSORS] + fx_b["lost"].get(topics.SENSORS, 0) == 1000
    for run, n in ((run_a, 2000), (_run_dir(tmp_path, "b"), 1000)):
        s = json.loads((run / "summary.json").read_text())
        assert s["steps"] == n
    print(f"\nclient saw: subprotocol {seen['subprotocol']}, {len(chans)} channels, "
          f"{got[topics.SENSORS]} sensor / {got[topics.STATE]} state messages of 2000 "
          f"(all equal to the bag); bridge A: {fx_a['received_total']} received, {fx_a['forwarded_total']} "
          f"forwarded, {fx_a['lost_total']} lost, slow-client reports {fx_a['slow_client_reports']}; "
          f"bridge B: {fx_b['received_total']} received, no client")


# ------------------------------------------------------------------ replay of a bag
def test_view_bag_replays_every_message_with_its_time(tmp_path: Path) -> None:
    """play_bag (scripts/view_bag.py) serves a bag's messages with their recorded times; a
    client subscribed before the first message gets every message of its topics, in order."""
    import threading

    from maglev_numeric.simulate import simulate_run

    run = simulate_run(RunConfig(duration=0.2, cars=1, magnets_per_car=3), tmp_path / "run")
    _, msgs, _ = bag_messages(run.bag_path)
    port = free_port()
    result: dict[str, Any] = {}

    def serve() -> None:
        result["play"] = play_bag(run.bag_path, "127.0.0.1", port, rate=4.0, wait_for_client=60.0,
                                  wait_subscriptions=len(WATCHED))
    t = threading.Thread(target=serve, daemon=True)
    t.start()

    async def watch() -> Client:
        deadline = time.monotonic() + 60
        c = Client(f"ws://127.0.0.1:{port}")
        await c.connect(deadline)
        await c.until(lambda: set(WATCHED) <= c.topics(), deadline)
        await c.subscribe(WATCHED)
        want = sum(1 for _, topic, _ in msgs if topic in WATCHED)
        await c.until(lambda: len(c.frames) >= want, deadline)
        await c.ws.close()
        return c
    c = asyncio.run(watch())
    t.join(timeout=60)
    assert not t.is_alive()
    expected = [(topic, lt, data) for lt, topic, data in msgs if topic in WATCHED]
    assert sorted(c.frames, key=lambda f: (f[1], f[0])) == sorted(expected, key=lambda f: (f[1], f[0]))
    assert result["play"].messages == len(msgs) and result["play"].stats.clients_seen == 1

"""RecorderNode alone, in a child process (one test: in this process, never spun, to hold
messages in its subscriptions until it stops): the test node publishes known messages.

The bag is read back with rosbags (rosbag2 Reader + the project's typestore), with the
``mcap`` library (ros2msg schemas) and with maglev_analysis.read_bag (after SIGKILL).
"""
from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rclpy.duration import Duration
from rosbags.rosbag2 import Reader

from maglev_msgs.msg import PlantStateBatch, RunEvent, SuspensionSensors
from maglev_sim import topics
from maglev_sim.exit_codes import ExitCode
from maglev_analysis import BagError, read_bag
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.recorder_node import RecorderNode
from node_harness import NodeProcess, Probe, RosSession, check_bad_parameters, parameter_error, sensors, stamp

MODULE = "maglev_sim.recorder_node"
T0 = 2.0   # stamps start here [s]


def sensor_msg(k: int) -> SuspensionSensors:
    return sensors(k, T0 + k * 1e-3, [0.01 + 1e-6 * k], [0.5 * k], [-0.25 * k, 3.0], [1e-4 * k])


STATE_FIELDS = ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                "secondary_force_command", "secondary_force")


def state_row(k: int) -> dict[str, list[float]]:
    """The ground truth of step k as the test publishes it: 1 magnet, 1 car, 2 links."""
    values = ([1e-3 * k], [-1e-3 * k], [1e-6 * k], [2e-6 * k], [3e-6 * k], [4e-6 * k], [10.0 * k], [11.0 * k],
              [-12.0 * k, 0.25], [-13.0 * k, 0.5])
    return dict(zip(STATE_FIELDS, values))


def state_batch(ks: list[int]) -> PlantStateBatch:
    """The rows of steps ``ks`` in one PlantStateBatch (the plant's format)."""
    m = PlantStateBatch(n_magnets=1, n_cars=1, n_links=2)
    m.header.stamp = stamp(T0 + ks[-1] * 1e-3)
    m.step = ks
    m.stamp_sec = [stamp(T0 + k * 1e-3).sec for k in ks]
    m.stamp_nanosec = [stamp(T0 + k * 1e-3).nanosec for k in ks]
    for f in STATE_FIELDS:
        setattr(m, f, [v for k in ks for v in state_row(k)[f]])
    return m


def event_msg(k: int, code: str, detail: str) -> RunEvent:
    m = RunEvent(step=k, level=RunEvent.WARN, source="node_test", code=code, detail=detail)
    m.header.stamp = stamp(T0 + k * 1e-3)
    return m


def start_probe(s: RosSession, n_recorders: int = 1, timeout: float = 40.0, depth: int | None = None) -> Probe:
    """Publishers of sensors, state batches and events (``depth``: the data topics' history, as
    qos_for's), matched with ``n_recorders``."""
    probe = s.add(Probe())
    for topic, typ in ((topics.SENSORS, SuspensionSensors), (topics.STATE_BATCH, PlantStateBatch),
                       (topics.EVENTS, RunEvent)):
        probe.publisher(topic, typ, depth)
    assert s.spin_until(lambda: probe.matched(pubs=[topics.SENSORS, topics.STATE_BATCH, topics.EVENTS],
                                              n=n_recorders), timeout=timeout), \
        "recorder did not subscribe to the test topics"
    return probe


def wait_readable(s: RosSession, bag: Path, counts: dict[str, int], timeout: float = 60.0):
    """Spin until read_bag(bag) sees at least ``counts`` (data on disk, i.e. flushed);
    ``timeout`` [s] only guards against a hang."""
    seen: dict[str, int] = {}

    def ok() -> bool:
        nonlocal seen
        try:
            b = read_bag(bag)
        except BagError:
            return False
        seen = {t: len(b.topics[t]) if t in b.topics else 0 for t in counts}
        return all(seen[t] >= n for t, n in counts.items())

    assert s.spin_until(ok, timeout=timeout, slice_s=0.2), \
        f"waited {timeout} s for the bag on disk to hold at least {counts}: it has {seen}"


def wait_acked(probe: Probe, topic: str, timeout: float = 60.0) -> None:
    """Wait until every subscriber (the recorder) has acknowledged every message published
    on ``topic`` (reliable QoS): it has them, whatever it did with them since."""
    assert probe.pubs[topic].wait_for_all_acked(Duration(seconds=timeout)), \
        f"waited {timeout} s for the recorder to acknowledge every message on {topic}"


def check_sensor_fields(topic_data, ks) -> None:
    want = [sensor_msg(k) for k in ks]
    assert topic_data["step"].tolist() == list(ks)
    np.testing.assert_array_equal(topic_data.stamp, [T0 + k * 1e-3 for k in ks])
    np.testing.assert_array_equal(np.asarray(topic_data["air_gap"], float).reshape(len(ks), -1)[:, 0],
                                  [w.air_gap[0] for w in want])


def test_sigint_closes_a_bag_rosbags_reads_with_every_message(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    n_s, n_p = 40, 30
    events = [event_msg(0, "run_started", "graph connected"),
              event_msg(5, "air_gap_violation", "gap 1.9 mm < 2 mm; Δ = 100 µm"),
              event_msg(9, "note", json.dumps({"a": [1, 2], "b": "x"}))]
    with NodeProcess(MODULE, {"bag_path": str(bag), "flush_period": 0.2, "bag_layout": "batched"}, tmp_path) as rec, \
            RosSession() as s:
        probe = start_probe(s)
        for k in range(n_s):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        for k0 in range(0, n_p, 3):   # 10 batches of 3 steps
            probe.pubs[topics.STATE_BATCH].publish(state_batch(list(range(k0, k0 + 3))))
        for e in events:
            probe.pubs[topics.EVENTS].publish(e)
        wait_readable(s, bag, {topics.SENSORS: n_s, topics.STATE: n_p, topics.EVENTS: len(events)})
        assert rec.poll() is None, rec.stderr()
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=20) == ExitCode.INTERRUPTED, rec.stderr()   # 130: stopped, bag closed

    assert sorted(p.name for p in bag.iterdir()) == ["bag_0.mcap", "metadata.yaml"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["relative_file_paths"] == ["bag_0.mcap"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts[topics.SENSORS] == n_s and counts[topics.STATE_BATCH] == n_p // 3 and counts[topics.EVENTS] == 3
    assert set(counts) == set(topics.TOPIC_TYPES)       # every topic of a run is declared
    for t in meta["topics_with_message_count"]:
        md = t["topic_metadata"]
        assert md["type"] == topics.TOPIC_TYPES[md["name"]] and md["serialization_format"] == "cdr"
        assert md["offered_qos_profiles"], md            # QoS metadata present for ros2 bag play

    # rosbags: every message, every value
    store = maglev_typestore()
    got: dict[str, list] = {}
    with Reader(bag) as reader:
        for conn in reader.connections:
            assert conn.msgtype == topics.TOPIC_TYPES[conn.topic]
            qos = conn.ext.offered_qos_profiles
            assert len(qos) == 1
            assert qos[0].reliability.name == ("BEST_EFFORT" if conn.topic == topics.CLOCK else "RELIABLE")
            assert qos[0].durability.name == ("TRANSIENT_LOCAL" if conn.topic in topics.LATCHED_TOPICS
                                              else "VOLATILE")
        for conn, log_ns, raw in reader.messages():
            got.setdefault(conn.topic, []).append((log_ns, store.deserialize_cdr(raw, conn.msgtype)))
    assert len(got[topics.SENSORS]) == n_s and len(got[topics.STATE_BATCH]) == n_p // 3
    for k, (log_ns, m) in enumerate(got[topics.SENSORS]):
        w = sensor_msg(k)
        assert m.step == k and log_ns == w.header.stamp.sec * 10**9 + w.header.stamp.nanosec
        assert m.air_gap.tolist() == list(w.air_gap) and m.magnet_acceleration.tolist() == list(w.magnet_acceleration)
        assert m.body_acceleration.tolist() == list(w.body_acceleration)
        assert m.guideway_deflection.tolist() == list(w.guideway_deflection)
    for b, (log_ns, m) in enumerate(got[topics.STATE_BATCH]):
        ks = list(range(3 * b, 3 * b + 3))
        w = state_batch(ks)
        assert m.step.tolist() == ks and log_ns == w.header.stamp.sec * 10**9 + w.header.stamp.nanosec
        assert m.stamp_sec.tolist() == list(w.stamp_sec) and m.stamp_nanosec.tolist() == list(w.stamp_nanosec)
        for f in STATE_FIELDS:
            assert getattr(m, f).tolist() == [v for k in ks for v in state_row(k)[f]], (ks, f)
    # the analysis reads the rows back as one /maglev/state entry per step
    state = read_bag(bag).topics[topics.STATE]
    assert state["step"].tolist() == list(range(n_p))
    np.testing.assert_array_equal(state.stamp, [T0 + k * 1e-3 for k in range(n_p)])
    for f in STATE_FIELDS:
        assert state[f].tolist() == [state_row(k)[f] for k in range(n_p)], f
    assert [(m.step, m.level, m.source, m.code, m.detail) for _, m in got[topics.EVENTS]] == \
        [(e.step, e.level, e.source, e.code, e.detail) for e in events]

    # mcap: ros2msg schemas carrying their dependencies
    with open(bag / "bag_0.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    schemas = {sc.name: sc for sc in summary.schemas.values()}
    for name in ("maglev_msgs/msg/SuspensionSensors", "maglev_msgs/msg/PlantStateBatch", "maglev_msgs/msg/RunEvent"):
        assert schemas[name].encoding == "ros2msg"
        text = schemas[name].data.decode("utf-8")
        assert "MSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
    assert {ch.topic: ch.message_encoding for ch in summary.channels.values()}[topics.SENSORS] == "cdr"


def test_sigkill_keeps_what_was_flushed_readable(ros_domain: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    flush_period = 0.3
    n_a, n_b = 25, 30
    with NodeProcess(MODULE, {"bag_path": str(bag), "flush_period": flush_period}, tmp_path) as rec, \
            RosSession() as s:
        probe = start_probe(s)
        for k in range(n_a):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        probe.pubs[topics.EVENTS].publish(event_msg(1, "run_started", "batch A"))
        # the stream pauses: batch A must reach the disk without another message coming to
        # trigger the flush (nothing is published while waiting)
        wait_readable(s, bag, {topics.SENSORS: n_a, topics.EVENTS: 1})
        for k in range(n_a, n_a + n_b):            # batch B: probably still in memory when killed
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        wait_acked(probe, topics.SENSORS)          # the recorder has batch B
        rec.send_signal(signal.SIGKILL)
        assert rec.wait(timeout=10) == -signal.SIGKILL

    assert not (bag / "metadata.yaml").exists()
    b = read_bag(bag)
    assert not b.complete
    assert any("metadata.yaml" in w for w in b.warnings), b.warnings
    sens = b.topics[topics.SENSORS]
    n = len(sens)
    assert n_a <= n <= n_a + n_b
    check_sensor_fields(sens, list(range(n)))           # batch A intact, then a prefix of batch B
    ev = b.topics[topics.EVENTS]
    assert len(ev) == 1 and str(ev["code"][0]) == "run_started" and str(ev["detail"][0]) == "batch A"


def test_closes_and_exits_after_run_finished_with_the_published_counts(ros_domain: int, tmp_path: Path) -> None:
    """Two recorders on the same stream: one drains the late messages and exits 0, the one
    with a short drain_timeout closes without them and exits 5; both bags are complete."""
    patient, hasty = tmp_path / "patient", tmp_path / "hasty"
    n_early, n_late, n_state = 25, 5, 10
    finished = event_msg(n_early + n_late, "run_finished", json.dumps(
        {"steps": n_early + n_late, "exit_code": 0,
         "published": {topics.SENSORS: n_early + n_late, topics.STATE_BATCH: n_state,
                       topics.LOOP_STATUS_BATCH: 0}}))
    (tmp_path / "p").mkdir()
    (tmp_path / "h").mkdir()
    with NodeProcess(MODULE, {"bag_path": str(patient), "drain_timeout": 10.0, "bag_layout": "batched"},
                     tmp_path / "p") as rec_p, \
            NodeProcess(MODULE, {"bag_path": str(hasty), "drain_timeout": 0.5, "bag_layout": "batched"},
                        tmp_path / "h") as rec_h, \
            RosSession() as s:
        probe = start_probe(s, n_recorders=2)
        for k in range(n_early):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        for k in range(n_state):
            probe.pubs[topics.STATE_BATCH].publish(state_batch([2 * k, 2 * k + 1]))
        probe.pubs[topics.EVENTS].publish(finished)
        # the hasty recorder gives up on the missing sensors and exits 5
        assert s.spin_until(lambda: rec_h.poll() is not None, timeout=60.0), \
            "waited 60 s for the hasty recorder (drain_timeout 0.5 s) to exit"
        assert rec_h.poll() == 5, rec_h.stderr()
        assert "missing" in rec_h.stderr()
        assert rec_p.poll() is None, rec_p.stderr()      # the patient one is still waiting
        for k in range(n_early, n_early + n_late):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        assert s.spin_until(lambda: rec_p.poll() is not None, timeout=60.0), \
            "waited 60 s for the patient recorder to exit after the late sensors"
        assert rec_p.poll() == 0, rec_p.stderr()         # 0: it drained them all (5: its drain_timeout ran out)

    for path, n_sensors in ((patient, n_early + n_late), (hasty, n_early)):
        meta = yaml.safe_load((path / "metadata.yaml").read_text(encoding="utf-8"))
        counts = {t["topic_metadata"]["name"]: t["message_count"]
                  for t in meta["rosbag2_bagfile_information"]["topics_with_message_count"]}
        assert counts[topics.SENSORS] == n_sensors and counts[topics.STATE_BATCH] == n_state
        assert counts[topics.EVENTS] == 1
        b = read_bag(path)
        assert b.complete
        check_sensor_fields(b.topics[topics.SENSORS], list(range(n_sensors)))
        assert str(b.topics[topics.EVENTS]["code"][0]) == "run_finished"


def test_bad_parameters_exit_2_naming_the_parameter(ros_domain: int, tmp_path: Path) -> None:
    exists = tmp_path / "exists"
    exists.mkdir()
    failures = check_bad_parameters(MODULE, {
        "bag_path exists": ({"bag_path": str(exists)}, ["bag_path", "exists"]),
    })
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("params, word", [
    ({}, "bag_path"),
    ({"flush_period": 0.0}, "flush_period"),
    ({"drain_timeout": float("nan")}, "drain_timeout"),
])
def test_more_bad_parameters_raise_naming_the_parameter(ros_domain: int, tmp_path: Path, params: dict,
                                                        word: str) -> None:
    if params:
        params = {"bag_path": str(tmp_path / "b1"), **params}
    assert word in parameter_error(RecorderNode, params)
    assert not (tmp_path / "b1").exists()


def test_per_step_layout_writes_each_batch_as_its_rows(ros_domain: int, tmp_path: Path) -> None:
    """The default layout: every PlantStateBatch becomes one /maglev/state message per row, at
    the row's own stamp, with the bytes of the per-message encoder's PlantState of that row;
    the file has no batch topic; the drain after run_finished counts
    the batches received (the plant's counts), and the recorder exits 0."""
    from maglev_sim.loop_messages import LoopMessages

    bag = tmp_path / "bag"
    n_s, n_batches = 20, 8
    batches = [state_batch([3 * b, 3 * b + 1, 3 * b + 2]) for b in range(n_batches)]
    finished = event_msg(n_s, "run_finished", json.dumps(
        {"steps": n_s, "exit_code": 0, "published": {topics.SENSORS: n_s, topics.STATE_BATCH: n_batches,
                                                       topics.LOOP_STATUS_BATCH: 0}}))
    with NodeProcess(MODULE, {"bag_path": str(bag), "drain_timeout": 20.0}, tmp_path) as rec, RosSession() as s:
        probe = start_probe(s)
        for k in range(n_s):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        for m in batches:
            probe.pubs[topics.STATE_BATCH].publish(m)
        probe.pubs[topics.EVENTS].publish(finished)
        assert s.spin_until(lambda: rec.poll() is not None, timeout=60.0), \
            "waited 60 s for the recorder to drain and exit after run_finished"
        assert rec.poll() == 0, rec.stderr()

    meta = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert set(counts) == set(topics.recorded_topic_types("per_step"))
    assert topics.STATE_BATCH not in counts and topics.LOOP_STATUS_BATCH not in counts
    assert counts[topics.STATE] == 3 * n_batches and counts[topics.SENSORS] == n_s
    for t in meta["topics_with_message_count"]:
        assert t["topic_metadata"]["type"] == topics.recorded_topic_types("per_step")[t["topic_metadata"]["name"]]
    per_message = LoopMessages()   # the per-message encoder, row by row: PlantState of step k
    want = []
    for k in range(3 * n_batches):
        st = stamp(T0 + k * 1e-3)
        want.append((st.sec * 10**9 + st.nanosec,
                     per_message.plant_state(k, st.sec, st.nanosec,
                                             {f: np.asarray(v) for f, v in state_row(k).items()})))
    with Reader(bag) as reader:
        got = [(t, bytes(raw)) for conn, t, raw in reader.messages() if conn.topic == topics.STATE]
    assert got == want
    state = read_bag(bag).topics[topics.STATE]
    assert state["step"].tolist() == list(range(3 * n_batches))
    np.testing.assert_array_equal(state.stamp, [T0 + k * 1e-3 for k in range(3 * n_batches)])
    for f in STATE_FIELDS:
        assert state[f].tolist() == [state_row(k)[f] for k in range(3 * n_batches)], f


def test_a_bad_bag_layout_exits_2_naming_it(ros_domain: int, tmp_path: Path) -> None:
    assert "bag_layout" in parameter_error(RecorderNode, {"bag_path": str(tmp_path / "b"), "bag_layout": "rows"})
    assert not (tmp_path / "b").exists()


def test_a_stop_takes_what_the_subscriptions_hold_before_closing(ros_domain: int, tmp_path: Path) -> None:
    """The recorder's way out of SIGINT / SIGTERM (ros_common.run_node: the spinning stops
    between two callbacks, then close()): messages DDS has acknowledged that the executor has
    not taken are taken and written before the bag closes. The recorder runs in this process
    and is never spun, so every message is still in its subscriptions when close() comes (in a
    child process the executor mostly keeps up, and what it had not taken was lost only under
    load: a CI run's SIGINT left most of a bag unwritten)."""
    bag = tmp_path / "bag"
    n_s, n_b, rows = 1000, 100, 10
    with RosSession({"bag_path": str(bag)}) as s:
        rec = RecorderNode()              # not added to the session's executor: it takes nothing itself
        try:
            probe = start_probe(s)
            for b in range(n_b):
                for k in range(b * n_s // n_b, (b + 1) * n_s // n_b):
                    probe.pubs[topics.SENSORS].publish(sensor_msg(k))
                probe.pubs[topics.STATE_BATCH].publish(state_batch(list(range(b * rows, (b + 1) * rows))))
            probe.pubs[topics.EVENTS].publish(event_msg(3, "run_started", "graph connected"))
            for topic in (topics.SENSORS, topics.STATE_BATCH, topics.EVENTS):
                wait_acked(probe, topic)  # in the recorder's subscriptions
            assert sum(rec.received.values()) == 0
            rec.close()
        finally:
            rec.close()
            rec.destroy_node()
    meta = yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts[topics.SENSORS] == n_s and counts[topics.STATE] == n_b * rows and counts[topics.EVENTS] == 1
    b = read_bag(bag)
    assert b.complete
    sens = b.topics[topics.SENSORS]
    assert sens["step"].tolist() == list(range(n_s))
    np.testing.assert_allclose(sens.stamp, [T0 + k * 1e-3 for k in range(n_s)], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(np.asarray(sens["air_gap"], float)[:, 0],
                                  [sensor_msg(k).air_gap[0] for k in range(n_s)])
    state = b.topics[topics.STATE]
    assert state["step"].tolist() == list(range(n_b * rows))
    assert state["primary_force"].tolist() == [state_row(k)["primary_force"] for k in range(n_b * rows)]


def _sensors_only_finished(n: int):
    """The plant's run_finished event of an n-step run that published n sensor samples only."""
    return event_msg(n, "run_finished", json.dumps(
        {"steps": n, "exit_code": 0, "published": {topics.SENSORS: n, topics.STATE_BATCH: 0,
                                                   topics.LOOP_STATUS_BATCH: 0}}))


def _publish_sensors_while_stopped(rec, probe, n: int) -> None:
    """Steps 0 .. n-1 on /maglev/sensors while the recorder process is stopped (SIGSTOP), then
    let it run again (SIGCONT), whatever happened."""
    rec.send_signal(signal.SIGSTOP)
    try:
        for k in range(n):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
    finally:
        rec.send_signal(signal.SIGCONT)


def test_a_recorder_lagging_10_000_behind_the_plants_publishers_loses_nothing(ros_domain: int,
                                                                                 tmp_path: Path) -> None:
    """The plant's and the controllers' publishers of the data topics and the recorder's
    subscriptions keep RECORDER_DEPTH (20,000) samples: a recorder stopped (SIGSTOP) while
    10,000 are published (10 s of a 1 kHz run: what a real-time loop that runs flat out after
    an overrun can leave it behind) takes every one once it runs again, in order, and exits 0.
    The same with the 1000-deep history loses most of them (the test below)."""
    from maglev_sim.ros_common import RECORDER_DEPTH

    assert RECORDER_DEPTH >= 10_000
    bag = tmp_path / "bag"
    n = 10_000
    finished = _sensors_only_finished(n)
    with NodeProcess(MODULE, {"bag_path": str(bag), "drain_timeout": 30.0}, tmp_path) as rec, RosSession() as s:
        probe = start_probe(s, depth=RECORDER_DEPTH)
        _publish_sensors_while_stopped(rec, probe, n)
        wait_acked(probe, topics.SENSORS)
        probe.pubs[topics.EVENTS].publish(finished)
        assert s.spin_until(lambda: rec.poll() is not None, timeout=120.0), \
            "waited 120 s for the recorder to exit after run_finished: " + rec.stderr()
        assert rec.poll() == 0, rec.stderr()
    assert read_bag(bag).topics[topics.SENSORS]["step"].tolist() == list(range(n))


def test_a_lagging_recorder_loses_what_keep_last_drops_and_exits_5_counting_it(ros_domain: int,
                                                                                     tmp_path: Path) -> None:
    """A writer that keeps the last 1000 samples (DDS memory bounded): a recorder stopped
    (SIGSTOP) while 10,000 are published gets at most what the transport's buffers and the
    writer's 1000-deep history still hold (in the runs seen, none of them before its 1 s drain
    timeout), and after run_finished counts the rest as missing (its log names the topic and
    how many) and exits 5. (1500 were all delivered: the shared-memory transport buffered them.)"""
    bag = tmp_path / "bag"
    n = 10_000
    finished = _sensors_only_finished(n)
    with NodeProcess(MODULE, {"bag_path": str(bag), "drain_timeout": 1.0}, tmp_path) as rec, RosSession() as s:
        probe = start_probe(s)
        _publish_sensors_while_stopped(rec, probe, n)
        wait_acked(probe, topics.SENSORS)      # what the writer still holds (the newest 1000) has arrived
        probe.pubs[topics.EVENTS].publish(finished)
        assert s.spin_until(lambda: rec.poll() is not None, timeout=60.0), \
            "waited 60 s for the recorder to exit after run_finished: " + rec.stderr()
        assert rec.poll() == ExitCode.RECORDING_INCOMPLETE, rec.stderr()
        log = rec.stderr()
    sens = read_bag(bag).topics[topics.SENSORS]
    got = len(sens)
    assert got < n, log
    steps = sens["step"].tolist()
    assert steps == sorted(set(steps)) and set(steps) <= set(range(n))   # each at most once, in order
    assert f"'{topics.SENSORS}': {n - got}" in log                   # what is missing, counted

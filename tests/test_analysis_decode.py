"""Bag reading for the analysis: bulk CDR decoding == rosbags, truncated and foreign files."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from maglev_analysis import BagError, read_bag
from maglev_analysis.bag_writer import RunBagWriter, default_run_config, write_synthetic_run
from maglev_analysis.cdr_bulk import compile_layout, decode_messages
from maglev_analysis.mcap_scan import scan_mcap
from maglev_sim.msg_types import maglev_typestore

N = 1500


def _signals(n: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(3)
    t = np.arange(n) * 1e-3
    return t, {k: rng.standard_normal(n) for k in ("y_i", "v_i", "y_p", "v_p", "y_s", "v_s",
                                                     "a_p", "a_s", "f_p", "f_s")}


@pytest.fixture(scope="module")
def run_dirs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("bags")
    t, s = _signals(N)
    events = [(0.2, 1, "command_rejected", "length 2, expected 1"), (0.9, 2, "fallback_passive", "timeout")]
    status = {"primary": (np.arange(N) % 97 == 0).astype(np.uint8), "secondary": np.zeros(N, np.uint8)}
    out = {}
    for name, compress, batch in (("plain", False, 64), ("zstd", True, 64), ("per_step", False, 0)):
        out[name] = write_synthetic_run(base / name, default_run_config(), t, s, events=events,
                                        statuses=status, frame_id="car0", compress=compress, batch_steps=batch)
    return out


def _assert_same(a, b) -> None:
    assert set(a.topics) == set(b.topics)
    for topic in a.topics:
        ta, tb = a.topics[topic], b.topics[topic]
        assert np.array_equal(ta.log_time, tb.log_time), topic
        assert set(ta.fields) == set(tb.fields), topic
        for name in ta.fields:
            x, y = ta.fields[name], tb.fields[name]
            assert x.dtype == y.dtype and x.shape == y.shape, (topic, name, x.dtype, y.dtype, x.shape, y.shape)
            assert np.array_equal(x, y), (topic, name)


@pytest.mark.parametrize("name", ["plain", "zstd"])
def test_bulk_decoder_equals_rosbags(run_dirs, name):
    bulk = read_bag(run_dirs[name])
    ref = read_bag(run_dirs[name], bulk=False)
    _assert_same(bulk, ref)
    sensors = bulk.topics["/maglev/sensors"]
    assert sensors.n_bulk == N and sensors.n_fallback == 0
    assert ref.topics["/maglev/sensors"].n_fallback == N
    # values are what was written
    t, s = _signals(N)
    state = bulk.topics["/maglev/state"]
    assert np.array_equal(state["primary_displacement"][:, 0], s["y_p"])
    assert np.allclose(state.stamp, t, atol=1e-9)
    assert np.array_equal(sensors["air_gap"][:, 0], 0.01 + s["y_p"] - s["y_i"])
    assert set(sensors["header.frame_id"]) == {"car0"}
    assert bulk.run_config["design"] == "tr06_passive"
    assert bulk.warnings == []


def test_batched_and_per_step_bags_read_the_same(run_dirs):
    """A bag with the ground truth and loop status in batches (64 steps per message, the last
    one partial: 1500 = 23 x 64 + 28) reads as the same per-step arrays, dtypes and times as a
    bag with one PlantState / LoopStatus per step (decoded by the bulk CDR decoder)."""
    batched, per_step = read_bag(run_dirs["plain"]), read_bag(run_dirs["per_step"])
    assert "/maglev/state_batch" not in batched.topics and "/maglev/loop_status_batch" not in batched.topics
    for topic in ("/maglev/state", "/maglev/loop_status"):
        a, b = batched.topics[topic], per_step.topics[topic]
        assert len(a) == len(b) == N and a.msgtype == b.msgtype
        assert np.array_equal(a.log_time, b.log_time), topic
        assert set(a.fields) == set(b.fields), (topic, set(a.fields) ^ set(b.fields))
        for name in a.fields:
            x, y = a.fields[name], b.fields[name]
            assert x.dtype == y.dtype and x.shape == y.shape, (topic, name, x.dtype, y.dtype, x.shape, y.shape)
            assert np.array_equal(x, y), (topic, name)
    scan = scan_mcap(next(run_dirs["plain"].glob("*.mcap")))
    counts = {ch.topic: len(scan.positions.get(cid, [])) for cid, ch in scan.channels.items()}
    assert counts["/maglev/state_batch"] == counts["/maglev/loop_status_batch"] == 24
    assert "/maglev/state" not in counts
    assert batched.warnings == [] and per_step.warnings == []


def test_bulk_decoder_against_rosbags_deserialize_per_message(run_dirs):
    """The decoded arrays equal rosbags' deserialisation of each message."""
    scan = scan_mcap(next(run_dirs["per_step"].glob("*.mcap")))   # one LoopStatus per step
    store = maglev_typestore()
    cid = next(c for c, ch in scan.channels.items() if ch.topic == "/maglev/loop_status")
    dec = decode_messages(scan, cid, store, "maglev_msgs/msg/LoopStatus")
    for i in (0, 1, 96, 97, N - 1):
        msg = store.deserialize_cdr(scan.payload(cid, i), "maglev_msgs/msg/LoopStatus")
        assert dec.fields["step"][i] == msg.step
        assert dec.fields["primary_status"][i] == msg.primary_status
        assert dec.fields["primary_round_trip"][i] == msg.primary_round_trip
        assert dec.fields["deadline_missed"][i] == msg.deadline_missed
        assert dec.fields["header.stamp.nanosec"][i] == msg.header.stamp.nanosec


def test_layout_alignment_follows_cdr():
    store = maglev_typestore()
    T = store.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2), frame_id="ab")
    msg = T["maglev_msgs/msg/ActuatorCommand"](header=hdr, step=7, force=np.array([1.5, -2.0]))
    raw = bytes(store.serialize_cdr(msg, "maglev_msgs/msg/ActuatorCommand"))
    lay = compile_layout(store, "maglev_msgs/msg/ActuatorCommand", raw)
    off = {n: lay.dtype.fields[n][1] for n in lay.fields}
    # 4-byte encapsulation; sec@0 nanosec@4 frame_id len@8 "ab\0"@12..14; step aligned to 8 -> 16
    assert off["header.stamp.sec"] == 4 and off["header.stamp.nanosec"] == 8
    assert off["step"] == 4 + 16
    # force length u32 @24, doubles aligned to 8 -> 32
    assert off["force"] == 4 + 32 and lay.size == len(raw) == 4 + 32 + 16


def test_layout_change_falls_back_per_message(tmp_path):
    """Messages with another array length or frame_id are decoded one by one, values kept."""
    store = maglev_typestore()
    T = store.types
    path = tmp_path / "mixed"
    n1, n2 = 40, 15
    with RunBagWriter(path, topics=["/maglev/run_config", "/maglev/sensors"]) as w:
        for k in range(n1 + n2):
            width = 1 if k < n1 or k % 2 else 2
            frame = "" if k < n1 + 5 else "other"
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=k * 1000),
                                           frame_id=frame)
            vals = np.arange(width, dtype=float) + k
            w.write("/maglev/sensors", T["maglev_msgs/msg/SuspensionSensors"](
                header=hdr, step=k, air_gap=vals, magnet_acceleration=vals, body_acceleration=vals[:1],
                guideway_deflection=vals), k * 1000)
    bag = read_bag(path)
    s = bag.topics["/maglev/sensors"]
    n_changed = sum(1 for k in range(n1 + n2) if not (k < n1 or k % 2) or k >= n1 + 5)
    assert s.n_fallback == n_changed and s.n_bulk == n1 + n2 - n_changed
    assert s["air_gap"].shape == (n1 + n2, 2)
    assert np.isnan(s["air_gap"][0, 1]) and s["air_gap"][n1, 1] == n1 + 1.0
    assert np.array_equal(s["air_gap"][:, 0], np.arange(n1 + n2, dtype=float))
    assert list(s["header.frame_id"][n1 + 4: n1 + 6]) == ["", "other"]
    assert any("decoded one by one" in w for w in bag.warnings)
    ref = read_bag(path, bulk=False)
    assert np.array_equal(np.nan_to_num(ref.topics["/maglev/sensors"]["air_gap"], nan=-1),
                          np.nan_to_num(s["air_gap"], nan=-1))


def test_bare_mcap_and_missing_metadata(run_dirs, tmp_path):
    mcap = next(run_dirs["plain"].glob("*.mcap"))
    assert mcap.name == "plain_0.mcap"
    bare = read_bag(mcap)
    _assert_same(bare, read_bag(run_dirs["plain"]))
    d = tmp_path / "nometa"
    d.mkdir()
    shutil.copy(mcap, d / "x_0.mcap")
    bag = read_bag(d)
    assert len(bag.topics["/maglev/state"]) == N
    assert any("no metadata.yaml" in w for w in bag.warnings)


@pytest.mark.parametrize("name", ["plain", "zstd"])
def test_truncated_bag_keeps_every_complete_message(run_dirs, tmp_path, name):
    mcap = next(run_dirs[name].glob("*.mcap"))
    data = mcap.read_bytes()
    full = read_bag(mcap)
    counts = []
    for frac in (0.35, 0.5, 0.8, 0.95, 0.999):
        cut = int(len(data) * frac)
        f = tmp_path / f"cut_{frac}.mcap"
        f.write_bytes(data[:cut])
        bag = read_bag(f)
        assert not bag.complete
        assert any("file ends inside" in w and str(f) in w for w in bag.warnings), bag.warnings
        assert any("footer" in w for w in bag.warnings)
        n = len(bag.topics["/maglev/sensors"])
        counts.append(n)
        # a prefix of the full recording, decoded identically
        for topic, td in bag.topics.items():
            ref = full.topics[topic]
            k = len(td)
            for field in td.fields:
                assert np.array_equal(td.fields[field], ref.fields[field][:k]), (frac, topic, field)
    assert counts == sorted(counts) and counts[0] > 0 and counts[-1] == N
    # a cut inside a chunk: uncompressed, every complete record of it is recovered; zstd,
    # every complete compression block. Either way more than at the chunk's start.
    import struct
    pos, chunks = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            chunks.append((pos, pos + 9 + length))
        pos += 9 + length
    start, end = chunks[-1]
    n_at = {}
    for label, cut in (("start", start), ("mid", (start + end) // 2), ("end", end)):
        f = tmp_path / f"chunk_{label}.mcap"
        f.write_bytes(data[:cut])
        try:
            n_at[label] = len(read_bag(f).topics["/maglev/sensors"])
        except BagError as exc:  # cut before the first chunk: nothing in the file yet
            assert "cut short" in str(exc) and len(chunks) == 1
            n_at[label] = 0
    assert n_at["start"] < n_at["end"]
    if name == "plain":
        assert n_at["start"] < n_at["mid"] < n_at["end"]


def test_truncated_bag_still_analyses(run_dirs, tmp_path):
    from maglev_analysis import analyze_run

    data = next(run_dirs["plain"].glob("*.mcap")).read_bytes()
    f = tmp_path / "killed.mcap"
    f.write_bytes(data[: int(len(data) * 0.7)])
    result = analyze_run(f)
    lh = result.numbers["loop_health"]
    assert lh["actuators"]["primary"]["round_trip_s"]["count"] == len(result.bag.topics["/maglev/loop_status"])
    assert result.numbers["bag"]["complete"] is False
    assert result.numbers["bag"]["warnings"]


def test_foreign_and_corrupt_files(tmp_path):
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a bag\n")
    with pytest.raises(BagError, match=r"notes\.mcap: not an MCAP file.*magic"):
        read_bag(text)
    empty_dir = tmp_path / "empty"
    empty_dir.mkdir()
    with pytest.raises(BagError, match=r"empty: no \.mcap file"):
        read_bag(empty_dir)
    with pytest.raises(BagError, match="no such file"):
        read_bag(tmp_path / "missing")
    # a valid MCAP bag of another project
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    other = tmp_path / "other"
    with Writer(other, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/imu", "std_msgs/msg/String", typestore=store)
        w.write(c, 1, store.serialize_cdr(store.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    with pytest.raises(BagError, match=r"not a bag of this project.*'/imu'"):
        read_bag(other)
    # sqlite3 storage is named
    sq = tmp_path / "sq"
    sq.mkdir()
    (sq / "metadata.yaml").write_text("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n"
                                      "  relative_file_paths: [sq_0.db3]\n")
    with pytest.raises(BagError, match="storage 'sqlite3'"):
        read_bag(sq)
    # garbage after a valid magic
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x89MCAP0\r\n" + bytes(range(256)) * 4)
    with pytest.raises(BagError, match="junk.mcap"):
        read_bag(junk)


def test_unbatch_bag_writes_the_per_step_messages_byte_for_byte(run_dirs, tmp_path):
    """scripts/unbatch_bag.py: the batched bag's copy holds the same per-step PlantState /
    LoopStatus bytes as the bag written one message per step, and every other topic as it was."""
    import importlib.util

    from maglev_analysis.bag_reader import raw_messages

    spec = importlib.util.spec_from_file_location("unbatch_bag", Path(__file__).parents[1] / "scripts" / "unbatch_bag.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    out = tmp_path / "copy"
    assert script.main([str(run_dirs["plain"]), str(out)]) == 0
    assert script.main([str(run_dirs["plain"]), str(out)]) == 2          # exists: not overwritten
    assert script.main([str(tmp_path / "nothing"), str(tmp_path / "x")]) == 2
    copy, _ = raw_messages(out)
    want, _ = raw_messages(run_dirs["per_step"])
    assert {m.topic for m in copy} == {m.topic for m in want}
    for topic in ("/maglev/state", "/maglev/loop_status", "/maglev/sensors", "/maglev/events"):
        a = [(m.log_time, m.data) for m in copy if m.topic == topic]
        b = [(m.log_time, m.data) for m in want if m.topic == topic]
        assert len(a) == len(b) > 0 and a == b, topic

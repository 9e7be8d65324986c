"""Bags split like rosbag2 (``max_bag_size``, ``max_bag_duration``: maglev_sim.recording), read
as one run by every reader.

The numeric path writes one run twice, whole and split; the split bag's files, read in
order by each reader (the analysis's read_bag, the replay's bag_messages, unbatch_bag,
rosbags' AnyReader, mcap-ros2-support file by file), must give the whole bag's messages,
each exactly once, in its order. The recorder node splits the same way; SIGKILLed mid-run
(no metadata.yaml), what it flushed reads back in order.
"""
from __future__ import annotations

import json
import signal
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

import maglev_numeric.simulate as numeric
from maglev_analysis import read_bag
from maglev_analysis.bag_reader import raw_messages
from maglev_analysis.foxglove_bridge import bag_messages
from maglev_analysis.mcap_scan import scan_mcap
from maglev_analysis.step_rows import unbatch_bag
from maglev_bringup.graph_config import RunConfig, node_parameters
from maglev_sim import topics
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.recording import MESSAGE_OVERHEAD, split_file_name

from node_harness import NodeProcess, RosSession
from test_recorder_node import MODULE, sensor_msg, start_probe, state_batch, wait_acked, wait_readable

RUN = dict(scenario="roughness", duration=1.5)
MAX_BYTES = 120_000      # [B] a 1.5 s run's per-step bag is about 1 MB: 8 or more files
MAX_DURATION = 0.4       # [s] of bag time: a 1.5 s run in 4 files


SPLIT_KEYS = ("max_bag_size", "max_bag_duration")


def same_run(msgs: list[tuple]) -> list[tuple]:
    """The messages with /maglev/run_config's JSON as it is without the split bounds (the one
    message in which a split run differs from the whole: it names its settings)."""
    out = []
    for m in msgs:
        topic, data = m[0], m[2]
        if topic == topics.RUN_CONFIG:
            doc = json.loads(bytes(data)[8:].rstrip(b"\0"))
            for key in SPLIT_KEYS:
                doc["run"].pop(key)
            m = (*m[:2], json.dumps(doc, sort_keys=True).encode(), *m[3:])
        out.append(m)
    return out


def meta_of(bag: Path) -> dict:
    return yaml.safe_load((bag / "metadata.yaml").read_text(encoding="utf-8"))["rosbag2_bagfile_information"]


def ros2_messages(file: Path, topics: list[str] | None = None) -> list[tuple[str, int, bytes, object]]:
    """(topic, log time, bytes, decoded message) of every message of one MCAP file in its
    order, read and decoded with mcap-ros2-support."""
    with open(file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, m.log_time, bytes(m.data), msg)
                for _, ch, m, msg in reader.iter_decoded_messages(topics=topics, log_time_order=False)]


def file_messages(bag: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of every message, file after file in metadata.yaml's order."""
    out = []
    for rel in meta_of(bag)["relative_file_paths"]:
        out += [(t, ns, data) for t, ns, data, msg in ros2_messages(bag / rel) if msg is not None]
    return out


def whole_messages(bag: Path) -> list[tuple[str, int, bytes]]:
    (f,) = bag.glob("*.mcap")
    return [(t, ns, data) for t, ns, data, _ in ros2_messages(f)]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("split")
    cfg = RunConfig(**RUN)
    out = {"whole": base / "whole", "by_size": base / "by_size", "by_duration": base / "by_duration",
           "batched_whole": base / "bw", "batched_by_size": base / "bs"}
    numeric.simulate(cfg, bag=out["whole"])
    numeric.simulate(cfg.replace(max_bag_size=MAX_BYTES), bag=out["by_size"])
    numeric.simulate(cfg.replace(max_bag_duration=MAX_DURATION), bag=out["by_duration"])
    numeric.simulate(cfg.replace(bag_layout="batched"), bag=out["batched_whole"])
    numeric.simulate(cfg.replace(bag_layout="batched", max_bag_size=MAX_BYTES), bag=out["batched_by_size"])
    return out


def test_split_by_size_files_and_metadata_as_rosbag2(runs) -> None:
    bag = runs["by_size"]
    meta = meta_of(bag)
    names = meta["relative_file_paths"]
    assert len(names) >= 3 and names == [split_file_name(bag, i) for i in range(len(names))]
    assert sorted(p.name for p in bag.iterdir()) == sorted(names + ["metadata.yaml"])
    assert [f["path"] for f in meta["files"]] == names
    # per file: its count and time range are those of the messages in it (the mcap scanner's)
    biggest = 0
    for info in meta["files"]:
        scan = scan_mcap(bag / info["path"])
        assert scan.complete
        times = np.concatenate([t for t in scan.log_times.values() if len(t)])
        assert info["message_count"] == len(times)
        assert info["starting_time"]["nanoseconds_since_epoch"] == times.min()
        assert info["duration"]["nanoseconds"] == times.max() - times.min()
        biggest = max(biggest, max(len(scan.payload(c, i)) for c, p in scan.positions.items() for i in range(len(p))))
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"]
    whole = meta_of(runs["whole"])
    assert meta["message_count"] == whole["message_count"]
    count = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert count == {t["topic_metadata"]["name"]: t["message_count"] for t in whole["topics_with_message_count"]}
    assert meta["starting_time"] == whole["starting_time"] and meta["duration"] == whole["duration"]
    # every file but the last reached the bound before the next began; none passed it by more
    # than one message and its summary (schemas, channels, indexes: under 32 kB here)
    sizes = [(bag / n).stat().st_size for n in names]
    assert all(s >= MAX_BYTES for s in sizes[:-1]), sizes
    assert all(s < MAX_BYTES + biggest + MESSAGE_OVERHEAD + 32_000 for s in sizes), sizes


def test_split_by_duration_starts_a_file_per_interval_of_bag_time(runs) -> None:
    meta = meta_of(runs["by_duration"])
    files = meta["files"]
    assert len(files) == 4    # 1.5 s in 0.4 s files
    limit = int(MAX_DURATION * 1e9)
    starts = [f["starting_time"]["nanoseconds_since_epoch"] for f in files]
    assert all(f["duration"]["nanoseconds"] < limit for f in files), files
    # the first message at or past the bound opened the next file: the next file begins at
    # least MAX_DURATION after this one's start, within one control period (1 ms) of it
    for a, b in zip(starts, starts[1:]):
        assert limit <= b - a <= limit + 1_000_000, (a, b)


@pytest.mark.parametrize("name", ["by_size", "by_duration"])
def test_mcap_ros2_reads_the_files_in_order_giving_every_message_once(runs, name: str) -> None:
    """The split files, one after the other, are the whole bag message for message."""
    whole, split = whole_messages(runs["whole"]), file_messages(runs[name])
    assert len(split) == len(whole)
    assert same_run(split) == same_run(whole)


@pytest.mark.parametrize("name", ["by_size", "by_duration"])
def test_anyreader_reads_the_split_bag_as_one(runs, name: str) -> None:
    store = maglev_typestore()

    def read(bag: Path) -> list[tuple[str, int, bytes]]:
        with AnyReader([bag], default_typestore=store) as r:
            return [(c.topic, t, bytes(raw)) for c, t, raw in r.messages()]
    whole, split = read(runs["whole"]), read(runs[name])
    assert len(split) == len(whole) and sorted(same_run(split)) == sorted(same_run(whole))


@pytest.mark.parametrize("name", ["by_size", "by_duration"])
def test_the_analysis_and_the_replay_read_the_split_bag_as_one(runs, name: str) -> None:
    whole, split = read_bag(runs["whole"]), read_bag(runs[name])
    assert len(split.files) >= 3 and split.complete and not split.warnings, split.warnings
    assert set(split.topics) == set(whole.topics)
    assert {k: v for k, v in split.run_config["run"].items() if k not in SPLIT_KEYS} == \
        {k: v for k, v in whole.run_config["run"].items() if k not in SPLIT_KEYS}
    for topic, data in whole.topics.items():
        if topic == topics.RUN_CONFIG:
            continue
        got = split.topics[topic]
        np.testing.assert_array_equal(got.log_time, data.log_time, err_msg=topic)
        for field, values in data.fields.items():
            np.testing.assert_array_equal(got.fields[field], values, err_msg=f"{topic} {field}")
    steps = split.topics[topics.STATE]["step"]
    assert steps.tolist() == list(range(1, 1501))    # every step once (the state after it)
    w_schemas, w_msgs, _ = bag_messages(runs["whole"])
    s_schemas, s_msgs, warnings = bag_messages(runs[name])
    assert not warnings and s_schemas == w_schemas
    swap = [(t, topic, d) for topic, t, d in same_run([(topic, t, d) for t, topic, d in s_msgs])]
    wawp = [(t, topic, d) for topic, t, d in same_run([(topic, t, d) for t, topic, d in w_msgs])]
    assert len(s_msgs) == len(w_msgs) and sorted(swap) == sorted(wawp)   # at equal times: the order recorded
    assert [t for t, _, _ in s_msgs] == [t for t, _, _ in w_msgs]


def test_unbatch_bag_copies_a_split_batched_bag_as_the_whole(runs, tmp_path: Path) -> None:
    assert len(meta_of(runs["batched_by_size"])["relative_file_paths"]) >= 3
    c_split, w_split = unbatch_bag(runs["batched_by_size"], tmp_path / "a")
    c_whole, _ = unbatch_bag(runs["batched_whole"], tmp_path / "b")
    assert not w_split and c_split == c_whole and c_split[topics.STATE] == 1500
    got, _ = raw_messages(tmp_path / "a")
    want, _ = raw_messages(tmp_path / "b")
    assert same_run([(m.topic, m.log_time, m.data) for m in got]) == \
        same_run([(m.topic, m.log_time, m.data) for m in want])


def test_without_metadata_the_files_are_taken_in_their_numbers_order(runs, tmp_path: Path) -> None:
    """A bag whose metadata.yaml is gone, with more than 10 files (``_10`` sorts after ``_9``):
    read_bag and the replay take the files by number, every step once."""
    bag = tmp_path / "bag"
    numeric.simulate(RunConfig(**RUN).replace(max_bag_size=60_000), bag=bag)
    names = meta_of(bag)["relative_file_paths"]
    assert len(names) > 10
    want = read_bag(bag)
    (bag / "metadata.yaml").unlink()
    got = read_bag(bag)
    assert [f.name for f in got.files] == names
    assert any("metadata.yaml" in w for w in got.warnings)
    for topic, data in want.topics.items():
        np.testing.assert_array_equal(got.topics[topic].log_time, data.log_time, err_msg=topic)
    assert got.topics[topics.STATE]["step"].tolist() == list(range(1, 1501))
    assert len(bag_messages(bag)[1]) == len(bag_messages(runs["whole"])[1])


def test_split_bounds_are_run_parameters_given_to_the_recorder() -> None:
    cfg = RunConfig(max_bag_size=5_000_000, max_bag_duration=60.0)
    rec = node_parameters(cfg, bag_path="/x/bag")[topics.NODE_NAMES["recorder"]]["ros__parameters"]
    assert rec["max_bag_size"] == 5_000_000 and rec["max_bag_duration"] == 60.0


def test_recorder_splits_and_sigkill_leaves_the_flushed_files_readable_in_order(ros_domain: int,
                                                                                  tmp_path: Path) -> None:
    """The recorder with a 16 kB bound (its header: about 7 kB): a stream of sensors and state batches (per_step layout,
    so write and write_many both split) fills three files or more; SIGKILLed, it leaves no
    metadata.yaml, every closed file whole and the open one read up to its last flush: the
    analysis reads the steps in order, each once; mcap-ros2-support reads the closed files."""
    bag = tmp_path / "bag"
    n_a, n_b = 150, 60
    with NodeProcess(MODULE, {"bag_path": str(bag), "flush_period": 0.3, "max_bag_size": 16_000}, tmp_path) as rec, \
            RosSession() as s:
        probe = start_probe(s)
        for k in range(n_a):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
            if k % 3 == 2:
                probe.pubs[topics.STATE_BATCH].publish(state_batch([k - 2, k - 1, k]))
        wait_readable(s, bag, {topics.SENSORS: n_a, topics.STATE: n_a})
        for k in range(n_a, n_a + n_b):      # probably still in memory when killed
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        wait_acked(probe, topics.SENSORS)
        rec.send_signal(signal.SIGKILL)
        assert rec.wait(timeout=10) == -signal.SIGKILL

    files = sorted(bag.glob("*.mcap"), key=lambda f: int(f.stem.rsplit("_", 1)[1]))
    assert not (bag / "metadata.yaml").exists() and len(files) >= 3
    assert [f.name for f in files] == [split_file_name(bag, i) for i in range(len(files))]
    b = read_bag(bag)
    assert not b.complete and [f.name for f in b.files] == [f.name for f in files]
    n = len(b.topics[topics.SENSORS])
    assert n_a <= n <= n_a + n_b
    assert b.topics[topics.SENSORS]["step"].tolist() == list(range(n))     # in order, each once
    assert b.topics[topics.STATE]["step"].tolist() == list(range(n_a))
    seen: list[int] = []
    for f in files[:-1]:                     # closed by the split: whole MCAP files
        assert scan_mcap(f).complete
        seen += [msg.step for _, _, _, msg in ros2_messages(f, [topics.SENSORS])]
    assert seen == list(range(len(seen))) and 0 < len(seen) <= n


def test_recorder_closes_a_split_bag_with_metadata_listing_every_file(ros_domain: int, tmp_path: Path) -> None:
    """SIGINT: the split bag closed, metadata.yaml lists the files with the published counts,
    rosbags' AnyReader reads every message once."""
    bag = tmp_path / "bag"
    n_s = 200
    with NodeProcess(MODULE, {"bag_path": str(bag), "max_bag_size": 12_000}, tmp_path) as rec, RosSession() as s:
        probe = start_probe(s)
        for k in range(n_s):
            probe.pubs[topics.SENSORS].publish(sensor_msg(k))
        # written, not only acknowledged: a loaded recorder may still hold acknowledged samples in
        # its reader's history when the signal comes (seen in a CI run: one file, the rest unread)
        wait_readable(s, bag, {topics.SENSORS: n_s})
        rec.send_signal(signal.SIGINT)
        assert rec.wait(timeout=20) == 130, rec.stderr()
    meta = meta_of(bag)
    assert len(meta["relative_file_paths"]) >= 3
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    assert counts[topics.SENSORS] == n_s    # and its own /diagnostics and node_ready
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == sum(counts.values())
    with AnyReader([bag], default_typestore=maglev_typestore()) as r:
        sensors = [c for c in r.connections if c.topic == topics.SENSORS]
        steps = [r.deserialize(raw, c.msgtype).step for c, _, raw in r.messages(connections=sensors)]
    assert steps == list(range(n_s))


def _write_one_and_many(tmp_path: Path, store, names: list[str], times: list[int], data: list[bytes],
                        max_duration: float) -> None:
    """The same messages into tmp_path/one/bag through SafeBagWriter.write, one at a time, and
    into tmp_path/many/bag through write_many, split every ``max_duration`` s of bag time."""
    from maglev_sim.recording import SafeBagWriter

    for how in ("one", "many"):
        (tmp_path / how).mkdir()
        with SafeBagWriter(tmp_path / how / "bag", topics.TOPIC_TYPES, store, flush_period=1e9,
                           max_duration=max_duration) as w:
            if how == "one":
                for topic, t, d in zip(names, times, data):
                    w.write(topic, t, d)
            else:
                w.write_many(names, times, data)


def test_write_many_writes_the_bytes_rosbags_writes_message_by_message(tmp_path: Path) -> None:
    """SafeBagWriter.write_many stores its records in one loop (maglev_sim.recording._store_messages);
    the files must be byte for byte what rosbags' McapWriter.write gives called per message
    (SafeBagWriter.write), chunks closed and files split at the same messages."""
    rng = np.random.default_rng(5)
    data = [bytes(rng.integers(0, 256, int(rng.integers(40, 3000)), dtype=np.uint8)) for _ in range(3000)]
    names = [(topics.SENSORS, topics.PRIMARY_COMMAND, topics.EVENTS)[i % 3] for i in range(len(data))]
    times = sorted(int(x) for x in rng.integers(0, 10**10, len(data)))
    store = maglev_typestore()
    _write_one_and_many(tmp_path, store, names, times, data, max_duration=3.0)
    one, many = sorted((tmp_path / "one" / "bag").iterdir()), sorted((tmp_path / "many" / "bag").iterdir())
    assert [f.name for f in one] == [f.name for f in many] and len(one) >= 4     # 3 s splits of 10 s, metadata
    for a, b in zip(one, many):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_topic_written_late_does_not_split_the_bag_at_every_message(tmp_path: Path) -> None:
    """A recorder that lags on one topic writes its messages long after newer ones of the
    others (the soak's starved recorder: 100 s of bag time behind). The bag's time is the
    latest log time written, so the late messages go into the open file: a file per 60 s of
    it (5 for 300 s), not a file at each late message as when a file's age was measured from
    its oldest message (the old rule: hundreds of files here); every message once, and the
    same files through write and write_many."""
    store = maglev_typestore()
    names, times = [], []
    for i in range(3000):                      # sensors at 10 Hz over 0-300 s ...
        names.append(topics.SENSORS)
        times.append(i * 100_000_000)
        if i >= 1000:                          # ... events 100 s behind them
            names.append(topics.EVENTS)
            times.append((i - 1000) * 100_000_000)
    data = [bytes([k % 251]) * 48 for k in range(len(times))]
    _write_one_and_many(tmp_path, store, names, times, data, max_duration=60.0)
    bag = tmp_path / "one" / "bag"
    meta = meta_of(bag)
    assert [f["path"] for f in meta["files"]] == [split_file_name(bag, k) for k in range(5)]
    assert sum(f["message_count"] for f in meta["files"]) == len(data)
    def raw(file: Path) -> list[tuple[str, int]]:
        with open(file, "rb") as fh:
            return [(ch.topic, m.log_time) for _, ch, m in make_reader(fh).iter_messages(log_time_order=False)]

    per_file = [raw(bag / f["path"]) for f in meta["files"]]
    assert sorted(x for f in per_file for x in f) == sorted(zip(names, times))
    # each file opened at a bag time 60 s after the previous one: its first sensor sample
    sensor_first = [min(t for topic, t in f if topic == topics.SENSORS) for f in per_file]
    assert sensor_first == [k * 60_000_000_000 for k in range(5)]
    one, many = sorted(bag.iterdir()), sorted((tmp_path / "many" / "bag").iterdir())
    assert [f.name for f in one] == [f.name for f in many]
    for a, b in zip(one, many):
        assert a.read_bytes() == b.read_bytes(), a.name

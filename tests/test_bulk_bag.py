"""The numeric path's bag written in bulk (maglev_numeric.bag_output) is the bag the plant's
per-message LoopOutput writes, message for message, in either layout; every reader of the
project (and rosbags, mcap, mcap-ros2-support where installed) reads each topic in time order.

References: the bag written through maglev_sim.loop_output.LoopOutput, one message at a time
with the per-message encoder (what the plant node publishes), and for the per-step layout
that bag's batches expanded by maglev_analysis.step_rows.unbatch_bag (the per-message
encoder again, row by row).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

import maglev_numeric.simulate as numeric
from maglev_analysis import read_bag
from maglev_analysis.bag_reader import raw_messages
from maglev_analysis.foxglove_bridge import bag_messages
from maglev_analysis.mcap_scan import scan_mcap
from maglev_analysis.step_rows import unbatch_bag
from maglev_bringup.graph_config import RunConfig
from maglev_sim import topics
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.plant_setup import build_output

CASES = {
    # 2-DOF, the scalar plant and laws; 2,500 steps: three chunks and a partial one
    "roughness": dict(scenario="roughness", duration=2.5, fade_in=0.2, start_time=0.0, seed=4),
    # a 2 x 3 semi-active consist, batches of 7 (the last one partial), /clock every 3rd step
    "consist": dict(design="active_primary_semiactive_secondary", scenario="roughness", duration=1.1, fade_in=0.1,
                    start_time=0.0, cars=2, magnets_per_car=3, semi_active=True, batch_steps=7, clock_every=3),
    # the flexible guideway: the loaded spans change along the line (ragged rows), /maglev/guideway
    "flexible": dict(design="active_primary_semiactive_secondary", scenario="crossing", guideway="single_span",
                     spans=2, duration=0.6),
    # NaN samples the primary refuses (no command for those steps: gaps in its topic), a sample
    # missing, commands dropped and corrupted: events all along the run
    "faults": dict(design="active_primary_semiactive_secondary", scenario="step", duration=0.5, start_time=0.05,
                   faults=[{"kind": "sensor_dropout", "channel": "air_gap", "mode": "nan", "start": 100, "end": 110},
                           {"kind": "sensor_dropout", "channel": "air_gap", "mode": "no_sample", "start": 200,
                            "end": 204},
                           {"kind": "command_drop", "controller": "secondary", "start": 300, "end": 305},
                           {"kind": "command_corrupt", "controller": "primary", "mode": "length", "start": 350,
                            "end": 351}]),
}


def per_message_output(setup, writer, messages, source, state, sensors, bag_layout):
    """The plant node's LoopOutput writing into the bag one message at a time (the reference)."""
    out = build_output(setup, writer.write, messages, source)
    out.drain = lambda: None
    return out


def by_topic(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    """(log time, bytes) of every message, per topic, in the file's order (the MCAP scanner)."""
    scan = scan_mcap(next(Path(path).glob("*.mcap")))
    out: dict[str, list[tuple[int, bytes]]] = {}
    for cid, ch in scan.channels.items():
        times = scan.log_times.get(cid, [])
        out[ch.topic] = [(int(times[i]), bytes(scan.payload(cid, i))) for i in range(len(times))]
    return {t: v for t, v in out.items() if v}


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, dict[str, Path]]:
    """Every case as the per-message reference (batched), in bulk batched and in bulk per step."""
    base = tmp_path_factory.mktemp("bulk")
    out: dict[str, dict[str, Path]] = {}
    for name, kw in CASES.items():
        cfg = RunConfig(**kw, bag_layout="batched")
        paths = {"reference": base / f"{name}_ref", "batched": base / f"{name}_batched",
                 "per_step": base / f"{name}_per_step"}
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(numeric, "bulk_output", per_message_output)
            numeric.simulate(cfg, bag=paths["reference"])
        numeric.simulate(cfg, bag=paths["batched"])
        numeric.simulate(cfg.replace(bag_layout="per_step"), bag=paths["per_step"])
        out[name] = paths
    return out


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_bulk_bag_holds_the_per_message_bag_message_for_message(bags, case: str) -> None:
    ref, got = by_topic(bags[case]["reference"]), by_topic(bags[case]["batched"])
    assert set(got) == set(ref)
    for topic in ref:
        assert len(got[topic]) == len(ref[topic]), topic
        assert got[topic] == ref[topic], f"{topic}: the bytes or log times differ"
    if case == "faults":   # the case can fail: gaps and events are there
        steps = [LoopMessages().typestore.deserialize_cdr(d, "maglev_msgs/msg/ActuatorCommand").step
                 for _, d in ref[topics.PRIMARY_COMMAND]]
        assert 105 not in steps and len(steps) < 500 and len(ref[topics.EVENTS]) > 5
    if case == "flexible":
        assert len(ref[topics.GUIDEWAY]) == len(ref[topics.SENSORS]) == 600   # one per step


@pytest.mark.parametrize("case", sorted(CASES))
def test_the_per_step_bag_holds_the_batches_rows(bags, case: str, tmp_path) -> None:
    """The per-step layout: the batches' rows as unbatch_bag writes them (per message), the
    other topics as in the batched bag; no batch topic in the file."""
    unbatch_bag(bags[case]["reference"], tmp_path / "unbatched")
    ref, got = by_topic(tmp_path / "unbatched"), by_topic(bags[case]["per_step"])
    assert set(got) == set(ref) and not set(got) & set(topics.BATCHED)
    for topic in ref:
        if topic == topics.RUN_CONFIG:   # it names the run's bag_layout
            continue
        assert got[topic] == ref[topic], f"{topic}: the bytes or log times differ"
    n_state = len(got[topics.STATE])
    assert n_state == len(got[topics.LOOP_STATUS]) and n_state >= 300
    unbatch_bag(bags[case]["per_step"], tmp_path / "again")   # a per-step bag: copied as it is
    assert by_topic(tmp_path / "again") == got


def test_the_run_finished_event_and_metadata_are_the_per_message_bags(bags) -> None:
    """run_finished names what the plant publishes (the batches, as in the graph); metadata.yaml
    counts every message of each topic and has the reference's time range."""
    def meta(path: Path) -> dict:
        return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for case, paths in bags.items():
        ref, per_step = meta(paths["reference"]), meta(paths["per_step"])
        assert per_step["duration"] == ref["duration"] and per_step["starting_time"] == ref["starting_time"]
        for path in paths.values():
            m = meta(path)
            counts = {t["topic_metadata"]["name"]: t["message_count"] for t in m["topics_with_message_count"]}
            held = {t: len(v) for t, v in by_topic(path).items()}
            assert {t: n for t, n in counts.items() if n} == held, (case, path.name)
            assert m["message_count"] == sum(held.values())
        events = {p: [e for e in read_bag(p).topics[topics.EVENTS]["code"]] for p in paths.values()}
        assert all(ev[-1] == "run_finished" for ev in events.values()), case
        finished = [read_bag(p).topics[topics.EVENTS]["detail"][-1] for p in paths.values()]
        assert finished[0] == finished[1] == finished[2], case


@pytest.mark.parametrize("case", sorted(CASES))
def test_every_reader_gives_each_topic_in_time_order(bags, case: str) -> None:
    """The project's reader, rosbags' AnyReader, the mcap reader (file order and log-time
    order), view_bag's loader and replay's raw reader, on both layouts: each topic's messages
    in nondecreasing log time, and the same messages whichever reader."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    for layout in ("batched", "per_step"):
        path = bags[case][layout]
        want = by_topic(path)
        for topic, msgs in want.items():
            times = [t for t, _ in msgs]
            assert times == sorted(times), (layout, topic)
        with AnyReader([path]) as reader:
            got: dict[str, list] = {}
            for conn, t, raw in reader.messages():
                got.setdefault(conn.topic, []).append((t, bytes(raw)))
        assert got == want, layout
        for in_order in (False, True):
            with open(next(path.glob("*.mcap")), "rb") as f:
                got = {}
                for _, ch, m in make_reader(f).iter_messages(log_time_order=in_order):
                    got.setdefault(ch.topic, []).append((m.log_time, m.data))
            assert got == want, (layout, in_order)
        raw, _ = raw_messages(path)
        got = {}
        for m in raw:
            got.setdefault(m.topic, []).append((m.log_time, m.data))
        assert got == want, layout
        _, played, _ = bag_messages(path)   # scripts/view_bag.py: what Foxglove is sent
        shown = {}
        for t, topic, data in played:
            shown.setdefault(topic, []).append((t, data))
        for topic in want:
            assert shown[topic] == want[topic], (layout, topic)
    a, b = read_bag(bags[case]["batched"]), read_bag(bags[case]["per_step"])
    assert a.warnings == [] and b.warnings == []
    for topic in (topics.STATE, topics.LOOP_STATUS):
        assert np.array_equal(a.topics[topic].log_time, b.topics[topic].log_time)
        for name, col in a.topics[topic].fields.items():
            np.testing.assert_array_equal(b.topics[topic][name], col, err_msg=f"{topic}.{name}")


def test_mcap_ros2_support_decodes_each_topic_in_time_order(bags) -> None:
    """mcap-ros2-support (Foxglove's Python decoder of the bag's ros2msg schemas), where installed."""
    reader_mod = pytest.importorskip("mcap_ros2.reader")
    path = bags["consist"]["per_step"]
    seen: dict[str, list[int]] = {}
    for msg in reader_mod.read_ros2_messages(str(next(path.glob("*.mcap")))):
        seen.setdefault(msg.channel.topic, []).append(msg.log_time_ns)
        if msg.channel.topic == topics.STATE:
            assert len(msg.ros_msg.primary_displacement) == 6 and len(msg.ros_msg.secondary_velocity) == 2
    assert {t: len(v) for t, v in seen.items()} == {t: len(v) for t, v in by_topic(path).items()}
    assert all(v == sorted(v) for v in seen.values())


def test_a_batch_that_is_not_one_is_refused_by_name() -> None:
    m = LoopMessages()
    with pytest.raises(ValueError, match=r"/maglev/state_batch: not a readable maglev_msgs/msg/PlantStateBatch"):
        m.batch_rows(topics.STATE_BATCH, b"\x00\x01\x00\x00\x01")
    fields = {"step": [1, 2], "stamp_sec": [0], "stamp_nanosec": [0, 1], **{n: [0.0, 0.0] for n in (
        "primary_status", "secondary_status", "primary_round_trip", "secondary_round_trip", "step_wall_time")},
        "deadline_missed": [False, False]}
    fields["stamp_sec"] = [0, 0]
    data = m.status_batch({**fields, "primary_status": [0, 1], "secondary_status": [0, 0], "step_wall_time": [0.0]})
    with pytest.raises(ValueError, match="LoopStatusBatch.step_wall_time: 1 values, expected 2"):
        m.batch_rows(topics.LOOP_STATUS_BATCH, data)

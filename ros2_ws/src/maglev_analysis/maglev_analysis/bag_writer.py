"""Write bags in the recorder's layout with rosbags (for tests, the benchmark, examples).

Layout: a rosbag2 directory with metadata.yaml and ``<name>_0.mcap`` (rosbag2 version 9,
MCAP storage, CDR, ros2msg schemas), topics as in :data:`.bag_reader.TOPIC_TYPES`.
``write_synthetic_run`` turns sampled signals into a complete run (sensors, state,
commands, loop status, events, clock, run config) so an analysis has a known answer.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .bag_reader import RUN_CONFIG_FORMAT, RUN_CONFIG_TOPIC, TOPIC_TYPES
from maglev_sim import topics as names
from maglev_sim.loop_messages import (SENSORS_TYPE, STATE_BATCH_TYPE, STATUS_BATCH_TYPE, LoopMessages,
                                      header_of_stamp)
from maglev_sim.step_batch import DEFAULT_BATCH_STEPS, stamp_parts
from maglev_sim.topics import BATCHED, TOPIC_TYPES as RECORDED_TOPICS
from maglev_sim.recording import rename_to_rosbag2_layout
from maglev_sim.msg_types import maglev_typestore

class RunBagWriter:
    """Context manager writing one rosbag2/MCAP run directory named like the recorder's.

    ``write(topic, msg, t_ns)`` serialises a rosbags message object; ``write_raw`` takes
    CDR bytes. On exit ``<dir>/<dir>.mcap`` (rosbags' name) becomes ``<dir>_0.mcap``.
    """

    def __init__(self, path: str | Path, typestore=None, topics: Sequence[str] | None = None,
                 compress: bool = False) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        self.path = Path(path)
        self.store = typestore or maglev_typestore()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._topics = list(topics or TOPIC_TYPES)
        self._conns: dict[str, Any] = {}

    def __enter__(self) -> "RunBagWriter":
        self._writer.open()
        for topic in self._topics:
            self._conns[topic] = self._writer.add_connection(topic, TOPIC_TYPES[topic],
                                                             typestore=self.store)
        return self

    def msg(self, typename: str, **fields: Any):
        """Build a message object of ``typename`` (a TOPIC_TYPES value)."""
        return self.store.types[typename](**fields)

    def write(self, topic: str, msg: Any, t_ns: int) -> None:
        self._writer.write(self._conns[topic], int(t_ns),
                           self.store.serialize_cdr(msg, TOPIC_TYPES[topic]))

    def write_raw(self, topic: str, data: bytes | memoryview, t_ns: int) -> None:
        self._writer.write(self._conns[topic], int(t_ns), data)

    def __exit__(self, *exc: Any) -> None:
        self._writer.close()
        if exc[0] is None:
            rename_to_rosbag2_layout(self.path)


#: signals with one column per car (the others: per magnet, or per secondary link for f_s)
PER_CAR_SIGNALS = ("y_s", "v_s", "a_s")


def default_run_config(**overrides: Any) -> dict[str, Any]:
    """A run config in the recorder's format with the TR06 passive vehicle."""
    from maglev_sim.parameters import load_study_parameters

    study = load_study_parameters()
    config: dict[str, Any] = {
        "format": RUN_CONFIG_FORMAT, "design": "tr06_passive",
        "vehicle": study.vehicle.as_dict(), "primary_control": None, "secondary_control": None,
        "scenario": {"kind": "step", "amplitude": 0.01, "start_time": 0.1, "frequency": 1.0,
                     "width": 0.1, "roughness": study.roughness.as_dict(), "seed": 1},
        "control_period": 0.001, "duration": 2.0, "mode": "lockstep",
        "nominal_air_gap": 0.01, "n_magnets": 1, "n_cars": 1,
    }
    config.update(overrides)
    return config


def write_synthetic_run(path: str | Path, config: Mapping[str, Any], t: np.ndarray,
                        signals: Mapping[str, np.ndarray],
                        round_trip: np.ndarray | None = None,
                        statuses: Mapping[str, np.ndarray] | None = None,
                        events: Sequence[tuple[float, int, str, str]] = (),
                        frame_id: str = "", compress: bool = False,
                        topics: Sequence[str] | None = None, batch_steps: int = DEFAULT_BATCH_STEPS) -> Path:
    """Write a complete run from sampled signals.

    Args:
        t: sample times [s] (simulated time; header.stamp and log time).
        signals: any of y_i, v_i, y_p, v_p, y_s, v_s [m, m/s], a_p, a_s [m/s^2],
            f_p, f_s [N]; missing ones are zero. A 1-D array is one magnet / car; an
            (n, k) array gives k columns: per magnet (y_i, v_i, y_p, v_p, a_p, f_p and the
            per-link f_s: k = M*N) or per car (y_s, v_s, a_s: k = M), indexed as in
            ``maglev_sim.consist`` (magnet j = car * N + n). Missing signals get the
            widths of ``config['n_magnets']`` / ``config['n_cars']`` (default 1).
        round_trip: primary/secondary round trip [s] per sample (default 1e-4 s).
        statuses: "primary"/"secondary" LoopStatus codes per sample (default OK).
        events: (time [s], level, code, detail) RunEvent messages.
        topics: write only these topics (default all; the run config is always written).
            ``/maglev/state`` and ``/maglev/loop_status`` stand for their batch topics.
        batch_steps: rows per state / loop-status batch message, as the plant's parameter
            (maglev_sim.step_batch); 0 writes one PlantState / LoopStatus per step, the format
            of bags recorded before batching.
    Returns:
        The run directory.
    """
    path = Path(path)
    n = len(t)
    widths = {"magnet": int(config.get("n_magnets") or 1), "car": int(config.get("n_cars") or 1)}
    s: dict[str, np.ndarray] = {}
    for k in ("y_i", "v_i", "y_p", "v_p", "y_s", "v_s", "a_p", "a_s", "f_p", "f_s"):
        width = widths["car" if k in PER_CAR_SIGNALS else "magnet"]
        x = np.asarray(signals[k], dtype=float) if k in signals else np.zeros((n, width))
        s[k] = x.reshape(n, -1)
    rt = np.full(n, 1e-4) if round_trip is None else np.asarray(round_trip, float)
    st = statuses or {}
    st_p = np.asarray(st.get("primary", np.zeros(n, np.uint8)), np.uint8)
    st_s = np.asarray(st.get("secondary", np.zeros(n, np.uint8)), np.uint8)
    gap0 = float(config.get("nominal_air_gap", 0.0))
    wanted = set(RECORDED_TOPICS if topics is None else topics) | {RUN_CONFIG_TOPIC}
    for batch, per_step in BATCHED.items():   # either name stands for the format batch_steps says
        if per_step in wanted or batch in wanted:
            wanted -= {per_step, batch}
            wanted.add(per_step if batch_steps == 0 else batch)
    with RunBagWriter(path, compress=compress, topics=[t for t in TOPIC_TYPES if t in wanted]) as w:
        m = LoopMessages(w.store)

        def put(topic: str, data: bytes, ns: int) -> None:
            if topic in wanted:
                w.write_raw(topic, data, ns)
        t0 = int(round(float(t[0]) * 1e9)) if n else 0
        w.write_raw(names.RUN_CONFIG, m.string(json.dumps(dict(config))), t0)
        ev = sorted(events)
        j = 0
        for k in range(n):
            tk = float(t[k])
            ns = int(round(tk * 1e9))
            sec, nsec = stamp_parts(tk)
            while j < len(ev) and ev[j][0] <= tk:
                et, level, code, detail = ev[j]
                put(names.EVENTS, m.event(k, et, level, "synthetic", code, detail, frame_id=frame_id), int(round(et * 1e9)))
                j += 1
            row = {name: np.ascontiguousarray(s[key][k], dtype=np.float64) for name, key in _STATE_SIGNALS.items()}
            put(names.CLOCK, m.clock(tk), ns)
            put(names.SENSORS, m.encode(SENSORS_TYPE, {
                **header_of_stamp(sec, nsec, frame_id), "step": k, "air_gap": gap0 + s["y_p"][k] - s["y_i"][k],
                "magnet_acceleration": np.ascontiguousarray(s["a_p"][k], np.float64),
                "body_acceleration": np.ascontiguousarray(s["a_s"][k], np.float64),
                "guideway_deflection": row["guideway_displacement"]}), ns)
            for channel, key in (("primary", "f_p"), ("secondary", "f_s")):
                put(names.COMMAND_TOPICS[channel], m.command(k, sec, nsec, np.ascontiguousarray(s[key][k], np.float64),
                                                              frame_id), ns)
            if batch_steps:
                if (k + 1) % batch_steps == 0 or k == n - 1:
                    _put_batches(put, m, s, st_p, st_s, rt, t, k - k % batch_steps, k + 1, frame_id)
                continue
            put(names.STATE, m.plant_state(k, sec, nsec, row, frame_id), ns)   # rigid guideway
            put(names.LOOP_STATUS, m.loop_status(k, sec, nsec, {
                "primary_status": int(st_p[k]), "secondary_status": int(st_s[k]),
                "primary_round_trip": float(rt[k]), "secondary_round_trip": float(rt[k]),
                "step_wall_time": 1e-5, "deadline_missed": False}, frame_id), ns)
    return path


#: PlantState array -> the synthetic signal it holds (the commands and the realised forces alike)
_STATE_SIGNALS = {"guideway_displacement": "y_i", "guideway_velocity": "v_i", "primary_displacement": "y_p",
                  "primary_velocity": "v_p", "secondary_displacement": "y_s", "secondary_velocity": "v_s",
                  "primary_force_command": "f_p", "primary_force": "f_p", "secondary_force_command": "f_s",
                  "secondary_force": "f_s"}


def _put_batches(put: Any, m: LoopMessages, s: dict[str, np.ndarray], st_p: np.ndarray, st_s: np.ndarray,
                 rt: np.ndarray, t: np.ndarray, k0: int, k1: int, frame_id: str) -> None:
    """Steps k0..k1-1 as one PlantStateBatch and one LoopStatusBatch (the plant's layout)."""
    rows = np.arange(k0, k1, dtype=np.uint64)
    stamps = [stamp_parts(float(x)) for x in t[k0:k1]]
    sec = np.array([a for a, _ in stamps], dtype=np.int32)
    nsec = np.array([b for _, b in stamps], dtype=np.uint32)
    ns = int(sec[-1]) * 1_000_000_000 + int(nsec[-1])
    head = header_of_stamp(int(sec[-1]), int(nsec[-1]), frame_id)
    f = lambda x: np.ascontiguousarray(x[k0:k1], dtype=np.float64).ravel()  # noqa: E731
    state = {name: f(s[key]) for name, key in _STATE_SIGNALS.items()}
    put(names.STATE_BATCH, m.encode(STATE_BATCH_TYPE, {
        **head, "n_magnets": s["y_p"].shape[1], "n_cars": s["y_s"].shape[1], "n_links": s["f_s"].shape[1],
        "step": rows, "stamp_sec": sec, "stamp_nanosec": nsec, **state, "beam_deflection": np.zeros(0),
        "loaded_span_count": np.zeros(0, np.uint32), "loaded_spans": np.zeros(0, np.uint32),
        "midspan_deflection": np.zeros(0)}), ns)
    n = k1 - k0
    put(names.LOOP_STATUS_BATCH, m.encode(STATUS_BATCH_TYPE, {
        **head, "step": rows, "stamp_sec": sec, "stamp_nanosec": nsec, "primary_status": st_p[k0:k1],
        "secondary_status": st_s[k0:k1], "primary_round_trip": np.asarray(rt[k0:k1], np.float64),
        "secondary_round_trip": np.asarray(rt[k0:k1], np.float64), "step_wall_time": np.full(n, 1e-5),
        "deadline_missed": np.zeros(n, dtype=np.bool_)}), ns)


def long_run_body_acceleration(seed: int, block: int, n: int) -> np.ndarray:
    """The body acceleration [m/s^2] :func:`write_long_run` writes in block ``block`` (n steps):
    white noise of unit variance, reproducible per (seed, block)."""
    return np.random.default_rng([seed, block]).standard_normal(n)


def write_long_run(path: str | Path, config: Mapping[str, Any], duration_s: float, seed: int = 0,
                   max_bag_duration: float = 0.0, block_steps: int = 10_000) -> Path:
    """A synthetic run of ``duration_s`` [s] at ``config['control_period']`` (one magnet, one
    car), bulk-encoded block by block (maglev_sim.cdr_bulk_encode) and written as the recorder
    writes, split by ``max_bag_duration`` [s] (maglev_sim.recording.SafeBagWriter): per step a
    SuspensionSensors, PlantState, LoopStatus and both ActuatorCommands (the per-step layout),
    the run config and the run_started / run_finished events. The body acceleration is
    :func:`long_run_body_acceleration` (white noise), the air gap the nominal one plus 1e-4
    times it; the state's arrays zero, round trips 100 us, every command status OK. Memory: one
    block. Returns the bag directory."""
    from maglev_sim.loop_messages import COMMAND_TYPE
    from maglev_sim.recording import SafeBagWriter
    from maglev_sim.topics import recorded_topic_types

    period = float(config.get("control_period") or 1e-3)
    n_steps = int(round(duration_s / period))
    store = maglev_typestore()
    m = LoopMessages(store)
    gap0 = float(config.get("nominal_air_gap", 0.01))
    topic_order = (names.SENSORS, names.STATE, names.LOOP_STATUS, names.PRIMARY_COMMAND, names.SECONDARY_COMMAND)
    with SafeBagWriter(path, recorded_topic_types("per_step"), store, flush_period=1e9,
                       max_duration=max_bag_duration) as w:
        w.write(names.RUN_CONFIG, 0, m.string(json.dumps(dict(config))))
        w.write(names.EVENTS, 0, m.event(0, 0.0, 0, "synthetic", "run_started", "synthetic long run"))
        for block, k0 in enumerate(range(0, n_steps, block_steps)):
            n = min(block_steps, n_steps - k0)
            k = np.arange(k0, k0 + n, dtype=np.uint64)
            ns = np.round(k.astype(np.float64) * period * 1e9).astype(np.int64)
            head = {"header.stamp.sec": (ns // 1_000_000_000).astype(np.int32),
                    "header.stamp.nanosec": (ns % 1_000_000_000).astype(np.uint32), "header.frame_id": "",
                    "step": k}
            a = long_run_body_acceleration(seed, block, n)[:, None]
            col = np.zeros((n, 1))
            payloads = [
                m.bulk(SENSORS_TYPE).encode({**head, "air_gap": gap0 + 1e-4 * a, "magnet_acceleration": col,
                                             "body_acceleration": a, "guideway_deflection": col}, n),
                m.plant_states({**{f: head[f] for f in ("header.stamp.sec", "header.stamp.nanosec", "step")},
                                **{name: col for name in _STATE_SIGNALS}}),
                m.loop_statuses({**{f: head[f] for f in ("header.stamp.sec", "header.stamp.nanosec", "step")},
                                 "primary_status": np.zeros(n, np.uint8), "secondary_status": np.zeros(n, np.uint8),
                                 "primary_round_trip": np.full(n, 1e-4), "secondary_round_trip": np.full(n, 1e-4),
                                 "step_wall_time": np.full(n, 1e-5), "deadline_missed": np.zeros(n, np.bool_)}),
                m.bulk(COMMAND_TYPE).encode({**head, "header.frame_id": "primary_controller", "force": col}, n),
                m.bulk(COMMAND_TYPE).encode({**head, "header.frame_id": "secondary_controller", "force": col}, n)]
            times = np.repeat(ns, len(topic_order)).tolist()
            w.write_many([t for _ in range(n) for t in topic_order], times,
                         [p for row in zip(*payloads) for p in row])
        t_end = float((n_steps - 1) * period)
        w.write(names.EVENTS, int(round(t_end * 1e9)), m.event(n_steps - 1, t_end, 0, "synthetic", "run_finished",
                                                               json.dumps({"steps": n_steps, "exit_code": 0})))
    return Path(path)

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


def _stamp(store, t: float):
    sec, nanosec = stamp_parts(t)
    return store.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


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
        T = w.store.types
        _write = w.write

        def put(topic: str, msg: Any, ns: int) -> None:
            if topic in wanted:
                _write(topic, msg, ns)
        Header = T["std_msgs/msg/Header"]
        t0 = int(round(float(t[0]) * 1e9)) if n else 0
        w.write(RUN_CONFIG_TOPIC, T["std_msgs/msg/String"](data=json.dumps(dict(config))), t0)
        ev = sorted(events)
        no_f, no_u = np.zeros(0, dtype=np.float64), np.zeros(0, dtype=np.uint32)
        j = 0
        for k in range(n):
            tk = float(t[k])
            ns = int(round(tk * 1e9))
            while j < len(ev) and ev[j][0] <= tk:
                et, level, code, detail = ev[j]
                put("/maglev/events", T["maglev_msgs/msg/RunEvent"](
                    header=Header(stamp=_stamp(w.store, et), frame_id=frame_id), step=k,
                    level=level, source="synthetic", code=code, detail=detail), int(round(et * 1e9)))
                j += 1
            hdr = Header(stamp=_stamp(w.store, tk), frame_id=frame_id)
            put("/clock", T["rosgraph_msgs/msg/Clock"](clock=_stamp(w.store, tk)), ns)
            a = lambda x: np.ascontiguousarray(x[k], dtype=np.float64)  # noqa: E731
            put("/maglev/sensors", T["maglev_msgs/msg/SuspensionSensors"](
                header=hdr, step=k, air_gap=gap0 + s["y_p"][k] - s["y_i"][k],
                magnet_acceleration=a(s["a_p"]), body_acceleration=a(s["a_s"]),
                guideway_deflection=a(s["y_i"])), ns)
            put("/maglev/primary/command", T["maglev_msgs/msg/ActuatorCommand"](
                header=hdr, step=k, force=a(s["f_p"])), ns)
            put("/maglev/secondary/command", T["maglev_msgs/msg/ActuatorCommand"](
                header=hdr, step=k, force=a(s["f_s"])), ns)
            if batch_steps:
                if (k + 1) % batch_steps == 0 or k == n - 1:
                    _put_batches(put, T, s, st_p, st_s, rt, t, k - k % batch_steps, k + 1, frame_id)
                continue
            put("/maglev/state", T["maglev_msgs/msg/PlantState"](
                header=hdr, step=k, guideway_displacement=a(s["y_i"]), guideway_velocity=a(s["v_i"]),
                primary_displacement=a(s["y_p"]), primary_velocity=a(s["v_p"]),
                secondary_displacement=a(s["y_s"]), secondary_velocity=a(s["v_s"]),
                primary_force_command=a(s["f_p"]), primary_force=a(s["f_p"]),
                secondary_force_command=a(s["f_s"]), secondary_force=a(s["f_s"]),
                beam_deflection=no_f, loaded_spans=no_u, midspan_deflection=no_f), ns)  # rigid guideway
            put("/maglev/loop_status", T["maglev_msgs/msg/LoopStatus"](
                header=hdr, step=k, primary_status=int(st_p[k]), secondary_status=int(st_s[k]),
                primary_round_trip=float(rt[k]), secondary_round_trip=float(rt[k]),
                step_wall_time=1e-5, deadline_missed=False), ns)
    return path


def _put_batches(put: Any, T: Any, s: dict[str, np.ndarray], st_p: np.ndarray, st_s: np.ndarray,
                 rt: np.ndarray, t: np.ndarray, k0: int, k1: int, frame_id: str) -> None:
    """Steps k0..k1-1 as one PlantStateBatch and one LoopStatusBatch (the plant's layout)."""
    rows = np.arange(k0, k1, dtype=np.uint64)
    stamps = [stamp_parts(float(x)) for x in t[k0:k1]]
    sec = np.array([a for a, _ in stamps], dtype=np.int32)
    nsec = np.array([b for _, b in stamps], dtype=np.uint32)
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=int(sec[-1]), nanosec=int(nsec[-1])),
                                   frame_id=frame_id)
    ns = int(sec[-1]) * 1_000_000_000 + int(nsec[-1])
    f = lambda x: np.ascontiguousarray(x[k0:k1], dtype=np.float64).ravel()  # noqa: E731
    no_f, no_u = np.zeros(0, dtype=np.float64), np.zeros(0, dtype=np.uint32)
    put("/maglev/state_batch", T["maglev_msgs/msg/PlantStateBatch"](
        header=hdr, n_magnets=s["y_p"].shape[1], n_cars=s["y_s"].shape[1], n_links=s["f_s"].shape[1], step=rows,
        stamp_sec=sec, stamp_nanosec=nsec, guideway_displacement=f(s["y_i"]), guideway_velocity=f(s["v_i"]),
        primary_displacement=f(s["y_p"]), primary_velocity=f(s["v_p"]),
        secondary_displacement=f(s["y_s"]), secondary_velocity=f(s["v_s"]),
        primary_force_command=f(s["f_p"]), primary_force=f(s["f_p"]),
        secondary_force_command=f(s["f_s"]), secondary_force=f(s["f_s"]),
        beam_deflection=no_f, loaded_span_count=no_u, loaded_spans=no_u, midspan_deflection=no_f), ns)
    m = k1 - k0
    put("/maglev/loop_status_batch", T["maglev_msgs/msg/LoopStatusBatch"](
        header=hdr, step=rows, stamp_sec=sec, stamp_nanosec=nsec, primary_status=st_p[k0:k1].copy(),
        secondary_status=st_s[k0:k1].copy(), primary_round_trip=np.asarray(rt[k0:k1], np.float64).copy(),
        secondary_round_trip=np.asarray(rt[k0:k1], np.float64).copy(), step_wall_time=np.full(m, 1e-5),
        deadline_missed=np.zeros(m, dtype=np.bool_)), ns)

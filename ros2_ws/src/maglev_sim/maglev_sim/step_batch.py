"""Ground truth and loop status of K steps in one message: rows in, fields out, and back (no rclpy).

The loop needs one sensor sample and two commands per step; the ground truth
(``PlantState``) and the loop status (``LoopStatus``) are for the recorder and the
analysis, so they travel in batches: ``/maglev/state_batch`` (``PlantStateBatch``) and
``/maglev/loop_status_batch`` (``LoopStatusBatch``), one message per ``batch_steps``
steps and the remainder when the run ends (issue 12: two publications and two recorded
messages fewer per step). Each row is exactly what the per-step message carried; arrays
of a row are stored row-major (row r, element j at ``r * width + j``).

:class:`StepBatcher` collects the rows (the plant node and the numeric path use the same
one, so both bags hold the same values); :func:`state_rows` and :func:`status_rows` turn
one decoded batch back into per-step columns, the layout the bag reader gives
``/maglev/state`` and ``/maglev/loop_status`` (maglev_analysis.bag_reader), for bags of
either format.
"""
from __future__ import annotations

import array
import math
from typing import Any, Callable

import numpy as np

from . import topics

#: the plant's default: one batch per 50 steps (50 ms of simulated time at 1 kHz)
DEFAULT_BATCH_STEPS = 50

#: PlantState arrays of fixed width per row, and what the width counts
STATE_ARRAYS: tuple[tuple[str, str], ...] = (
    ("guideway_displacement", "magnet"), ("guideway_velocity", "magnet"),
    ("primary_displacement", "magnet"), ("primary_velocity", "magnet"),
    ("secondary_displacement", "car"), ("secondary_velocity", "car"),
    ("primary_force_command", "magnet"), ("primary_force", "magnet"),
    ("secondary_force_command", "link"), ("secondary_force", "link"),
)
#: LoopStatus fields (one value per row) and the array typecode of each in a batch
STATUS_FIELDS: tuple[tuple[str, str], ...] = (
    ("primary_status", "B"), ("secondary_status", "B"), ("primary_round_trip", "d"),
    ("secondary_round_trip", "d"), ("step_wall_time", "d"), ("deadline_missed", "?"),
)
#: typecodes (Python ``array``) of the batch fields that are not float64
TYPECODES: dict[str, str] = {"step": "Q", "stamp_sec": "i", "stamp_nanosec": "I", "loaded_span_count": "I",
                             "loaded_spans": "I", **{n: c for n, c in STATUS_FIELDS}}


def _vals(v: Any) -> list:
    """The values of a vector (a float array, or a list of floats from a law on floats) as a list."""
    return v if type(v) is list else v.tolist()


def stamp_parts(t: float) -> tuple[int, int]:
    """(sec, nanosec) of builtin_interfaces/Time for t [s]: the stamp of every project message."""
    sec = math.floor(t)
    return int(sec), int(round((t - sec) * 1e9)) % 1_000_000_000


def stamp_arrays(t: Any) -> tuple[np.ndarray, np.ndarray]:
    """:func:`stamp_parts` of every element of ``t`` [s] at once: (sec, nanosec) as int64
    arrays, the same values (the same floor, the same round half to even)."""
    t = np.asarray(t, dtype=np.float64)
    sec = np.floor(t)
    return sec.astype(np.int64), (np.round((t - sec) * 1e9) % 1e9).astype(np.int64)


def check_batch_steps(value: Any) -> int:
    """``batch_steps`` as an int >= 1, or ValueError naming what was expected."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"parameter 'batch_steps' = {value!r}: expected an integer >= 1 [steps per "
                         "state / loop-status message]")
    return value


class StepBatcher:
    """Rows of the ground truth and the loop status until ``batch_steps`` are waiting.

    Args:
        batch_steps: rows per message (>= 1).
        period: control period T [s] (row stamps: the status of step k at k T, the state
            after it at (k + 1) T, as the per-step messages had them).
        n_magnets, n_cars: the consist's M*N and M.
        flexible: the run has a flexible guideway (rows carry the beam fields).
    """

    def __init__(self, batch_steps: int, period: float, n_magnets: int, n_cars: int, flexible: bool) -> None:
        self.batch_steps = check_batch_steps(batch_steps)
        self.period = float(period)
        self.flexible = bool(flexible)
        #: the batch message's width fields (secondary links: one per magnet)
        self.widths = {"n_magnets": int(n_magnets), "n_cars": int(n_cars), "n_links": int(n_magnets)}
        self._new()

    def _new(self) -> None:
        self.rows = 0
        self.state: dict[str, list] = {n: [] for n, _ in STATE_ARRAYS}
        for n in ("step", "stamp_sec", "stamp_nanosec"):
            self.state[n] = []
        if self.flexible:
            for n in ("beam_deflection", "loaded_span_count", "loaded_spans", "midspan_deflection"):
                self.state[n] = []
        self.status: dict[str, list] = {n: [] for n, _ in STATUS_FIELDS}
        for n in ("step", "stamp_sec", "stamp_nanosec"):
            self.status[n] = []

    def add(self, rec: Any) -> bool:
        """Append step ``rec`` (a maglev_sim.loop.StepRecord); True when the batch is full."""
        st, tr = self.status, rec.truth
        st["step"].append(rec.step)
        sec, ns = stamp_parts(rec.step * self.period)
        st["stamp_sec"].append(sec)
        st["stamp_nanosec"].append(ns)
        st["primary_status"].append(int(rec.statuses[0]))
        st["secondary_status"].append(int(rec.statuses[1]))
        st["primary_round_trip"].append(float(rec.round_trips[0]))
        st["secondary_round_trip"].append(float(rec.round_trips[1]))
        st["step_wall_time"].append(float(rec.wall_time))
        st["deadline_missed"].append(bool(rec.deadline_missed))
        s = self.state
        s["step"].append(rec.step + 1)
        sec, ns = stamp_parts((rec.step + 1) * self.period)
        s["stamp_sec"].append(sec)
        s["stamp_nanosec"].append(ns)
        s["guideway_displacement"].extend(_vals(tr.y_i))
        s["guideway_velocity"].extend(_vals(tr.dy_i))
        s["primary_displacement"].extend(_vals(tr.y_p))
        s["primary_velocity"].extend(_vals(tr.v_p))
        s["secondary_displacement"].extend(_vals(tr.y_s))
        s["secondary_velocity"].extend(_vals(tr.v_s))
        s["primary_force_command"].extend(_vals(rec.f_p_command))
        s["primary_force"].extend(_vals(tr.f_p))
        s["secondary_force_command"].extend(_vals(rec.f_s_command))
        s["secondary_force"].extend(_vals(tr.f_s))
        if self.flexible:
            g = rec.guideway
            s["beam_deflection"].extend(_vals(tr.beam_deflection))
            s["loaded_span_count"].append(int(g.spans.size))
            s["loaded_spans"].extend(_vals(g.spans))
            s["midspan_deflection"].extend(_vals(g.midspan[g.spans]))
        self.rows += 1
        return self.rows >= self.batch_steps

    def __len__(self) -> int:
        return self.rows

    def take(self) -> tuple[dict[str, list], dict[str, list]]:
        """(state fields, status fields) of the waiting rows as lists, and start a new batch.
        Typecodes of the non-float64 fields: :data:`TYPECODES`."""
        out = self.state, self.status
        self._new()
        return out


def as_arrays(fields: dict[str, list]) -> dict[str, Any]:
    """The lists of :meth:`StepBatcher.take` as the values rclpy's generated setters take
    without a per-element check: ``array.array`` of the field's typecode (bool[]: the list)."""
    return {name: values if TYPECODES.get(name, "d") == "?" else array.array(TYPECODES.get(name, "d"), values)
            for name, values in fields.items()}


def as_numpy(fields: dict[str, list]) -> dict[str, np.ndarray]:
    """The lists of :meth:`StepBatcher.take` as numpy arrays of the message's types."""
    out = {}
    for name, values in fields.items():
        code = TYPECODES.get(name, "d")
        dtype = {"Q": np.uint64, "i": np.int32, "I": np.uint32, "B": np.uint8, "?": np.bool_, "d": np.float64}[code]
        out[name] = np.asarray(values, dtype=dtype)
    return out


def _stamp_columns(msg: Any) -> dict[str, np.ndarray]:
    return {"header.stamp.sec": np.asarray(msg.stamp_sec, dtype=np.int32),
            "header.stamp.nanosec": np.asarray(msg.stamp_nanosec, dtype=np.uint32),
            "header.frame_id": np.full(len(msg.step), msg.header.frame_id, dtype=object),   # the batch's
            "step": np.asarray(msg.step, dtype=np.uint64)}


def state_rows(msg: Any) -> dict[str, np.ndarray]:
    """Per-step columns (the /maglev/state layout of the bag reader) of one PlantStateBatch.

    ``msg`` has the batch's fields as attributes (a rosbags or rclpy message). Returns
    'header.stamp.sec', 'header.stamp.nanosec', 'header.frame_id', 'step' of shape (K,),
    each array field of shape (K, width), and ``loaded_spans`` / ``midspan_deflection`` as
    lists of K arrays (ragged: the caller pads them). Raises ValueError if the lengths do
    not fit K rows."""
    k = len(msg.step)
    widths = {"magnet": int(msg.n_magnets), "car": int(msg.n_cars), "link": int(msg.n_links)}
    out = _stamp_columns(msg)
    if len(out["header.stamp.sec"]) != k or len(out["header.stamp.nanosec"]) != k:
        raise ValueError(f"PlantStateBatch of {k} rows has {len(msg.stamp_sec)} / {len(msg.stamp_nanosec)} stamps")
    for name, kind in STATE_ARRAYS:
        values = np.asarray(getattr(msg, name), dtype=np.float64)
        if values.size != k * widths[kind]:
            raise ValueError(f"PlantStateBatch.{name}: {values.size} values, expected {k} rows x "
                             f"{widths[kind]} ({kind}s)")
        out[name] = values.reshape(k, widths[kind])
    beam = np.asarray(msg.beam_deflection, dtype=np.float64)
    if beam.size not in (0, k * widths["magnet"]):
        raise ValueError(f"PlantStateBatch.beam_deflection: {beam.size} values, expected 0 or "
                         f"{k} x {widths['magnet']}")
    out["beam_deflection"] = beam.reshape(k, -1) if beam.size else np.zeros((k, 0))
    counts = np.asarray(msg.loaded_span_count, dtype=np.int64)
    spans = np.asarray(msg.loaded_spans, dtype=np.uint32)
    mid = np.asarray(msg.midspan_deflection, dtype=np.float64)
    if counts.size == 0:
        if spans.size or mid.size:
            raise ValueError("PlantStateBatch: loaded_spans without loaded_span_count")
        out["loaded_spans"] = [spans[:0]] * k
        out["midspan_deflection"] = [mid[:0]] * k
        return out
    if counts.size != k or counts.sum() != spans.size or spans.size != mid.size:
        raise ValueError(f"PlantStateBatch: loaded_span_count ({counts.size} rows, sum {counts.sum()}) does not "
                         f"fit {k} rows, {spans.size} loaded_spans, {mid.size} midspan_deflection")
    cut = np.cumsum(counts)[:-1]
    out["loaded_spans"] = np.split(spans, cut)
    out["midspan_deflection"] = np.split(mid, cut)
    return out


def status_rows(msg: Any) -> dict[str, np.ndarray]:
    """Per-step columns (the /maglev/loop_status layout) of one LoopStatusBatch."""
    k = len(msg.step)
    out = _stamp_columns(msg)
    dtypes = {"B": np.uint8, "d": np.float64, "?": np.bool_}
    for name, code in STATUS_FIELDS:
        values = np.asarray(getattr(msg, name), dtype=dtypes[code])
        if values.size != k:
            raise ValueError(f"LoopStatusBatch.{name}: {values.size} values, expected {k} (one per row)")
        out[name] = values
    if len(out["header.stamp.sec"]) != k or len(out["header.stamp.nanosec"]) != k:
        raise ValueError(f"LoopStatusBatch of {k} rows has {len(msg.stamp_sec)} / {len(msg.stamp_nanosec)} stamps")
    return out


def pad_ragged(rows: list[np.ndarray], dtype: Any) -> np.ndarray:
    """Ragged rows as one (n, max width) array: ``dtype`` when all widths agree, else float
    padded with NaN (the bulk decoder's convention for loaded spans)."""
    widths = {len(r) for r in rows}
    width = max(widths) if widths else 0
    if len(widths) <= 1:
        return np.asarray(rows, dtype=dtype).reshape(len(rows), width)
    out = np.full((len(rows), width), np.nan)
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


def rows_reader(batch_topic: str) -> Callable[[Any], dict[str, Any]]:
    """:func:`state_rows` or :func:`status_rows`, for a topic of ``topics.BATCHED``."""
    readers = {topics.STATE_BATCH: state_rows, topics.LOOP_STATUS_BATCH: status_rows}
    if batch_topic not in readers:
        raise ValueError(f"{batch_topic!r} is not a batch topic; expected one of {sorted(readers)}")
    return readers[batch_topic]

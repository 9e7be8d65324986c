"""The numeric path's bag: the run's messages encoded in bulk, a chunk of steps at a time (no rclpy).

The plant node's LoopOutput (maglev_sim.loop_output) encodes and sends each message as the
step makes it: the controllers wait for the sample. A numeric run only writes a file, so
:class:`BulkBagOutput` keeps LoopOutput's cadence and counts but encodes the messages of
``CHUNK`` steps at once, column by column from the run's arrays (maglev_numeric.run_arrays:
they hold every sample and step record already) with the bulk encoder
(maglev_sim.cdr_bulk_encode, the layouts of the one serializer), and writes them in
log-time order, every topic in its own order. Message for message the bag is the one
LoopOutput writes (the same topics, bytes and log times; tests/test_bulk_bag.py): the
batches as the plant publishes them (``bag_layout`` "batched"), or their rows as one
PlantState / LoopStatus per step, the messages the graph's recorder writes for them
("per_step"). Only the order across topics within a chunk differs (the file in log-time
order instead of the order the step makes them). Events and the flexible guideway's state
are encoded one by one (they vary in layout) and written with their chunk.
"""
from __future__ import annotations

from itertools import chain
from typing import Any

import numpy as np

from maglev_sim import topics
from maglev_sim.loop import Event, SensorSample, StepRecord
from maglev_sim.loop_messages import (CLOCK_TYPE, COMMAND_TYPE, PITCH_SENSORS_TYPE, PITCH_STATE_TYPE, SENSORS_TYPE,
                                     LoopMessages)
from maglev_sim.loop_output import LoopOutput
from maglev_sim.recording import SafeBagWriter
from maglev_sim.sensors import CHANNELS
from maglev_sim.step_batch import STATE_ARRAYS, STATUS_FIELDS, StepBatcher, stamp_arrays

from .run_arrays import CHUNK, SensorArrays, StateArrays

#: at equal log times, the order the step makes its messages in
_RANK = {topics.SENSORS: 0, topics.PITCH_SENSORS: 1, topics.CLOCK: 2, topics.PRIMARY_COMMAND: 3,
         topics.SECONDARY_COMMAND: 4, topics.LOOP_STATUS: 5, topics.LOOP_STATUS_BATCH: 5, topics.STATE: 6,
         topics.STATE_BATCH: 6, topics.GUIDEWAY: 7, topics.PITCH_STATE: 8, topics.EVENTS: 9}
_STATUS_NAMES = tuple(n for n, _ in STATUS_FIELDS)


class BulkBagOutput(LoopOutput):
    """LoopOutput's messages of a numeric run, written to ``writer`` a chunk at a time.

    Args:
        writer: the run's bag (its topics: ``topics.recorded_topic_types(bag_layout)``).
        messages, batcher, clock_every, source, beam: as LoopOutput's.
        state, sensors: the run's arrays (the port adds every record and sample to them
            before it hands them on here).
        bag_layout: "per_step" or "batched" (maglev_sim.topics.BAG_LAYOUTS).
        pitch: the car bodies pitch: /maglev/pitch_sensors and /maglev/pitch_state too (one per
            step in either layout, from the sensor arrays' gyro and end accelerometers and the state
            arrays' pitch).
    """

    def __init__(self, writer: SafeBagWriter, messages: LoopMessages, batcher: StepBatcher, clock_every: int,
                 source: str, beam: tuple[float, int] | None, state: StateArrays, sensors: SensorArrays,
                 bag_layout: str, pitch: bool = False) -> None:
        super().__init__(writer.write, messages, batcher, clock_every, source, beam=beam, pitch=pitch)
        topics.recorded_topic_types(bag_layout)   # a layout it knows, or ValueError
        self.writer = writer
        self.per_step = bag_layout == "per_step"
        self.state, self.sensors = state, sensors
        self._rows = 0              # step records handed over
        self._batch_open = 0        # first row of the batch being filled
        self._batches: list[tuple[int, int]] = []   # closed batches (row ranges) not written yet
        self._since_chunk = 0
        self._samples_done = self._rows_done = 0    # rows of the arrays written as messages
        self._pitch_done = 0                         # rows of the state arrays written as PitchState
        self._commands: dict[tuple[str, str], list[tuple[int, float, Any]]] = {}
        self._extra: list[tuple[str, int, bytes]] = []   # events, guideway states: encoded already

    # ------------------------------------------------------------------ LoopOutput's calls
    def sample(self, s: SensorSample) -> None:
        self.published[topics.SENSORS] += 1     # the sample itself is in the sensor arrays
        if self.pitch:
            self.published[topics.PITCH_SENSORS] += 1

    def command(self, step: int, t: float, force: Any, frame_id: str, topic: str) -> None:
        items = self._commands.get((topic, frame_id))
        if items is None:
            items = self._commands[(topic, frame_id)] = []
        items.append((step, t, force))

    def record(self, rec: StepRecord) -> None:
        self._rows += 1
        if self.pitch:
            self.published[topics.PITCH_STATE] += 1
        if self._rows - self._batch_open >= self.batcher.batch_steps:
            self._close_batch()
        g = rec.guideway
        if g is not None and self.beam is not None:
            t = (rec.step + 1) * self.batcher.period
            sec, ns = stamp_arrays(t)
            self._extra.append((topics.GUIDEWAY, int(sec) * 1_000_000_000 + int(ns),
                                self.messages.guideway(rec.step + 1, t, g, *self.beam)))
            self.published[topics.GUIDEWAY] += 1
        self._since_chunk += 1
        if self._since_chunk >= CHUNK:
            self.drain()

    def flush(self) -> None:
        """The partial batch closed (as LoopOutput sends it), and everything written."""
        if self._rows > self._batch_open:
            self._close_batch()
        self.drain()

    def event(self, ev: Event) -> None:
        sec, ns = stamp_arrays(ev.time)
        self._extra.append((topics.EVENTS, int(sec) * 1_000_000_000 + int(ns),
                            self.messages.event(ev.step, ev.time, ev.level, self.source, ev.code, ev.detail)))

    def _close_batch(self) -> None:
        self._batches.append((self._batch_open, self._rows))
        self._batch_open = self._rows
        self.published[topics.LOOP_STATUS_BATCH] += 1
        self.published[topics.STATE_BATCH] += 1

    # ------------------------------------------------------------------ writing
    def drain(self) -> None:
        """Encode and write everything handed over so far (call it before the bag is closed)."""
        self.sensors.flush()
        self.state.flush()
        parts = self._sample_parts() + self._command_parts()
        if self.per_step:
            parts += self._step_parts(self._rows_done, self.state.count)
            self._rows_done = self.state.count
        else:
            parts += self._batch_parts()
        if self.pitch:
            parts += self._pitch_state_parts()
        for topic, ns, data in self._extra:
            parts.append((topic, np.array([ns], dtype=np.int64), [data]))
        self._extra.clear()
        self._since_chunk = 0
        self._write(parts)

    def _write(self, parts: list[tuple[str, np.ndarray, list[bytes]]]) -> None:
        """The messages of ``parts`` (topic, log times [ns], CDR) in log-time order; at equal
        times in the step's order; each topic in its own order."""
        parts = [p for p in parts if len(p[2])]
        if not parts:
            return
        times = np.concatenate([t for _, t, _ in parts])
        key = np.concatenate([np.maximum.accumulate(t) for _, t, _ in parts])
        rank = np.concatenate([np.full(len(t), _RANK[topic]) for topic, t, _ in parts])
        order = np.lexsort((np.arange(len(times)), rank, key)).tolist()
        names = list(chain.from_iterable([topic] * len(d) for topic, _, d in parts))
        data = list(chain.from_iterable(d for _, _, d in parts))
        ns = times.tolist()
        self.writer.write_many([names[i] for i in order], [ns[i] for i in order], [data[i] for i in order])

    def _sample_parts(self) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """/maglev/sensors of the samples not written yet, and /clock on every clock_every-th."""
        a, r0, r1 = self.sensors.arrays, self._samples_done, self.sensors.count
        self._samples_done = r1
        if r1 == r0:
            return []
        step = a["step"][r0:r1]
        sec, ns = stamp_arrays(a["time"][r0:r1])
        log = sec * 1_000_000_000 + ns
        cols = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "header.frame_id": "", "step": step,
                **{ch: a[ch][r0:r1] for ch in CHANNELS}}
        parts = [(topics.SENSORS, log, self.messages.bulk(SENSORS_TYPE).encode(cols, r1 - r0))]
        if self.pitch:   # BodyPitchSensors of the same samples (LoopMessages.pitch_sensors' fields)
            cols = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "header.frame_id": "", "step": step,
                    "pitch_rate": a["pitch_rate"][r0:r1], "body_acceleration_centre": a["body_acceleration"][r0:r1],
                    "body_acceleration_front": a["body_acceleration_front"][r0:r1],
                    "body_acceleration_rear": a["body_acceleration_rear"][r0:r1]}
            parts.append((topics.PITCH_SENSORS, log, self.messages.bulk(PITCH_SENSORS_TYPE).encode(cols, r1 - r0)))
        tick = np.nonzero(step % self.clock_every == 0)[0]
        if tick.size:
            clock = self.messages.bulk(CLOCK_TYPE).encode({"clock.sec": sec[tick], "clock.nanosec": ns[tick]},
                                                          tick.size)
            parts.append((topics.CLOCK, log[tick], clock))
        return parts

    def _command_parts(self) -> list[tuple[str, np.ndarray, list[bytes]]]:
        parts = []
        for (topic, frame_id), items in self._commands.items():
            if not items:
                continue
            steps, times, forces = zip(*items)
            items.clear()
            sec, ns = stamp_arrays(times)
            try:
                force: Any = np.array(forces, dtype=np.float64)
                if force.ndim != 2:
                    raise ValueError("not one row per command")
            except ValueError:   # commands of different lengths: one row each
                force = [np.asarray(f, dtype=np.float64).reshape(-1) for f in forces]
            cols = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "header.frame_id": frame_id,
                    "step": np.asarray(steps, dtype=np.int64), "force": force}
            parts.append((topic, sec * 1_000_000_000 + ns, self.messages.bulk(COMMAND_TYPE).encode(cols, len(steps))))
        return parts

    def _pitch_state_parts(self) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """One /maglev/pitch_state per state row not written yet (LoopMessages.pitch_state's fields)."""
        a, r0, r1 = self.state.arrays, self._pitch_done, self.state.count
        self._pitch_done = r1
        if r1 == r0:
            return []
        after = a["step"][r0:r1]                     # the state after step k is step k + 1
        sec, ns = stamp_arrays(after * self.batcher.period)
        cols = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "header.frame_id": "", "step": after,
                "pitch": a["pitch"][r0:r1], "pitch_rate": a["pitch_rate"][r0:r1]}
        return [(topics.PITCH_STATE, sec * 1_000_000_000 + ns,
                 self.messages.bulk(PITCH_STATE_TYPE).encode(cols, r1 - r0))]

    def _row_columns(self, r0: int, r1: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """(the state's, the loop status's) per-step columns of rows r0..r1 (the
        maglev_sim.step_batch.state_rows / status_rows layout) from the state arrays."""
        a, period = self.state.arrays, self.batcher.period
        after = a["step"][r0:r1]                     # the state after step k is step k + 1
        sec, ns = stamp_arrays(after * period)
        state: dict[str, Any] = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "step": after,
                                 **{name: a[name][r0:r1] for name, _ in STATE_ARRAYS}}
        if self.batcher.flexible:
            spans = self.state.loaded_spans[r0:r1]
            mid = a["midspan_deflection_all"][r0:r1]
            state["beam_deflection"] = a["beam_deflection"][r0:r1]
            state["loaded_spans"] = spans
            state["midspan_deflection"] = [mid[i][s] for i, s in enumerate(spans)]
        step = after - 1
        sec, ns = stamp_arrays(step * period)
        both = {**a, **self.state.loop_status}
        status = {"header.stamp.sec": sec, "header.stamp.nanosec": ns, "step": step,
                  **{name: both[name][r0:r1] for name in _STATUS_NAMES}}
        return state, status

    def _step_parts(self, r0: int, r1: int) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """One /maglev/loop_status and one /maglev/state message per row."""
        if r1 == r0:
            return []
        state, status = self._row_columns(r0, r1)
        return [(topics.LOOP_STATUS, _log(status), self.messages.loop_statuses(status)),
                (topics.STATE, _log(state), self.messages.plant_states(state))]

    def _batch_parts(self) -> list[tuple[str, np.ndarray, list[bytes]]]:
        """The closed batches, each one PlantStateBatch and one LoopStatusBatch (the fields
        StepBatcher.take gives, row-major)."""
        out: dict[str, tuple[list[int], list[bytes]]] = {topics.LOOP_STATUS_BATCH: ([], []),
                                                         topics.STATE_BATCH: ([], [])}
        for r0, r1 in self._batches:
            state, status = self._row_columns(r0, r1)
            fields = {"step": status["step"], "stamp_sec": status["header.stamp.sec"],
                      "stamp_nanosec": status["header.stamp.nanosec"], **{n: status[n] for n in _STATUS_NAMES}}
            times, data = out[topics.LOOP_STATUS_BATCH]
            times.append(int(_log(status)[-1]))
            data.append(self.messages.status_batch(fields))
            fields = {"step": state["step"], "stamp_sec": state["header.stamp.sec"],
                      "stamp_nanosec": state["header.stamp.nanosec"],
                      **{name: state[name].reshape(-1) for name, _ in STATE_ARRAYS}}
            if self.batcher.flexible:
                fields["beam_deflection"] = state["beam_deflection"].reshape(-1)
                fields["loaded_span_count"] = [len(s) for s in state["loaded_spans"]]
                fields["loaded_spans"] = np.concatenate(state["loaded_spans"]).astype(np.uint32)
                fields["midspan_deflection"] = np.concatenate(state["midspan_deflection"])
            times, data = out[topics.STATE_BATCH]
            times.append(int(_log(state)[-1]))
            data.append(self.messages.state_batch(fields, self.batcher.widths))
        self._batches.clear()
        return [(topic, np.asarray(times, dtype=np.int64), data) for topic, (times, data) in out.items()]


def _log(columns: dict[str, Any]) -> np.ndarray:
    """Log times [ns] of per-step columns: their header stamps."""
    return columns["header.stamp.sec"] * 1_000_000_000 + columns["header.stamp.nanosec"]


def bulk_output(setup: Any, writer: SafeBagWriter, messages: LoopMessages, source: str, state: StateArrays,
                sensors: SensorArrays, bag_layout: str) -> BulkBagOutput:
    """The run's BulkBagOutput (``setup``: its maglev_sim.plant_setup.PlantSetup; the settings
    of the plant node's LoopOutput, maglev_sim.plant_setup.output_settings)."""
    from maglev_sim.plant_setup import output_settings

    o = output_settings(setup)
    return BulkBagOutput(writer, messages, o["batcher"], o["clock_every"], source, o["beam"], state, sensors,
                         bag_layout, pitch=o["pitch"])

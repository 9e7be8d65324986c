"""Every message a run writes, as CDR bytes, from the loop's objects (no rclpy).

One function per message type maps a loop object (a sensor sample, a command, an event,
a batch of step rows, a guideway snapshot) to the message's fields; the bytes come from
maglev_sim.cdr_encode, laid out from the .msg definitions. The plant node publishes these
bytes, the controller nodes publish their commands with them, the numeric path writes
them into its bag, and the tests' synthetic bags are made of them: one serializer.

Stamps: every message carries the simulated time of what it describes
(``step_batch.stamp_parts``): a sample and the commands answering it at t_k = k T, a
step's loop status at t_k, the state after step k at t_{k+1}; a batch's header carries
its last row's stamp.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from .cdr_bulk_encode import BulkEncoder
from .cdr_encode import MessageEncoder
from .step_batch import rows_reader, stamp_parts
from .topics import BATCHED, ENCODED_TOPIC_TYPES, STATE, TOPIC_TYPES

SENSORS_TYPE = "maglev_msgs/msg/SuspensionSensors"
COMMAND_TYPE = "maglev_msgs/msg/ActuatorCommand"
STATE_TYPE = "maglev_msgs/msg/PlantState"
STATUS_TYPE = "maglev_msgs/msg/LoopStatus"
STATE_BATCH_TYPE = "maglev_msgs/msg/PlantStateBatch"
STATUS_BATCH_TYPE = "maglev_msgs/msg/LoopStatusBatch"
EVENT_TYPE = "maglev_msgs/msg/RunEvent"
GUIDEWAY_TYPE = "maglev_msgs/msg/GuidewayState"
PITCH_SENSORS_TYPE = "maglev_msgs/msg/BodyPitchSensors"
PITCH_STATE_TYPE = "maglev_msgs/msg/PitchState"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
STRING_TYPE = "std_msgs/msg/String"
_EMPTY_F = np.zeros(0)
_EMPTY_U = np.zeros(0, dtype=np.uint32)


def header(t: float, frame_id: str = "") -> dict[str, Any]:
    """The std_msgs/Header fields of a message stamped t [s]."""
    sec, nanosec = stamp_parts(t)
    return {"header.stamp.sec": sec, "header.stamp.nanosec": nanosec, "header.frame_id": frame_id}


def header_of_stamp(sec: int, nanosec: int, frame_id: str = "") -> dict[str, Any]:
    return {"header.stamp.sec": int(sec), "header.stamp.nanosec": int(nanosec), "header.frame_id": frame_id}


class LoopMessages:
    """Encoders of the project's message types (``typestore``: maglev_sim.msg_types; built once)."""

    def __init__(self, typestore: Any = None) -> None:
        if typestore is None:
            from .msg_types import maglev_typestore
            typestore = maglev_typestore()
        self.typestore = typestore
        self._encoders = {t: MessageEncoder(typestore, t) for t in sorted(set(ENCODED_TOPIC_TYPES.values()))}
        self._bulk: dict[str, BulkEncoder] = {}

    def encode(self, typename: str, values: Mapping[str, Any]) -> bytes:
        """Any message type of the project from its leaf fields (maglev_sim.cdr_encode)."""
        return self._encoders[typename].encode(values)

    def bulk(self, typename: str) -> BulkEncoder:
        """The bulk encoder of a message type (maglev_sim.cdr_bulk_encode; the same field list)."""
        enc = self._bulk.get(typename)
        if enc is None:
            enc = self._bulk[typename] = BulkEncoder(self._encoders[typename])
        return enc

    def fields(self, typename: str) -> tuple[str, ...]:
        """The leaf field paths of a message type, in wire order (from its definition)."""
        return self._encoders[typename].paths

    # ------------------------------------------------------------------ the loop's messages
    def sensors(self, step: int, t: float, air_gap: Sequence[float], magnet_acceleration: Sequence[float],
                body_acceleration: Sequence[float], guideway_deflection: Sequence[float]) -> bytes:
        """SuspensionSensors of step ``step`` at t [s]."""
        return self._encoders[SENSORS_TYPE].encode({
            **header(t), "step": step, "air_gap": air_gap, "magnet_acceleration": magnet_acceleration,
            "body_acceleration": body_acceleration, "guideway_deflection": guideway_deflection})

    def sample(self, sample: Any) -> bytes:
        """SuspensionSensors of a maglev_sim.loop.SensorSample."""
        return self.sensors(sample.step, sample.time, sample.air_gap, sample.magnet_acceleration,
                            sample.body_acceleration, sample.guideway_deflection)

    def pitch_sensors(self, sample: Any) -> bytes:
        """BodyPitchSensors of a maglev_sim.loop.SensorSample of a run with pitch (its gyro and the
        body's accelerometers at the centre and both ends; the stamp and step of its SuspensionSensors)."""
        return self._encoders[PITCH_SENSORS_TYPE].encode({
            **header(sample.time), "step": sample.step, "pitch_rate": sample.pitch_rate,
            "body_acceleration_centre": sample.body_acceleration,
            "body_acceleration_front": sample.body_acceleration_front,
            "body_acceleration_rear": sample.body_acceleration_rear})

    def pitch_state(self, step: int, t: float, pitch: Sequence[float], pitch_rate: Sequence[float]) -> bytes:
        """PitchState: the state at step ``step`` (t [s]); theta [rad] and its rate [rad/s] per car."""
        return self._encoders[PITCH_STATE_TYPE].encode({**header(t), "step": step, "pitch": pitch,
                                                        "pitch_rate": pitch_rate})

    def command(self, step: int, sec: int, nanosec: int, force: Sequence[float], frame_id: str) -> bytes:
        """ActuatorCommand answering step ``step`` (the stamp of its sample); ``frame_id``: the controller."""
        return self._encoders[COMMAND_TYPE].encode({**header_of_stamp(sec, nanosec, frame_id), "step": step,
                                                    "force": force})

    def event(self, step: int, t: float, level: int, source: str, code: str, detail: str,
              stamp: tuple[int, int] | None = None, frame_id: str = "") -> bytes:
        """RunEvent at step ``step`` (t [s], or the header ``stamp`` (sec, nanosec)) from node ``source``."""
        head = header(t, frame_id) if stamp is None else header_of_stamp(*stamp, frame_id)
        return self._encoders[EVENT_TYPE].encode({**head, "step": step, "level": level, "source": source,
                                                  "code": code, "detail": detail})

    def clock(self, t: float) -> bytes:
        sec, nanosec = stamp_parts(t)
        return self._encoders[CLOCK_TYPE].encode({"clock.sec": sec, "clock.nanosec": nanosec})

    def string(self, text: str) -> bytes:
        return self._encoders[STRING_TYPE].encode({"data": text})

    def state_batch(self, fields: Mapping[str, Any], widths: Mapping[str, int]) -> bytes:
        """PlantStateBatch of the rows in ``fields`` (maglev_sim.step_batch.StepBatcher.take)."""
        values = {"beam_deflection": _EMPTY_F, "loaded_span_count": _EMPTY_U, "loaded_spans": _EMPTY_U,
                  "midspan_deflection": _EMPTY_F, **fields, **widths,
                  **header_of_stamp(fields["stamp_sec"][-1], fields["stamp_nanosec"][-1])}
        return self._encoders[STATE_BATCH_TYPE].encode(values)

    def status_batch(self, fields: Mapping[str, Any]) -> bytes:
        """LoopStatusBatch of the rows in ``fields``."""
        return self._encoders[STATUS_BATCH_TYPE].encode(
            {**fields, **header_of_stamp(fields["stamp_sec"][-1], fields["stamp_nanosec"][-1])})

    def guideway(self, step: int, t: float, snapshot: Any, span_length: float, n_modes: int) -> bytes:
        """GuidewayState after a step (``snapshot``: maglev_sim.guideway_coupling.BeamSnapshot)."""
        g = snapshot
        return self._encoders[GUIDEWAY_TYPE].encode({
            **header(t), "step": step, "n_spans": int(g.midspan.size), "n_modes": int(n_modes),
            "span_length": float(span_length), "front_position": float(g.front_position),
            "loaded_spans": g.spans, "midspan_deflection": g.midspan, "modal_beams": g.beams,
            "modal_amplitude": g.modal.ravel()})

    def plant_state(self, step: int, sec: int, nanosec: int, values: Mapping[str, Any], frame_id: str = "") -> bytes:
        """A per-step PlantState (a batch's row; the bags before batching; synthetic bags);
        ``values``: its arrays (the beam's may be left out on a rigid guideway)."""
        return self._encoders[STATE_TYPE].encode({"beam_deflection": _EMPTY_F, "loaded_spans": _EMPTY_U,
                                                  "midspan_deflection": _EMPTY_F, **values,
                                                  **header_of_stamp(sec, nanosec, frame_id), "step": step})

    def loop_status(self, step: int, sec: int, nanosec: int, values: Mapping[str, Any], frame_id: str = "") -> bytes:
        """A per-step LoopStatus (a batch's row; the bags before batching; synthetic bags)."""
        return self._encoders[STATUS_TYPE].encode({**values, **header_of_stamp(sec, nanosec, frame_id), "step": step})

    # ------------------------------------------------------------------ per-step rows in bulk
    def plant_states(self, rows: Mapping[str, Any]) -> list[bytes]:
        """The per-step PlantState of every row of ``rows``: the per-step columns of
        maglev_sim.step_batch.state_rows (stamps, ``step``, the arrays as (K, width), the
        loaded spans and their midspan deflections as K rows); the beam fields may be left out
        on a rigid guideway, ``header.frame_id`` too (""). Bytes equal :meth:`plant_state`'s."""
        n = len(rows["step"])
        empty = np.zeros((n, 0))
        return self.bulk(STATE_TYPE).encode({"header.frame_id": "", "beam_deflection": empty,
                                             "midspan_deflection": empty,
                                             "loaded_spans": np.zeros((n, 0), dtype=np.uint32), **rows}, n)

    def loop_statuses(self, rows: Mapping[str, Any]) -> list[bytes]:
        """The per-step LoopStatus of every row of ``rows`` (maglev_sim.step_batch.status_rows's
        columns; ``header.frame_id`` may be left out: ""). Bytes equal :meth:`loop_status`'s."""
        n = len(rows["step"])
        return self.bulk(STATUS_TYPE).encode({"header.frame_id": "", **rows}, n)

    def batch_rows(self, batch_topic: str, data: bytes | memoryview) -> tuple[str, list[int], list[bytes]]:
        """The rows of one batch message (``data``: its CDR bytes, ``batch_topic`` one of
        topics.BATCHED) as the per-step messages a bag of the per-step layout holds instead:
        (their topic, their log times [ns]: each row's stamp, their CDR bytes).

        Raises:
            ValueError: the bytes are not such a batch, or its lengths do not fit its rows.
        """
        typename = TOPIC_TYPES[batch_topic]
        try:
            msg = self.typestore.deserialize_cdr(bytes(data), typename)
        except Exception as exc:  # noqa: BLE001 - any decoding failure is the same bad input
            raise ValueError(f"{batch_topic}: not a readable {typename} ({exc.__class__.__name__}: {exc})") from None
        rows = rows_reader(batch_topic)(msg)
        rows["header.frame_id"] = msg.header.frame_id   # every row's is the batch's
        per_step = BATCHED[batch_topic]
        times = rows["header.stamp.sec"].astype(np.int64) * 1_000_000_000 + rows["header.stamp.nanosec"]
        encode = self.plant_states if per_step == STATE else self.loop_statuses
        return per_step, times.tolist(), encode(rows)

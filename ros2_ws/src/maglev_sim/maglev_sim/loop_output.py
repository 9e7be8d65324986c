"""What a run publishes, and when (no rclpy): the output half of every LoopPort.

The plant node sends these bytes on DDS, the numeric path into its bag; both through
:class:`LoopOutput`, so both write the same messages with the same cadence:

- every sample: ``/maglev/sensors`` (with pitch also ``/maglev/pitch_sensors``), and ``/clock``
  on every ``clock_every``-th step;
- every step's record: a row of the current state / loop-status batch (sent when
  ``batch_steps`` rows wait, and the rest by ``flush`` before run_finished), and with a
  flexible guideway its ``/maglev/guideway`` state, with pitch its ``/maglev/pitch_state``;
- every event: ``/maglev/events`` from the plant;
- once: ``/maglev/run_config``.
``published`` counts what went out on the data topics (run_finished names these counts,
the recorder drains to them).
"""
from __future__ import annotations

import json
from typing import Any, Callable

from . import topics
from .loop import Event, SensorSample, StepRecord
from .loop_messages import LoopMessages
from .step_batch import StepBatcher, stamp_parts

#: send(topic, log time [ns], CDR bytes)
Send = Callable[[str, int, bytes], None]


def _ns(t: float) -> int:
    sec, nanosec = stamp_parts(t)
    return sec * 1_000_000_000 + nanosec


class LoopOutput:
    """The plant side's messages of one run.

    Args:
        send: where the bytes go.
        messages: the encoders (maglev_sim.loop_messages.LoopMessages).
        batcher: the run's StepBatcher (period, widths, flexible).
        clock_every: /clock on every this many steps.
        source: the plant node's name (RunEvent.source).
        beam: (span length [m], modes per beam) of a flexible guideway, else None.
        publish_state: False: the state batches are not sent (loop status still is; nor the pitch state).
        pitch: the car bodies pitch: the pitch topics too (maglev_sim.topics.PITCH_TOPIC_TYPES).
    """

    def __init__(self, send: Send, messages: LoopMessages, batcher: StepBatcher, clock_every: int,
                 source: str, beam: tuple[float, int] | None = None, publish_state: bool = True,
                 pitch: bool = False) -> None:
        self.send = send
        self.messages = messages
        self.batcher = batcher
        self.clock_every = int(clock_every)
        self.source = source
        self.beam = beam
        self.publish_state = publish_state
        self.published: dict[str, int] = {topics.SENSORS: 0, topics.STATE_BATCH: 0, topics.LOOP_STATUS_BATCH: 0}
        if beam is not None:
            self.published[topics.GUIDEWAY] = 0
        self.pitch = bool(pitch)
        if self.pitch:
            self.published[topics.PITCH_SENSORS] = 0
            if publish_state:
                self.published[topics.PITCH_STATE] = 0

    def run_config(self, document: dict[str, Any]) -> None:
        """/maglev/run_config (JSON), stamped at t = 0."""
        self.send(topics.RUN_CONFIG, 0, self.messages.string(json.dumps(document)))

    def sample(self, s: SensorSample) -> None:
        """The sensor sample of a step (and /clock on every clock_every-th)."""
        ns = _ns(s.time)
        self.send(topics.SENSORS, ns, self.messages.sample(s))
        self.published[topics.SENSORS] += 1
        if self.pitch:
            self.send(topics.PITCH_SENSORS, ns, self.messages.pitch_sensors(s))
            self.published[topics.PITCH_SENSORS] += 1
        if s.step % self.clock_every == 0:
            self.send(topics.CLOCK, ns, self.messages.clock(s.time))

    def command(self, step: int, t: float, force: Any, frame_id: str, topic: str) -> None:
        """A controller's command answering the sample of ``step`` (numeric path: the bag)."""
        sec, nanosec = stamp_parts(t)
        self.send(topic, sec * 1_000_000_000 + nanosec, self.messages.command(step, sec, nanosec, force, frame_id))

    def record(self, rec: StepRecord) -> None:
        """A completed step: a batch row (the batch sent when full), the guideway's state."""
        if self.batcher.add(rec):
            self.flush()
        g = rec.guideway
        if g is not None and self.beam is not None:
            t = (rec.step + 1) * self.batcher.period
            self.send(topics.GUIDEWAY, _ns(t), self.messages.guideway(rec.step + 1, t, g, *self.beam))
            self.published[topics.GUIDEWAY] += 1
        if self.pitch and self.publish_state:
            t = (rec.step + 1) * self.batcher.period
            tr = rec.truth
            self.send(topics.PITCH_STATE, _ns(t), self.messages.pitch_state(rec.step + 1, t, tr.theta, tr.omega))
            self.published[topics.PITCH_STATE] += 1

    def flush(self) -> None:
        """Send the waiting rows as one loop-status and one state batch (nothing waits: nothing)."""
        if not len(self.batcher):
            return
        state, status = self.batcher.take()
        ns = status["stamp_sec"][-1] * 1_000_000_000 + status["stamp_nanosec"][-1]
        self.send(topics.LOOP_STATUS_BATCH, ns, self.messages.status_batch(status))
        self.published[topics.LOOP_STATUS_BATCH] += 1
        if self.publish_state:
            ns = state["stamp_sec"][-1] * 1_000_000_000 + state["stamp_nanosec"][-1]
            self.send(topics.STATE_BATCH, ns, self.messages.state_batch(state, self.batcher.widths))
            self.published[topics.STATE_BATCH] += 1

    def event(self, ev: Event) -> None:
        """A loop event from the plant."""
        self.send(topics.EVENTS, _ns(ev.time),
                  self.messages.event(ev.step, ev.time, ev.level, self.source, ev.code, ev.detail))

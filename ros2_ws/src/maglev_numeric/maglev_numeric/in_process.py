"""The numeric path's LoopPort: the controller classes called in process (no DDS).

``send_sample`` hands the sample to both controllers at once and gives their answers to
the runner before it returns (a synchronous port: a step without both answers is completed
in counted fallback at once, as a timed-out graph step). A controller that cannot use the
sample raises SensorSampleError: the port records a ``sensor_sample_rejected`` event (a
plug-in law that fails on it: ``law_failed``, maglev_control.plugins.LawError), as the
controller node publishes one, and the runner does not wait for it. A
``controller_restart`` fault's start builds a fresh controller (its state is lost, as a
restarted process's); ``recorder_restart`` changes nothing here (the bag records on).
Every sample, command, record and event goes to the in-memory arrays and, with a bag, to
the run's LoopOutput.
"""
from __future__ import annotations

import math
from typing import Any, Callable

from maglev_control.controllers import SensorSampleError
from maglev_sim import topics
from maglev_sim.loop import CHANNELS, ERROR, Event, SensorSample, StepRecord
from maglev_sim.loop_output import LoopOutput
from maglev_sim.runner import RESTART_START, LoopRunner

from .run_arrays import SensorArrays, StateArrays

_NAN = math.nan   # the arrival time of an answer in process (no wall clock)


class InProcessPort:
    """Controllers in this process; arrays in memory; optionally a bag.

    Args:
        make_controller: builds a fresh controller of a channel (``answer(sample)`` -> forces).
        state, sensors: the run's arrays.
        output: the bag's LoopOutput, or None.
        command_frames: the frame_id of each channel's commands (the controller node's name).
        between_steps: called after every ``CHECK_EVERY``-th step's record (a safe point to
            stop the run).
    """

    synchronous = True
    CHECK_EVERY = 256   # steps between two calls of between_steps (a Ctrl-C stops within them)

    def __init__(self, make_controller: Callable[[str], Any], state: StateArrays, sensors: SensorArrays,
                 output: LoopOutput | None, command_frames: dict[str, str],
                 between_steps: Callable[[], None] | None = None) -> None:
        self.make_controller = make_controller
        self.controllers = {name: make_controller(name) for name in CHANNELS}
        self._answers = [(name, c.answer) for name, c in self.controllers.items()]
        self.state = state
        self.sensors = sensors
        self.output = output
        self.command_frames = command_frames
        self.between_steps = between_steps   # e.g. raise a noted Ctrl-C at a step boundary
        self._countdown = self.CHECK_EVERY
        self._add_sample, self._add_record = sensors.add, state.add
        self.runner: LoopRunner | None = None
        self.exit_code: int | None = None
        self.summary: dict[str, Any] = {}

    def attach(self, runner: LoopRunner) -> None:
        self.runner = runner
        self._offer = runner.loop.offer

    def send_sample(self, sample: SensorSample) -> None:
        # the runner holds its lock and pumps when this returns: the answers go straight to the loop
        self._add_sample(sample)
        out = self.output
        if out is not None:
            out.sample(sample)
        step, offer = sample.step, self._offer
        for name, answer in self._answers:
            try:
                force = answer(sample)
            except SensorSampleError as err:   # the node's event: sensor_sample_rejected, or law_failed (a plug-in)
                self._rejected(name, step, err)
                continue
            offer(name, step, force, _NAN)
            if out is not None:
                out.command(step, sample.time, force, self.command_frames[name], topics.COMMAND_TOPICS[name])

    def _rejected(self, name: str, step: int, err: Exception) -> None:
        """A controller could not use the sample (or its plug-in law failed on it: ``law_failed``):
        an event, as the controller node publishes one."""
        loop = self.runner.loop
        code = getattr(err, "code", "sensor_sample_rejected")
        loop.event(ERROR, code, f"{name}: {err}" if code != "sensor_sample_rejected" else
                   f"{name}: sensor sample of step {step} unusable: {err}")
        loop.hear(name, step, code)

    def send_record(self, record: StepRecord) -> None:
        self._add_record(record)
        if self.output is not None:
            self.output.record(record)
        self._countdown -= 1
        if not self._countdown:
            self._countdown = self.CHECK_EVERY
            if self.between_steps is not None:
                self.between_steps()

    def send_event(self, event: Event) -> None:
        if self.output is not None:
            self.output.event(event)

    def flush_records(self) -> None:
        if self.output is not None:
            self.output.flush()

    def restart(self, action: str, name: str) -> bool:
        if action == RESTART_START and name in self.controllers:   # a fresh controller, state lost
            self.controllers[name] = self.make_controller(name)
            self._answers = [(n, c.answer) for n, c in self.controllers.items()]
        return True

    def restart_matched(self) -> bool:
        return True

    def command_publishers(self) -> dict[str, int] | None:
        return None

    def finished(self, exit_code: int, summary: dict[str, Any]) -> None:
        self.exit_code, self.summary = exit_code, summary

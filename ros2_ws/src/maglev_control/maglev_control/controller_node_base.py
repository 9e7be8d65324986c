"""What both controller nodes share: sensor subscription, command publishing, events.

A controller answers every SuspensionSensors sample with one ActuatorCommand carrying the
same step index and stamp (the lockstep handshake). A sample it cannot use (wrong length,
NaN/Inf) is not answered: it reports a RunEvent and the plant counts the missing command.
A step index that goes back to 0 means a new run: the controller state is reset.
The sample is read straight from its CDR bytes (a raw subscription, maglev_sim.cdr_wire:
no message object per step); bytes that are no SuspensionSensors get an event
``sensor_sample_unreadable`` and no answer. With a plug-in law (parameter ``law``,
maglev_control.plugins) the node declares the law's own parameters as ``law_params.NAME``;
a step the law fails on gets no command and an event ``law_failed`` (the plant does not
wait for it and counts the step).

With pitch (parameter ``pitch``, the secondary controller of a run with pitch: true) the node also
subscribes /maglev/pitch_sensors and pairs each BodyPitchSensors with the SuspensionSensors of the
same step (whichever comes second completes the pair; DDS orders each topic, not the two): the law
is given the sample with ``pitch_rate`` and the end accelerometers (maglev_sim.cdr_wire.WireSensors).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
from rclpy.node import Node

from maglev_msgs.msg import ActuatorCommand, BodyPitchSensors, RunEvent, SuspensionSensors
from maglev_sim import topics
from maglev_sim.cdr_wire import WireFormatError, WirePitchSensors, WireSensors, read_pitch_sensors, read_sensors
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.diagnostics import OK, WARN, Status
from maglev_sim.ros_common import RECORDER_DEPTH, declare, qos_for, refuse_undeclared, start_diagnostics

from .controllers import SensorSampleError

#: samples of one topic kept while the other topic's of the same step is awaited (pitch pairing)
MAX_UNPAIRED = 1000
LOGGED_FAILURES = 5   # a law that fails every step: the first few in the log, then every 1000th (events: each)


class ControllerNode(Node):
    """Base node: subclasses implement ``make_controller()`` and ``compute(msg)``."""

    command_topic = ""

    def __init__(self, name: str, spec: list[tuple[str, Any, str]], **node_kwargs: Any) -> None:
        super().__init__(name, **node_kwargs)
        self.p = declare(self, spec + [
            ("command_topic", self.command_topic, "where the commands go"),
            ("required_command_subscribers", 1, "announce 'node_ready' once this many readers matched "
                                                "the command publisher (plant, recorder)"),
        ], refuse_others=False)
        if self.p.get("law"):
            self.p["law_params"] = self._declare_law_params()
        refuse_undeclared(self)
        self.executor_kind = self.p["executor"]
        self.controller = self.make_controller()
        self.pub = self.create_publisher(ActuatorCommand, self.p["command_topic"], qos_for(topics.PRIMARY_COMMAND, RECORDER_DEPTH))
        self.pub_events = self.create_publisher(RunEvent, topics.EVENTS, qos_for(topics.EVENTS))
        # raw: the sample is read from its CDR bytes (maglev_sim.cdr_wire), no message objects
        self.sub = self.create_subscription(SuspensionSensors, topics.SENSORS, self._on_sensor_bytes,
                                            qos_for(topics.SENSORS), raw=True)
        #: with pitch: the pitch sensors' subscription, and each topic's samples awaiting the other's
        self.pitch_sub = None
        self._unpaired: tuple[dict[int, WireSensors], dict[int, WirePitchSensors]] = ({}, {})
        if self.p.get("pitch"):
            self.pitch_sub = self.create_subscription(BodyPitchSensors, topics.PITCH_SENSORS, self._on_pitch_bytes,
                                                      qos_for(topics.PITCH_SENSORS), raw=True)
        self._last_step: int | None = None
        self._messages = LoopMessages()   # the project's one serializer (maglev_sim.loop_messages)
        self._name = self.get_name()
        self.answered = 0
        self.unusable = 0
        self._ready_timer = self.create_timer(0.05, self._announce_ready)
        self._unusable_reported = 0
        self._diagnostics = start_diagnostics(self, self._diagnostic_status)

    def _diagnostic_status(self) -> Status:
        """/diagnostics: the samples answered and the unusable ones (WARN for an interval with any)."""
        new, self._unusable_reported = self.unusable - self._unusable_reported, self.unusable
        values = {"samples_answered": str(self.answered), "samples_unusable_total": str(self.unusable),
                  "samples_unusable_last_interval": str(new), "law": type(self.controller).__name__}
        if new:
            return Status("controller", WARN, f"{new} unusable sensor sample(s) in the last interval", values)
        return Status("controller", OK, f"{self.answered} samples answered", values)

    def _declare_law_params(self) -> dict[str, Any]:
        """The plug-in's own parameters (its PARAMETERS) as ROS parameters ``law_params.NAME``."""
        from .controller_setup import law_class
        from .plugins import declared_parameters

        cls = law_class(self.p)
        declared = declared_parameters(cls, self.p["law"], "parameter law")
        values = declare(self, [(f"law_params.{name}", default, f"{self.p['law']}: {help_text}")
                                for name, (default, help_text) in declared.items()], refuse_others=False)
        return {name: values[f"law_params.{name}"] for name in declared}

    def _announce_ready(self) -> None:
        """Tell the plant (RunEvent 'node_ready') once our endpoints are matched both ways."""
        if self.pub.get_subscription_count() < self.p["required_command_subscribers"] \
                or self.sub.get_publisher_count() < 1 \
                or (self.pitch_sub is not None and self.pitch_sub.get_publisher_count() < 1):
            return
        self._ready_timer.cancel()
        self.pub_events.publish(self._messages.event(0, 0.0, RunEvent.INFO, self._name, "node_ready",
                                                     f"{self.pub.get_subscription_count()} command reader(s) matched"))

    def make_controller(self):  # pragma: no cover - abstract
        raise NotImplementedError

    def compute(self, msg: WireSensors) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _on_sensor_bytes(self, data: bytes) -> None:
        try:
            msg = read_sensors(data)
        except WireFormatError as err:
            # no step to name: the plant's command timeout covers the step it was meant to be
            self._unusable(0, 0, 0, f"a message on {topics.SENSORS} that is not readable: {err}",
                           code="sensor_sample_unreadable")
            return
        if self.pitch_sub is None:
            self._on_sensors(msg)
            return
        pitch = self._unpaired[1].pop(msg.step, None)
        if pitch is None:
            self._keep(0, msg.step, msg)
        else:
            self._on_sensors(msg.with_pitch(pitch))

    def _on_pitch_bytes(self, data: bytes) -> None:
        """A BodyPitchSensors sample: the pair of its step's SuspensionSensors, or kept until it comes."""
        try:
            msg = read_pitch_sensors(data)
        except WireFormatError as err:
            self._unusable(0, 0, 0, f"a message on {topics.PITCH_SENSORS} that is not readable: {err}",
                           code="sensor_sample_unreadable")
            return
        sensors = self._unpaired[0].pop(msg.step, None)
        if sensors is None:
            self._keep(1, msg.step, msg)
        else:
            self._on_sensors(sensors.with_pitch(msg))

    def _keep(self, which: int, step: int, msg) -> None:
        """Keep an unpaired sample (``which``: 0 sensors, 1 pitch sensors); a new run (step 0)
        forgets the old run's, and at most MAX_UNPAIRED are kept (the oldest go)."""
        kept = self._unpaired[which]
        if step == 0:
            for d in self._unpaired:
                d.clear()
        kept[step] = msg
        if len(kept) > MAX_UNPAIRED:
            del kept[min(kept)]

    def _unusable(self, step: int, sec: int, nanosec: int, text: str, code: str = "sensor_sample_rejected") -> None:
        """Not answered: an error in the log and an event for the plant (sensor_sample_rejected:
        it need not wait for this step's command)."""
        self.unusable += 1
        if self.unusable <= LOGGED_FAILURES or self.unusable % 1000 == 0:
            self.get_logger().error(text + (f" ({self.unusable} so far)" if self.unusable > LOGGED_FAILURES else ""))
        self.pub_events.publish(self._messages.event(step, 0.0, RunEvent.ERROR, self._name, code, text,
                                                     stamp=(sec, nanosec)))

    def _on_sensors(self, msg: WireSensors) -> None:
        step = msg.step
        if self._last_step is not None and step <= self._last_step:
            if step == 0:
                self.controller = self.make_controller()
            else:
                return  # a duplicate or an old sample: already answered
        self._last_step = step
        try:
            force = self.compute(msg)
        except SensorSampleError as err:
            code = getattr(err, "code", "sensor_sample_rejected")
            text = str(err) if code != "sensor_sample_rejected" else f"sensor sample of step {step} unusable: {err}"
            self._unusable(step, msg.sec, msg.nanosec, text, code=code)
            return
        self.pub.publish(self._messages.command(step, msg.sec, msg.nanosec, force, self._name))
        self.answered += 1


def controller_main(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    from maglev_sim.ros_common import run_node
    return run_node(factory, args)

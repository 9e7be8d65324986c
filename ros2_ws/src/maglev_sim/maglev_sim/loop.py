"""The control loop as a library (no rclpy): read / update / write around the plant.

The way ros2_control builds its loop, each cycle is
    read    ``ControlLoop.read()``: the plant's sensor sample of the current step k
            (true channels through the sensor model), air-gap watch;
    update  the controllers answer the sample: ``ControlLoop.offer(channel, step, forces)``
            puts each answer through its command gate (maglev_sim.command_gate: wrong
            step, wrong length, NaN/Inf are rejected and counted);
    write   ``ControlLoop.write()``: take what each gate has for step k (the command, or
            the counted fallback: passive for a late or dead controller, the last force
            held in real time), advance the plant one period, and return the step's
            record (loop status + ground truth after the step).
Who calls these and when is a pacing policy (maglev_sim.pacing): lockstep (write as soon
as both commands for k are there, or a timeout passed) or real time (write at absolute
deadlines). The plant node wires this to DDS; ``maglev_bringup.simulate`` calls the
controller classes directly. Statistics, events and ``summary()`` (summary.json) come
from here, so every runner reports the same way.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from .command_gate import STATUS_OK, CommandChannel
from .stats import LogHistogram
from .exit_codes import ExitCode
from .faults import Fault, FaultInjector
from .finite import vector_min
from .plant import Plant, PlantTruth, SensorSample
from .sensors import SensorModel

_new = tuple.__new__
_BOTH_OK = (STATUS_OK, STATUS_OK)   # a step's statuses when both commands were applied (one shared tuple)
_NO_TRIPS = (math.nan, math.nan)    # its round trips without a wall clock

# RunEvent levels (= maglev_msgs/RunEvent constants)
INFO, WARN, ERROR = 0, 1, 2
CHANNELS = ("primary", "secondary")

# exit codes of a run (maglev_sim.exit_codes: the one table)
EXIT_OK, EXIT_STARTUP_TIMEOUT, EXIT_DIVERGED, EXIT_TOUCHDOWN = (ExitCode.OK, ExitCode.STARTUP_TIMEOUT,
                                                               ExitCode.DIVERGED, ExitCode.TOUCHDOWN)
TOUCHDOWN_MODES = ("stop", "continue")
#: events the summary lists (the first ones, and run_finished); all are counted by code and
#: published on /maglev/events, so a bag holds every one (an hour of a late controller is
#: 3.6 million command_late events)
MAX_EVENTS_KEPT = 10_000
DIVERGED_GAPS = 10.0   # |y_p - y_i| beyond this many nominal air gaps: the loop has diverged


class StepRecord(NamedTuple):
    """One completed step k: what the loop applied and the state it led to (at t_{k+1})."""

    step: int
    statuses: tuple[int, int]          # primary, secondary (command_gate STATUS_*)
    round_trips: tuple[float, float]   # [s] sample -> command arrival; NaN if none
    wall_time: float                   # [s] of this cycle (read -> write done)
    deadline_missed: bool
    truth: PlantTruth                  # after the step (t_{k+1})
    f_p_command: np.ndarray | list[float]   # [N] the commands the gates took (before actuator faults)
    f_s_command: np.ndarray | list[float]
    guideway: Any = None               # maglev_sim.guideway_coupling.BeamSnapshot after the step, or None


@dataclass
class Event:
    step: int
    time: float
    level: int
    code: str
    detail: str

    def as_dict(self) -> dict[str, Any]:
        return {"step": self.step, "time": self.time, "level": self.level, "code": self.code,
                "detail": self.detail}


def _no_clock() -> float:
    """The clock of a loop without one (``clock=None``): every time is NaN."""
    return math.nan


@dataclass
class LoopSettings:
    """How the loop runs (not the physics): SI units."""

    n_steps: int
    mode: str = "lockstep"             # lockstep | realtime (recorded in the summary)
    design: str = ""                   # recorded only
    min_air_gap: float = 0.002         # [m] below it: an air_gap_violation event
    dead_after: int = 3                # consecutive missed steps -> controller dead
    accelerometer: str = "mean"        # mean | instantaneous (maglev_sim.plant.Plant.sense)
    faults: list[Fault] = field(default_factory=list)   # maglev_sim.faults schedule
    touchdown: str = "stop"            # stop: air gap < 0 ends the run (EXIT_TOUCHDOWN); continue: no
                                       # contact model, the negative gap is reported as penetration
    physics: dict = field(default_factory=dict)   # resolved vehicle, consist, beam (recorded in the summary)


class ControlLoop:
    """read / update / write around one Plant; see the module docstring.

    Args:
        plant: the plant, at step 0.
        sensors: the sensor model (noise, bias, delay).
        settings: loop settings.
        on_event: called with every Event as it happens (the node publishes it).
        clock: monotonic clock [s] for round trips and cycle times; None: no wall clock (the
            numeric path: every round trip and cycle time is NaN).
    """

    def __init__(self, plant: Plant, sensors: SensorModel, settings: LoopSettings,
                 on_event: Callable[[Event], None] | None = None,
                 clock: Callable[[], float] | None = time.monotonic) -> None:
        self.plant = plant
        self.sensors = sensors
        self.settings = settings
        self.on_event = on_event
        self._timed = clock is not None
        self.clock: Callable[[], float] = clock if clock is not None else _no_clock
        self.channels = {"primary": CommandChannel("primary", plant.n_magnets, settings.dead_after),
                         "secondary": CommandChannel("secondary", plant.n_magnets, settings.dead_after)}
        self.events: list[Event] = []
        self.event_counts: dict[str, int] = {}   # every event, by code (events: the first MAX_EVENTS_KEPT)
        #: per channel, the steps its controller said it would not answer, by reason (``hear``)
        self.reports: dict[str, dict[str, int]] = {"primary": {}, "secondary": {}}
        self.finished = False
        self.exit_code: int | None = None
        self._t_read = math.nan
        #: distributions in bounded memory (maglev_sim.stats): no statistic is kept per step
        self._round_trips = {"primary": LogHistogram(), "secondary": LogHistogram()}
        self._step_wall = LogHistogram()
        self._plant_step = LogHistogram()   # [s] plant.advance alone, per step (with a wall clock)
        self.min_gap = math.inf
        self.gap_violations = 0
        self.deadline_misses = 0
        self.late_starts = 0
        self.deadlines_skipped = 0   # real time: deadlines that passed with no cycle (a late start skips them)
        self._wall_start: float | None = None
        self._wall_end: float | None = None
        self.published: dict[str, int] = {}
        #: called once when the run finishes, before run_finished is recorded (the plant
        #: sends its last, partial state / loop-status batch there, so the counts include it)
        self.before_finish: Callable[[], None] | None = None
        self.faults = FaultInjector(settings.faults, plant.period)
        self.has_faults = bool(self.faults)
        self._plain_sensors = sensors.config.ideal and not self.has_faults
        self._accelerometer = settings.accelerometer
        self._pair = (self.channels["primary"], self.channels["secondary"])
        self._flexible = plant.beam is not None
        self._gap_limit = settings.min_air_gap
        self._diverged_at = DIVERGED_GAPS * plant.nominal_air_gap   # [m] |y_p| or |y_s| beyond: diverged
        self._touchdown_steps = 0
        self._n_steps = settings.n_steps
        self.no_sample_steps = 0
        self._sent = False
        #: set when the loop must stop (touchdown): the runner sends the last step's record,
        #: then finishes with this exit code
        self.stop_code: int | None = None

    # ------------------------------------------------------------------ helpers
    @property
    def step(self) -> int:
        """The current step k (the one read() samples and write() completes)."""
        return self.plant.step_index

    @property
    def done(self) -> bool:
        """All planned steps completed (or the run was stopped, or asked to stop)."""
        return self.finished or self.stop_code is not None or self.plant.step_index >= self._n_steps

    def event(self, level: int, code: str, detail: str) -> Event:
        """Record an event at the current step (and hand it to ``on_event``)."""
        ev = Event(self.plant.step_index, self.plant.time, int(level), code, detail)
        self.event_counts[code] = self.event_counts.get(code, 0) + 1
        if len(self.events) < MAX_EVENTS_KEPT or code == "run_finished":   # (every one is published)
            self.events.append(ev)
        if self.on_event is not None:
            self.on_event(ev)
        return ev

    def start(self, how: str = "graph connected") -> None:
        """Mark the start of the run (wall clock) with a run_started event (``how``: what started it)."""
        self._wall_start = self.clock()
        self.event(INFO, "run_started", f"{how}; {self.settings.n_steps} steps")

    # ------------------------------------------------------------------ read
    def read(self) -> SensorSample | None:
        """The sensor sample of the current step (and the air-gap watch on the true gap).

        Returns None when no sample goes out this step: a ``sensor_dropout`` fault with
        ``mode: no_sample``, or the run just stopped (touchdown).
        """
        if self.stop_code is not None:
            return None
        plant = self.plant
        k = plant.step_index
        if self.has_faults:
            for code, fault in self.faults.transitions(k):
                self.event(WARN, code, f"{fault.label()} (steps {fault.start}..{fault.end})")
            for channel, step, forces in self.faults.released(k):
                self._offer_now(channel, step, forces, self.clock())
        self._sent = False
        true = plant.sense(self._accelerometer)
        if self._timed:
            self._t_read = self.clock()
        air = true.air_gap
        gap = air[0] if type(air) is list and len(air) == 1 else vector_min(air)
        if gap < self.min_gap:
            self.min_gap = gap
        if gap < self._gap_limit:
            self.gap_violations += 1
            j = int(np.argmin(true.air_gap))
            if self.gap_violations == 1:
                self.event(WARN, "air_gap_violation",
                           f"air gap {gap * 1e3:.3f} mm at magnet {j} ({plant.consist.magnet_label(j)}) below "
                           f"the limit {self.settings.min_air_gap * 1e3:.3f} mm")
            if gap < 0.0:
                self._touchdown_steps += 1
                if self._touchdown_steps == 1:
                    self.event(ERROR, "touchdown", f"magnet {j} ({plant.consist.magnet_label(j)}) touched the "
                                                   f"guideway: air gap {gap * 1e3:.3f} mm")
                if self.settings.touchdown == "stop":
                    self.stop_code = EXIT_TOUCHDOWN   # the runner finishes once the last step's record is out
                    return None
        if self._plain_sensors:   # ideal sensors, no fault schedule: the true channels
            self._sent = True
            return true
        measured = self.sensors.measure(true.as_dict())
        if self.has_faults:
            measured = self.faults.sensors(k, measured)
            if measured is None:
                self.no_sample_steps += 1
                return None
        self._sent = True
        return SensorSample(k, plant.time, measured["air_gap"], measured["magnet_acceleration"],
                            measured["body_acceleration"], measured["guideway_deflection"], measured.get("pitch_rate"),
                            measured.get("body_acceleration_front"), measured.get("body_acceleration_rear"))

    # ------------------------------------------------------------------ update
    def offer(self, channel: str, step: int, forces, arrival: float | None = None) -> str | None:
        """A controller's answer for ``step`` (an int). Returns the rejection reason (also an event) or None."""
        if self.finished:
            return None
        if arrival is None:
            arrival = self.clock()
        if self.has_faults:
            return self._offer_faulted(channel, int(step), forces, arrival)
        reason = self.channels[channel].offer(step, forces, self.plant.step_index, arrival)
        if reason is not None:
            self.event(WARN, "command_rejected", reason)
        return reason

    def _offer_faulted(self, channel: str, step: int, forces, arrival: float) -> str | None:
        """An answer through the fault schedule (it may delay, drop, duplicate or corrupt it)."""
        reason = None
        delivered = self.faults.commands(self.plant.step_index, channel, step, forces)
        if step == self.plant.step_index and not any(k == step for k, _ in delivered):
            self.channels[channel].hear(step)   # it answered; a fault took the answer away
        for k, f in delivered:
            reason = self._offer_now(channel, k, f, arrival) or reason
        return reason

    def _offer_now(self, channel: str, step: int, forces, arrival: float) -> str | None:
        reason = self.channels[channel].offer(int(step), forces, self.plant.step_index, arrival)
        if reason is not None:
            self.event(WARN, "command_rejected", reason)
        return reason

    def reject_unreadable(self, channel: str, why: str) -> None:
        """Bytes on a command topic that are not a command (maglev_sim.cdr_wire): rejected, with
        a command_rejected event."""
        if not self.finished:
            self.event(WARN, "command_rejected", self.channels[channel].reject_unreadable(why))

    def ready(self) -> bool:
        """Both gates have a command for the current step, or must not be waited for."""
        k = self.plant.step_index
        p, s = self._pair
        return p.ready(k) and s.ready(k)

    def hear(self, channel: str, step: int, code: str = "sensor_sample_rejected") -> None:
        """The controller reported that no command comes for the sample of ``step`` (``code``: why,
        sensor_sample_rejected or a plug-in's law_failed: counted per channel in the summary)."""
        self.channels[channel].hear(int(step))
        reports = self.reports[channel]
        reports[code] = reports.get(code, 0) + 1

    def declare_dead(self, channel: str, reason: str) -> None:
        """A controller left (its publisher vanished, its process died): passive from now on."""
        text = self.channels[channel].declare_dead(reason)
        if text:
            self.event(ERROR, "controller_lost", text)

    # ------------------------------------------------------------------ write
    def write(self, hold_last: bool = False, timed_out: bool = False, missed: bool = False,
              timeout_text: str = "") -> StepRecord | None:
        """Complete the current step: gate the commands, advance the plant.

        Args:
            hold_last: a channel without a valid command holds its last force (real time)
                instead of the passive fallback (lockstep).
            timed_out: lockstep: the wait for the commands timed out (events name it).
            missed: real time: this cycle started past its deadline.
            timeout_text: how long the wait was, for the event text.
        Returns:
            The step's record, or None when the plant diverged (the run is finished with
            exit code EXIT_DIVERGED and a plant_diverged event).
        """
        plant = self.plant
        k = plant.step_index
        ch_p, ch_s = self._pair
        sent, timed = self._sent, self._timed
        f_p, st_p, arrival, text = ch_p.take(k, hold_last, sent, timed_out)
        if text or st_p or timed:   # (an accepted command in process: no event, no round trip)
            trip_p = self._taken(ch_p, k, st_p, arrival, text, timed_out, timeout_text)
        else:
            trip_p = math.nan
        f_s, st_s, arrival, text = ch_s.take(k, hold_last, sent, timed_out)
        if text or st_s or timed:
            trip_s = self._taken(ch_s, k, st_s, arrival, text, timed_out, timeout_text)
        else:
            trip_s = math.nan
        a_p, a_s = f_p, f_s
        if self.has_faults:
            a_p, a_s = self.faults.actuators(k, f_p, f_s, (plant.f_p, plant.f_s))
        try:
            if timed:   # the plant's step inside the node (its p50 / p99: what bounds the loop's rate)
                t_adv = self.clock()
                plant.advance(a_p, a_s)
                self._plant_step.add(self.clock() - t_adv)
            else:
                plant.advance(a_p, a_s)
        except FloatingPointError as err:
            self.event(ERROR, "plant_diverged", str(err))
            self.finish(EXIT_DIVERGED)
            return None
        if plant.max_displacement() > self._diverged_at and self._diverged():   # cheap: displacements only
            return None
        if timed:
            wall = self.clock() - self._t_read
            if wall == wall:
                self._step_wall.add(wall)
            trips = (trip_p, trip_s)
        else:   # (no wall clock: NaN round trips, unless a take set one; shared tuples, fewer objects)
            wall = math.nan
            trips = _NO_TRIPS if trip_p != trip_p and trip_s != trip_s else (trip_p, trip_s)
        # tuple.__new__: the named tuple without its Python-level constructor (the hot path)
        return _new(StepRecord, (k, _BOTH_OK if not (st_p or st_s) else (st_p, st_s), trips, wall, missed,
                                 plant.truth(), f_p, f_s, plant.guideway_snapshot() if self._flexible else None))

    def _taken(self, channel: CommandChannel, k: int, status: int, arrival: float, text: str | None,
               timed_out: bool, timeout_text: str) -> float:
        """The events of one channel's take at step k; its command's round trip [s] (NaN
        when none was applied, or no wall clock)."""
        if text:
            self.event(ERROR if channel.dead else INFO,
                       "fallback_passive" if channel.dead else "controller_recovered", text)
        elif status != STATUS_OK and timed_out:
            self.event(WARN, "command_late", f"no valid {channel.name} command for step {k} within "
                                             f"{timeout_text}: passive for this step")
        if status != STATUS_OK:
            return math.nan
        trip = arrival - self._t_read
        if trip == trip and trip not in (math.inf, -math.inf):
            self._round_trips[channel.name].add(trip)
        return trip

    def _diverged(self) -> bool:
        """Stop a loop that has left the linear range far behind (before it becomes NaN),
        naming what grew: the gap collapsing under a primary force, or the body running away."""
        p = self.plant
        if p.max_displacement() <= self._diverged_at:
            return False
        stroke = np.abs(p.channel("y_p") - self._now_y_i())
        j = int(np.argmax(stroke))
        f = float(np.abs(p.f_p).max())
        who = ("the primary loop (its controller's force grew to "
               f"{f:.3g} N)" if f > 0 else "the passive suspension")
        self.event(ERROR, "unstable", f"step {p.step_index}: magnet {j} moved {stroke[j] * 1e3:.1f} mm from the "
                                      f"guideway (> {DIVERGED_GAPS:g} nominal air gaps): {who} is unstable; stopped")
        self.finish(EXIT_DIVERGED)
        return True

    def _now_y_i(self) -> np.ndarray:
        return self.plant.truth().y_i

    # ------------------------------------------------------------------ end of run
    def finish(self, exit_code: int = EXIT_OK) -> None:
        """Stop the run (idempotent): records run_finished with the counts."""
        if self.finished:
            return
        self.finished = True
        self.exit_code = exit_code
        self._wall_end = self.clock()
        if self.before_finish is not None:
            self.before_finish()
        counts = {n: c.counters.as_dict() for n, c in self.channels.items()}
        fallbacks = {n: c["fallback_steps"] for n, c in counts.items() if c["fallback_steps"]}
        detail = {"steps": self.plant.step_index, "published": dict(self.published),
                  "fallback_steps": fallbacks, "exit_code": exit_code}
        self.event(INFO if exit_code == EXIT_OK else ERROR, "run_finished", json.dumps(detail))

    def summary(self) -> dict[str, Any]:
        """Loop statistics of the run (what summary.json holds)."""
        start = self._wall_start
        end = self._wall_end if self._wall_end is not None else self.clock()
        wall = (end - start) if start is not None else 0.0
        steps = self.plant.step_index
        s = self.settings
        fallbacks = {n: c.counters.fallback_steps for n, c in self.channels.items()}
        return {
            "design": s.design, "mode": s.mode, "steps": steps, "steps_planned": s.n_steps,
            "physics": dict(s.physics),
            "simulated_time": self.plant.time, "wall_time": wall,
            "steps_per_second": steps / wall if wall > 0 else None,
            "consist": {"n_cars": self.plant.n_cars, "n_magnets": self.plant.n_magnets,
                        "magnets_per_car": self.plant.consist.magnets_per_car},
            "round_trip_s": {n: h.summary() for n, h in self._round_trips.items()},
            "step_wall_time_s": self._step_wall.summary(),
            "plant_step_s": self._plant_step.summary(),
            "deadline_misses": self.deadline_misses,
            # of the deadlines that passed (one per step, plus those a late start skipped)
            "deadline_miss_fraction": (self.deadline_misses / (steps + self.deadlines_skipped)
                                       if steps + self.deadlines_skipped else 0.0),
            "deadlines_skipped": self.deadlines_skipped,
            "late_cycle_starts": self.late_starts,
            "commands": {n: c.counters.as_dict() for n, c in self.channels.items()},
            "controller_reports": {n: dict(r) for n, r in self.reports.items()},
            "fallback_steps": fallbacks,
            "air_gap": {"min": self.min_gap, "limit": s.min_air_gap, "steps_below_limit": self.gap_violations,
                        "touchdown_steps": self._touchdown_steps, "touchdown": s.touchdown},
            "faults": [f.as_dict() for f in s.faults],
            "no_sample_steps": self.no_sample_steps,
            "published": dict(self.published),
            "exit_code": self.exit_code,
            "events": [e.as_dict() for e in self.events],
            "event_counts": dict(self.event_counts),
            "events_not_kept": sum(self.event_counts.values()) - len(self.events),
        }


def write_summary(path, summary: dict[str, Any]) -> None:
    """summary.json, written atomically (a reader never sees half a file)."""
    from pathlib import Path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(summary, indent=2, default=float), encoding="utf-8")
    tmp.replace(path)

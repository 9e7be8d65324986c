"""Bookkeeping of the commands that close the loop (no rclpy): which step a command
answers, whether it is usable, and what the plant applies when it is not.

Each actuator group (primary, secondary) has a :class:`CommandChannel`. A command is
accepted for step k only if it answers step k, has the expected number of forces and
all are finite; otherwise it is rejected with a reason. When no accepted command is there
in time the plant falls back to passive behaviour for that actuator (zero active force:
the passive springs and dampers remain), and after ``dead_after`` consecutive misses the
controller is declared dead (passive fallback until it answers again).

Waiting (lockstep): the plant waits for a channel until it has *heard* from it for the
current step (a valid command answering it, a command a fault injection took away, or a
controller's word that it could not use the sample; a malformed command is not an answer:
the plant waits on until the timeout), unless the controller's publisher is gone or the plant has already
timed out on it ``dead_after`` times in a row without hearing anything (a hung controller).
So a controller that comes back (a restarted process, a silence that ends) is waited for
again and rejoins on the first step it answers, and steps it was never asked about (no
sample sent) neither wait nor count as its misses.
"""
from __future__ import annotations

import math
from math import isfinite
from dataclasses import dataclass, field

import numpy as np

from .finite import all_finite

STATUS_OK, STATUS_LATE, STATUS_REJECTED, STATUS_FALLBACK = 0, 1, 2, 3   # = LoopStatus constants


@dataclass
class ChannelCounters:
    accepted: int = 0
    late: int = 0            # steps with no valid command in time
    rejected: int = 0        # malformed commands (length, NaN/Inf)
    stale: int = 0           # commands for a step already done (arrived too late)
    duplicates: int = 0      # further commands for a step that already has one (the first stands)
    fallback_steps: int = 0  # steps applied in passive fallback
    deaths: int = 0          # times the controller was declared dead
    recoveries: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class CommandChannel:
    """One actuator group's command stream."""

    name: str
    n: int
    dead_after: int = 3
    counters: ChannelCounters = field(default_factory=ChannelCounters)
    dead: bool = False
    last_force: np.ndarray = field(init=False)
    _pending: dict[int, tuple[np.ndarray, float]] = field(default_factory=dict)
    _heard: set[int] = field(default_factory=set)
    _misses: int = 0
    _timeouts: int = 0           # consecutive steps timed out without hearing from it
    gone: bool = False           # its publisher left the graph
    _rejected_now: bool = False

    def __post_init__(self) -> None:
        self.last_force = np.zeros(self.n)

    def hear(self, step: int) -> None:
        """The controller answered ``step`` (a command, even one not used, or its report
        that it could not use the sample): the plant need not wait for it."""
        self._heard.add(step)

    def offer(self, step: int, forces, expected_step: int, arrival: float) -> str | None:
        """A command arrived at ``arrival`` [s, monotonic]. Returns a rejection reason or None."""
        if step == expected_step and type(forces) is list and len(forces) == 1 and self.n == 1:
            v = forces[0]   # a law on floats (maglev_control.controllers.Scalar*): the common answer
            if type(v) is float and isfinite(v) and step not in self._pending:
                self._pending[step] = (forces, arrival)
                return None
        if step < expected_step:
            self.counters.stale += 1
            return None
        if step > expected_step:
            self.counters.rejected += 1
            self._rejected_now = True
            return f"{self.name} command answers step {step}, but step {expected_step} is current"
        if type(forces) is list and all(type(v) is float for v in forces):   # floats: used as they are
            f = forces
        else:
            try:
                f = np.asarray(forces, dtype=float)
            except (TypeError, ValueError):
                f = None
            if f is None or f.ndim != 1:
                self.counters.rejected += 1
                self._rejected_now = True
                return f"{self.name} command is not a sequence of {self.n} number(s): {str(forces)[:80]}"
        if len(f) != self.n:
            self.counters.rejected += 1
            self._rejected_now = True
            return f"{self.name} command has {len(f)} force(s), expected {self.n}"
        if not all_finite(f):
            self.counters.rejected += 1
            self._rejected_now = True
            return f"{self.name} command contains NaN/Inf: {list(map(float, f))}"
        return self._store(step, f, arrival)

    def _store(self, step: int, f, arrival: float) -> None:
        if step in self._pending:   # the first answer stands; a second one is counted, not applied
            self.counters.duplicates += 1
            return None
        self._pending[step] = (f, arrival)
        return None

    def reject_unreadable(self, why: str) -> str:
        """A message arrived on the command topic that is not a readable command: counted as
        rejected. Returns the reason."""
        self.counters.rejected += 1
        self._rejected_now = True
        return f"{self.name} command unreadable: {why}"

    def ready(self, step: int) -> bool:
        """True if the plant has heard from the controller for ``step``, or must not wait."""
        return (step in self._pending or step in self._heard or self.gone
                or (self.dead and self._timeouts >= self.dead_after))

    def has(self, step: int) -> bool:
        return step in self._pending

    def take(self, step: int, hold_last: bool = False, asked: bool = True,
             timed_out: bool = False) -> tuple[np.ndarray, int, float, str | None]:
        """(force, status, arrival, event) to apply at ``step``; clears older entries.

        ``hold_last``: when nothing valid arrived, hold the last force (real-time ZOH)
        instead of the passive fallback (zero active force). ``asked``: False when no
        sample was sent for this step (not the controller's miss). ``timed_out``: the
        plant stopped waiting for it (counts towards not waiting any more).
        """
        pending = self._pending
        entry = pending.pop(step, None)
        if entry is not None and not pending and not self._heard and not self.dead and not self._rejected_now:
            # the common step: its command arrived and nothing else is waiting (the rules below, in short)
            self._timeouts = self._misses = 0
            self.counters.accepted += 1
            self.last_force = entry[0]
            return entry[0], STATUS_OK, entry[1], None
        event = None
        if pending:
            for old in [k for k in pending if k < step]:
                del pending[old]
        heard = False
        if self._heard:
            heard = step in self._heard
            self._heard = {k for k in self._heard if k > step}
        if heard or entry is not None:
            self._timeouts = 0
        elif timed_out and asked:
            self._timeouts += 1
        rejected, self._rejected_now = self._rejected_now, False
        if entry is not None:
            force, arrival = entry
            self.counters.accepted += 1
            self._misses = 0
            if self.dead:
                self.dead = False
                self.counters.recoveries += 1
                event = f"{self.name} controller answers again at step {step}: active control resumed"
            self.last_force = force
            return force, STATUS_OK, arrival, event
        if asked:
            self._misses += 1
        if not self.dead and self._misses >= self.dead_after:
            self.dead = True
            self.counters.deaths += 1
            event = (f"{self.name} controller missed {self._misses} consecutive steps: declared dead, "
                     f"actuator in passive fallback")
        if self.dead:
            self.counters.fallback_steps += 1
            self.last_force = np.zeros(self.n)
            return self.last_force, STATUS_FALLBACK, math.nan, event
        if rejected:
            status = STATUS_REJECTED
        else:
            status = STATUS_LATE
            self.counters.late += 1
        if hold_last:
            return self.last_force, status, math.nan, event
        self.counters.fallback_steps += 1
        return np.zeros(self.n), status, math.nan, event

    def declare_dead(self, reason: str) -> str | None:
        """Declare dead now (e.g. its publisher disappeared). Returns an event text."""
        self.gone = True
        if self.dead:
            return None
        self.dead = True
        self.counters.deaths += 1
        return f"{self.name} controller lost ({reason}): actuator in passive fallback"

    def rejoin(self) -> None:
        """A restarted controller announced that it is ready: wait for it again from now on,
        whatever its timeouts before the restart (it still counts as dead until it answers)."""
        self.gone = False
        self._timeouts = 0

    def present(self) -> bool:
        """Its publisher is back (a restarted controller): wait for it again. Returns True
        if it had been gone."""
        was, self.gone = self.gone, False
        return was

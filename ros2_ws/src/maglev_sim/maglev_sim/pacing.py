"""When the loop writes a step: the two pacing strategies of ``maglev_sim.runner.LoopRunner`` (no rclpy).

lockstep  :class:`Lockstep`: write step k as soon as both commands for k are there
          (``ControlLoop.ready()``), or in counted fallback once ``command_timeout``
          seconds of wall time passed since its sample went out (a watchdog tick asks).
          With controllers in the same process (the numeric path) every answer is in
          when the sample has been handed over, so a missing one is missing at once.
          Deterministic: the result does not depend on timing unless a controller is late.
realtime  :class:`Realtime`: cycles on absolute deadlines t_k = t_0 + k T on the monotonic
          clock (ros2_control's loop, :class:`DeadlineClock`): at each deadline the loop
          applies the commands answering the previous sample (zero-order hold of the last
          valid one when late), advances one period and sends the next sample, so the
          controllers get one period for their round trip. A cycle that starts more than a
          period late re-anchors the schedule instead of running cycles back to back, and
          is counted.

A strategy decides *when*; what a step does (gates, fallbacks, restarts, statistics) is
the runner's and the loop's, the same for both. Clocks and sleeps are injected, so the
strategies are tested without waiting (tests/test_pacing.py).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:   # the runner imports this module
    from .runner import LoopRunner

MODES = ("lockstep", "realtime")
#: text of a lockstep step completed in fallback because its sample never went out
NO_SAMPLE_TEXT = "its step (no sensor sample was sent)"
#: text of a numeric (in-process) step completed without a controller's answer
IN_PROCESS_TEXT = "the numeric loop's step"


@dataclass
class Lockstep:
    """Advance on both commands, or after ``command_timeout`` [s] in fallback.

    ``synchronous``: the controllers answer inside the sample hand-over (in process): a
    step that is not ready then is completed at once in counted fallback.
    """

    command_timeout: float = 2.0
    synchronous: bool = False
    clock: Callable[[], float] = time.monotonic
    mode: str = field(default="lockstep", init=False)
    _sent_at: float = field(default=0.0, init=False)

    @property
    def watchdog_period(self) -> float:
        """How often [s] a remote graph should call ``LoopRunner.tick()``."""
        return min(0.05, self.command_timeout / 4)

    @property
    def timeout_text(self) -> str:
        return IN_PROCESS_TEXT if self.synchronous else f"{self.command_timeout} s"

    def begin(self, runner: "LoopRunner") -> None:
        """Step 0: send its sample and take whatever is ready."""
        runner.send_step()
        runner.pump()

    def sample_sent(self) -> None:
        """The sample of a new step went out now."""
        self._sent_at = self.clock()

    def timed_out(self) -> bool:
        """True when the controllers had ``command_timeout`` seconds and did not answer."""
        return self.clock() - self._sent_at > self.command_timeout

    def answered(self, runner: "LoopRunner") -> None:
        """A command or a controller's word came in: advance as far as the answers go."""
        runner.pump()

    def tick(self, runner: "LoopRunner") -> None:
        """Watchdog: a controller that does not answer in time gets its step in fallback."""
        if self.timed_out():
            runner.advance(timed_out=True, why=self.timeout_text)
        runner.pump()

    def stop(self) -> None:
        """Nothing runs on its own."""


@dataclass
class DeadlineClock:
    """Absolute deadlines every ``period`` [s]; counts misses and re-anchored (late) starts."""

    period: float
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep
    spin_margin: float = 50e-6   # sleep until this close to the deadline, then spin [s]
    misses: int = 0
    late_starts: int = 0
    skipped: int = 0             # deadlines that passed with no cycle at all (a late start skips them)
    _next: float = field(default=0.0, init=False)

    def start(self) -> None:
        self._next = self.clock()

    def wait_next(self) -> bool:
        """Sleep until the next deadline. Returns True if this cycle starts past it by more
        than a period (the schedule was re-anchored, the skipped deadlines counted)."""
        self._next += self.period
        remaining = self._next - self.clock()
        if remaining > 0:
            self.sleep(max(0.0, remaining - self.spin_margin))
            while self.clock() < self._next:
                pass
            return False
        if -remaining > self.period:
            skipped = int(-remaining // self.period)
            self.late_starts += 1
            self.misses += skipped
            self.skipped += skipped
            self._next += skipped * self.period
            return True
        return False

    def overran(self) -> bool:
        """After the cycle's work: True (and counted) if it ran past the next deadline."""
        if self.clock() > self._next + self.period:
            self.misses += 1
            return True
        return False

    def behind(self) -> bool:
        """True if now is already past the next deadline (the cycle will be late)."""
        return self.clock() > self._next + self.period


@dataclass
class Realtime:
    """Cycles on the deadlines of a :class:`DeadlineClock`, on a thread of their own
    (``begin`` starts it; ``threaded=False`` runs the cycles in the caller, for tests)."""

    period: float
    clock: Callable[[], float] = time.monotonic
    sleep: Callable[[float], None] = time.sleep
    threaded: bool = True
    presence_every: int = 100   # check the command publishers every this many steps
    mode: str = field(default="realtime", init=False)
    deadlines: DeadlineClock = field(init=False)
    synchronous: bool = field(default=False, init=False)
    _thread: threading.Thread | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.deadlines = DeadlineClock(self.period, self.clock, self.sleep)

    @property
    def timeout_text(self) -> str:
        return f"its deadline ({self.period} s)"

    def begin(self, runner: "LoopRunner") -> None:
        if not self.threaded:
            self.run(runner)
            return
        self._thread = threading.Thread(target=self.run, args=(runner,), name="loop_realtime", daemon=True)
        self._thread.start()

    def run(self, runner: "LoopRunner") -> None:
        """read, update, write at every deadline until the loop finishes."""
        d = self.deadlines
        d.start()
        with runner.lock:
            runner.send_step()
            runner.stop_if_asked()
        while True:
            d.wait_next()
            with runner.lock:
                if runner.loop.finished:
                    break
                if runner.loop.step % self.presence_every == 0:
                    runner.check_presence()
                runner.advance(hold_last=True, missed=d.behind(), why=self.timeout_text)
                if runner.loop.finished:
                    break
                runner.send_step()
                runner.stop_if_asked()
                if runner.loop.finished:
                    break
            d.overran()

    def sample_sent(self) -> None:
        """Real time does not wait on the sample."""

    def answered(self, runner: "LoopRunner") -> None:
        """Answers are taken at the next deadline."""

    def tick(self, runner: "LoopRunner") -> None:
        """The deadlines pace the loop; nothing to do between them."""

    def stop(self) -> None:
        """Wait for the cycle thread (the loop has finished)."""
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)


def make_pacing(mode: str, control_period: float, command_timeout: float, synchronous: bool = False
                ) -> Lockstep | Realtime:
    """The strategy of ``mode`` (one of MODES)."""
    if mode == "lockstep":
        return Lockstep(command_timeout, synchronous=synchronous)
    if mode == "realtime":
        if synchronous:
            raise ValueError("mode 'realtime' needs controllers that answer on their own (a graph): the "
                             "numeric path runs lockstep only")
        return Realtime(control_period)
    raise ValueError(f"mode = {mode!r}: expected one of {MODES}")

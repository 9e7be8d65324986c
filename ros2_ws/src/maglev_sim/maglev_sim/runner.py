"""The loop runner (no rclpy): one driver of ``ControlLoop`` for the node graph and the numeric path.

``ControlLoop`` (maglev_sim.loop) holds what a step is (read / update / write, the command
gates, statistics, events). ``LoopRunner`` holds what happens between steps, once for
every runner:

- the pacing strategy (maglev_sim.pacing): lockstep or real time;
- the lockstep step: send step k's sample, advance when both commands for k are in, or
  when no sample went out (a no-sample dropout: nothing can answer it), or in counted
  fallback when the strategy says the wait is over (watchdog, or at once in process);
- the controllers' presence (a command publisher that leaves: passive from then on);
- controller and recorder restarts (``controller_restart`` / ``recorder_restart``
  faults): the sample of the step a restart ends on is held until the new node is ready
  and matched, so a restarted controller rejoins on that step in every runner;
- the end of the run: the last partial batch, run_finished, the summary.

It talks to the world through a :class:`LoopPort`: the plant node implements it over DDS
(samples, records and events published; commands, node_ready and sample_rejected events
come back through ``on_command`` / ``on_node_ready`` / ``on_sample_rejected``), the numeric
path in process (maglev_numeric: the controller classes called directly, a synchronous
port). Every entry point takes ``lock``, so DDS callbacks and the real-time thread never
interleave inside a step.
"""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Protocol, Sequence

from .loop import ERROR, EXIT_OK, EXIT_STARTUP_TIMEOUT, INFO, WARN, ControlLoop, Event, SensorSample, StepRecord
from .pacing import NO_SAMPLE_TEXT, Lockstep, Realtime

#: process restarts the runner coordinates (maglev_sim.faults)
RESTART_KILL, RESTART_START = "kill", "start"


class LoopPort(Protocol):
    """What the runner needs from the world around the loop.

    ``synchronous``: the controllers answer inside ``send_sample`` (in process).
    """

    synchronous: bool

    def send_sample(self, sample: SensorSample) -> None:
        """Hand step k's sensor sample to the controllers (publish it)."""

    def send_record(self, record: StepRecord) -> None:
        """A completed step: its loop status and the state after it (batch it, write it)."""

    def send_event(self, event: Event) -> None:
        """A loop event as it happens (publish it, record it)."""

    def flush_records(self) -> None:
        """Send what ``send_record`` still holds (the last partial batch), before run_finished."""

    def restart(self, action: str, name: str) -> bool:
        """A restart fault's ``kill`` or ``start`` of ``name`` (primary, secondary, recorder) is
        due. Returns True when the restarted node is ready at once (in process); False when
        the runner must wait for its ``node_ready`` (another process restarts it)."""

    def restart_matched(self) -> bool:
        """Our side of a restarted node's endpoints has matched too (always True in process)."""

    def command_publishers(self) -> dict[str, int] | None:
        """Command publishers per channel now, or None when the controllers cannot leave."""

    def finished(self, exit_code: int, summary: dict[str, Any]) -> None:
        """The run ended with ``exit_code``; ``summary`` is what summary.json holds."""


class LoopRunner:
    """Drives one ControlLoop through a LoopPort with a pacing strategy.

    Args:
        loop: the loop at step 0.
        port: the world around it.
        pacing: ``maglev_sim.pacing.Lockstep`` or ``Realtime``.
        restart_timeout: how long [s] a held sample waits for a restarted node.
        progress: called as progress(step, n_steps) every ``progress_every`` steps.
        clock: monotonic clock [s] of the restart hold (injected in tests).
    """

    def __init__(self, loop: ControlLoop, port: LoopPort, pacing: Lockstep | Realtime,
                 restart_timeout: float = 30.0, progress: Callable[[int, int], None] | None = None,
                 progress_every: int = 0, clock: Callable[[], float] = time.monotonic) -> None:
        self.loop = loop
        self.port = port
        self.pacing = pacing
        self.restart_timeout = restart_timeout
        self.progress = progress
        self.progress_every = max(1, progress_every or loop.settings.n_steps // 10)
        self.clock = clock
        self.lock = threading.RLock()
        self.started = False
        self.exit_code: int | None = None
        self._busy = False          # inside pump(): an answer given synchronously only offers
        self._unsent = False        # the current step's sample never went out
        self._restarting: set[str] = set()
        self._held: SensorSample | None = None
        self._holding = False
        self._held_since = 0.0
        self._lockstep = pacing.mode == "lockstep"
        loop.on_event = port.send_event
        loop.before_finish = port.flush_records

    @property
    def lockstep(self) -> bool:
        return self._lockstep

    @property
    def holding(self) -> bool:
        """The current step's sample waits for a restarted node."""
        return self._holding

    # ------------------------------------------------------------------ start and stop
    def begin(self, how: str = "graph connected") -> None:
        """The controllers are there (``how``: what the run_started event says): step 0, and
        (lockstep in process) the whole run."""
        with self.lock:
            self.started = True
            self.loop.start(how)
            self.pacing.begin(self)

    def startup_failed(self, why: str) -> None:
        """The graph never connected: a startup_timeout event and exit 3."""
        with self.lock:
            self.loop.event(ERROR, "startup_timeout", f"graph not connected: {why}")
            self.finish(EXIT_STARTUP_TIMEOUT)

    def finish(self, exit_code: int = EXIT_OK) -> None:
        """End the run once: the pacing's counts, run_finished, the summary to the port."""
        with self.lock:
            if self.exit_code is not None:
                return
            if isinstance(self.pacing, Realtime):
                d = self.pacing.deadlines
                self.loop.deadline_misses, self.loop.late_starts = d.misses, d.late_starts
                self.loop.deadlines_skipped = d.skipped
            self.loop.finish(exit_code)
            self.exit_code = int(self.loop.exit_code or 0)
            self.port.finished(self.exit_code, self.loop.summary())

    def request_stop(self, exit_code: int, code: str, detail: str) -> bool:
        """Another node asks to stop the run (the recorder: the disk is nearly full): an ERROR
        event ``code`` with ``detail``, then the run finishes between two steps with
        ``exit_code`` (run_finished, the summary), as a touchdown does. False if the run has
        not started or has finished already."""
        with self.lock:
            if not self.started or self.loop.finished or self.loop.stop_code is not None:
                return False
            self.loop.event(ERROR, code, detail)
            self.loop.stop_code = int(exit_code)
            if not self._busy:   # inside pump() the pump's end finishes it
                self.stop_if_asked()
            return True

    # ------------------------------------------------------------------ answers coming in
    def on_command(self, channel: str, step: int, forces: Sequence[float], arrival: float | None = None) -> None:
        """A controller's command for ``step`` (``arrival``: its monotonic arrival time [s])."""
        with self.lock:
            if not self.started or self.loop.finished:
                return
            self.loop.offer(channel, step, forces, arrival)
            if not self._busy:
                self.pacing.answered(self)

    def on_unreadable_command(self, channel: str, why: str) -> None:
        """Bytes on a command topic that are no command: rejected, with an event."""
        with self.lock:
            if self.started and not self.loop.finished:
                self.loop.reject_unreadable(channel, why)

    def on_sample_rejected(self, channel: str, step: int, code: str = "sensor_sample_rejected") -> None:
        """The controller said no command comes for the sample of ``step`` (``code``: it cannot use
        the sample, or its plug-in law failed on it): no need to wait for it."""
        with self.lock:
            if not self.started or self.loop.finished:
                return
            self.loop.hear(channel, step, code)
            if not self._busy:
                self.pacing.answered(self)

    def on_node_ready(self, name: str) -> None:
        """A node (primary, secondary, recorder) announced that it is ready; a restarted one
        is waited for again from now on."""
        with self.lock:
            if name not in self._restarting:
                return
            self._restarting.discard(name)
            if name in self.loop.channels:   # its timeouts before the restart do not count
                self.loop.channels[name].rejoin()
            if self._holding and not self._restarting and self.port.restart_matched():
                self._release()              # else tick() releases it once matched

    def tick(self) -> None:
        """Watchdog (a remote graph calls it every ``pacing.watchdog_period`` s)."""
        with self.lock:
            if self.loop.finished or not self.started:
                return
            self.check_presence()
            if self._holding:
                self._tick_held()
                return
            self.pacing.tick(self)

    def check_presence(self) -> None:
        """A controller whose command publisher left is declared dead; one that came back is waited for."""
        counts = self.port.command_publishers()
        if counts is None:
            return
        for name, count in counts.items():
            channel = self.loop.channels[name]
            if not channel.gone and count == 0:
                self.loop.declare_dead(name, "its command publisher left the graph")
            elif channel.gone and count > 0 and channel.present():
                self.loop.event(INFO, "controller_present", f"a {name} command publisher is back: waiting for "
                                                            "its commands again")

    # ------------------------------------------------------------------ the steps
    def send_step(self) -> None:
        """read: the sample of the current step goes out (or is held for a restarted node,
        or none goes out: then the step is marked unsent)."""
        loop = self.loop
        restart_due = False
        if loop.has_faults:
            for action, name in loop.faults.restarts(loop.step):
                if action == RESTART_KILL:
                    self._restarting.add(name)
                    self.port.restart(action, name)
                elif name in self._restarting:
                    restart_due = self._lockstep   # real time does not wait for it: it rejoins when it answers
                    if self.port.restart(action, name):
                        self.on_node_ready(name)
        sample = loop.read()   # (emits fault_start / fault_end: a graph's orchestrator restarts the process)
        if sample is None:   # none goes out (a no-sample dropout), or the loop must stop (touchdown)
            self._unsent = True
            return
        if restart_due and self._restarting:
            self._holding, self._held, self._held_since = True, sample, self.clock()
            return
        self._send(sample)

    def _send(self, sample: SensorSample) -> None:
        pacing = self.pacing
        if not pacing.synchronous:   # (in process the answers are in at once: no wait to time)
            pacing.sample_sent()
        self.port.send_sample(sample)

    def pump(self) -> None:
        """Lockstep: advance as long as the current step can be completed."""
        loop = self.loop
        busy, self._busy = self._busy, True
        try:
            while not loop.done and not self._holding:
                if self._unsent:
                    self.advance(timed_out=True, why=NO_SAMPLE_TEXT)
                elif loop.ready():
                    self.advance()
                elif self.pacing.synchronous:
                    self.advance(timed_out=True, why=self.pacing.timeout_text)
                else:
                    break
        finally:
            self._busy = busy
        self.stop_if_asked()

    def stop_if_asked(self) -> None:
        """Finish a run the loop asked to stop (touchdown), once the last record is out."""
        if self.loop.stop_code is not None and not self.loop.finished:
            self.finish(self.loop.stop_code)

    def advance(self, timed_out: bool = False, hold_last: bool = False, missed: bool = False,
                why: str = "") -> None:
        """write: apply the current step's commands, integrate one period, send the next sample
        (lockstep) and the step's record."""
        loop = self.loop
        self._unsent = False
        record = loop.write(hold_last, timed_out, missed, why)
        if record is None:   # the plant diverged: the loop finished with its exit code
            self.finish(loop.exit_code or EXIT_OK)
            return
        last = loop.done
        if self._lockstep and not last:
            self.send_step()   # the critical path first: the controllers work on k+1 ...
        self.port.send_record(record)   # ... while the step's record goes out
        if self.progress is not None and record.step % self.progress_every == self.progress_every - 1:
            self.progress(record.step + 1, loop.settings.n_steps)
        if last:
            self.finish(loop.exit_code or EXIT_OK)
        elif loop.stop_code is not None:
            self.finish(loop.stop_code)

    # ------------------------------------------------------------------ restart hold
    def _tick_held(self) -> None:
        if not self._restarting and self.port.restart_matched():
            self._release()
            return
        if self.clock() - self._held_since < self.restart_timeout:
            return
        self.loop.event(WARN, "controller_restart_timeout",
                        f"{sorted(self._restarting)} not ready {self.restart_timeout} s after the restart: going "
                        "on without them")
        self._restarting.clear()
        self._release()

    def _release(self) -> None:
        """Send the held sample and go on."""
        self._holding = False
        sample, self._held = self._held, None
        if sample is not None and not self.loop.finished:
            self._send(sample)
            self.pump()

"""The loop runner (maglev_sim.runner) through a fake port on an injected clock: the lockstep
handshake, the watchdog's fallback and the dead controller, the restart hold and its
release, real-time pacing with late commands and missed deadlines, the in-process port.

The loop and the plant are the real ones (maglev_sim.plant_setup); only the world around
them (what a DDS port or the controllers would do) is scripted here.
"""
from __future__ import annotations

import json
import math
from typing import Any

import pytest

from maglev_sim.command_gate import STATUS_FALLBACK, STATUS_LATE, STATUS_OK
from maglev_sim.pacing import Lockstep, Realtime
from maglev_sim.plant_setup import build_loop, make_setup, parameter_spec
from maglev_sim.runner import LoopRunner


class FakeTime:
    def __init__(self) -> None:
        self.now = 0.0

    def clock(self) -> float:
        self.now += 1e-7
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class FakePort:
    """A remote graph: records what goes out; ``answer`` (if set) answers each sample at once."""

    synchronous = False

    def __init__(self, answer=None) -> None:
        self.samples, self.records, self.events, self.restarts = [], [], [], []
        self.answer = answer
        self.matched = True
        self.publishers = {"primary": 1, "secondary": 1}
        self.exit_code = None
        self.summary: dict[str, Any] = {}
        self.runner: LoopRunner | None = None

    def send_sample(self, s) -> None:
        self.samples.append(s.step)
        if self.answer is not None:
            self.answer(self.runner, s)

    def send_record(self, r) -> None:
        self.records.append(r)

    def send_event(self, ev) -> None:
        self.events.append(ev.code)

    def flush_records(self) -> None:
        pass

    def restart(self, action: str, name: str) -> bool:
        self.restarts.append((action, name))
        return False

    def restart_matched(self) -> bool:
        return self.matched

    def command_publishers(self) -> dict[str, int]:
        return dict(self.publishers)

    def finished(self, code: int, summary: dict) -> None:
        self.exit_code, self.summary = code, summary


def both(runner: LoopRunner, s) -> None:
    for channel in ("primary", "secondary"):
        runner.on_command(channel, s.step, [0.0], math.nan)


def make(port: FakePort, steps: int = 10, mode: str = "lockstep", faults: list | None = None,
         timeout: float = 1.0, t: FakeTime | None = None) -> LoopRunner:
    values = {name: default for name, default, _ in parameter_spec()}
    values.update(duration=steps * 1e-3, mode=mode, command_timeout=timeout, faults=json.dumps(faults or []))
    t = t or FakeTime()
    loop = build_loop(make_setup(values), clock=t.clock)
    pacing = (Lockstep(timeout, clock=t.clock) if mode == "lockstep"
              else Realtime(1e-3, clock=t.clock, sleep=t.sleep, threaded=False))
    runner = LoopRunner(loop, port, pacing, restart_timeout=5.0, clock=t.clock)
    port.runner = runner
    runner.time = t
    return runner


def test_lockstep_advances_on_both_commands_and_sends_each_sample_once() -> None:
    port = FakePort(answer=both)
    runner = make(port)
    runner.begin()
    assert port.exit_code == 0 and port.samples == list(range(10))
    assert [r.step for r in port.records] == list(range(10))
    assert all(r.statuses == (STATUS_OK, STATUS_OK) for r in port.records)
    assert port.events[0] == "run_started" and port.events[-1] == "run_finished"


def test_one_command_is_not_enough_and_the_watchdog_falls_back_after_the_timeout() -> None:
    port = FakePort(answer=lambda r, s: r.on_command("primary", s.step, [0.0], math.nan))
    runner = make(port, steps=6, timeout=1.0)
    runner.begin()
    assert port.records == []                  # step 0 waits for the secondary
    runner.tick()                              # before the timeout: nothing happens
    assert port.records == []
    runner.time.now += 1.5
    runner.tick()                              # past it: step 0 in fallback for the secondary only
    assert [r.statuses for r in port.records] == [(STATUS_OK, STATUS_LATE)]
    assert "command_late" in port.events
    for _ in range(2):                         # after dead_after (3) timeouts it is dead ...
        runner.time.now += 1.5
        runner.tick()
    assert port.records[-1].statuses == (STATUS_OK, STATUS_FALLBACK) and "fallback_passive" in port.events
    assert port.exit_code == 0                 # ... and not waited for: the rest runs without a tick
    assert len(port.records) == 6


def test_a_controller_whose_publisher_left_is_declared_dead_at_the_next_tick() -> None:
    port = FakePort(answer=lambda r, s: r.on_command("primary", s.step, [0.0], math.nan))
    runner = make(port, steps=4)
    runner.begin()
    port.publishers["secondary"] = 0
    runner.tick()
    assert "controller_lost" in port.events and port.exit_code == 0
    assert all(r.statuses[1] == STATUS_FALLBACK for r in port.records)


RESTART = [{"kind": "controller_restart", "controller": "primary", "start": 3, "end": 6}]


def test_the_sample_a_restart_ends_on_is_held_until_the_restarted_node_is_ready_and_matched() -> None:
    port = FakePort(answer=both)
    runner = make(port, steps=10, faults=RESTART)
    port.matched = False
    runner.begin()
    assert port.restarts == [("kill", "primary"), ("start", "primary")]
    assert port.samples == list(range(6)) and runner.holding    # step 6's sample waits
    runner.tick()
    assert runner.holding                                       # not ready: still held
    runner.on_node_ready("primary")
    assert runner.holding                                       # ready, but our side not matched yet
    port.matched = True
    runner.tick()                                               # the watchdog releases it once matched
    assert not runner.holding and port.samples == list(range(10)) and port.exit_code == 0


def test_a_restarted_node_that_never_comes_back_is_given_up_after_the_restart_timeout() -> None:
    port = FakePort(answer=both)
    runner = make(port, steps=10, faults=RESTART)
    runner.begin()
    assert runner.holding
    runner.time.now += 4.0
    runner.tick()
    assert runner.holding
    runner.time.now += 2.0                                      # past restart_timeout (5 s)
    runner.tick()
    assert "controller_restart_timeout" in port.events and port.exit_code == 0
    assert port.samples == list(range(10))


def test_real_time_holds_the_last_command_when_one_is_late_and_counts_missed_deadlines() -> None:
    t = FakeTime()
    answered = []

    def answer(runner: LoopRunner, s) -> None:
        if s.step == 4:
            t.now += 2.5e-3                                      # a slow cycle: two deadlines lost
        if s.step != 2:                                          # the answer to sample 2 never comes
            both(runner, s)
        answered.append(s.step)
    port = FakePort(answer=answer)
    runner = make(port, steps=8, mode="realtime", t=t)
    runner.begin()                                               # threaded=False: runs to the end here
    statuses = {r.step: r.statuses for r in port.records}
    assert statuses[2] == (STATUS_LATE, STATUS_LATE) and statuses[3] == (STATUS_OK, STATUS_OK)
    assert port.summary["deadline_misses"] >= 2 and port.summary["late_cycle_starts"] == 1
    assert port.exit_code == 0 and len(port.records) == 8


def test_a_synchronous_port_completes_an_unanswered_step_at_once() -> None:
    port = FakePort(answer=lambda r, s: r.loop.offer("primary", s.step, [0.0], math.nan))
    port.synchronous = True
    runner = make(port, steps=5)
    runner.pacing = Lockstep(1.0, synchronous=True)
    runner.begin()
    assert port.exit_code == 0 and len(port.records) == 5       # no tick was needed
    assert port.records[0].statuses == (STATUS_OK, STATUS_LATE)
    assert port.records[-1].statuses == (STATUS_OK, STATUS_FALLBACK)


def test_a_touchdown_sends_the_last_record_before_run_finished() -> None:
    """A 20 mm guideway step into the 10 mm gap: the sample of the step after it shows the
    touchdown; the record of the step that led there still goes out, then run_finished."""
    values = {name: default for name, default, _ in parameter_spec()}
    values.update(duration=0.2, **{"scenario.amplitude": 0.02, "scenario.start_time": 0.05})
    t = FakeTime()
    loop = build_loop(make_setup(values), clock=t.clock)
    port = FakePort(answer=both)
    runner = LoopRunner(loop, port, Lockstep(1.0, clock=t.clock), clock=t.clock)
    port.runner = runner
    runner.begin()
    assert port.exit_code == 6 and port.events[-1] == "run_finished" and "touchdown" in port.events
    last = port.records[-1]
    assert last.step + 1 == loop.plant.step_index == 50         # the state at the touchdown is recorded
    assert 0.01 + last.truth.y_p[0] - last.truth.y_i[0] < 0.0   # ... and it is the touched-down one


@pytest.mark.parametrize("code", ["node_ready"])
def test_node_ready_of_a_node_that_was_not_restarted_changes_nothing(code: str) -> None:
    port = FakePort(answer=both)
    runner = make(port, steps=3)
    runner.on_node_ready("primary")
    runner.begin()
    assert port.exit_code == 0 and len(port.records) == 3

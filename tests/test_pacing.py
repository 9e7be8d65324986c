"""The pacing strategies (maglev_sim.pacing) on an injected clock: deadlines, misses, late
starts and the lockstep timeout, without waiting for real time."""
from __future__ import annotations

import pytest

from maglev_sim.pacing import DeadlineClock, Lockstep, make_pacing, Realtime


class FakeTime:
    """A monotonic clock that a fake sleep moves forward; each read adds ``tick`` [s]."""

    def __init__(self, tick: float = 1e-6) -> None:
        self.now, self.tick, self.slept = 0.0, tick, []

    def clock(self) -> float:
        self.now += self.tick
        return self.now

    def sleep(self, seconds: float) -> None:
        self.slept.append(seconds)
        self.now += seconds


def test_a_cycle_on_time_sleeps_to_its_deadline_and_counts_nothing() -> None:
    t = FakeTime()
    d = DeadlineClock(1e-3, t.clock, t.sleep)
    d.start()
    start = t.now
    for k in range(1, 6):
        assert d.wait_next() is False
        assert t.now >= start + k * 1e-3          # never before the deadline ...
        assert t.now < start + k * 1e-3 + 1e-4    # ... and not long after it
        assert d.overran() is False
    assert (d.misses, d.late_starts) == (0, 0)
    assert all(s <= 1e-3 for s in t.slept)


def test_a_late_start_reanchors_and_counts_the_skipped_deadlines() -> None:
    t = FakeTime(tick=0.0)
    d = DeadlineClock(1e-3, t.clock, t.sleep, spin_margin=0.0)
    d.start()                      # t = 0, next deadline 1 ms
    t.now = 3.5e-3                 # the cycle's work took 3.5 ms
    assert d.wait_next() is True   # 2.5 periods past the 1 ms deadline: re-anchored
    assert (d.late_starts, d.misses, d.skipped) == (1, 2, 2)
    assert d.wait_next() is False and t.now == pytest.approx(4e-3)   # the next deadline is on the new grid


def test_overrun_and_behind_are_measured_against_the_next_deadline() -> None:
    t = FakeTime(tick=0.0)
    d = DeadlineClock(1e-3, t.clock, t.sleep, spin_margin=0.0)
    d.start()
    d.wait_next()                  # at 1 ms
    t.now = 2.2e-3                 # the cycle's work ran past the 2 ms deadline
    assert d.behind() is True and d.overran() is True and d.misses == 1
    d.wait_next()                  # 2 ms was missed: no sleep, not re-anchored (less than a period late)
    assert d.overran() is False and d.misses == 1


def test_lockstep_times_out_after_command_timeout_of_its_clock() -> None:
    t = FakeTime(tick=0.0)
    lock = Lockstep(command_timeout=0.5, clock=t.clock)
    lock.sample_sent()
    t.now = 0.49
    assert not lock.timed_out()
    t.now = 0.51
    assert lock.timed_out()
    assert lock.watchdog_period == pytest.approx(0.05) and Lockstep(0.1).watchdog_period == pytest.approx(0.025)
    assert lock.timeout_text == "0.5 s" and Lockstep(synchronous=True).timeout_text == "the numeric loop's step"


def test_make_pacing_refuses_real_time_in_process_and_unknown_modes() -> None:
    assert isinstance(make_pacing("realtime", 1e-3, 2.0), Realtime)
    with pytest.raises(ValueError, match="numeric path runs lockstep only"):
        make_pacing("realtime", 1e-3, 2.0, synchronous=True)
    with pytest.raises(ValueError, match="expected one of"):
        make_pacing("fast", 1e-3, 2.0)

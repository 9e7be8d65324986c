"""Command bookkeeping: acceptance, rejection reasons, late steps, dead controllers, recovery."""
from __future__ import annotations

import math

import numpy as np

from maglev_sim.command_gate import (STATUS_FALLBACK, STATUS_LATE, STATUS_OK, STATUS_REJECTED,
                                     CommandChannel)


def test_accepts_the_current_step_and_reports_its_arrival() -> None:
    ch = CommandChannel("primary", n=2)
    assert ch.offer(5, [1.0, -2.0], expected_step=5, arrival=10.5) is None
    assert ch.ready(5) and not ch.ready(6)
    force, status, arrival, event = ch.take(5)
    np.testing.assert_array_equal(force, [1.0, -2.0])
    assert (status, arrival, event) == (STATUS_OK, 10.5, None)
    assert ch.counters.accepted == 1


def test_rejections_name_the_reason_and_are_counted() -> None:
    ch = CommandChannel("secondary", n=1)
    assert "2 force(s), expected 1" in ch.offer(3, [1.0, 2.0], 3, 0.0)
    assert "NaN/Inf" in ch.offer(3, [math.nan], 3, 0.0)
    assert "answers step 4, but step 3" in ch.offer(4, [0.0], 3, 0.0)
    assert ch.counters.rejected == 3 and not ch.ready(3)
    force, status, _, _ = ch.take(3)
    assert status == STATUS_REJECTED and list(force) == [0.0]     # passive for this step


def test_stale_commands_are_counted_not_applied() -> None:
    ch = CommandChannel("primary", n=1)
    assert ch.offer(2, [9.0], expected_step=3, arrival=0.0) is None
    assert ch.counters.stale == 1 and not ch.ready(3)


def test_late_then_dead_then_recovered() -> None:
    ch = CommandChannel("primary", n=1, dead_after=3)
    ch.offer(0, [7.0], 0, 0.0)
    assert ch.take(0)[1] == STATUS_OK
    statuses = [ch.take(k, timed_out=True)[1] for k in (1, 2)]     # the plant waited in vain
    assert statuses == [STATUS_LATE, STATUS_LATE] and ch.counters.late == 2 and not ch.dead
    force, status, _, event = ch.take(3, timed_out=True)
    assert ch.dead and status == STATUS_FALLBACK and list(force) == [0.0]
    assert "declared dead" in event and ch.counters.deaths == 1
    assert ch.ready(4)                         # the plant no longer waits for a hung controller
    ch.offer(4, [1.5], 4, 0.0)
    force, status, _, event = ch.take(4)
    assert status == STATUS_OK and not ch.dead and "resumed" in event and ch.counters.recoveries == 1


def test_hold_last_keeps_the_previous_force_in_real_time() -> None:
    ch = CommandChannel("primary", n=1, dead_after=100)
    ch.offer(0, [4.0], 0, 0.0)
    ch.take(0)
    force, status, _, _ = ch.take(1, hold_last=True)
    assert status == STATUS_LATE and list(force) == [4.0]
    assert ch.counters.fallback_steps == 0


def test_declare_dead_once() -> None:
    ch = CommandChannel("secondary", n=1)
    assert "publisher left" in ch.declare_dead("its publisher left")
    assert ch.declare_dead("again") is None and ch.counters.deaths == 1


def test_a_controller_that_answered_is_waited_for_again_and_rejoins() -> None:
    """Dead after misses it was heard for (its answers were taken away): the plant still
    waits for it, so it rejoins on the first step it answers; unsent steps are no misses;
    a publisher that left is not waited for until it is back."""
    ch = CommandChannel("primary", n=1, dead_after=3)
    for k in range(3):
        ch.hear(k)
        assert ch.ready(k)
        ch.take(k)
    assert ch.dead and not ch.ready(3)          # alive: wait for its answer
    ch.offer(3, [2.0], 3, 0.0)
    assert ch.take(3)[1] == STATUS_OK and not ch.dead and ch.counters.recoveries == 1
    for k in range(4, 10):                      # no sample sent: neither a wait nor a miss
        ch.take(k, asked=False)
    assert not ch.dead
    ch.declare_dead("its publisher left")
    assert ch.ready(10) and ch.gone
    assert ch.present() and not ch.ready(10)    # back: waited for again


def test_a_restarted_controller_is_waited_for_again_after_its_timeouts() -> None:
    """Timed out dead_after times in a row: not waited for (a hung controller). Its restart
    (rejoin) makes the plant wait for it again, so it rejoins on the step it answers."""
    ch = CommandChannel("primary", n=1, dead_after=3)
    for k in range(3):
        assert not ch.ready(k)                  # waited for ...
        ch.take(k, timed_out=True)              # ... and it did not answer in time
    assert ch.dead and ch.ready(3)              # now the plant does not wait for it
    ch.rejoin()
    assert ch.dead and not ch.ready(3) and not ch.gone   # waited for again, still dead until it answers
    ch.offer(3, [1.0], 3, 0.0)
    assert ch.ready(3) and ch.take(3)[1] == STATUS_OK and not ch.dead and ch.counters.recoveries == 1

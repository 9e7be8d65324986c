"""The loop-speed options of issue 12: /clock at a lower rate, SCHED_FIFO for the loop.

``clock_every``: the plant publishes /clock on every N-th step only (tools read it; the
lockstep handshake keys on the step index). The numeric path writes the same bag layout.
``realtime_priority``: the graph runner starts the loop's processes under ``chrt --fifo``;
a priority out of range or one the OS refuses is a clear error before anything starts.
"""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import GraphRunError, run_graph
from maglev_bringup.realtime_priority import fifo_prefix
from maglev_bringup.simulate import simulate_run
from maglev_sim.parameters import ParameterError


@pytest.mark.parametrize("every", [1, 10, 7])
def test_numeric_bag_has_clock_on_every_nth_step(every: int, tmp_path) -> None:
    cfg = RunConfig(scenario="step", duration=0.1, clock_every=every)
    res = simulate_run(cfg, tmp_path / "run")
    from mcap.reader import make_reader
    steps = []
    for f in sorted((tmp_path / "run" / "bag").glob("*.mcap")):
        with open(f, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=["/clock"]):
                steps.append(round(message.log_time / 1e6))   # stamped with the step's time (1 ms period)
    assert res.summary["steps"] == 100
    assert steps == list(range(0, 100, every))


def test_graph_publishes_clock_on_every_tenth_step_by_default(ros_domain: int, tmp_path) -> None:
    cfg = RunConfig(scenario="step", duration=0.2)
    res = run_graph(cfg, tmp_path / "run", single_process=True, domain_id=ros_domain, quiet=True)
    from mcap.reader import make_reader
    steps = []
    for f in sorted(res.bag_path.glob("*.mcap")):
        with open(f, "rb") as stream:
            for _, channel, message in make_reader(stream).iter_messages(topics=["/clock"]):
                steps.append(round(message.log_time / 1e6))
    # /clock is best effort (it may drop): every one that arrived is on a 10th step, and most arrived
    assert steps and all(s % 10 == 0 for s in steps)
    assert len(steps) >= 15
    assert res.summary["steps"] == 200


def test_realtime_priority_out_of_range_is_refused() -> None:
    for bad in (120, -1, True, 1.5):
        with pytest.raises(ParameterError, match="realtime_priority"):
            if isinstance(bad, int) and not isinstance(bad, bool) and bad > 0:
                RunConfig(realtime_priority=bad)
            else:
                fifo_prefix(bad)
    assert fifo_prefix(0) == []


def _fifo_allowed() -> bool:
    try:
        fifo_prefix(10)
        return True
    except ParameterError:
        return False


@pytest.mark.skipif(not _fifo_allowed(), reason="this user may not use SCHED_FIFO (not root, no RLIMIT_RTPRIO)")
def test_the_prefix_really_runs_a_process_under_sched_fifo() -> None:
    prefix = fifo_prefix(10)
    out = subprocess.run([*prefix, sys.executable, "-c", "import os; print(os.sched_getscheduler(0), "
                          "os.sched_getparam(0).sched_priority)"], capture_output=True, text=True, check=True)
    policy, prio = out.stdout.split()
    assert int(policy) == os.SCHED_FIFO and int(prio) == 10
    # and without the prefix the same command is not (so the check can fail)
    plain = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                           capture_output=True, text=True, check=True)
    assert int(plain.stdout) != os.SCHED_FIFO


@pytest.mark.skipif(_fifo_allowed(), reason="this user may use SCHED_FIFO: the refusal cannot be shown")
def test_a_graph_asking_for_sched_fifo_without_permission_is_refused_before_it_starts(tmp_path) -> None:
    with pytest.raises(GraphRunError, match="may not use SCHED_FIFO"):
        run_graph(RunConfig(scenario="step", duration=0.1, realtime_priority=50), tmp_path / "run", quiet=True)
    assert not (tmp_path / "run" / "logs").exists()

"""The loop-speed options of issue 12: /clock at a lower rate, ground truth and loop status in
batches, SCHED_FIFO for the loop.

``clock_every``: the plant publishes /clock on every N-th step only (tools read it; the
lockstep handshake keys on the step index). The numeric path writes the same bag layout.
``batch_steps``: one PlantStateBatch / LoopStatusBatch per K steps (and the rest at the end);
the bag reads back the same per-step arrays whatever K.
``realtime_priority``: the graph runner starts the loop's processes under ``chrt --fifo``;
a priority out of range or one the OS refuses is a clear error before anything starts.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import GraphRunError, run_graph
from maglev_bringup.realtime_priority import fifo_prefix
from maglev_numeric.simulate import simulate_run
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


def test_numeric_bags_with_any_batch_size_read_back_the_same_steps(tmp_path) -> None:
    """K = 1, 7 and 50 over 100 steps: ceil(100 / K) batch messages of each kind, the last one
    partial, and read_bag gives identical per-step /maglev/state and /maglev/loop_status."""
    from maglev_analysis import read_bag
    from maglev_analysis.mcap_scan import scan_mcap

    got = {}
    for k in (1, 7, 50):
        res = simulate_run(RunConfig(scenario="step", duration=0.1, batch_steps=k, bag_layout="batched"),
                           tmp_path / f"k{k}")
        scan = scan_mcap(next(res.bag_path.glob("*.mcap")))
        counts = {ch.topic: len(scan.positions.get(cid, [])) for cid, ch in scan.channels.items()}
        assert counts["/maglev/state_batch"] == counts["/maglev/loop_status_batch"] == -(-100 // k), counts
        assert res.summary["published"]["/maglev/state_batch"] == -(-100 // k)
        got[k] = read_bag(res.bag_path)
    for topic in ("/maglev/state", "/maglev/loop_status"):
        ref = got[1].topics[topic]
        assert ref["step"].tolist() == list(range(1, 101) if topic == "/maglev/state" else range(100))
        for k in (7, 50):
            other = got[k].topics[topic]
            assert other.log_time.tolist() == ref.log_time.tolist()
            for name, col in ref.fields.items():
                np.testing.assert_array_equal(other[name], col, err_msg=f"{topic}.{name} K={k}")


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


def test_the_recorder_runs_one_priority_below_the_loop() -> None:
    from maglev_bringup.realtime_priority import recorder_priority
    assert [recorder_priority(p) for p in (0, 1, 2, 50, 99)] == [0, 1, 1, 49, 98]
    with pytest.raises(ParameterError, match="realtime_priority"):
        recorder_priority(100)

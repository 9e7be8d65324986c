"""Replay: a controller re-run on a recorded sensor stream reproduces the recorded commands
exactly with unchanged parameters and differs with changed ones; play mode republishes the
recorded bytes in order."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_bringup.replay import ReplayError, play, rerun_controller
from maglev_msgs.msg import SuspensionSensors
from maglev_sim import topics
from maglev_analysis.bag_reader import raw_messages
from maglev_sim.ros_common import qos_for


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory):
    import os
    os.environ["ROS_DOMAIN_ID"] = "199"
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="roughness", duration=0.8,
                    start_time=0.0, fade_in=0.1, semi_active=True)
    result = run_graph(cfg, tmp_path_factory.mktemp("replay") / "run", domain_id=199, quiet=True)
    return result.bag_path


@pytest.mark.parametrize("which", ["primary", "secondary"])
def test_rerun_with_same_parameters_is_exact(recorded_run, which: str, ros_domain: int) -> None:
    result = rerun_controller(recorded_run, which)
    assert result.steps == result.answered == 800
    assert result.recorded_rms[0] > 0.0          # the comparison is not between zeros
    assert result.max_abs_difference == [0.0]
    assert result.rms_difference == [0.0]


def test_rerun_with_changed_gain_differs(recorded_run, ros_domain: int) -> None:
    result = rerun_controller(recorded_run, "primary", {"gain": "3.7e8"})
    assert result.parameters["gain"] == 3.7e8
    # same sensor stream through a 37/27 larger gain: forces scale by that factor exactly
    np.testing.assert_allclose(result.forces, result.recorded * 3.7 / 2.7, rtol=1e-9)
    assert result.max_abs_difference[0] > 0.1 * result.recorded_rms[0]


def test_rerun_rejects_unknown_parameter(recorded_run) -> None:
    with pytest.raises(ReplayError, match="not a primary controller parameter"):
        rerun_controller(recorded_run, "primary", {"gian": "1"})


def test_play_republishes_recorded_bytes_in_order(recorded_run, ros_domain: int) -> None:
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("replay_listener", context=context)
    got: list[bytes] = []
    node.create_subscription(SuspensionSensors, topics.SENSORS, lambda m: got.append(bytes(m)),
                             qos_for(topics.SENSORS), raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        t0 = time.monotonic()
        counts = play(recorded_run, rate=4.0, topic_filter=[topics.SENSORS])
        elapsed = time.monotonic() - t0
        deadline = time.monotonic() + 10
        while len(got) < 800 and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=context)
    recorded = [m.data for m in raw_messages(recorded_run, [topics.SENSORS])[0]]
    assert counts == {topics.SENSORS: 800}
    assert got == recorded
    # 0.8 s of recorded time at rate 4 takes at least 0.2 s (pacing honoured, not a timing target)
    assert elapsed >= 0.8 / 4.0 * 0.95

"""Car bodies that pitch in the node graph (issue 24): the pitch sensors and the pitch state on
their own topics, the secondary controller pairing them by step, the bags and their analysis.

* Graph = numeric path, bit for bit, with ``--pitch --skyhook local`` (one process per node) and
  ``--skyhook modal`` (``--single-process``): /maglev/state, /maglev/pitch_state,
  /maglev/pitch_sensors and the commands. The numeric path's pitch is checked independently
  (tests/test_pitch_model.py, test_pitch_skyhook.py), and the graph only adds DDS between the
  same classes, so "identical" is the expectation.
* The numeric path's bag holds the same pitch messages, its sensors the plant's gyro and end
  accelerometers (independently: the finite difference of y_s' + x theta' from the state).
* A heave-only run's bag and node parameters are unchanged (no pitch topic, no pitch parameter).
* The body points' ride comfort from a graph run's bag equals the numeric run's.
"""
from __future__ import annotations

import numpy as np
import pytest

from maglev_analysis import read_bag
from maglev_analysis.body_points import bag_pitch_arrays, body_point_comfort, write_body_points
from maglev_bringup.graph_config import RunConfig, node_parameters
from maglev_bringup.graph_runner import run_graph
from maglev_bringup.scenario_runs import write_graph_body_points
from maglev_numeric.simulate import simulate
from maglev_sim import topics
from state_compare import assert_state_identical

#: a Table 1 car on four magnets in two groups (the wheelbase of tests/test_pitch_wheelbase.py),
#: a guideway step reaching the front group first
PITCH_RUN = dict(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=[2.0, 6.0, 19.0, 23.0],
                 design="active_primary_semiactive_secondary", scenario="step", duration=0.4)


def _assert_pitch_topics_equal(bag_dir, numeric) -> None:
    """The bag's pitch topics hold the numeric run's arrays, bit for bit, one message per step."""
    bag = read_bag(bag_dir)
    assert bag.warnings == []
    ps = bag.topic(topics.PITCH_STATE)
    np.testing.assert_array_equal(ps["step"], numeric.state["step"])
    np.testing.assert_array_equal(ps["pitch"], numeric.state["pitch"])
    np.testing.assert_array_equal(ps["pitch_rate"], numeric.state["pitch_rate"])
    sensors = bag.topic(topics.PITCH_SENSORS)
    np.testing.assert_array_equal(sensors["step"], numeric.sensors["step"])
    np.testing.assert_array_equal(sensors["pitch_rate"], numeric.sensors["pitch_rate"])
    np.testing.assert_array_equal(sensors["body_acceleration_centre"], numeric.sensors["body_acceleration"])
    for end in ("front", "rear"):
        np.testing.assert_array_equal(sensors[f"body_acceleration_{end}"],
                                      numeric.sensors[f"body_acceleration_{end}"], err_msg=end)
    np.testing.assert_array_equal(sensors.log_time, bag.topic(topics.SENSORS).log_time)   # same stamps


def _assert_the_pitch_skyhook_acted(numeric) -> None:
    """The comparison can fail: the car pitched and the links of a car got different forces (the
    heave skyhook gives each link of a car the same force)."""
    assert np.abs(numeric.state["pitch"]).max() > 1e-6
    f = numeric.state["secondary_force_command"][:, :4]
    assert np.abs(f[:, 0] - f[:, 3]).max() > 1e-3 * np.abs(f).max() > 0.0


@pytest.mark.parametrize("skyhook,single_process", [("local", False), ("modal", True)])
def test_graph_runs_the_pitch_skyhooks_as_the_numeric_path(skyhook: str, single_process: bool, ros_domain: int,
                                                           tmp_path) -> None:
    cfg = RunConfig(**PITCH_RUN, skyhook=skyhook)
    numeric = simulate(cfg)
    graph = run_graph(cfg, tmp_path / "run", single_process=single_process, domain_id=ros_domain, quiet=True)
    assert graph.summary["steps"] == numeric.summary["steps"] == 400
    assert graph.summary["fallback_steps"] == numeric.summary["fallback_steps"]
    assert sum(graph.summary["fallback_steps"].values()) == 0   # every command answered its step
    assert_state_identical(graph.bag_path, numeric)
    _assert_pitch_topics_equal(graph.bag_path, numeric)
    _assert_the_pitch_skyhook_acted(numeric)
    # run_graph.py's body_points.json (from the bag) is the numeric run's (from its arrays)
    write_graph_body_points(tmp_path / "graph.json", cfg, graph.bag_path)
    write_body_points(tmp_path / "numeric.json", cfg, numeric.state)
    assert (tmp_path / "graph.json").read_text() == (tmp_path / "numeric.json").read_text()


@pytest.mark.parametrize("bag_layout", ["per_step", "batched"])
def test_the_numeric_bag_holds_the_pitch_topics(bag_layout: str, tmp_path) -> None:
    cfg = RunConfig(**PITCH_RUN, skyhook="local", bag_layout=bag_layout)
    numeric = simulate(cfg, bag=tmp_path / "bag")
    _assert_pitch_topics_equal(tmp_path / "bag", numeric)
    # the end accelerometers, independently: (v_k - v_{k-1}) / T of y_s' + x theta' at x = +-l_b/2,
    # the sample of step k from the state after step k - 1 (at rest before step 0)
    half = 0.5 * cfg.consist().body_length
    period = 1.0 / cfg.control_rate
    v_s, om = numeric.state["secondary_velocity"], numeric.state["pitch_rate"]
    for end, x in (("front", half), ("rear", -half)):
        v = np.vstack([np.zeros((1, v_s.shape[1])), v_s + x * om])[:-1]    # the velocity at each sample
        expected = np.diff(v, axis=0, prepend=np.zeros((1, v.shape[1]))) / period
        np.testing.assert_allclose(numeric.sensors[f"body_acceleration_{end}"], expected, rtol=0,
                                   atol=1e-12 * np.abs(expected).max(), err_msg=end)
    assert np.abs(numeric.sensors["body_acceleration_front"]).max() > 1e-3
    # nose-up positive: the step reaches the front group first, so the front end rises first (the gyro
    # reads a positive pitch rate while the rear group is still on the old level)
    first = np.argmax(np.abs(numeric.sensors["pitch_rate"][:, 0]) > 1e-9)
    assert numeric.sensors["pitch_rate"][first, 0] > 0
    assert numeric.sensors["body_acceleration_front"][first, 0] > numeric.sensors["body_acceleration_rear"][first, 0]


def test_a_heave_only_run_has_no_pitch_topic_or_parameter(tmp_path) -> None:
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="step", duration=0.05,
                    cars=1, magnets_per_car=2)
    simulate(cfg, bag=tmp_path / "bag")
    bag = read_bag(tmp_path / "bag")
    assert set(bag.topics) >= {topics.SENSORS, topics.STATE}
    assert not set(bag.topics) & set(topics.PITCH_TOPIC_TYPES)
    assert topics.recorded_topic_types("per_step") == topics.recorded_topic_types("per_step", pitch=False)
    # the run config lists the sensors a heave-only run has, as before the pitch sensors existed
    assert not any(k.startswith(("pitch_rate", "body_acceleration_front", "body_acceleration_rear"))
                   for k in bag.run_config["sensors"]), bag.run_config["sensors"]
    params = node_parameters(cfg)
    for node, values in params.items():
        assert not {"pitch", "required_pitch_subscribers"} & set(values["ros__parameters"]), node
    pitched = node_parameters(RunConfig(**PITCH_RUN))
    assert pitched["maglev_plant"]["ros__parameters"]["required_pitch_subscribers"] == 2   # secondary + recorder
    assert pitched["maglev_secondary_controller"]["ros__parameters"]["pitch"] is True
    assert pitched["maglev_recorder"]["ros__parameters"]["pitch"] is True


def test_body_point_comfort_of_a_bag_is_the_numeric_runs(tmp_path) -> None:
    """The comfort at each car's centre and ends from the bag (bag_pitch_arrays) equals what the
    numeric path's arrays give (its body_points.json): the same accelerations, bit for bit."""
    cfg = RunConfig(**{**PITCH_RUN, "scenario": "roughness", "duration": 1.0, "fade_in": 0.1, "start_time": 0.0,
                       "seed": 5}, skyhook="local")
    numeric = simulate(cfg, bag=tmp_path / "bag")
    arrays = bag_pitch_arrays(read_bag(tmp_path / "bag"))
    for name in ("time", "pitch", "pitch_rate", "body_acceleration_centre", "body_acceleration_front",
                 "body_acceleration_rear"):
        np.testing.assert_array_equal(arrays[name], numeric.state[name], err_msg=name)
    period = 1.0 / cfg.control_rate
    from_bag, from_numeric = body_point_comfort(arrays, period, 0.1), body_point_comfort(numeric.state, period, 0.1)
    assert from_bag == from_numeric
    ends = {p["point"]: p["a_w_m_s2"] for p in from_bag}
    assert ends["front"] > 0 and ends["rear"] > 0 and ends["centre"] > 0


def test_a_bag_without_pitch_is_refused_by_name(tmp_path) -> None:
    simulate(RunConfig(scenario="step", duration=0.05), bag=tmp_path / "bag")
    with pytest.raises(ValueError, match="no /maglev/pitch_state in the bag: expected a run with pitch"):
        bag_pitch_arrays(read_bag(tmp_path / "bag"))


@pytest.mark.parametrize("skyhook", ["local", "modal"])
def test_replay_reruns_the_pitch_skyhook_on_the_recorded_gyro(skyhook: str, ros_domain: int, tmp_path) -> None:
    """replay_bag --rerun secondary on a pitch run: the controller gets each step's recorded
    BodyPitchSensors beside its sample and answers every step with the recorded forces exactly;
    with a different pitch damping (modal) or without the gyro's effect the forces differ."""
    from maglev_bringup.replay import rerun_controller

    cfg = RunConfig(**PITCH_RUN, skyhook=skyhook)
    numeric = simulate(cfg, bag=tmp_path / "bag")
    _assert_the_pitch_skyhook_acted(numeric)
    same = rerun_controller(tmp_path / "bag", "secondary")
    assert same.steps == same.answered == numeric.summary["steps"]
    assert max(same.recorded_rms) > 0.0 and max(same.max_abs_difference) == 0.0
    if skyhook == "local":   # the primary of the 1 x 4 car too: the per-magnet gain K/N, as the graph gave it
        prim = rerun_controller(tmp_path / "bag", "primary")
        assert prim.parameters["gain"] == pytest.approx(cfg.node_laws()[0].gain / 4, rel=1e-15)
        assert max(prim.recorded_rms) > 0.0 and max(prim.max_abs_difference) == 0.0
    if skyhook == "modal":
        c_theta = same.parameters["pitch_skyhook_damping"]
        other = rerun_controller(tmp_path / "bag", "secondary", {"pitch_skyhook_damping": str(3.0 * c_theta)})
        assert max(other.max_abs_difference) > 1e-3 * max(other.recorded_rms)

"""Runs of an M x N consist: the 1 x N special case against the 2-DOF, a 2 x 4 graph run's
channels and the delay of each magnet's input, bad consists refused with a clear error."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_analysis import read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate
from maglev_sim.parameters import ParameterError
from maglev_sim.plant_setup import make_setup
from maglev_numeric.simulate import plant_values
from maglev_bringup.graph_config import node_parameters

A = 1.0e-3


@pytest.mark.parametrize("design", ["tr06_passive", "active_primary_semiactive_secondary"])
@pytest.mark.parametrize("n", [2, 4])
def test_one_car_on_n_magnets_at_one_position_is_the_2dof(design: str, n: int) -> None:
    """Table 2 shared out over N links (each magnet m_p/N, k_p/N, c_p/N, K/N; each link k_s/N,
    c_s/N, 1/N of the skyhook force) at one position is the 2-DOF vehicle: the car body and
    every magnet move as the 2-DOF's do, to round-off."""
    base = dict(design=design, scenario="step", duration=1.5, amplitude=A, start_time=0.05)
    ref = simulate(RunConfig(**base))
    car = simulate(RunConfig(**base, magnets_per_car=n, magnet_positions=[10.0] * n))
    assert car.state["primary_displacement"].shape == (1500, n)
    np.testing.assert_allclose(car.state["secondary_displacement"], ref.state["secondary_displacement"],
                               rtol=0, atol=1e-12 * A)
    for j in range(n):
        np.testing.assert_allclose(car.state["primary_displacement"][:, j],
                                   ref.state["primary_displacement"][:, 0], rtol=0, atol=1e-12 * A)
    # each link carries 1/N of the 2-DOF's forces
    for name in ("primary_force", "secondary_force"):
        np.testing.assert_allclose(car.state[name].sum(axis=1), ref.state[name][:, 0], rtol=0,
                                   atol=1e-9 * max(1.0, np.max(np.abs(ref.state[name]))))
    # and the comparison is not trivial: the body moves by most of the step
    assert np.max(ref.state["secondary_displacement"]) > 0.5 * A


def test_two_cars_on_four_magnets_graph_run(ros_domain: int, tmp_path) -> None:
    """8 magnet and 2 car channels; each magnet's input arrives offset/speed after the first."""
    speed, start = 100.0, 0.05
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="step", duration=0.6, amplitude=A,
                    start_time=start, speed=speed, cars=2, magnets_per_car=4, intercar_stiffness=1.0e5)
    result = run_graph(cfg, tmp_path / "run", domain_id=ros_domain, quiet=True)
    bag = read_bag(result.bag_path)
    sensors, state = bag.topic("/maglev/sensors"), bag.topic("/maglev/state")
    assert sensors["air_gap"].shape == (600, 8) and sensors["body_acceleration"].shape == (600, 2)
    assert state["primary_displacement"].shape == (600, 8) and state["secondary_displacement"].shape == (600, 2)
    assert state["secondary_force"].shape == (600, 8)      # one secondary actuator per link
    assert np.asarray(bag.topic("/maglev/primary/command")["force"]).shape == (600, 8)   # one force per magnet
    offsets = np.asarray(bag.run_config["magnet_offsets"])
    np.testing.assert_allclose(offsets, [0.0, 6.25, 12.5, 18.75, 25.0, 31.25, 37.5, 43.75])
    T = cfg.control_period
    y_i, y_p = state["guideway_displacement"], state["primary_displacement"]
    t = state.stamp
    for j, off in enumerate(offsets):
        arrival = start + off / speed
        # the guideway input of magnet j steps at its own delay (sampled at the step after)
        first_input = t[np.argmax(y_i[:, j] > 0.5 * A)]
        assert arrival <= first_input <= arrival + T + 1e-12, (j, first_input, arrival)
        # the magnet responds there: before it only the body's coupling moves it (< 2 % of A)
        before = t < arrival - 1e-9
        assert np.max(np.abs(y_p[before, j]), initial=0.0) < 0.02 * A, j
        first_move = t[np.argmax(np.abs(y_p[:, j]) > 0.03 * A)]
        assert arrival <= first_move <= arrival + 3 * T + 1e-12, (j, first_move, arrival)
    # the two car bodies: the rear one follows later
    y_s = state["secondary_displacement"]
    k_front, k_rear = np.argmax(y_s[:, 0] > 0.2 * A), np.argmax(y_s[:, 1] > 0.2 * A)
    assert k_rear > k_front


@pytest.mark.parametrize("changes, match", [
    ({"cars": 0}, "cars"),
    ({"magnets_per_car": 2, "magnet_positions": [1.0, 2.0, 3.0]}, "magnet_positions has 3"),
    ({"magnet_positions": [30.0]}, r"magnet_positions = \[30.0\]"),
    ({"intercar_stiffness": -1.0}, "intercar_stiffness"),
    ({"car_length": 0.0}, "car_length"),
])
def test_bad_consists_are_refused_by_name(changes, match) -> None:
    with pytest.raises(ParameterError, match=match):
        RunConfig(**changes)


def test_plant_rejects_a_command_of_the_wrong_length() -> None:
    setup = make_setup(plant_values(node_parameters(RunConfig(cars=2, magnets_per_car=2), expect_recorder=False)))
    from maglev_sim.plant_setup import build_loop
    loop = build_loop(setup)
    with pytest.raises(ParameterError, match="primary command has 3 force"):
        loop.plant.advance(np.zeros(3), np.zeros(4))
    # the loop's gate refuses it before it reaches the plant, with a reason
    assert "expected 4" in loop.offer("secondary", 0, np.zeros(2))

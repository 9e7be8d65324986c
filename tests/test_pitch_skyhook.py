"""The secondary skyhook with pitch (issue 24): ``--skyhook local`` and ``--skyhook modal``.

* The laws on one sample: local gives each link -(c_sky/N)(v_s + x_n omega); modal's link
  forces add up to the heave force -c_sky v_s and their moments about the centre to
  -c_theta omega, also for magnets placed asymmetrically.
* Closed loop on a car with symmetric magnets (the numeric path): heave and pitch decouple
  there (sum x_n = 0), so the local skyhook leaves the heave y_s as the heave skyhook gives it
  (to round-off) and damps the pitch the heave skyhook does not reach; modal with its default
  c_theta = (c_sky/N) sum x_n^2 is then the local law (f_n = F/N + M x_n / sum x^2).
* Refusals: local/modal without pitch (the graph runs them: tests/test_pitch_graph.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.run_checks import check_runs
from maglev_control.controllers import SecondaryController, SecondaryControllerConfig
from maglev_numeric.simulate import simulate
from maglev_sim.parameters import ParameterError, SecondaryControlParameters

T = 1.0e-3
C_SKY = 8.8e4


def _controller(kind: str, levers, cars: int = 2, c_theta: float = 0.0) -> SecondaryController:
    n = len(levers)
    return SecondaryController(SecondaryControllerConfig(
        law=SecondaryControlParameters(skyhook_damping=C_SKY), control_period=T, n_cars=cars, n_magnets=cars * n,
        skyhook=kind, link_levers=tuple(levers), pitch_damping=c_theta))


def test_local_skyhook_acts_on_the_velocity_at_each_link() -> None:
    levers = (9.0, 3.0, -4.0, -11.0)
    ctl = _controller("local", levers)
    acc, omega = np.array([0.5, -0.2]), np.array([0.01, -0.03])
    f = ctl.update(acc, np.full(8, 0.01), np.zeros(8), omega)
    v_s = acc * T                                                   # one rectangular step from rest
    for i in range(2):
        for k, x in enumerate(levers):
            assert f[4 * i + k] == pytest.approx(-C_SKY / 4 * (v_s[i] + x * omega[i]), rel=1e-12)


def test_modal_skyhook_gives_the_heave_force_and_the_pitch_moment() -> None:
    levers = np.array([10.0, 6.0, 1.0, -8.0, -9.5])                # asymmetric: sum x != 0
    c_theta = 2.5e6
    ctl = _controller("modal", levers, c_theta=c_theta)
    acc, omega = np.array([0.4, -0.7]), np.array([-0.02, 0.05])
    f = ctl.update(acc, np.full(10, 0.01), np.zeros(10), omega).reshape(2, 5)
    v_s = acc * T
    assert f.sum(axis=1) == pytest.approx(-C_SKY * v_s, rel=1e-12)
    assert (f * levers).sum(axis=1) == pytest.approx(-c_theta * omega, rel=1e-12)


def test_pitch_skyhooks_need_the_gyro_and_two_positions() -> None:
    ctl = _controller("local", (5.0, -5.0))
    from maglev_control.controllers import SensorSampleError
    with pytest.raises(SensorSampleError, match="pitch_rate"):
        ctl.update(np.zeros(2), np.full(4, 0.01), np.zeros(4), None)
    with pytest.raises(ParameterError, match="link_levers"):
        _controller("modal", (5.0, 5.0))


def _run(skyhook: str, **kw):
    cfg = RunConfig(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=[2.0, 6.0, 19.0, 23.0],
                    design="active_primary_semiactive_secondary", skyhook=skyhook, duration=2.0, **kw)
    result = simulate(cfg)
    assert result.exit_code == 0
    return result.state


def test_closed_loop_local_skyhook_damps_pitch_and_leaves_the_decoupled_heave() -> None:
    heave, local, modal = _run("heave"), _run("local"), _run("modal")
    y_heave, y_local = heave["secondary_displacement"][:, 0], local["secondary_displacement"][:, 0]
    assert np.abs(y_heave).max() > 5e-4                                        # a real heave response
    assert np.max(np.abs(y_local - y_heave)) < 1e-9 * np.abs(y_heave).max()  # heave decoupled from pitch
    om_heave, om_local = heave["pitch_rate"][:, 0], local["pitch_rate"][:, 0]
    late = heave["time"] > 0.6                                                 # after the rear magnets' step
    assert np.sqrt(np.mean(om_local[late] ** 2)) < 0.8 * np.sqrt(np.mean(om_heave[late] ** 2))
    scale = np.abs(om_local).max()
    assert np.max(np.abs(modal["pitch_rate"][:, 0] - om_local)) < 1e-9 * scale   # modal default = local here


def test_pitch_skyhooks_are_refused_where_they_cannot_work() -> None:
    with pytest.raises(ParameterError, match="without pitch"):
        RunConfig(skyhook="local")
    with pytest.raises(ParameterError, match="expected skyhook: modal"):
        RunConfig(pitch=True, magnets_per_car=2, pitch_skyhook_damping=1e6)
    check_runs([RunConfig(pitch=True, magnets_per_car=2)], "graph")   # the graph has the gyro's topic now


def test_graph_runs_a_pitching_car_with_the_heave_skyhook_as_the_numeric_path(ros_domain: int, tmp_path) -> None:
    """The graph's plant pitches too (its sensors and state messages unchanged): with the heave
    skyhook (no gyro needed) the recorded /maglev/state is the numeric path's, bit for bit."""
    from maglev_analysis import read_bag
    from maglev_bringup.graph_runner import run_graph

    cfg = RunConfig(pitch=True, vehicle="table1", magnets_per_car=4, skyhook="heave", duration=0.4,
                    design="active_primary_semiactive_secondary")
    numeric = simulate(cfg)
    graph = run_graph(cfg, tmp_path / "run", domain_id=ros_domain, quiet=True)
    state = read_bag(graph.bag_path).topic("/maglev/state")
    for name in ("primary_displacement", "secondary_displacement", "secondary_velocity", "secondary_force"):
        assert state[name].shape == numeric.state[name].shape
        assert np.array_equal(state[name], numeric.state[name]), name
    assert np.abs(numeric.state["pitch"]).max() > 1e-6     # and the car did pitch

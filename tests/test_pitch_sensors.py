"""The pitch sensors' models and faults (issue 24): the pitch-rate gyro and the accelerometers at
the body's ends have the noise, bias and faults of the other sensors; a secondary plug-in law
gets the gyro in its sample (in the numeric path and, paired by step, in the graph).

Independent references: the sensors of step k are the state after step k - 1 (the gyro) plus what
the model adds (a bias, a fault window); the law's forces are recomputed here from the recorded gyro.
"""
from __future__ import annotations

import textwrap

import numpy as np
import pytest

from maglev_analysis import read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate
from maglev_sim import topics
from maglev_sim.parameters import ParameterError
from state_compare import assert_state_identical

BASE = dict(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=[2.0, 6.0, 19.0, 23.0],
            design="active_primary_semiactive_secondary", scenario="step", duration=0.3)


def _gyro_truth(numeric) -> np.ndarray:
    """The true pitch rate at each sample: the state after the previous step (rest before step 0)."""
    om = numeric.state["pitch_rate"]
    return np.vstack([np.zeros((1, om.shape[1])), om[:-1]])


def test_gyro_bias_and_noise_act_on_the_gyro_only() -> None:
    ideal = simulate(RunConfig(**BASE))
    biased = simulate(RunConfig(**BASE, sensors={"pitch_rate_bias": 0.01}))
    np.testing.assert_allclose(biased.sensors["pitch_rate"] - _gyro_truth(biased), 0.01, rtol=0, atol=1e-15)
    # the local skyhook reads the biased gyro: other forces than the ideal run's
    assert np.abs(biased.state["secondary_force_command"] - ideal.state["secondary_force_command"]).max() > 1.0
    noisy = simulate(RunConfig(**BASE, sensors={"body_acceleration_front_noise": 0.5}))
    err = noisy.sensors["body_acceleration_front"] - ideal.sensors["body_acceleration_front"]
    assert 0.4 < np.std(err) < 0.6                                # the stated std [m/s^2]
    # the centre accelerometer and the gyro are untouched, and so is the loop (nothing reads the ends)
    np.testing.assert_array_equal(noisy.sensors["body_acceleration"], ideal.sensors["body_acceleration"])
    np.testing.assert_array_equal(noisy.sensors["pitch_rate"], ideal.sensors["pitch_rate"])
    np.testing.assert_array_equal(noisy.state["secondary_force_command"], ideal.state["secondary_force_command"])


def test_a_gyro_fault_is_applied_in_its_window_and_costs_the_skyhook_those_steps() -> None:
    stuck = simulate(RunConfig(**BASE, faults=[{"kind": "sensor_stuck", "channel": "pitch_rate", "index": 0,
                                                "value": 0.02, "start": 100, "end": 150}]))
    rate = stuck.sensors["pitch_rate"][:, 0]
    assert np.all(rate[100:150] == 0.02)
    np.testing.assert_array_equal(rate[:100], _gyro_truth(stuck)[:100, 0])
    np.testing.assert_array_equal(rate[150:], _gyro_truth(stuck)[150:, 0])
    lost = simulate(RunConfig(**BASE, faults=[{"kind": "sensor_dropout", "channel": "pitch_rate", "mode": "nan",
                                               "start": 100, "end": 110}]))
    # a NaN gyro: the local skyhook cannot use those 10 samples (passive fallback, counted); the primary can
    assert lost.summary["fallback_steps"]["secondary"] == 10
    assert lost.summary["fallback_steps"]["primary"] == 0


def test_a_pitch_sensor_fault_without_pitch_is_refused_by_name() -> None:
    with pytest.raises(ParameterError, match="pitch_rate.*in a run without pitch.*need pitch: true"):
        RunConfig(scenario="step", duration=0.1,
                  faults=[{"kind": "sensor_bias", "channel": "pitch_rate", "value": 0.1}])
    with pytest.raises(ParameterError, match="pitch_rate_bias"):
        RunConfig(**BASE, sensors={"pitch_rate_bias": float("nan")})


LAW = textwrap.dedent('''
    import numpy as np

    class PitchDamper:
        """Secondary: each link of a car -c * pitch_rate * (+1 front half, -1 rear half) [N]."""
        PARAMETERS = {"c": (2.0e5, "[N s/rad]")}

        def __init__(self, context, params):
            self.n, self.cars, self.c = context.magnets_per_car, context.n_cars, params["c"]
            self.sign = np.where(np.arange(self.n) < self.n / 2, 1.0, -1.0)

        def reset(self):
            pass

        def update(self, sample):
            if sample.pitch_rate is None:
                raise ValueError("no gyro in the sample")
            return (-self.c * np.outer(sample.pitch_rate, self.sign)).reshape(-1)
''')


def test_a_secondary_plugin_gets_the_gyro_in_the_graph_as_in_the_numeric_path(ros_domain: int, tmp_path) -> None:
    law = tmp_path / "pitch_damper.py"
    law.write_text(LAW, encoding="utf-8")
    cfg = RunConfig(**BASE, secondary_law=f"{law}:PitchDamper")
    numeric = simulate(cfg)
    assert sum(numeric.summary["fallback_steps"].values()) == 0
    f = numeric.state["secondary_force_command"]
    expected = -2.0e5 * numeric.sensors["pitch_rate"][:, [0]] * np.array([1.0, 1.0, -1.0, -1.0])
    np.testing.assert_array_equal(f, expected)                 # the law saw the sample's gyro
    assert np.abs(f).max() > 1.0
    graph = run_graph(cfg, tmp_path / "run", domain_id=ros_domain, quiet=True)
    assert sum(graph.summary["fallback_steps"].values()) == 0
    assert_state_identical(graph.bag_path, numeric)
    np.testing.assert_array_equal(read_bag(graph.bag_path).topic(topics.PITCH_SENSORS)["pitch_rate"],
                                  numeric.sensors["pitch_rate"])


def test_the_pitch_channels_are_the_message_s_and_read_from_their_bytes() -> None:
    from maglev_sim.cdr_wire import WireFormatError, read_pitch_sensors
    from maglev_sim.loop_messages import PITCH_SENSORS_TYPE, LoopMessages
    from maglev_sim.plant import SensorSample
    from maglev_sim.sensors import PITCH_CHANNELS

    messages = LoopMessages()
    fields = [name for name, _ in messages.typestore.fielddefs[PITCH_SENSORS_TYPE][1]]
    assert fields == ["header", "step", "pitch_rate", "body_acceleration_centre", *PITCH_CHANNELS[1:]]
    sample = SensorSample(7, 0.007, np.zeros(4), np.zeros(4), np.array([0.5, -0.25]), np.zeros(4),
                          pitch_rate=np.array([1e-3, -2e-3]), body_acceleration_front=np.array([1.0, 2.0]),
                          body_acceleration_rear=np.array([-1.0, -3.0]))
    data = messages.pitch_sensors(sample)
    wire = read_pitch_sensors(data)
    assert (wire.step, wire.sec, wire.nanosec) == (7, 0, 7_000_000)
    assert wire.pitch_rate.tolist() == [1e-3, -2e-3] and wire.body_acceleration_centre.tolist() == [0.5, -0.25]
    assert wire.body_acceleration_front.tolist() == [1.0, 2.0] and wire.body_acceleration_rear.tolist() == [-1.0, -3.0]
    with pytest.raises(WireFormatError, match="BodyPitchSensors"):
        read_pitch_sensors(data[:40])

"""The analysis, the report and the viewer layouts on M cars x N magnets.

Runs of the numeric path (maglev_bringup.simulate: the graph's loop without DDS, recorded
in the graph's bag layout) with a known answer:

- a 1 x 4 car with every magnet at one position moves as the 2-DOF car of Section 3: every
  magnet's step metrics equal magnet 0's, and all of them match the run's model within the
  tolerances of tests/test_graph_end_to_end.py (overshoot 0.5 percentage points, 5 %
  settling time 1 %); that model (the plant's per-magnet ``vehicle`` on the 1 x 4 consist,
  K/N per magnet) is the 2-DOF closed loop of ``vehicle_per_car``, while the per-magnet
  values taken for a whole car would be another loop;
- a 2 x 4 consist with distributed magnets: 8 magnet and 2 car channels, each magnet's
  y_p meets the step at start_time + offset_j / speed (within one control period), the
  car bodies follow the run's 2 x 4 model with its magnets' delayed inputs; on roughness
  one PSD / ride-comfort entry per car (each against that model's PSD) and H1 of the
  first and last magnet and car.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from maglev_analysis import analyze_run, read_bag, write_report
from maglev_analysis.bag_writer import default_run_config, write_synthetic_run
from maglev_analysis.viewer_layouts import (foxglove_layout, foxglove_paths, plotjuggler_curves,
                                            plotjuggler_layout)
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate_run

ROOT = Path(__file__).resolve().parent.parent
AMPLITUDE = 1.0e-3
START = 0.1
PERIOD = 1.0e-3


@pytest.fixture(scope="module")
def one_position(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("consist") / "1x4_one_position"
    simulate_run(RunConfig(scenario="step", duration=2.0, amplitude=AMPLITUDE, start_time=START, cars=1,
                           magnets_per_car=4, magnet_positions=[12.5, 12.5, 12.5, 12.5]), run)
    return run


@pytest.fixture(scope="module")
def distributed_step(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("consist") / "2x4_step"
    simulate_run(RunConfig(scenario="step", duration=3.0, amplitude=AMPLITUDE, start_time=START, cars=2,
                           magnets_per_car=4), run)
    return run


def _metrics(entry: dict) -> dict:
    return entry["measured"]


def test_one_position_car_every_magnet_is_the_2dof_car(one_position: Path) -> None:
    result = analyze_run(one_position / "bag")
    s = result.numbers["step_response"]
    assert s["consist"]["n_cars"] == 1 and s["consist"]["magnets_per_car"] == 4
    assert s["model_exact"] is True
    assert len(s["magnets"]) == 4 and len(s["cars"]) == 1
    first = s["magnets"][0]["channels"]
    for m in s["magnets"]:
        assert m["arrival_s"] == pytest.approx(START)
        for name in ("y_p", "air_gap"):
            got, ref = _metrics(m["channels"][name]), _metrics(first[name])
            for key in ("overshoot", "peak_time", "settling_time", "steady_state"):
                assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-12), (m["label"], name, key)
    # every channel against the 2-DOF model: the e2e tolerances
    channels = [(m["label"], name, m["channels"][name]) for m in s["magnets"] for name in ("y_p", "air_gap")]
    channels.append(("car 1", "y_s", s["cars"][0]["channels"]["y_s"]))
    for label, name, e in channels:
        got, model = e["measured"], e["predicted"]
        assert abs(got["overshoot"] - model["overshoot"]) <= 0.5, (label, name, got, model)
        assert got["settling_time"] == pytest.approx(model["settling_time"], rel=0.01), (label, name, got, model)
    # the 2-DOF keys are the first magnet and car, as for a single magnet
    assert s["channels"]["y_p"] == first["y_p"] and s["channels"]["y_s"] == s["cars"][0]["channels"]["y_s"]


def test_model_is_built_from_the_car_level_vehicle(one_position: Path) -> None:
    """The run's model (the plant's per-magnet ``vehicle`` on the 1 x 4 consist, K/N per
    magnet, c_sky per car) has the 2-DOF closed loop of the car-level values
    (maglev_control.designs.closed_loop of ``vehicle_per_car``) as its y_s response; the
    per-magnet values (m_p/4, k_p/4, ...) taken for a whole car would be another loop."""
    import control
    from maglev_analysis import model
    from maglev_control.designs import closed_loop
    from maglev_sim.parameters import (PrimaryControlParameters, SecondaryControlParameters,
                                       VehicleParameters)

    config = read_bag(one_position / "bag").run_config
    assert config["vehicle"] != config["vehicle_per_car"]
    t_end = 1.9
    laws = (PrimaryControlParameters(**config["primary_control"]),
            SecondaryControlParameters(**config["secondary_control"]))
    t = np.linspace(0.0, t_end, 4001)
    car = control.step_response(closed_loop(VehicleParameters(**config["vehicle_per_car"]), *laws)["y_s", "y_i"],
                                T=t).outputs.squeeze()
    lm = model.loop_model(config)
    tm, y = lm.step_response([0.0] * 4, t_end)
    assert np.max(np.abs(np.interp(t, tm, y["y_s"][:, 0]) - car)) < 1e-6
    per_magnet = control.step_response(closed_loop(VehicleParameters(**config["vehicle"]), *laws)["y_s", "y_i"],
                                       T=t).outputs.squeeze()
    assert np.max(np.abs(car - per_magnet)) > 0.05


def test_distributed_consist_channels_arrivals_and_report(distributed_step: Path) -> None:
    bag = read_bag(distributed_step / "bag")
    cfg = bag.run_config
    offsets = np.asarray(cfg["magnet_offsets"])
    speed = cfg["scenario"]["roughness"]["speed"]
    assert offsets.size == 8 and offsets[-1] > 40.0
    result = analyze_run(distributed_step / "bag")
    s = result.numbers["step_response"]
    assert len(s["magnets"]) == 8 and len(s["cars"]) == 2
    assert s["model_exact"] is True    # the run's 2 x 4 model with the magnets' delays
    # measured arrival: first sample where |y_p| exceeds 1 % of the step
    state = bag.topic("/maglev/state")
    t, yp = state.stamp, state["primary_displacement"]
    for j, m in enumerate(s["magnets"]):
        expected = START + offsets[j] / speed
        assert m["arrival_s"] == pytest.approx(expected)
        k = int(np.argmax(np.abs(yp[:, j]) > 0.01 * AMPLITUDE))
        assert 0.0 < t[k] - expected <= PERIOD + 1e-9, (j, t[k], expected)
        assert m["channels"]["y_p"]["arrival_measured_s"] == pytest.approx(t[k])
    # each magnet measured from its own arrival: the magnets of car 2 repeat car 1's
    for n in range(4):
        a, b = s["magnets"][n]["channels"]["y_p"]["measured"], s["magnets"][4 + n]["channels"]["y_p"]["measured"]
        assert b["peak_time"] == pytest.approx(a["peak_time"], abs=PERIOD)
        assert b["overshoot"] == pytest.approx(a["overshoot"], abs=0.01)
    # the car body follows the run's 2 x 4 model driven by its magnets' delayed inputs
    for c in s["cars"]:
        dev = c["channels"]["y_s"]["deviation"]
        assert dev["response_max_abs"] < 2e-3, c
    assert s["cars"][1]["arrival_s"] == pytest.approx(START + offsets[4] / speed)
    out = write_report(result, distributed_step / "analysis")
    report = out.read_text()
    assert "Model: the run's loop, 2 x 4 vehicle" in report
    assert "#### Car 1" in report and "#### Car 2" in report
    assert report.count("| y_p car 2 magnet") == 4 and report.count("| y_s car") == 2
    for fig in ("fig_step_response.png", "fig_step_metrics_per_channel.png"):
        assert (out.parent / fig).stat().st_size > 10_000
    numbers = json.loads((out.parent / "analysis.json").read_text())
    assert numbers["consist"]["n_magnets"] == 8
    # the run's PlotJuggler layout names the first and last elements that the bag holds
    curves = plotjuggler_curves((out.parent / "plotjuggler_layout.xml").read_text())
    assert "/maglev/sensors/air_gap[7]" in curves and "/maglev/sensors/body_acceleration[1]" in curves
    for name in curves:
        topic, _, leaf = name.rpartition("/")
        field, _, idx = leaf.partition("[")
        data = bag.topic(topic)[field]
        if idx:
            assert int(idx.rstrip("]")) < data.shape[1], name
            assert int(idx.rstrip("]")) in (0, data.shape[1] - 1), name


def test_distributed_roughness_psd_and_h1_per_car(tmp_path: Path) -> None:
    run = tmp_path / "2x4_roughness"
    simulate_run(RunConfig(scenario="roughness", duration=12.0, start_time=0.0, fade_in=1.0, cars=2,
                           magnets_per_car=4, seed=3), run)
    result = analyze_run(run / "bag")
    n = result.numbers
    per_car = n["body_acceleration_per_car"]
    assert [e["car"] for e in per_car] == [0, 1]
    assert n["body_acceleration"] is per_car[0]          # the 2-DOF key is the first car
    for e in per_car:
        assert e["ride_comfort"]["a_w"] > 0 and len(e["psd_g2_hz"]) == len(e["f_hz"])
        b = e["band_rms"]
        # magnets spread over 18.75 m filter the roughness: the model's PSD has the car's
        # magnet delays in it (the 2-DOF PSD alone was 25 % too high here)
        assert b["ratio"] == pytest.approx(1.0, abs=0.12)
    assert per_car[0]["rms_g"] != per_car[1]["rms_g"]
    fr = n["frequency_response_channels"]
    assert [(e["channel"], e["index"]) for e in fr] == [("y_p", 0), ("y_p", 7), ("y_s", 0), ("y_s", 1)]
    for e in fr:
        assert e["coherent_band"]["median_rel_error"] < 0.1, e["label"]
    assert n["frequency_response"]["y_s"]["input"] == "mean y_i of the 4 magnets of car 1"
    # the stationary part starts after the input reached the last magnet
    assert n["stationary_from_s"] == pytest.approx(0.0 + 43.75 / 100.0 + 1.0 + 3.0)


def test_synthetic_delays_each_channel_from_its_own_arrival(tmp_path: Path) -> None:
    """Three magnets with the same closed-form response, each started offset/speed later:
    every channel has the closed-form metrics (measured from its own arrival)."""
    zeta, wn = 0.3, 2 * math.pi * 4.0
    offsets, speed = [0.0, 5.0, 12.5], 50.0
    t = np.arange(0.0, 2.5, PERIOD)

    def response(tau: np.ndarray) -> np.ndarray:
        wd = wn * math.sqrt(1 - zeta**2)
        tau = np.clip(tau, 0, None)
        return np.where(tau > 0, 1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau) + zeta * wn / wd * np.sin(wd * tau)),
                        0.0)
    arrive = [START + o / speed for o in offsets]
    yi = np.column_stack([np.where(t >= a, AMPLITUDE, 0.0) for a in arrive])
    yp = np.column_stack([AMPLITUDE * response(t - a) for a in arrive])
    cfg = default_run_config(scenario={"kind": "step", "amplitude": AMPLITUDE, "start_time": START,
                                       "roughness": {"amplitude": 1e-6, "speed": speed}},
                             n_cars=1, n_magnets=3, magnet_offsets=offsets,
                             consist={"n_cars": 1, "magnets_per_car": 3, "car_length": 25.0,
                                      "magnet_positions": [2.0, 7.0, 14.5]})
    run = write_synthetic_run(tmp_path / "syn", cfg, t, {"y_i": yi, "y_p": yp, "y_s": yp.mean(axis=1)},
                              topics=["/maglev/state", "/maglev/sensors"])
    s = analyze_run(run).numbers["step_response"]
    wd = wn * math.sqrt(1 - zeta**2)
    for m in s["magnets"]:
        got = m["channels"]["y_p"]["measured"]
        assert got["overshoot"] == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.05)
        assert got["peak_time"] == pytest.approx(math.pi / wd, abs=PERIOD)
        assert m["channels"]["air_gap"]["measured"]["overshoot"] == pytest.approx(got["overshoot"], abs=1e-9)


def test_viewer_layouts_show_first_and_last_magnet_and_car() -> None:
    shipped = json.loads((ROOT / "viewers" / "foxglove_layout.json").read_text(encoding="utf-8"))
    assert shipped == foxglove_layout()
    paths = foxglove_paths(shipped)
    for field in ("/maglev/sensors.air_gap", "/maglev/sensors.magnet_acceleration",
                  "/maglev/sensors.body_acceleration", "/maglev/state.primary_displacement",
                  "/maglev/state.secondary_displacement", "/maglev/state.secondary_force",
                  "/maglev/primary/command.force", "/maglev/secondary/command.force"):
        assert f"{field}[0]" in paths and f"{field}[-1]" in paths, field
    pj = (ROOT / "viewers" / "plotjuggler_layout.xml").read_text(encoding="utf-8")
    assert pj == plotjuggler_layout(1, 1)
    big = plotjuggler_curves(plotjuggler_layout(4, 8))
    for name in ("/maglev/sensors/air_gap[0]", "/maglev/sensors/air_gap[31]", "/maglev/state/secondary_force[31]",
                 "/maglev/sensors/body_acceleration[0]", "/maglev/sensors/body_acceleration[3]",
                 "/maglev/state/secondary_displacement[3]"):
        assert name in big, name
    assert not any("[-" in c for c in big)  # PlotJuggler has no index from the end

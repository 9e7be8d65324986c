"""The report's model of a run whose car bodies pitch (issue 24): maglev_analysis.model with
``consist.pitch``, against what the model code does not compute.

* Poles of a passive pitch car (asymmetric magnets, so heave and pitch couple; two cars
  with intercar k_v, c_v) against the eigenvalues of the plant's exact one-substep map,
  log(eig(exp(A h))) / h (maglev_sim.plant.Plant), to 1e-6.
* A step that reaches the front magnets first, closed loop (lag-lead per magnet, each
  skyhook variant): the model's pitch theta(t) against the numeric run's (maglev_numeric
  .simulate, bit-identical to the graph), and the analysis's step metrics of y_p and y_s
  against the recording's own samples, to the tolerances of the heave-only comparison
  (tests/test_report_review.py: the run closes the loop once per control period T, the
  model in continuous time: peak time within T, steady state within 1e-3 of the step).
* A roughness run: the recorded acceleration PSD at each car body's centre, front and rear
  end against the model's (``body_point_psd``), inside the Welch PSD's 95 % band in at least
  85 % of the bins of the roughness band (measured: 90-97 %), while the front's model is
  not the rear's.
* The analysis and report of a pitch roughness bag: the model is the run's (nothing left
  out), the recorded centre's roughness-band r.m.s. over the model's within 0.12 of 1 (the
  heave-only consist's tolerance, tests/test_analysis_consist.py; measured 1.05), and the
  comfort table's r.m.s. at the centre and ends, body_points.json beside the model's,
  within 0.1 of 1 (measured 1.02-1.05).
"""
from __future__ import annotations


import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from maglev_analysis import analyze_run, read_bag
from maglev_analysis.model import body_point_psd, loop_model, roughness_of
from maglev_analysis.spectra import welch_psd
from maglev_bringup.graph_config import RunConfig, node_parameters
from maglev_numeric.simulate import plant_values, simulate_run
from maglev_sim.plant_setup import build_loop, make_setup
from maglev_sim.step_metrics import step_metrics

PERIOD = 1.0e-3
POSITIONS = [1.0, 5.0, 12.0, 20.0]     # behind a 25 m car's front: levers 11.5, 7.5, 0.5, -7.5 m (sum != 0)


def _setup(cfg: RunConfig):
    return make_setup(plant_values(node_parameters(cfg, expect_recorder=False)))


def _matched_rel_error(got: np.ndarray, want: np.ndarray) -> float:
    cost = np.abs(got[:, None] - want[None, :])
    r, c = linear_sum_assignment(cost)
    return float(np.max(np.abs(got[r] - want[c]) / np.abs(want[c])))


@pytest.mark.parametrize("cars", [1, 2])
def test_passive_pitch_model_poles_are_the_plants_exact_map(cars: int) -> None:
    cfg = RunConfig(design="tr06_passive", pitch=True, cars=cars, magnets_per_car=4, magnet_positions=POSITIONS,
                    intercar_stiffness=2.26e5, intercar_damping=2.0e4, duration=0.1)
    setup = _setup(cfg)
    plant = build_loop(setup, on_event=None, clock=None).plant
    exact = np.log(np.linalg.eigvals(plant._ad).astype(complex)) / plant.h
    lm = loop_model(setup.run_config_document())
    assert lm.pitch and lm.exact and lm.a.shape == (2 * (4 * cars + 2 * cars),) * 2
    assert _matched_rel_error(lm.poles(), exact) < 1e-6
    # the heave-only model of the same car is not it (the pitch modes are in the comparison)
    heave = loop_model(_setup(cfg.replace(pitch=False)).run_config_document())
    assert heave.a.shape[0] < lm.a.shape[0]


@pytest.fixture(scope="module", params=["local", "modal", "heave"])
def pitch_step(request, tmp_path_factory):
    run = tmp_path_factory.mktemp("pitch_step") / request.param
    cfg = RunConfig(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=POSITIONS, scenario="step",
                    duration=3.0, skyhook=request.param)
    result = simulate_run(cfg, run)
    assert result.exit_code == 0
    return run, result


def test_pitch_step_model_against_the_numeric_run(pitch_step) -> None:
    run, result = pitch_step
    config = read_bag(run / "bag").run_config
    lm = loop_model(config)
    assert lm.exact and not any("pitch" in x for x in lm.left_out)
    amp, t0 = config["scenario"]["amplitude"], config["scenario"]["start_time"]
    delays = np.asarray(config["magnet_offsets"]) / config["scenario"]["roughness"]["speed"]
    t, y = lm.step_response(delays, 3.0 - t0, dt=PERIOD / 10)
    st = result.state
    keep = st["time"] >= t0
    tr = st["time"][keep] - t0
    theta_rec = st["pitch"][keep, 0] / amp
    theta_mod = np.interp(tr, t, y["theta"][:, 0])
    peak = np.max(np.abs(theta_mod))
    assert peak > 1e-2                                              # rad per m of step: a real rocking
    assert theta_mod[np.argmax(np.abs(theta_mod))] > 0              # nose up first (front magnets first)
    assert abs(tr[np.argmax(theta_rec)] - tr[np.argmax(theta_mod)]) <= PERIOD
    assert np.max(np.abs(theta_rec) ) == pytest.approx(peak, rel=0.01)
    # the sampled loop lags the continuous one by about T/2: the whole trace within the slope's T
    slope = np.max(np.abs(np.diff(theta_mod))) / (tr[1] - tr[0])
    assert np.max(np.abs(theta_rec - theta_mod)) < slope * PERIOD
    # the body points: the model's front-end acceleration against the recorded one, in m/s^2 per m
    a_rec = st["body_acceleration_front"][keep, 0] / amp
    a_mod = np.interp(tr, t, y["a_front"][:, 0])
    late = tr > delays.max() + 0.05                                  # after the last step's impulse
    assert np.max(np.abs(a_rec[late] - a_mod[late])) < 0.05 * np.max(np.abs(a_mod[late]))


def test_pitch_step_metrics_in_the_analysis(pitch_step) -> None:
    run, _ = pitch_step
    bag = read_bag(run / "bag")
    s = analyze_run(run / "bag").numbers["step_response"]
    assert s["model_exact"] is True
    state = bag.topic("/maglev/state")
    amp = bag.run_config["scenario"]["amplitude"]
    for group, name in [(m, "y_p") for m in s["magnets"]] + [(c, "y_s") for c in s["cars"]]:
        e = group["channels"][name]
        field = "primary_displacement" if name == "y_p" else "secondary_displacement"
        keep = state.stamp >= e["arrival_s"] - 1e-9
        rec = step_metrics(state.stamp[keep] - e["arrival_s"], state[field][keep, group["index"]] / amp)
        where = (group["label"], name)
        assert e["predicted"]["steady_state"] == pytest.approx(rec.steady_state, abs=1e-3), where
        assert e["predicted"]["peak_time"] == pytest.approx(rec.peak_time, abs=PERIOD), where
        assert e["predicted"]["overshoot"] == pytest.approx(rec.overshoot, abs=0.1), where


ROUGH = RunConfig(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=POSITIONS,
                  scenario="roughness", duration=14.0, start_time=0.0, fade_in=1.0, seed=3)


@pytest.fixture(scope="module")
def pitch_rough(tmp_path_factory):
    """One 14 s roughness run (a run directory: bag, body_points.json) and its arrays."""
    run = tmp_path_factory.mktemp("pitch_rough") / "run"
    result = simulate_run(ROUGH, run)
    assert result.exit_code == 0
    return run, result


def test_roughness_body_point_psds_against_the_model(pitch_rough) -> None:
    cfg = ROUGH
    _, result = pitch_rough
    setup = make_setup(plant_values(result.parameters))
    config = setup.run_config_document()
    lm, rough = loop_model(config), roughness_of(config)
    delays = setup.consist.magnet_offsets / rough.speed
    st = result.state
    keep = st["time"] > delays.max() + cfg.fade_in + 3.0
    model_of = {}
    for point in ("centre", "front", "rear"):
        psd = welch_psd(st[f"body_acceleration_{point}"][keep, 0], 1.0 / PERIOD)
        assert psd.confidence == pytest.approx(0.95)
        pm = body_point_psd(lm, rough, psd.f_hz, delays, point)[:, 0]
        band = (psd.f_hz >= 0.1) & (psd.f_hz <= 50.0)
        inside = (pm[band] >= psd.lower[band]) & (pm[band] <= psd.upper[band])
        assert np.mean(inside) >= 0.85, (point, np.mean(inside))
        model_of[point] = pm[band]
    # the ends differ (the asymmetric car pitches), and the centre is what the heave rows give
    assert np.max(np.abs(model_of["front"] / model_of["rear"] - 1)) > 0.2
    from maglev_analysis.model import body_acceleration_psd_g2
    from maglev_sim.constants import STANDARD_GRAVITY
    f_probe = welch_psd(st["body_acceleration_centre"][keep, 0], 1.0 / PERIOD).f_hz
    g2 = body_acceleration_psd_g2(lm, rough, f_probe, delays)[:, 0] * STANDARD_GRAVITY ** 2
    band = (f_probe >= 0.1) & (f_probe <= 50.0)
    assert np.allclose(g2[band], model_of["centre"], rtol=1e-8)


def test_a_pitch_roughness_report_has_the_model_beside_the_recording(pitch_rough) -> None:
    """The analysis of a pitch run's bag: the model is the run's (nothing left out), the
    recorded centre PSD over the model's in the roughness band near 1, and the report's
    comfort table gives body_points.json's r.m.s. at the centre and ends beside the model's."""
    from maglev_analysis import write_report

    run, _ = pitch_rough
    result = analyze_run(run / "bag")
    n = result.numbers
    assert n["model"]["exact"] is True and n["model"]["left_out"] == []
    ba = n["body_acceleration"]
    assert ba["band_rms"]["ratio"] == pytest.approx(1.0, abs=0.12)
    bp = ba["body_points"]
    assert set(bp["recorded_m_s2"]) == set(bp["model_m_s2"]) == {"centre", "front", "rear"}
    for point, rec in bp["recorded_m_s2"].items():
        assert rec / bp["model_m_s2"][point] == pytest.approx(1.0, abs=0.1), point   # measured 1.02-1.05
    assert abs(bp["model_m_s2"]["front"] / bp["model_m_s2"]["rear"] - 1) > 0.05
    # the bag's own pitch topics: the recorded r.m.s. at each point (the same run as body_points.json's,
    # its PSD over the analysis' stationary part and band) beside the model's, and the model inside the
    # recorded PSD's 95 % band in most bins of the roughness band
    for point, rec in bp["recorded_bag_m_s2"].items():
        assert rec / bp["model_m_s2"][point] == pytest.approx(1.0, abs=0.12), point
        assert bp["model_inside_band_fraction"][point] >= 0.8, point
    md = write_report(result, run / "analysis").read_text(encoding="utf-8")
    assert "the car bodies' pitch" not in md and "heave-only" not in md
    for point in ("centre", "front end", "rear end"):
        assert f"| r.m.s. acceleration at the body's {point} |" in md
    assert "fig_body_points_psd.png" in md and (run / "analysis" / "fig_body_points_psd.png").stat().st_size > 10_000


def test_a_two_car_pitch_report_lists_each_cars_body_points(tmp_path) -> None:
    """Two coupled cars that pitch: the report's per-car table is followed by each car's
    centre and ends, body_points.json beside the model (within 0.15 of 1, a shorter run:
    measured 0.92-1.03)."""
    from maglev_analysis import write_report

    run = tmp_path / "pitch_2x4"
    simulate_run(ROUGH.replace(cars=2, duration=10.0), run)
    result = analyze_run(run / "bag")
    per_car = result.numbers["body_acceleration_per_car"]
    assert [e["car"] for e in per_car] == [0, 1]
    for e in per_car:
        bp = e["body_points"]
        for point, rec in bp["recorded_m_s2"].items():
            assert rec / bp["model_m_s2"][point] == pytest.approx(1.0, abs=0.15), (e["car"], point)
    md = write_report(result, run / "analysis").read_text(encoding="utf-8")
    for car in (1, 2):
        for point in ("centre", "front end", "rear end"):
            assert f"| {car} | {point} | " in md

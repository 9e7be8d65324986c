"""Wheelbase filtering (issue 24): a car whose magnets stand in two groups b apart, symmetric
about its centre, at speed v. The rear group sees the profile b/v later, so (a textbook
result) the roughness-driven heave response is |cos(w b / 2v)| times the response to both
groups moving together, and the pitch response |sin(w b / 2v)| times the response to the
groups moving in opposition; the PSDs (|H|^2 S) carry the squares. Checked here against the
model's frequency responses (``maglev_sim.body_points.profile_response``, from
``maglev_sim.vehicle``), and the body-point accelerations of a numeric run against their
definition y_s'' + x theta''.
"""
from __future__ import annotations

import numpy as np
import pytest

from maglev_sim.body_points import body_point_accelerations, profile_response
from maglev_sim.consist import Consist
from maglev_sim.parameters import load_study_parameters

TABLE1 = load_study_parameters().vehicle_sets["table1"]


@pytest.mark.parametrize("b, speed", [(15.0, 100.0), (9.0, 50.0)])
def test_heave_and_pitch_psds_follow_the_wheelbase_filter(b: float, speed: float) -> None:
    front, rear = 12.5 - b / 2, 12.5 + b / 2
    consist = Consist(n_cars=1, magnets_per_car=4, car_length=25.0, magnet_positions=(front, front, rear, rear),
                      pitch=True, body_length=25.0)
    p = TABLE1.per_magnet(4)
    f = np.linspace(0.05, 30.0, 600)
    w = 2 * np.pi * f
    delays = consist.magnet_offsets / speed
    assert delays[-1] == pytest.approx(b / speed)
    h_s, h_t = profile_response(p, consist, f, delays)
    together_s, together_t = profile_response(p, consist, f)
    opposed_s, opposed_t = profile_response(p, consist, f, signs=np.array([1.0, 1.0, -1.0, -1.0]))
    # symmetry: together moves no pitch, opposition no heave
    assert np.abs(together_t).max() < 1e-12 * np.abs(opposed_t).max()
    assert np.abs(opposed_s).max() < 1e-12 * np.abs(together_s).max()
    cos2, sin2 = np.cos(w * b / (2 * speed)) ** 2, np.sin(w * b / (2 * speed)) ** 2
    heave, pitch = np.abs(h_s[:, 0]) ** 2, np.abs(h_t[:, 0]) ** 2
    assert np.max(np.abs(heave - cos2 * np.abs(together_s[:, 0]) ** 2)) < 1e-9 * heave.max()
    assert np.max(np.abs(pitch - sin2 * np.abs(opposed_t[:, 0]) ** 2)) < 1e-9 * pitch.max()
    # the filter's zeros are real: heave vanishes at w b / 2v = pi/2, pitch at w b / v = 2 pi
    f_heave_zero, f_pitch_zero = speed / (2 * b), speed / b
    zs, _ = profile_response(p, consist, [f_heave_zero], delays)
    _, zt = profile_response(p, consist, [f_pitch_zero], delays)
    near = profile_response(p, consist, [0.8 * f_heave_zero, 0.8 * f_pitch_zero], delays)
    assert abs(zs[0, 0]) < 1e-9 * abs(near[0][0, 0])
    assert abs(zt[0, 0]) < 1e-9 * abs(near[1][1, 0])


def test_body_point_accelerations_are_the_rigid_body_points() -> None:
    period = 1e-3
    t = np.arange(1, 2001) * period
    y_s, theta = 1e-3 * np.sin(2 * np.pi * 1.3 * t), 2e-4 * np.sin(2 * np.pi * 0.7 * t + 0.4)
    # velocities of the body's centre and rotation, as the plant reports them (analytic here)
    v_s, omega = 1e-3 * 2 * np.pi * 1.3 * np.cos(2 * np.pi * 1.3 * t), 2e-4 * 2 * np.pi * 0.7 * np.cos(
        2 * np.pi * 0.7 * t + 0.4)
    acc = body_point_accelerations(v_s[:, None], omega[:, None], 20.0, period)
    # the front end at +10 m: y = y_s + 10 theta, its acceleration by the second derivative
    a_front = -(2 * np.pi * 1.3) ** 2 * y_s - 10.0 * (2 * np.pi * 0.7) ** 2 * theta
    a_rear = -(2 * np.pi * 1.3) ** 2 * y_s + 10.0 * (2 * np.pi * 0.7) ** 2 * theta
    # mean over a period = the value half a period earlier, to O(T^2)
    shift = lambda a: np.interp(t - period / 2, t, a)   # noqa: E731
    assert np.max(np.abs(acc["front"][1:-1, 0] - shift(a_front)[1:-1])) < 1e-4 * np.abs(a_front).max()
    assert np.max(np.abs(acc["rear"][1:-1, 0] - shift(a_rear)[1:-1])) < 1e-4 * np.abs(a_rear).max()


def test_recorded_psds_at_the_centre_and_in_pitch_match_the_model_within_their_band() -> None:
    """A numeric roughness run of the passive car with its magnets in two groups 15 m apart at
    100 m/s: the centre's heave acceleration PSD and the pitch acceleration PSD (from the two
    ends: (a_front - a_rear) / l_b) against 2 pi A v w^2 |H|^2 (the boxcar accelerometer's
    sinc^2 included), H the model's wheelbase-filtered response; and the ride comfort at the
    ends, which pitch reaches, above the centre's."""
    from maglev_analysis.body_points import body_point_comfort
    from maglev_analysis.spectra import welch_psd
    from maglev_bringup.graph_config import RunConfig
    from maglev_numeric.simulate import simulate

    b, speed, period, amplitude, l_b = 15.0, 100.0, 1e-3, 1e-6, 25.0
    front, rear = 12.5 - b / 2, 12.5 + b / 2
    cfg = RunConfig(pitch=True, vehicle="table1", magnets_per_car=4, magnet_positions=[front, front, rear, rear],
                    design="tr06_passive", scenario="roughness", duration=25.0, speed=speed, roughness=amplitude)
    result = simulate(cfg)
    assert result.exit_code == 0
    s = result.state
    keep = s["time"] > cfg.start_time + cfg.fade_in + 1.0
    consist = Consist(n_cars=1, magnets_per_car=4, car_length=25.0, magnet_positions=(front, front, rear, rear),
                      pitch=True, body_length=l_b)
    p = TABLE1.per_magnet(4)
    records = {"heave": s["body_acceleration_centre"][keep, 0],
               "pitch": (s["body_acceleration_front"][keep, 0] - s["body_acceleration_rear"][keep, 0]) / l_b}
    for name, x in records.items():
        psd = welch_psd(x, 1.0 / period)
        f = psd.f_hz
        h_s, h_t = profile_response(p, consist, f, consist.magnet_offsets / speed)
        h = h_s[:, 0] if name == "heave" else h_t[:, 0]
        w = 2 * np.pi * f
        model = 2 * np.pi * amplitude * speed * w ** 2 * np.abs(h) ** 2 * np.sinc(f * period) ** 2
        band = (f >= 0.5) & (f <= 20.0)
        inside = (model[band] >= psd.lower[band]) & (model[band] <= psd.upper[band])
        assert inside.mean() > 0.85, (name, inside.mean())          # 95 % bands: ~95 % expected
        ratio = psd.psd[band].sum() / model[band].sum()
        assert 0.85 < ratio < 1.18, (name, ratio)
    comfort = {c["point"]: c for c in body_point_comfort(s, period, start=cfg.start_time + cfg.fade_in + 1.0)}
    assert comfort["front"]["a_w_m_s2"] > 1.3 * comfort["centre"]["a_w_m_s2"]
    assert comfort["rear"]["a_w_m_s2"] > 1.3 * comfort["centre"]["a_w_m_s2"]


def test_a_pitch_run_directory_holds_the_ride_comfort_at_each_body_point(tmp_path) -> None:
    import json

    from maglev_bringup.graph_config import RunConfig
    from maglev_numeric.simulate import simulate_run

    # 12 s stationary: the PSD resolves the body modes, so its r.m.s. is the record's
    cfg = RunConfig(pitch=True, cars=2, vehicle="table1", magnets_per_car=4, scenario="roughness", duration=14.0,
                    record=False)
    result = simulate_run(cfg, tmp_path / "run")
    doc = json.loads((tmp_path / "run" / "body_points.json").read_text())
    assert doc["from_s"] == pytest.approx(cfg.start_time + cfg.fade_in)
    points = {(p["car"], p["point"]): p for p in doc["points"]}
    assert set(points) == {(c, p) for c in (0, 1) for p in ("centre", "front", "rear")}
    keep = result.state["time"] > doc["from_s"]
    for (car, point), p in points.items():   # the unweighted r.m.s. is the record's (Parseval, Welch)
        rms = np.std(result.state[f"body_acceleration_{point}"][keep, car])
        assert p["rms_m_s2"] == pytest.approx(rms, rel=0.15)
        assert 0 < p["a_w_m_s2"] < p["rms_m_s2"] * 1.5 and p["sperling_wz"] > 0

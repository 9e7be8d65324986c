"""The analyser on bags whose answer is known in closed form, the model comparison, loop
health and the CLI end to end."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from maglev_analysis import analyze_run
from maglev_analysis.bag_writer import RunBagWriter, default_run_config, write_synthetic_run
from maglev_analysis.spectra import h1_estimate, welch_psd

ROOT = Path(__file__).resolve().parent.parent
G0 = 9.80665


def second_order_step(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    wd = wn * math.sqrt(1 - zeta**2)
    return 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))


@pytest.mark.parametrize("zeta,wn", [(0.2, 2 * math.pi * 3.0), (0.5, 2 * math.pi * 1.0)])
def test_step_metrics_of_closed_form_second_order(tmp_path, zeta, wn):
    amp, t0, dt = 0.004, 0.25, 1e-3
    t = np.arange(0.0, 3.0, dt)
    y = np.where(t >= t0, amp * second_order_step(np.clip(t - t0, 0, None), zeta, wn), 0.0)
    cfg = default_run_config(scenario={"kind": "step", "amplitude": amp, "start_time": t0})
    run = write_synthetic_run(tmp_path / "so", cfg, t, {"y_i": np.where(t >= t0, amp, 0.0), "y_p": y, "y_s": y},
                              topics=["/maglev/state", "/maglev/sensors"])
    result = analyze_run(run)
    cs = result.step.channels["y_p"]
    m = cs.measured
    # closed form: M_p = exp(-pi zeta / sqrt(1 - zeta^2)), t_p = pi / w_d
    wd = wn * math.sqrt(1 - zeta**2)
    assert m.overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=0.05)
    assert m.peak_time == pytest.approx(math.pi / wd, abs=dt)
    # 5 % settling: the last time |y - 1| = 0.05, from the closed form on a fine grid
    tf = np.arange(0.0, 5.0, 1e-6)
    outside = np.nonzero(np.abs(second_order_step(tf, zeta, wn) - 1) > 0.05)[0]
    assert m.settling_time == pytest.approx(tf[outside[-1]], abs=dt)
    assert m.steady_state == pytest.approx(1.0, abs=1e-3)
    # the air gap y_p - y_i starts at -1 and goes to 0: same shape, same metrics
    gap = result.step.channels["air_gap"].measured
    assert gap.overshoot == pytest.approx(m.overshoot, abs=0.05)
    # the prediction of the recorded TR06 vehicle sits beside it with its deviation
    assert cs.predicted is not None
    assert cs.deviation["overshoot"] == pytest.approx(m.overshoot - cs.predicted.overshoot)


def test_step_matches_the_model_of_the_recorded_parameters(tmp_path):
    """A bag of the closed loop's own response analyses to the model's metrics."""
    import control
    from maglev_control.designs import closed_loop, get_design

    d = get_design("active_primary")
    cfg = default_run_config(design=d.name, vehicle=d.vehicle.as_dict(), primary_control=d.primary.as_dict(),
                             scenario={"kind": "step", "amplitude": 0.002, "start_time": 0.0})
    cl = closed_loop(d.vehicle, d.primary)
    t = np.arange(0.0, 8.0, 2e-4)
    resp = control.step_response(cl, T=t)
    out = {name: 0.002 * np.squeeze(resp.outputs[i]) for i, name in enumerate(cl.output_labels)}
    sig = {"y_i": np.full(t.size, 0.002), "y_p": out["y_p"], "y_s": out["y_s"], "a_p": out["a_p"],
           "a_s": out["a_s"], "f_p": out["f_p"]}
    run = write_synthetic_run(tmp_path / "model", cfg, t[::5], {k: v[::5] for k, v in sig.items()},
                              topics=["/maglev/state", "/maglev/sensors"])
    result = analyze_run(run)
    for name in ("y_p", "y_s", "air_gap"):
        cs = result.step.channels[name]
        assert cs.deviation["response_max_abs"] < 1e-4, name
        assert abs(cs.deviation["overshoot"]) < 0.3, name
        assert abs(cs.deviation["settling_time"]) < 2e-3, name
        assert abs(cs.deviation["steady_state"]) < 5e-3, name


def test_welch_psd_of_known_spectrum():
    """AR(1) noise x[k] = a x[k-1] + e[k]: PSD 2 s^2 dt / |1 - a e^{-jw dt}|^2 per Hz."""
    rng = np.random.default_rng(7)
    fs, sigma, a = 200.0, 0.3, 0.6
    x = signal.lfilter([1.0], [1.0, -a], sigma * rng.standard_normal(400_000))
    psd = welch_psd(x, fs, nperseg=256)
    true = 2 * sigma**2 / fs / np.abs(1 - a * np.exp(-2j * np.pi * psd.f_hz / fs)) ** 2
    inner = slice(2, -2)
    ratio = psd.psd[inner] / true[inner]
    assert np.mean(ratio) == pytest.approx(1.0, abs=0.02)
    covered = np.mean((true[inner] >= psd.lower[inner]) & (true[inner] <= psd.upper[inner]))
    assert 0.88 <= covered <= 0.995  # a 95 % band
    # 50 % overlapped Hann: nu ~ 36 K^2 / (19 K - 1) (Welch 1967)
    k = psd.n_segments
    assert psd.dof == pytest.approx(36 * k**2 / (19 * k - 1), rel=0.02)


def test_h1_estimate_of_known_filter():
    rng = np.random.default_rng(11)
    fs = 500.0
    b, a = signal.butter(2, 20.0, fs=fs)
    x = rng.standard_normal(200_000)
    y = signal.lfilter(b, a, x) + 1e-3 * rng.standard_normal(x.size)
    est = h1_estimate(x, y, fs, nperseg=1024)
    _, h = signal.freqz(b, a, worN=est.f_hz, fs=fs)
    band = (est.f_hz > 1) & (est.f_hz < 40)
    assert np.all(est.coherence[band] > 0.99)
    assert np.max(np.abs(est.h[band] / h[band] - 1)) < 0.03


def test_body_acceleration_psd_of_white_noise_bag(tmp_path):
    """A bag of white body acceleration: the report's PSD is 2 s^2/fs/g^2 g^2/Hz."""
    fs, sigma, n = 200.0, 0.05, 30_000
    rng = np.random.default_rng(5)
    a = sigma * rng.standard_normal(n)
    path = tmp_path / "white"
    cfg = default_run_config(scenario={"kind": "roughness", "roughness": {"amplitude": 1e-6, "speed": 100.0}})
    with RunBagWriter(path, topics=["/maglev/run_config", "/maglev/sensors"]) as w:
        T = w.store.types
        w.write("/maglev/run_config", T["std_msgs/msg/String"](data=json.dumps(cfg)), 0)
        for k in range(n):
            ns = int(round(k / fs * 1e9))
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
                sec=ns // 10**9, nanosec=ns % 10**9), frame_id="")
            one = np.zeros(1)
            w.write("/maglev/sensors", T["maglev_msgs/msg/SuspensionSensors"](
                header=hdr, step=k, air_gap=one, magnet_acceleration=one, body_acceleration=a[k:k + 1],
                guideway_deflection=one), ns)
    result = analyze_run(path)
    ba = result.numbers["body_acceleration"]
    level = 2 * sigma**2 / fs / G0**2
    p = np.asarray(ba["psd_g2_hz"])[2:-2]
    assert np.mean(p) == pytest.approx(level, rel=0.03)
    lo, hi = np.asarray(ba["lower_g2_hz"])[2:-2], np.asarray(ba["upper_g2_hz"])[2:-2]
    assert 0.85 <= np.mean((lo <= level) & (level <= hi)) <= 1.0
    assert ba["rms_g"] == pytest.approx(sigma / G0, rel=0.02)
    assert "model_psd_g2_hz" in ba  # the analytic PSD of the recorded parameters is overlaid
    rc = ba["ride_comfort"]
    assert rc is not None and rc["a_rms"] == pytest.approx(sigma * math.sqrt(
        np.trapezoid(np.asarray(ba["psd_g2_hz"])[1:], np.asarray(ba["f_hz"])[1:]) * G0**2) / sigma, rel=1e-6)


def test_roughness_run_against_model(tmp_path):
    """A bag of the model's response to a roughness profile: PSD and H1 agree with the model."""
    import control
    from maglev_control.designs import closed_loop, get_design
    from maglev_sim.parameters import RoughnessParameters
    from maglev_sim.roughness import roughness_profile

    d = get_design("tr06_passive")
    rough = RoughnessParameters(amplitude=2e-6, speed=100.0)
    t, yi, _ = roughness_profile(24.0, 2e-3, rough, seed=4)
    cl = closed_loop(d.vehicle)
    resp = control.forced_response(cl, T=t, U=yi)
    out = {name: np.asarray(resp.outputs[i]) for i, name in enumerate(cl.output_labels)}
    cfg = default_run_config(scenario={"kind": "roughness", "roughness": rough.as_dict(), "seed": 4},
                             duration=24.0, control_period=2e-3)
    run = write_synthetic_run(tmp_path / "rough", cfg, t, {"y_i": yi, "y_p": out["y_p"], "y_s": out["y_s"],
                                                           "a_s": out["a_s"], "a_p": out["a_p"]},
                              topics=["/maglev/state", "/maglev/sensors"])
    result = analyze_run(run)
    ba = result.numbers["body_acceleration"]
    assert ba["band_rms"]["ratio"] == pytest.approx(1.0, abs=0.08)
    fr = result.numbers["frequency_response"]
    assert fr["y_s"]["coherent_band"]["median_rel_error"] < 0.05
    assert fr["y_p"]["coherent_band"]["median_rel_error"] < 0.05
    assert result.step is None


def test_loop_health_counts_and_latency(tmp_path):
    n = 3000
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(2)
    rt = rng.lognormal(np.log(2e-4), 0.5, n)
    rt[::50] = np.nan
    st_p = np.zeros(n, np.uint8)
    st_p[100:110] = 1
    st_p[500:503] = 2
    st_p[2000:] = 3
    events = [(0.1, 1, "command_late", "late"), (2.0, 2, "fallback_passive", "controller missing")]
    run = write_synthetic_run(tmp_path / "lh", default_run_config(), t, {}, round_trip=rt,
                              statuses={"primary": st_p}, events=events)
    lh = analyze_run(run).numbers["loop_health"]
    p = lh["actuators"]["primary"]
    finite = rt[np.isfinite(rt)]
    assert p["round_trip_s"]["count"] == finite.size and p["round_trip_s"]["count_nan"] == n - finite.size
    assert p["round_trip_s"]["p99"] == pytest.approx(np.percentile(finite, 99))
    assert p["round_trip_s"]["max"] == pytest.approx(finite.max())
    assert p["status_counts"] == {"ok": n - 10 - 3 - 1000, "late": 10, "rejected": 3, "fallback": 1000}
    assert p["status_intervals_s"]["fallback"] == [[pytest.approx(2.0), pytest.approx(2.999)]]
    assert [e["code"] for e in lh["events"]] == ["command_late", "fallback_passive"]
    assert lh["events"][1]["time_s"] == pytest.approx(2.0) and lh["events"][1]["level"] == "ERROR"
    assert p["commands"]["missing"] == 0


def test_cli_end_to_end(tmp_path):
    t = np.arange(0.0, 1.5, 1e-3)
    y = np.where(t >= 0.1, 0.01 * second_order_step(np.clip(t - 0.1, 0, None), 0.3, 20.0), 0.0)
    run = write_synthetic_run(tmp_path / "run1", default_run_config(), t,
                              {"y_i": np.where(t >= 0.1, 0.01, 0.0), "y_p": y, "y_s": y})
    import os
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("PYTHONPATH", None)  # the script finds the packages of the source tree itself
    cli = [sys.executable, str(ROOT / "scripts" / "analyze_bag.py")]
    proc = subprocess.run(cli + [str(run)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "step y_p" in proc.stdout and "overshoot" in proc.stdout
    out = run / "analysis"
    numbers = json.loads((out / "analysis.json").read_text())
    assert numbers["step_response"]["channels"]["y_p"]["measured"]["overshoot"] == pytest.approx(
        100 * math.exp(-math.pi * 0.3 / math.sqrt(1 - 0.09)), abs=0.1)
    report = (out / "report.md").read_text()
    assert "## Step response" in report and "fig_step_response.png" in report
    assert (out / "fig_step_response.png").stat().st_size > 1000
    # --out, a bare .mcap and a foreign file
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import analyze_bag
    finally:
        sys.path.pop(0)
    mcap = next(run.glob("*.mcap"))
    assert analyze_bag.main([str(mcap), "--out", str(tmp_path / "o2")]) == 0
    assert json.loads((tmp_path / "o2" / "analysis.json").read_text())["step_response"] == numbers["step_response"]
    bad = tmp_path / "photo.mcap"
    bad.write_bytes(b"\xff\xd8\xff\xe0 JFIF")
    proc = subprocess.run(cli + [str(bad)], capture_output=True, text=True, env=env, timeout=120)
    assert proc.returncode == 2 and "photo.mcap: not an MCAP file" in proc.stderr
    proc = subprocess.run(cli + ["--help"], capture_output=True, text=True, env=env, timeout=60)
    assert proc.returncode == 0 and "--limit-curve" in proc.stdout

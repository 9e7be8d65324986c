"""The metrics of one sweep point, from the in-memory arrays of a numeric run (no bag).

``point_metrics(cfg, result)`` turns a :class:`~maglev_numeric.simulate.SimulationResult`
into one flat row of scalars (every value a float, int, bool, str or None), with the
project's own functions and the definitions the bag analysis (``maglev_analysis``) uses,
so a sweep row and the report of the same run agree (tests/test_sweep.py checks it
against ``analyze_run`` of the point's bag):

- step metrics (step scenario) with ``maglev_sim.step_metrics.step_metrics``, per channel
  kind as ``maglev_analysis.step_analysis`` measures them: y_p and the air-gap deviation
  y_p - y_i per magnet, y_s per car, each from the time its own input arrives
  (start_time + offset / speed), normalised by the step amplitude, the value before the
  step the mean before start_time (the air gap jumps by -1). With M x N > 1 the row holds
  the worst channel: the largest overshoot (and its peak time) and the latest settling;
  the steady state is the first channel's.
- body acceleration (roughness and sine scenarios), on the stationary part as the report
  takes it (t >= start_time + last magnet's delay + roughness fade-in + 3 s): Welch PSD
  (``maglev_analysis.spectra.welch_psd``) in g^2/Hz, its peak and peak frequency inside the
  roughness band, the band r.m.s. (the report's ``band_rms.measured_g``), the ride comfort
  of ``maglev_sim.ride_comfort.evaluate_ride_comfort`` (a_w, the ISO 2631-1 Annex C
  verdict, Sperling W_z, an optional PSD limit curve); worst car for M > 1.
- min air gap (the loop's own statistic) and the steps below the safety limit;
- flexible guideway: max |midspan deflection| over every span and time, its dynamic
  amplification against the largest static midspan deflection under the same weights at
  their own offsets (``maglev_analysis.guideway_analysis.dynamic_amplification``, the bag
  analysis' definition: P L^3/48 EI for one magnet on single spans, the influence-line
  maximum for a car, a train or a two-span beam) and against the study's y_m of the whole weight
  (``study_reference_deflection``), the speed ratio v / v_c;
- loop health from the loop summary: steps, fallback / rejected / late commands, deaths,
  exit code.

``instability(cfg, result)`` says why a run diverged (non-finite state, or an air-gap
deviation beyond ``UNSTABLE_GAP_FACTOR`` nominal air gaps), or None.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from maglev_bringup.graph_config import NODE_NAMES, RunConfig
from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.step_metrics import step_metrics

#: an air-gap deviation |y_p - y_i| beyond this many nominal air gaps is a diverged run
UNSTABLE_GAP_FACTOR = 10.0
#: the report's rule: the stationary response starts this long after the input (and fade-in)
SETTLING_BEFORE_PSD = 3.0
STATIONARY_KINDS = ("roughness", "sine")
STEP_CHANNELS = ("y_p", "air_gap", "y_s")

#: every metric column: name -> (unit, meaning); the order of the table's columns
METRICS: dict[str, tuple[str, str]] = {
    **{f"step_{c}_{m}": (u, f"{c}: {d}") for c in STEP_CHANNELS for m, u, d in (
        ("overshoot", "%", "step overshoot (worst channel)"),
        ("peak_time", "s", "time of the peak after the input arrived (worst channel)"),
        ("settling_time", "s", "5 % settling time (latest channel; inf: not settled)"),
        ("steady_state", "m/m", "steady state per unit step (first channel)"))},
    "body_acc_rms_m_s2": ("m/s^2", "r.m.s. body acceleration, stationary part (worst car)"),
    "body_psd_peak_g2_hz": ("g^2/Hz", "peak of the body-acceleration PSD in the roughness band (worst car)"),
    "body_psd_peak_hz": ("Hz", "frequency of the body-acceleration PSD peak"),
    "body_band_rms_g": ("g", "r.m.s. of the body-acceleration PSD over the roughness band (worst car)"),
    "a_w_m_s2": ("m/s^2", "ISO 2631-1 W_k-weighted r.m.s. acceleration (worst car)"),
    "comfort": ("", "ISO 2631-1 Annex C reaction to that a_w"),
    "sperling_wz": ("", "Sperling ride index W_z (worst car)"),
    "sperling": ("", "Sperling scale wording"),
    "limit_passes": ("", "body PSD below the limit curve (every car)"),
    "limit_worst_ratio": ("", "largest PSD / limit ratio (> 1 exceeds)"),
    "worst_car": ("", "car (1-based) with the largest a_w"),
    "air_gap_min_m": ("m", "smallest air gap of the run (loop statistic)"),
    "air_gap_steps_below_limit": ("", "steps with an air gap below min_air_gap"),
    "primary_force_max_abs_n": ("N", "largest absolute primary actuator force"),
    "secondary_force_max_abs_n": ("N", "largest absolute secondary actuator force"),
    "guideway_max_midspan_m": ("m", "largest absolute midspan deflection, every span and time"),
    "guideway_amplification": ("", "max midspan deflection / the largest static one under the same weights "
                                   "rolled over the span (influence lines)"),
    "guideway_amplification_ym": ("", "max midspan deflection / the study's y_m = 2 P L^3 / (pi^4 EI)"),
    "guideway_last_span_ym": ("", "the last span's max midspan deflection (with its free vibration) / y_m: the "
                                  "repetitive state's Y_g on a line long enough for the lead-in"),
    "guideway_speed_ratio": ("", "v / v_c, v_c = 2 f_1 L"),
    "loop_steps": ("", "steps run"),
    "loop_fallback_steps": ("", "steps applied passive (primary + secondary)"),
    "loop_rejected": ("", "rejected commands (primary + secondary)"),
    "loop_late": ("", "late commands (primary + secondary)"),
    "loop_deaths": ("", "controllers declared dead"),
    "loop_exit_code": ("", "the loop's exit code (0: finished)"),
}
#: the metrics drawn by default (when the row has them)
HEADLINE = ("step_y_s_overshoot", "step_y_s_settling_time", "step_y_p_overshoot", "step_air_gap_overshoot",
            "a_w_m_s2", "body_band_rms_g", "body_psd_peak_g2_hz", "sperling_wz", "air_gap_min_m",
            "primary_force_max_abs_n", "guideway_max_midspan_m", "guideway_amplification")


def instability(cfg: RunConfig, result) -> str | None:
    """Why the run diverged, or None."""
    s = result.state
    for name, a in s.items():
        if a.dtype.kind == "f" and not np.all(np.isfinite(a)):
            k = int(np.flatnonzero(~np.all(np.isfinite(a.reshape(len(a), -1)), axis=1))[0])
            return f"unstable: {name} is not finite from step {int(s['step'][k])} on"
    gap = _cols(s["primary_displacement"]) - _cols(s["guideway_displacement"])
    if gap.size:
        worst = float(np.max(np.abs(gap)))
        bound = UNSTABLE_GAP_FACTOR * cfg.nominal_air_gap
        if worst > bound:
            k = int(np.argmax(np.max(np.abs(gap), axis=1) > bound))
            return (f"unstable: |y_p - y_i| = {worst:.3g} m exceeds {UNSTABLE_GAP_FACTOR:g} nominal air gaps "
                    f"({bound:g} m) from t = {float(s['time'][k]):.4g} s on")
    return None


def point_metrics(cfg: RunConfig, result, limit=None) -> dict[str, Any]:
    """One row of metrics (keys of ``METRICS``; None where a metric does not apply)."""
    row: dict[str, Any] = dict.fromkeys(METRICS)
    layout = _Layout(cfg)
    if cfg.scenario == "step":
        row.update(_step(cfg, result, layout))
    if cfg.scenario in STATIONARY_KINDS:
        row.update(_body_acceleration(cfg, result, layout, limit))
    s = result.state
    summary = result.summary
    gap = summary.get("air_gap") or {}
    row["air_gap_min_m"] = _float(gap.get("min"))
    row["air_gap_steps_below_limit"] = gap.get("steps_below_limit")
    row["primary_force_max_abs_n"] = _max_abs(s.get("primary_force"))
    row["secondary_force_max_abs_n"] = _max_abs(s.get("secondary_force"))
    if cfg.guideway != "rigid" and "midspan_deflection_all" in s:
        row.update(_guideway(cfg, result))
    cmds = summary.get("commands") or {}
    row["loop_steps"] = summary.get("steps")
    row["loop_fallback_steps"] = sum(int(c.get("fallback_steps", 0)) for c in cmds.values())
    row["loop_rejected"] = sum(int(c.get("rejected", 0)) for c in cmds.values())
    row["loop_late"] = sum(int(c.get("late", 0)) for c in cmds.values())
    row["loop_deaths"] = sum(int(c.get("deaths", 0)) for c in cmds.values())
    row["loop_exit_code"] = int(summary.get("exit_code") or 0)
    return row


# ----------------------------------------------------------------------------- helpers
class _Layout:
    """Magnet delays as the plant applies them: offset_j / speed behind the front magnet."""

    def __init__(self, cfg: RunConfig) -> None:
        c = cfg.consist()
        self.n_cars, self.per_car = c.n_cars, c.magnets_per_car
        self.delays = np.asarray(c.magnet_offsets, dtype=float) / cfg.vehicle_speed()

    def car_delay(self, i: int) -> float:
        return float(self.delays[i * self.per_car:(i + 1) * self.per_car].min())


def _cols(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a.reshape(len(a), -1) if a.ndim != 2 else a


def _float(x: Any) -> float | None:
    return None if x is None else float(x)


def _max_abs(a: np.ndarray | None) -> float | None:
    return None if a is None or not np.size(a) else float(np.max(np.abs(a)))


def _step(cfg: RunConfig, result, layout: _Layout) -> dict[str, Any]:
    """Step metrics per channel kind, as maglev_analysis.step_analysis measures them."""
    s = result.state
    t = np.asarray(s["time"], dtype=float)
    amp, t0 = cfg.amplitude, cfg.start_time
    if amp == 0.0 or len(t) < 3:
        return {}
    y_p, y_i, y_s = _cols(s["primary_displacement"]), _cols(s["guideway_displacement"]), \
        _cols(s["secondary_displacement"])
    channels = {"y_p": [(y_p[:, j], t0 + layout.delays[j]) for j in range(y_p.shape[1])],
                "air_gap": [((y_p - y_i)[:, j], t0 + layout.delays[j]) for j in range(y_p.shape[1])],
                "y_s": [(y_s[:, i], t0 + layout.car_delay(i)) for i in range(y_s.shape[1])]}
    before = t < t0 - 1e-9
    out: dict[str, Any] = {}
    for name, cols in channels.items():
        found = []
        for col, arrival in cols:
            y = col / amp
            pre = float(np.mean(y[before])) if before.any() else 0.0
            after = t >= arrival - 1e-9
            try:  # the air-gap deviation jumps to -1 at the step (y_p cannot jump)
                found.append(step_metrics(t[after] - arrival, y[after],
                                          initial=pre + (-1.0 if name == "air_gap" else 0.0)))
            except ValueError:
                continue
        if not found:
            continue
        worst = max(found, key=lambda m: m.overshoot)
        out[f"step_{name}_overshoot"] = worst.overshoot
        out[f"step_{name}_peak_time"] = worst.peak_time
        out[f"step_{name}_settling_time"] = max(m.settling_time for m in found)
        out[f"step_{name}_steady_state"] = found[0].steady_state
    return out


def _body_acceleration(cfg: RunConfig, result, layout: _Layout, limit) -> dict[str, Any]:
    """Welch PSD and ride comfort of each car's body accelerometer on the stationary part."""
    from maglev_analysis.spectra import welch_psd
    from maglev_sim.ride_comfort import evaluate_ride_comfort
    from maglev_sim.roughness import DEFAULT_F_MAX_HZ, DEFAULT_F_MIN_HZ

    fade = cfg.fade_in if cfg.scenario == "roughness" else 0.0
    start = cfg.start_time + float(layout.delays.max(initial=0.0)) + fade + SETTLING_BEFORE_PSD
    sens = result.sensors
    keep = np.asarray(sens["time"]) >= start
    acc = _cols(sens["body_acceleration"])[keep]
    if acc.shape[0] < 16 or not np.all(np.isfinite(acc)):
        return {}
    fs = 1.0 / cfg.control_period
    lo, hi = DEFAULT_F_MIN_HZ, min(DEFAULT_F_MAX_HZ, fs / 2)
    cars = []
    for i in range(acc.shape[1]):
        psd = welch_psd(acc[:, i], fs)
        f, p_g2 = psd.f_hz, psd.psd / G0 ** 2
        band = (f >= lo) & (f <= hi)
        pos = f > 0
        rc = evaluate_ride_comfort(f[pos], psd.psd[pos], limit=limit)
        k = int(np.argmax(np.where(band, p_g2, -np.inf))) if band.any() else None
        cars.append({
            "body_acc_rms_m_s2": float(np.std(acc[:, i])),
            "body_psd_peak_g2_hz": float(p_g2[k]) if k is not None else None,
            "body_psd_peak_hz": float(f[k]) if k is not None else None,
            "body_band_rms_g": (float(math.sqrt(np.trapezoid(p_g2[band], f[band])))
                                if cfg.scenario == "roughness" and band.sum() > 1 else None),
            "a_w_m_s2": rc.a_w, "comfort": " / ".join(rc.comfort), "sperling_wz": rc.sperling_wz,
            "sperling": rc.sperling,
            "limit_passes": None if rc.limit is None else bool(rc.limit.passes),
            "limit_worst_ratio": None if rc.limit is None else float(rc.limit.worst_ratio)})
    worst = max(range(len(cars)), key=lambda i: cars[i]["a_w_m_s2"])
    out = dict(cars[worst])
    for key in ("body_acc_rms_m_s2", "body_psd_peak_g2_hz", "body_band_rms_g", "sperling_wz", "limit_worst_ratio"):
        vals = [c[key] for c in cars if c[key] is not None]
        out[key] = max(vals) if vals else None
    if out["body_psd_peak_g2_hz"] is not None:  # the frequency of the largest peak over the cars
        out["body_psd_peak_hz"] = max(cars, key=lambda c: c["body_psd_peak_g2_hz"] or -1.0)["body_psd_peak_hz"]
    if out["limit_passes"] is not None:
        out["limit_passes"] = all(c["limit_passes"] for c in cars)
    out["worst_car"] = worst + 1
    return out


def _guideway(cfg: RunConfig, result) -> dict[str, Any]:
    from maglev_analysis.guideway_analysis import dynamic_amplification, static_weights
    from maglev_sim.guideway import study_reference_deflection

    mid = np.asarray(result.state["midspan_deflection_all"], dtype=float)
    if not mid.size:
        return {}
    peak = float(np.max(np.abs(mid)))
    veh = result.parameters[NODE_NAMES["plant"]]["ros__parameters"]["vehicle"]
    c = cfg.consist()
    weights = static_weights({"vehicle": veh}, c.n_magnets, c.magnets_per_car)   # (m_p + m_s / N) g0 per magnet
    beam = cfg.beam()
    y_m = abs(study_reference_deflection(beam, -float(weights.sum())))
    return {"guideway_max_midspan_m": peak,
            "guideway_amplification": dynamic_amplification(peak, cfg.guideway, beam.span_length,
                                                            beam.bending_stiffness, c.magnet_offsets, weights),
            "guideway_amplification_ym": peak / y_m,
            "guideway_last_span_ym": float(np.max(np.abs(mid.reshape(len(mid), -1)[:, -1]))) / y_m,
            "guideway_speed_ratio": cfg.vehicle_speed() / beam.critical_speed}

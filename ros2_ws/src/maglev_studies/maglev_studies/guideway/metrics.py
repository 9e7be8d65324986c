"""The study's numbers of one run: the 2-DOF maxima and histories (Figs. 3-5), the Table 1
sags and steady peak-to-peak accelerations (Figs. 6-14), the body-acceleration PSDs with
the span-passing lines, ride comfort and the limit-curve checks (Figs. 15-17)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0

from .runs import Run, crossed_spans

PSD_F_MAX = 30.0          # [Hz] PSD plots
N_HARMONICS = 10          # span-passing harmonics fitted in the PSD records


def _max_abs(x: np.ndarray) -> float:
    return float(np.max(np.abs(x))) if x.size else float("nan")


def two_dof_metrics(run: Run, y_m: float, a_ref: float, layout: str) -> dict[str, Any]:
    """Steady-state maxima of Y_g, |Ydd_p|, |Ydd_s| (last span / beam), the previous one
    (the steady-state residual) and the first one (from rest)."""
    length = run.span_length
    k = run.midspan.shape[1]
    y = run.midspan / y_m
    per = 1 if layout == "single_span" else 2
    unit = k // per                       # spans (single) or beams (two-span)

    def unit_metrics(u: int) -> dict[str, Any]:
        lo, hi = u * per * length, (u + 1) * per * length
        on = (run.x_acc >= lo) & (run.x_acc < hi)
        out = {"max_yp_acc": _max_abs(run.magnet_acc[on, 0]) / a_ref,
               "max_ys_acc": _max_abs(run.body_acc[on, 0]) / a_ref}
        for j in range(per):
            col = y[:, u * per + j]
            i = int(np.argmax(col))
            tag = "" if per == 1 else f"_xi{0.5 + j:.1f}"
            out["max_yg" + tag] = float(col[i])
            out["xi_at_max" + tag] = float((run.front[i] - u * per * length) / length)
        if per == 2:
            out["max_yg"] = max(out["max_yg_xi0.5"], out["max_yg_xi1.5"])
        return out

    last, prev, first = unit_metrics(unit - 1), unit_metrics(unit - 2), unit_metrics(0)
    residual = {key: abs(last[key] - prev[key]) for key in last if key.startswith("max_")}
    return {"steady": last, "previous": prev, "first": first, "steady_residual": residual,
            "spans": k, "speed": run.speed, "wall_time": run.wall_time, "steps": run.steps,
            "min_air_gap": run.min_air_gap, "touchdown_steps": run.touchdown_steps}


STEADY_KEPT = ("method", "law", "residual", "iterations", "map_runs", "contraction", "spectral_radius",
               "conserved_quantities", "measured_unit", "entry_time_s", "span_steps", "partial_period_s",
               "lead_in_vehicle_distance")


def two_dof_exact_metrics(run: Run, y_m: float, layout: str, steady: dict[str, Any]) -> dict[str, Any]:
    """The measured span (two_span: each span of the measured beam) of a ``steady: exact`` run
    (maglev_numeric.steady; ``steady`` is summary.json's ``steady``): max Y_g while the magnet
    is on the span (``max_yg_on_span``, and xi_v = x / L there) and over the whole run, the free
    vibration after it included (``max_yg``, the lead-in sweeps' and the model's measure), and
    the fixed point's method and residual (STEADY_KEPT)."""
    length = run.span_length
    per = 1 if layout == "single_span" else 2
    u = int(steady["measured_unit"])
    out: dict[str, Any] = {"steady": {k: steady.get(k) for k in STEADY_KEPT}}
    for j in range(per):
        span = u * per + j
        sag = run.midspan[:, span] / y_m
        x = (run.front - span * length) / length          # xi_v of the (front = only) magnet on the span
        on = (x >= 0.0) & (x <= 1.0)
        i = int(np.argmax(np.where(on, sag, -np.inf)))
        tag = "" if per == 1 else f"_xi{0.5 + j:.1f}"
        out["max_yg" + tag] = float(sag.max())
        out["max_yg_on_span" + tag] = float(sag[i])
        out["xi_v_at_max" + tag] = float(x[i])
    if per == 2:
        out["max_yg"] = max(out["max_yg_xi0.5"], out["max_yg_xi1.5"])
    return out


def two_dof_history(run: Run, y_m: float, a_ref: float, xi_range=(-0.25, 1.5)) -> dict[str, Any]:
    """Figs. 3-4: the last span's Y_g and the accelerations against xi_v = x / L - (K - 1)."""
    length = run.span_length
    k = run.midspan.shape[1]
    xi = run.front / length - (k - 1)
    xa = run.x_acc / length - (k - 1)
    m = (xi >= xi_range[0]) & (xi <= xi_range[1])
    ma = (xa >= xi_range[0]) & (xa <= xi_range[1])
    return {"xi": xi[m], "yg": run.midspan[m, k - 1] / y_m, "xi_acc": xa[ma],
            "yp_acc": run.magnet_acc[ma, 0] / a_ref, "ys_acc": run.body_acc[ma, 0] / a_ref}


def table1_metrics(run: Run, static: float) -> dict[str, Any]:
    """Max midspan sag (spans the train left), steady peak-to-peak body accelerations per car
    (over the run's steady window; NaN for runs without one)."""
    spans = crossed_spans(run)
    sag = -run.midspan[:, spans]
    w0, w1 = run.window or (math.nan, math.nan)
    win = (run.t_acc >= w0) & (run.t_acc <= w1)
    on = run.x_acc >= 0.0
    a = run.body_acc
    pp = [(float(a[win, i].max() - a[win, i].min()) / G0) if win.any() else float("nan") for i in range(a.shape[1])]
    pp_all = [float(a[on, i].max() - a[on, i].min()) / G0 for i in range(a.shape[1])]
    per_span = sag.max(axis=0)
    return {"speed": run.speed, "max_sag_m": float(per_span.max()), "max_sag_ratio": float(per_span.max() / static),
            "per_span_sag_m": per_span.tolist(), "spans_counted": int(spans.size),
            "pkpk_steady_g": pp, "pkpk_steady_max_g": max(pp), "pkpk_steady_mean_g": float(np.mean(pp)),
            "pkpk_whole_g": pp_all,
            "window": [w0, w1] if run.window else None, "wall_time": run.wall_time, "steps": run.steps,
            "min_air_gap": run.min_air_gap, "touchdown_steps": run.touchdown_steps}


def harmonic_lines(t: np.ndarray, x: np.ndarray, f0: float, n: int = N_HARMONICS) -> np.ndarray:
    """r.m.s. amplitude of x at k f0, k = 1..n (least squares with a constant) [x's unit]."""
    cols = [np.ones_like(t)]
    for k in range(1, n + 1):
        cols += [np.cos(2 * math.pi * k * f0 * t), np.sin(2 * math.pi * k * f0 * t)]
    coef, *_ = np.linalg.lstsq(np.column_stack(cols), x, rcond=None)
    return np.hypot(coef[1::2], coef[2::2]) / math.sqrt(2.0)


def band_verdict(f: np.ndarray, psd_g2: np.ndarray, limit) -> dict[str, Any]:
    """Resolution-free check against a limit curve of the example's kind (a PSD level that,
    filling one one-third-octave band, reaches the band's allowance): each band's mean square
    (the PSD integrated over the band [g^2]) against limit(f_c) x band width. A spectral line
    passes or fails the same at any resolution."""
    from maglev_sim.ride_comfort import third_octave_bands

    lo_f = max(limit.frequency_hz[0], f[1] if f.size > 1 else f[0])
    worst, worst_f, rows = 0.0, float("nan"), []
    for fc in third_octave_bands(lo_f * 10 ** 0.05, min(limit.frequency_hz[-1], f[-1]) * 10 ** -0.05):
        lo, hi = fc * 10 ** -0.05, fc * 10 ** 0.05
        grid = np.concatenate([[lo], f[(f > lo) & (f < hi)], [hi]])
        ms = float(np.trapezoid(np.interp(grid, f, psd_g2), grid))
        allowed = float(limit.limit_at(np.array([fc]))[0]) * (hi - lo)
        ratio = ms / allowed
        rows.append({"f_c_hz": float(fc), "band_mean_square_g2": ms, "allowed_g2": allowed, "ratio": ratio})
        if ratio > worst:
            worst, worst_f = ratio, float(fc)
    return {"passes": bool(worst <= 1.0), "worst_ratio": float(worst), "worst_band_hz": worst_f, "bands": rows}


def psd_metrics(run: Run, limit) -> dict[str, Any]:
    """Figs. 15-17: one-sided PSD [g^2/Hz] of each car's body acceleration over the steady
    window (Hann, one segment: resolution 1/T) and over the whole crossing (Tukey 0.1), the
    span-passing lines k v / L, ISO 2631-1 a_w and the example limit curve's verdict."""
    from scipy.signal import periodogram

    from maglev_sim.ride_comfort import evaluate_ride_comfort

    fs = 1.0 / run.period
    w0, w1 = run.window
    win = (run.t_acc >= w0) & (run.t_acc <= w1)
    whole = (run.x_acc >= 0.0) & (run.t_acc <= w1)
    f0 = run.speed / run.span_length
    cars = []
    for i in range(run.body_acc.shape[1]):
        x = run.body_acc[win, i]
        f, p = periodogram(x, fs, window="hann", detrend="constant", scaling="density")
        fw, pw = periodogram(run.body_acc[whole, i], fs, window=("tukey", 0.1), detrend="constant",
                             scaling="density")
        rc = evaluate_ride_comfort(f[1:], p[1:], limit)
        rcw = evaluate_ride_comfort(fw[1:], pw[1:], limit)
        lines = harmonic_lines(run.t_acc[win], x, f0)
        near_1hz = (fw > 0.5) & (fw < 1.6)
        cars.append({"f": f, "psd_g2": p / G0 ** 2, "f_whole": fw, "psd_whole_g2": pw / G0 ** 2,
                     "lines_rms_g": (lines / G0).tolist(),
                     "a_w": rc.a_w, "a_rms": rc.a_rms, "comfort": rc.comfort, "sperling_wz": rc.sperling_wz,
                     "limit": rc.limit.as_dict() if rc.limit else None,
                     "limit_bands": band_verdict(f, p / G0 ** 2, limit),
                     "a_w_whole": rcw.a_w, "limit_whole": rcw.limit.as_dict() if rcw.limit else None,
                     "body_mode_peak_whole_g2": float(pw[near_1hz].max() / G0 ** 2) if near_1hz.any() else None,
                     "peak_frequency_hz": float(f[1:][np.argmax(p[1:])])})
    return {"speed": run.speed, "span_frequency_hz": f0, "resolution_hz": 1.0 / (w1 - w0),
            "window": [w0, w1], "cars": cars}

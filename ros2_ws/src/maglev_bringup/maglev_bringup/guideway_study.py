"""Section 2.5 of Cai, Chen & Rote (1992), Figs. 3-17, recomputed with the plant.

Every simulated curve comes from the numeric path (``maglev_bringup.simulate.simulate``: the
same plant, beams and loop as the graph, no DDS) on the ``crossing`` scenario; the study's
statements are set beside the numbers, and independent checks (an ODE solution of the
coupled 2-DOF moving oscillator, the uncoupled moving-force library, quasi-static influence
lines, frozen-position eigenvalues) say which of them the physics supports.

``run_study(out_dir, quick=False)`` is what ``scripts/guideway_study.py`` calls: it plans
every run first (so progress can say "points done / total"), runs them serially, then
writes ``guideway_study.json`` (all numbers), ``summary.md`` and the PNG figures into
``out_dir``. No rclpy.

Units and signs: SI; up positive (a sag is negative). The study's ratios are reported with
the sag positive: Y_g = w / y_m with y_m = study_reference_deflection(beam, -(m_p + m_s) g)
(< 0), so Y_g > 0 under the weight. The study's acceleration "ratio" ydd / y_m has the unit
1/s^2; we plot the dimensionless ydd / (omega_1^2 |y_m|) (multiply by omega_1^2 = 981 s^-2
for the study's 1/s^2); with (m_p + m_s)/(mL) = 0.5 it is also ydd / g exactly.
"""
from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.guideway import (BeamParameters, load_beam_parameters, moving_force_response,
                                 static_midspan_deflection, study_reference_deflection)
from maglev_sim.parameters import load_study_parameters

from .graph_config import RunConfig
from .simulate import simulate

JSON_NAME = "guideway_study.json"
SUMMARY_NAME = "summary.md"
START_TIME = 0.1          # [s] the front magnet reaches the first span (RunConfig's default)
SETTLE_AFTER_EXIT = 0.3   # [s] simulated after the last magnet left the last span (> 1.5 beam periods)
TWO_DOF_MODAL_DAMPING = 0.02   # Sec. 2.5's zeta_n for the 2-DOF figures
TWO_SPAN_MODES = 10       # modes per two-span beam (docs/guideway.md: 5 are only 2.5 per span)
PSD_F_MAX = 30.0          # [Hz] PSD plots
N_HARMONICS = 10          # span-passing harmonics fitted in the PSD records

# --------------------------------------------------------------------------- the grids

@dataclass(frozen=True)
class StudyGrid:
    """Points, rates and windows of one study run (``full`` or ``quick``)."""

    name: str
    sweep_rate: float                 # [Hz] control rate of the speed sweeps and table1 runs
    history_rate: float               # [Hz] Figs. 3-4 time histories
    settle_time: float                # [s] crossing before a window counts as steady state
    record_time: float                # [s] steady record of the PSD runs (Figs. 15-17)
    alphas: tuple[float, ...]         # v / v_c of Fig. 5
    history_alphas: tuple[float, ...] = (0.25, 0.5)
    magnets: tuple[int, ...] = (1, 2, 4, 8)
    magnet_check: tuple[int, ...] = (16,)         # extra N at 100 m/s ("more than eight change nothing")
    magnet_speeds: tuple[float, ...] = tuple(float(v) for v in range(20, 201, 20))
    cars: tuple[int, ...] = (1, 2, 3, 4)
    car_speeds: tuple[float, ...] = (25.0, 50.0, 75.0, 100.0, 125.0, 150.0)
    long_train_speeds: tuple[float, ...] = (50.0, 100.0, 150.0)   # 3 and more cars (the costly runs)
    psd_speeds: tuple[float, ...] = (50.0, 75.0, 100.0, 125.0, 150.0)
    intercar: tuple[float, ...] = (0.0, 2.26e4, 2.26e5, 2.26e6, 2.26e7)
    ode_alphas: tuple[float, ...] = (0.25, 0.5)
    ode_spans: int = 4
    rate_check: bool = True
    diagnostics: bool = True          # Fig. 14's k_v = 0 / uncoupled runs

    @property
    def reference_speed(self) -> float:
        return 100.0


FULL = StudyGrid("full", sweep_rate=250.0, history_rate=1000.0, settle_time=2.5, record_time=4.0,
                 alphas=tuple(round(0.05 * k, 2) for k in range(1, 21)))
QUICK = StudyGrid("quick", sweep_rate=250.0, history_rate=250.0, settle_time=1.0, record_time=1.5,
                  alphas=(0.25, 0.5, 0.6), magnets=(1, 8), magnet_check=(),
                  magnet_speeds=(50.0, 150.0), cars=(1, 2), car_speeds=(100.0, 150.0),
                  long_train_speeds=(100.0,),
                  psd_speeds=(100.0, 150.0), intercar=(2.26e5, 2.26e7), ode_alphas=(0.5,),
                  ode_spans=3, rate_check=False, diagnostics=False)


# --------------------------------------------------------------------------- the vehicles

def table1_beam() -> BeamParameters:
    """Table 1's span (the study YAML)."""
    return load_beam_parameters()


def omega_1(beam: BeamParameters) -> float:
    """Fundamental circular frequency of a simply supported span [rad/s]."""
    return 2.0 * math.pi * beam.fundamental_frequency


def nondimensional_vehicle(beam: BeamParameters | None = None, mass_ratio: float = 0.5,
                           primary_secondary: float = 0.1, beam_primary: float = 0.3,
                           secondary_primary: float = 0.25, zeta_p: float = 0.10,
                           zeta_s: float = 0.25) -> dict[str, float]:
    """Per-car ``vehicle_parameters`` (2-DOF, M = N = 1) of Section 2.5's nondimensional set
    on ``beam`` (default Table 1's): (m_p + m_s)/(m L), m_p/m_s, omega_1/omega_p,
    omega_s/omega_p, zeta_p, zeta_s with Eq. 5's definitions for N = 1
    (omega_p^2 = k_p/m_p, zeta_p = c_p/(2 m_p omega_p), omega_s^2 = k_s/m_s,
    zeta_s = c_s/(2 m_s omega_s))."""
    beam = beam or table1_beam()
    total = mass_ratio * beam.mass_per_length * beam.span_length
    m_s = total / (1.0 + primary_secondary)
    m_p = total - m_s
    w_p = omega_1(beam) / beam_primary
    w_s = secondary_primary * w_p
    return {"primary_mass": m_p, "secondary_mass": m_s,
            "primary_stiffness": m_p * w_p ** 2, "secondary_stiffness": m_s * w_s ** 2,
            "primary_damping": 2.0 * zeta_p * m_p * w_p, "secondary_damping": 2.0 * zeta_s * m_s * w_s}


def two_dof_beam(layout: str) -> BeamParameters:
    """Table 1's span with Sec. 2.5's zeta_n = 2 % (and 10 modes per two-span beam)."""
    return table1_beam().replace(modal_damping=TWO_DOF_MODAL_DAMPING,
                                 n_modes=TWO_SPAN_MODES if layout == "two_span" else 5)


def reference_deflection(beam: BeamParameters, vehicle: dict[str, float]) -> float:
    """The study's y_m [m, up +, so < 0]: 2 (m_p + m_s) g / (m L omega_1^2) under the weight."""
    return study_reference_deflection(beam, -(vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0)


def table1_car_weight() -> float:
    """[N] weight of one Table 1 car (8 magnets m_p and the body m_s; any N keeps it)."""
    v = load_study_parameters().vehicle_sets["table1"].vehicle
    return (8.0 * v.primary_mass + v.secondary_mass) * G0


def midspan_influence(beam: BeamParameters, x: np.ndarray) -> np.ndarray:
    """Static midspan deflection of a simply supported span per unit downward force at x
    [m/N, positive = sag]: a (3 L^2 - 4 a^2) / (48 EI), a = min(x, L - x); 0 off the span."""
    length = beam.span_length
    x = np.asarray(x, dtype=float)
    a = np.minimum(x, length - x)
    out = a * (3.0 * length ** 2 - 4.0 * a ** 2) / (48.0 * beam.bending_stiffness)
    return np.where((x >= 0.0) & (x <= length), out, 0.0)


def quasi_static_max_midspan(beam: BeamParameters, offsets: np.ndarray, forces: np.ndarray,
                             points: int = 20001) -> float:
    """The largest static midspan sag [m, > 0] of a span as loads (``forces`` [N, downward
    > 0] at ``offsets`` [m] behind the front) roll over it: the v -> 0 limit of Figs. 7 and 11."""
    offsets = np.asarray(offsets, dtype=float)
    front = np.linspace(0.0, beam.span_length + offsets.max(), points)
    x = front[:, None] - offsets[None, :]
    return float((midspan_influence(beam, x) * np.asarray(forces, dtype=float)[None, :]).sum(axis=1).max())


# --------------------------------------------------------------------------- runs

@dataclass
class Run:
    """What the study keeps of one numeric-path run (arrays per step)."""

    key: str
    cfg: RunConfig
    speed: float
    period: float
    t_state: np.ndarray          # [s] after each step
    front: np.ndarray            # [m] front magnet position after each step
    midspan: np.ndarray          # [m] (steps, spans), up +
    t_acc: np.ndarray            # [s] centre of each accelerometer period
    x_acc: np.ndarray            # [m] front position at t_acc
    body_acc: np.ndarray         # [m/s^2] (steps, cars), mean over each period
    magnet_acc: np.ndarray       # [m/s^2] (steps, magnets)
    offsets: np.ndarray          # [m] magnet offsets behind the front magnet
    wall_time: float
    steps: int
    window: tuple[float, float] | None = None   # [s] steady-state window (table1 steady runs)
    min_air_gap: float = math.nan                # [m] smallest air gap of the run (nominal 10 mm)
    touchdown_steps: int = 0                     # steps with a negative air gap (the study has no gap)

    @property
    def span_length(self) -> float:
        return self.cfg.beam().span_length


def run_point(key: str, cfg: RunConfig, window: tuple[float, float] | None = None) -> Run:
    """One crossing through the numeric path, directly in this process (raises RuntimeError
    if the loop failed). The study itself runs its points through the sweep (study_point)."""
    t0 = time.monotonic()
    res = simulate(cfg)
    wall = time.monotonic() - t0
    if res.exit_code:
        raise RuntimeError(f"{key}: the numeric loop exited with code {res.exit_code}: "
                           f"{[e.get('detail') for e in res.summary.get('events', [])][-3:]}")
    return run_from_result(key, cfg, res, wall, window)


RUN_ARRAYS = ("t_state", "front", "midspan", "t_acc", "x_acc", "body_acc", "magnet_acc")


def run_from_result(key: str, cfg: RunConfig, res, wall: float, window: tuple[float, float] | None = None) -> Run:
    """The study's view of a numeric-path result (``simulate``'s SimulationResult)."""
    s, sens = res.state, res.sensors
    period = cfg.control_period
    speed = cfg.vehicle_speed()
    t_acc = sens["time"] - 0.5 * period
    return Run(key=key, cfg=cfg, speed=speed, period=period, t_state=s["time"], front=s["front_position"],
               midspan=s["midspan_deflection_all"], t_acc=t_acc, x_acc=speed * (t_acc - cfg.start_time),
               body_acc=sens["body_acceleration"], magnet_acc=sens["magnet_acceleration"],
               offsets=cfg.consist().magnet_offsets.copy(), wall_time=wall, steps=int(res.summary["steps"]),
               window=window, min_air_gap=float(res.summary["air_gap"]["min"]),
               touchdown_steps=int(res.summary["air_gap"].get("touchdown_steps", 0)))


def two_dof_spans(layout: str, speed: float, length: float, settle: float) -> int:
    """Spans so that the last span (single) / beam (two-span) starts after ``settle`` seconds."""
    ahead = math.ceil(settle * speed / length)
    if layout == "single_span":
        return max(2, ahead + 1)
    beams = max(1, math.ceil(ahead / 2))
    return 2 * beams + 2


def two_dof_config(layout: str, coupling: str, alpha: float, rate: float, settle: float,
                   vehicle: dict[str, float] | None = None) -> RunConfig:
    """Figs. 3-5: the nondimensional 2-DOF vehicle at v = alpha v_c over enough spans."""
    beam = two_dof_beam(layout)
    vehicle = vehicle or nondimensional_vehicle()
    speed = alpha * beam.critical_speed
    spans = two_dof_spans(layout, speed, beam.span_length, settle)
    duration = START_TIME + spans * beam.span_length / speed + SETTLE_AFTER_EXIT
    return RunConfig(design="tr06_passive", scenario="crossing", guideway=layout, coupling=coupling, spans=spans,
                     speed=speed, start_time=START_TIME, duration=duration, vehicle="table2",
                     vehicle_parameters=dict(vehicle), modal_damping=beam.modal_damping, beam_modes=beam.n_modes,
                     control_rate=rate, record=False, touchdown="continue")


def table1_config(cars: int, magnets: int, speed: float, rate: float, *, spans: int | None = None,
                  settle: float = 0.0, record: float = 0.0, intercar: float | None = None,
                  coupling: str = "coupled") -> tuple[RunConfig, tuple[float, float] | None]:
    """Figs. 6-17: Table 1 cars on Table 1's single spans.

    With ``spans``: that many spans, run until the last magnet left them (+ SETTLE_AFTER_EXIT).
    Otherwise a steady-state run: the window [whole train on the line + ``settle``,
    + max(record, 2 L / v, 1 s)] and the spans it needs; the run ends with the window.
    Returns (config, steady window or None)."""
    base = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", vehicle="table1",
                     cars=cars, magnets_per_car=magnets, speed=speed, control_rate=rate,
                     intercar_stiffness=intercar, coupling=coupling, start_time=START_TIME, record=False, spans=1,
                     touchdown="continue")
    length = base.beam().span_length
    train = float(base.consist().magnet_offsets.max())
    if spans is not None:
        duration = START_TIME + (spans * length + train) / speed + SETTLE_AFTER_EXIT
        return base.replace(spans=spans, duration=duration), None
    w0, w1 = steady_window(train, speed, length, settle, record)
    n = math.ceil(speed * (w1 - START_TIME) / length) + 1
    return base.replace(spans=n, duration=w1 + 2.0 / rate), (w0, w1)


def steady_window(train: float, speed: float, length: float, settle: float, record: float) -> tuple[float, float]:
    """[s] the steady-state window of a table1 run (see table1_config)."""
    w0 = START_TIME + train / speed + settle
    return w0, w0 + max(record, 2.0 * length / speed, 1.0)


# --------------------------------------------------------------------------- metrics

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


def crossed_spans(run: Run) -> np.ndarray:
    """Spans the last magnet had left (by SETTLE_AFTER_EXIT / 2 s) when the run ended (>= 1 span)."""
    length = run.span_length
    tail = run.front[-1] - run.offsets.max() - 0.5 * SETTLE_AFTER_EXIT * run.speed
    n = int(min(run.midspan.shape[1], max(1, math.floor(tail / length))))
    return np.arange(n)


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


# --------------------------------------------------------------------------- a point on a sweep worker

STUDY_POINT_FN = "maglev_bringup.guideway_study:study_point"


def _plain(obj: Any) -> Any:
    """JSON-able copy (numpy arrays to lists, numpy scalars to Python; NaN kept)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


SPECTRA = ("f", "psd_g2", "f_whole", "psd_whole_g2")


def study_point(cfg: RunConfig, result, args: dict[str, Any]) -> dict[str, Any]:
    """What the study keeps of one point, computed on the sweep worker from its arrays
    (maglev_bringup.sweep's per-point ``extra``): the 2-DOF maxima (two_dof_metrics), the
    per-span extreme midspan deflection (the ODE check), the Figs. 3-4 histories; the Table 1
    metrics (table1_metrics) and PSDs (psd_metrics, spectra up to PSD_F_MAX as the JSON and
    figures use them); with ``arrays`` the run's arrays for the time-history figures (stored
    by the client as OUT/sweep/arrays/<key>.npz). ``args``: kind ('2dof' / 'table1'), y_m,
    a_ref, history (2dof); static, window, psd (table1); arrays."""
    window = tuple(args["window"]) if args.get("window") else None
    run = run_from_result("point", cfg, result, 0.0, window)
    out: dict[str, Any] = {"steps": run.steps, "min_air_gap": run.min_air_gap, "touchdown_steps": run.touchdown_steps}
    if args["kind"] == "2dof":
        out["two_dof"] = two_dof_metrics(run, args["y_m"], args["a_ref"], cfg.guideway)
        out["span_min_midspan"] = run.midspan.min(axis=0)
        if args.get("history"):
            out["history"] = two_dof_history(run, args["y_m"], args["a_ref"])
    else:
        out["table1"] = table1_metrics(run, args["static"])
        if args.get("psd"):
            from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

            psd = psd_metrics(run, LimitCurve.load(example_limit_curve_path()))
            for car in psd["cars"]:
                for f_key, p_key in (("f", "psd_g2"), ("f_whole", "psd_whole_g2")):
                    m = car[f_key] <= PSD_F_MAX
                    car[f_key], car[p_key] = car[f_key][m], car[p_key][m]
            out["psd"] = psd
    out = _plain(out)
    if args.get("arrays"):
        out["_arrays"] = {k: getattr(run, k) for k in RUN_ARRAYS}
    return out


def run_from_arrays(key: str, cfg: RunConfig, arrays: dict[str, np.ndarray], rec: dict[str, Any],
                    window: tuple[float, float] | None) -> Run:
    """A Run rebuilt on the client from a point's stored arrays (for the figures)."""
    ex = rec["extra"]
    return Run(key=key, cfg=cfg, speed=cfg.vehicle_speed(), period=cfg.control_period,
               offsets=cfg.consist().magnet_offsets.copy(), wall_time=float(rec.get("wall_time_s") or 0.0),
               steps=int(ex["steps"]), window=window, min_air_gap=float(ex["min_air_gap"]),
               touchdown_steps=int(ex["touchdown_steps"]), **{k: arrays[k] for k in RUN_ARRAYS})


# --------------------------------------------------------------------------- independent checks

def ode_two_dof_single_span(vehicle: dict[str, float], beam: BeamParameters, speed: float, spans: int,
                            coupled: bool = True) -> list[float]:
    """Per-span max midspan sag [m] of the 2-DOF vehicle crossing ``spans`` simply supported
    spans, by scipy's DOP853 (rtol 1e-10) on the moving-oscillator equations written here
    independently of the plant: body, magnet, and each span's modes (unit-max sin shapes,
    M_n = m L / 2), span by span (each starts at rest), free vibration after the exit in
    closed form. Up positive; returns sags (> 0)."""
    from scipy.integrate import solve_ivp

    length, m = beam.span_length, beam.mass_per_length
    nm = beam.n_modes
    n = np.arange(1, nm + 1)
    wn = n ** 2 * omega_1(beam)
    zeta = beam.modal_damping
    mass_n = m * length / 2.0
    mp, ms = vehicle["primary_mass"], vehicle["secondary_mass"]
    kp, ks, cp, cs = (vehicle["primary_stiffness"], vehicle["secondary_stiffness"],
                      vehicle["primary_damping"], vehicle["secondary_damping"])
    weight = (mp + ms) * G0
    crossing = length / speed
    mid_phi = np.sin(n * math.pi / 2)

    def rhs(t, z):
        ys, yp, vs, vp = z[:4]
        q, qd = z[4:4 + nm], z[4 + nm:]
        arg = n * math.pi * speed * t / length
        phi, dphi = np.sin(arg), n * math.pi / length * np.cos(arg)
        yi, dyi = phi @ q, phi @ qd + speed * (dphi @ q)
        f_primary = cp * (vp - dyi) + kp * (yp - yi)       # on the beam, up +
        f_secondary = cs * (vs - vp) + ks * (ys - yp)
        force = -weight + (f_primary if coupled else 0.0)
        qdd = phi * force / mass_n - 2.0 * zeta * wn * qd - wn ** 2 * q
        return np.concatenate([[vs, vp, -f_secondary / ms, (f_secondary - f_primary) / mp], qd, qdd])

    veh = np.zeros(4)
    out = []
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    for _ in range(spans):
        sol = solve_ivp(rhs, (0.0, crossing), np.concatenate([veh, np.zeros(2 * nm)]), method="DOP853",
                        rtol=1e-10, atol=1e-13, dense_output=True)
        tt = np.linspace(0.0, crossing, 4001)
        zz = sol.sol(tt)
        sag = -(mid_phi @ zz[4:4 + nm]).min()
        q0, qd0 = zz[4:4 + nm, -1], zz[4 + nm:, -1]
        tf = np.linspace(0.0, 0.5, 2501)[:, None]
        qf = np.exp(-zeta * wn * tf) * (q0 * np.cos(wd * tf) + (qd0 + zeta * wn * q0) / wd * np.sin(wd * tf))
        out.append(float(max(sag, -(qf @ mid_phi).min())))
        veh = zz[:4, -1]
    return out


def library_moving_force(beam: BeamParameters, layout: str, weight: float, speed: float) -> dict[str, float]:
    """Uncoupled check: maglev_sim.guideway.moving_force_response of one constant weight over
    one span (single) / one two-span beam, h = 1 ms: max sag of each midspan [m]."""
    spans = 1 if layout == "single_span" else 2
    duration = spans * beam.span_length / speed + SETTLE_AFTER_EXIT
    r = moving_force_response(beam, [-weight], speed, n_spans=spans, layout=layout, time_step=1e-3,
                              duration=duration)
    return {f"xi{0.5 + j:.1f}": float(-r.midspan[:, j].min()) for j in range(spans)}


def frozen_eigen(vehicle: dict[str, float], beam: BeamParameters, xi: float) -> list[dict[str, float]]:
    """Lowest modes of the 2-DOF vehicle coupled to a simply supported span, the load frozen at
    xi L (Eq. 15's coupling, written here): frequency [Hz], damping ratio, alpha = v/v_c at
    which the span-passing frequency v/L equals it."""
    nm = beam.n_modes
    n = np.arange(1, nm + 1)
    wn = n ** 2 * omega_1(beam)
    mass_n = beam.mass_per_length * beam.span_length / 2.0
    phi = np.sin(n * math.pi * xi)
    mp, ms = vehicle["primary_mass"], vehicle["secondary_mass"]
    kp, ks, cp, cs = (vehicle["primary_stiffness"], vehicle["secondary_stiffness"],
                      vehicle["primary_damping"], vehicle["secondary_damping"])
    size = 2 + nm
    mm = np.diag([ms, mp] + [mass_n] * nm)
    kk, cc = np.zeros((size, size)), np.zeros((size, size))
    for mat, a, b, modal in ((kk, ks, kp, mass_n * wn ** 2), (cc, cs, cp, 2 * beam.modal_damping * wn * mass_n)):
        mat[0, 0], mat[0, 1], mat[1, 0], mat[1, 1] = a, -a, -a, a + b
        mat[1, 2:], mat[2:, 1] = -b * phi, -b * phi
        mat[2:, 2:] = np.diag(modal) + b * np.outer(phi, phi)
    a_mat = np.block([[np.zeros((size, size)), np.eye(size)],
                      [-np.linalg.solve(mm, kk), -np.linalg.solve(mm, cc)]])
    ev = np.linalg.eigvals(a_mat)
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))][:3]
    f1 = beam.fundamental_frequency
    return [{"frequency_hz": float(abs(e) / (2 * math.pi)), "damping": float(-e.real / abs(e)),
             "alpha_span_passing": float(abs(e) / (2 * math.pi) / (2 * f1))} for e in ev]


def vehicle_body_modes(cfg: RunConfig) -> list[dict[str, float]]:
    """Body modes of a Table 1 train on a rigid guideway (the plant's own matrices)."""
    from maglev_sim.vehicle import vehicle_matrices

    consist = cfg.consist()
    vehicle = cfg.vehicle_set().per_magnet(consist.magnets_per_car)
    ev = np.linalg.eigvals(vehicle_matrices(vehicle, consist).a)
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))][:consist.n_cars]
    return [{"frequency_hz": float(abs(e) / (2 * math.pi)), "damping": float(-e.real / abs(e))} for e in ev]


def static_limit_check(vehicle: dict[str, float] | None = None, alpha: float = 0.01,
                       rate: float = 250.0, modal_damping: float | None = None) -> dict[str, float]:
    """One slow uncoupled 2-DOF crossing of one span: its max midspan sag against
    static_midspan_deflection (F L^3 / 48 EI) and the 5-mode static sum. A larger
    ``modal_damping`` kills the entry vibration (relative size ~ alpha) sooner."""
    vehicle = vehicle or nondimensional_vehicle()
    beam = two_dof_beam("single_span")
    if modal_damping is not None:
        beam = beam.replace(modal_damping=modal_damping)
    speed = alpha * beam.critical_speed
    cfg = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                    spans=1, speed=speed, vehicle="table2", vehicle_parameters=dict(vehicle),
                    modal_damping=beam.modal_damping, control_rate=rate, record=False, touchdown="continue")
    run = run_point("static_limit", cfg)
    weight = (vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0
    n = np.arange(1, beam.n_modes + 1)
    modal = float((2.0 * weight * beam.span_length ** 3 / (math.pi ** 4 * beam.bending_stiffness)
                   * (np.sin(n * math.pi / 2) ** 2 / n ** 4)).sum())
    return {"plant_max_sag": float(-run.midspan[:, 0].min()),
            "static": -static_midspan_deflection(beam, -weight), "static_5_modes": modal,
            "speed": speed, "wall_time": run.wall_time}


# --------------------------------------------------------------------------- the plan

@dataclass
class Planned:
    key: str
    cfg: RunConfig
    label: str
    window: tuple[float, float] | None = None
    spec: dict[str, Any] = field(default_factory=dict)    # what study_point computes (plain data)


@dataclass
class Study:
    """The plan of a study run and, after ``execute``, what each point gave."""

    grid: StudyGrid
    points: list[Planned] = field(default_factory=list)
    records: dict[str, dict[str, Any]] = field(default_factory=dict)   # planned key -> sweep record
    runs: dict[str, Run] = field(default_factory=dict)                 # planned key -> Run (arrays points)
    _by_config: dict[str, str] = field(default_factory=dict)
    alias: dict[str, str] = field(default_factory=dict)
    outcome: Any = None                                                # the SweepOutcome

    def add(self, key: str, cfg: RunConfig | tuple, label: str, **spec: Any) -> str:
        """Plan a run (a config, or (config, steady window)) and what its point computes
        (``study_point``'s args); an identical configuration planned before is reused (its
        flags are merged; returns its key)."""
        cfg, window = cfg if isinstance(cfg, tuple) else (cfg, None)
        ident = json.dumps(cfg.as_dict(), sort_keys=True, default=str)
        if ident in self._by_config:
            self.alias[key] = self._by_config[ident]
            first = next(p for p in self.points if p.key == self.alias[key])
            for k, v in spec.items():
                if isinstance(v, bool):
                    first.spec[k] = bool(first.spec.get(k)) or v
                else:
                    first.spec.setdefault(k, v)
            return self.alias[key]
        self._by_config[ident] = key
        spec = dict(spec)
        if window is not None:
            spec["window"] = list(window)
        self.points.append(Planned(key, cfg, label, window, spec))
        return key

    def _key(self, key: str) -> str:
        return self.alias.get(key, key)

    def rec(self, key: str) -> dict[str, Any]:
        """The worker's numbers of a point (study_point), wall times from the sweep record."""
        return self.records[self._key(key)]["extra"]

    def run(self, key: str) -> Run:
        """The Run (arrays) of a point planned with arrays=True."""
        return self.runs[self._key(key)]

    def cfg(self, key: str) -> RunConfig:
        k = self._key(key)
        return next(p.cfg for p in self.points if p.key == k)

    def sweep_points(self) -> list:
        from maglev_sweeps.points import config_point

        return [config_point(i, p.cfg, {"study_point": p.key}, {"fn": STUDY_POINT_FN, "args": p.spec})
                for i, p in enumerate(self.points)]

    def execute(self, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                retry_failed: bool = False, progress: bool = True, stream=None) -> None:
        """Run every point through ``maglev_bringup.sweep.run_sweep`` into ``out`` (Dask
        workers or in process, resumable: points recorded there before are reused), then
        collect the records (raises RuntimeError naming the failed points)."""
        import sys

        from maglev_sweeps.execution import run_sweep
        from maglev_sweeps.store import load_arrays

        points = self.sweep_points()
        outcome = run_sweep(points, out, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                            progress=bool(progress), stream=stream or sys.stdout, figures="none", limit_curve=None,
                            axes=(), base=None)
        self.outcome = outcome
        failed = []
        for planned, point in zip(self.points, points):
            rec = outcome.records.get(point.key)
            if rec is None or rec.get("status") != "ok" or "extra" not in rec:
                why = "not run" if rec is None else rec.get("error") or "no study numbers in the record"
                failed.append(f"{planned.key} ({planned.label}): {why}")
                continue
            rec = json.loads(json.dumps(rec, default=str))       # the form a resumed study reads back
            ex = rec["extra"]
            if "two_dof" in ex:
                ex["two_dof"]["wall_time"] = rec.get("wall_time_s")
            if "table1" in ex:
                ex["table1"]["wall_time"] = rec.get("wall_time_s")
            for car in (ex.get("psd") or {}).get("cars", []):
                for k in SPECTRA:
                    car[k] = np.asarray(car[k], dtype=float)
            for k, v in (ex.get("history") or {}).items():
                ex["history"][k] = np.asarray(v, dtype=float)
            self.records[planned.key] = rec
            if planned.spec.get("arrays"):
                arrays = load_arrays(outcome.out, rec)
                if arrays is None:
                    failed.append(f"{planned.key}: its arrays file {rec.get('arrays')} is missing")
                    continue
                self.runs[planned.key] = run_from_arrays(planned.key, planned.cfg, arrays, rec, planned.window)
        if failed:
            raise RuntimeError(f"{len(failed)} of {len(self.points)} study point(s) failed (recorded in "
                               f"{outcome.out / 'points.jsonl'}; fix and rerun with --retry-failed): "
                               + "; ".join(failed[:5]))


def study_references() -> tuple[float, float]:
    """(y_m [m, < 0], the acceleration reference omega_1^2 |y_m| [m/s^2]) of the 2-DOF runs."""
    beam1 = two_dof_beam("single_span")
    y_m = reference_deflection(beam1, nondimensional_vehicle())
    return y_m, omega_1(beam1) ** 2 * abs(y_m)


def table1_static_sag() -> float:
    """[m, > 0] W L^3 / 48 EI of one Table 1 car's weight at midspan (the Table 1 ratios' reference)."""
    return -static_midspan_deflection(table1_beam(), -table1_car_weight())


def history_key(layout: str, coupling: str, alpha: float) -> str:
    return f"2dof/history/{layout}/{coupling}/{alpha:.2f}"


def sweep_key(layout: str, coupling: str, alpha: float) -> str:
    return f"2dof/sweep/{layout}/{coupling}/{alpha:.2f}"


def plan_study(grid: StudyGrid) -> Study:
    """Every run of the study, in the order they will run."""
    st = Study(grid)
    g = grid
    y_m, a_ref = study_references()
    two = {"kind": "2dof", "y_m": y_m, "a_ref": a_ref}
    t1 = {"kind": "table1", "static": table1_static_sag()}
    for alpha in g.history_alphas:
        for coupling in ("uncoupled", "coupled"):
            st.add(history_key("single_span", coupling, alpha),
                   two_dof_config("single_span", coupling, alpha, g.history_rate, g.settle_time),
                   f"Figs. 3-4: 2-DOF single span {coupling} v/v_c={alpha:.2f}", history=True, **two)
    for layout in ("single_span", "two_span"):
        for coupling in ("uncoupled", "coupled"):
            for alpha in g.alphas:
                st.add(sweep_key(layout, coupling, alpha),
                       two_dof_config(layout, coupling, alpha, g.sweep_rate, g.settle_time),
                       f"Fig. 5: 2-DOF {layout} {coupling} v/v_c={alpha:.2f}", history=False, **two)
    if g.rate_check:
        st.add("check/rate/2dof", two_dof_config("single_span", "coupled", 0.3, 1000.0, g.settle_time),
               "rate check: 2-DOF single span coupled v/v_c=0.30 at 1 kHz", history=False, **two)
    v0 = g.reference_speed
    # Figs. 6-9: one car, N magnets, 100 m/s (steady runs) and max sag over speed (4 spans)
    for n in g.magnets + g.magnet_check:
        st.add(f"magnets/{n}/steady", table1_config(1, n, v0, g.sweep_rate, settle=g.settle_time, record=g.record_time),
               f"Figs. 6, 8: 1 car x {n} magnets at {v0:.0f} m/s", arrays=True, psd=False, **t1)
    for n in g.magnets:
        for v in g.magnet_speeds:
            st.add(f"magnets/{n}/sweep/{v:.0f}", table1_config(1, n, v, g.sweep_rate, spans=4),
                   f"Fig. 7: 1 car x {n} magnets at {v:.0f} m/s", arrays=False, psd=False, **t1)
    # Figs. 10-17: M cars x 8 magnets; long records where a PSD is wanted
    long = {(c, v0) for c in g.cars} | {(c, v) for c in (1, 2) if c in g.cars for v in g.psd_speeds}
    for c in g.cars:
        speeds = g.car_speeds if c <= 2 else g.long_train_speeds
        for v in sorted(set(speeds) | {v for (cc, v) in long if cc == c}):
            rec = g.record_time if (c, v) in long else 0.0
            st.add(f"cars/{c}/{v:.0f}", table1_config(c, 8, v, g.sweep_rate, settle=g.settle_time, record=rec),
                   f"Figs. 10-17: {c} car(s) x 8 magnets at {v:.0f} m/s", arrays=v == v0, psd=(c, v) in long, **t1)
    default_kv = load_study_parameters().vehicle_sets["table1"].intercar_stiffness
    for kv in g.intercar:
        rec = g.record_time if kv == default_kv else 0.0
        st.add(f"intercar/{kv:g}", table1_config(2, 8, v0, g.sweep_rate, settle=g.settle_time, record=rec,
                                                  intercar=None if kv == default_kv else kv),
               f"Fig. 14: 2 cars, k_v = {kv:.3g} N/m", arrays=True, psd=False, **t1)
    if g.diagnostics:
        st.add("diag/1car/uncoupled", table1_config(1, 8, v0, g.sweep_rate, settle=g.settle_time, coupling="uncoupled"),
               "Fig. 14 diagnosis: 1 car uncoupled", arrays=False, psd=False, **t1)
        st.add("diag/2cars/kv0/uncoupled", table1_config(2, 8, v0, g.sweep_rate, settle=g.settle_time, intercar=0.0,
                                                         coupling="uncoupled"),
               "Fig. 14 diagnosis: 2 cars, k_v = 0, uncoupled", arrays=False, psd=False, **t1)
    if g.rate_check:
        for rate in (g.sweep_rate, 1000.0):
            st.add(f"check/rate/table1/{rate:.0f}", table1_config(1, 8, v0, rate, settle=g.settle_time),
                   f"rate check: 1 car x 8 magnets at 100 m/s at {rate:.0f} Hz", arrays=False, psd=False, **t1)
    return st


# --------------------------------------------------------------------------- analysis

STUDY_STATEMENTS = {
    "fig3_xi_at_max": "v/v_c = 0.25: the vehicle is at xi_v about 0.4 when Y_g is largest",
    "fig4_xi_at_max": "v/v_c = 0.5: xi_v about 0.65 at the largest Y_g",
    "fig34_secondary": "coupling has relatively little influence on the secondary suspension",
    "fig34_guideway": "the coupling effect on the guideway displacement is smaller at 0.25 than at 0.5",
    "fig34_primary": "the coupling effect on the primary acceleration is greater at 0.25 than at 0.5",
    "fig5_uncoupled_peak": "single span, uncoupled: peak max Y_g about 1.7 at v/v_c about 0.6",
    "fig5_coupled_peak": "single span, coupled: the peak declines to 1.5 at v/v_c about 0.4",
    "fig5_agreement": "below v/v_c = 0.4 coupled and uncoupled agree well",
    "fig5_two_span": "two-span: for v/v_c < 0.5 the max Y_g at xi = 0.5 and 1.5 are much smaller than single span",
    "fig5_two_span_coupling": "two-span: coupled/uncoupled differences smaller than single span",
    "fig5_two_span_acc": "two-span: max primary and secondary accelerations lower than single span",
    "fig67_one_magnet": "the one-magnet car deflects the span most",
    "fig7_four_eight": "4 and 8 magnets give almost the same deflection above 50 m/s",
    "fig8_levels": "distributed loads change the absolute acceleration level; more than 8 magnets change nothing",
    "fig1011_cars": "max midspan deflection the same for 1, 2, 3, 4 cars; it grows with speed",
    "fig1213_single_largest": "the single car has the largest peak-to-peak acceleration, much larger than multicar",
    "fig14_kv": "2 cars: as k_v decreases, the peak-to-peak acceleration increases",
    "fig15_criterion": "the PSDs satisfy the (UTACV) ride-comfort criterion at 100 m/s",
    "fig15_fundamental": "at the fundamental frequency the PSD decreases as the car number increases",
    "fig1617_harmonics": "the harmonic frequencies vary with the speed",
}


def _alpha_index(grid: StudyGrid, alpha: float) -> int:
    return int(np.argmin(np.abs(np.asarray(grid.alphas) - alpha)))


def analyse(st: Study) -> dict[str, Any]:
    """All numbers of the study run (JSON-able, plus arrays for the figures under '_plot')."""
    from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

    g = st.grid
    vehicle = nondimensional_vehicle()
    beam1 = two_dof_beam("single_span")
    y_m = reference_deflection(beam1, vehicle)
    a_ref = omega_1(beam1) ** 2 * abs(y_m)
    vc = beam1.critical_speed
    out: dict[str, Any] = {"_plot": {}}
    plot = out["_plot"]
    weight2 = (vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0

    # ---- the 2-DOF vehicle
    L = beam1.span_length
    two = {"vehicle_parameters": vehicle, "y_m": y_m, "acc_reference": a_ref, "omega_1": omega_1(beam1),
           "critical_speed": vc,
           "ratios": {"mass_ratio": (vehicle["primary_mass"] + vehicle["secondary_mass"]) / (beam1.mass_per_length * L),
                      "primary_secondary": vehicle["primary_mass"] / vehicle["secondary_mass"],
                      "beam_primary": omega_1(beam1) / math.sqrt(vehicle["primary_stiffness"] / vehicle["primary_mass"]),
                      "secondary_primary": math.sqrt(vehicle["secondary_stiffness"] / vehicle["secondary_mass"]
                                                     / (vehicle["primary_stiffness"] / vehicle["primary_mass"]))}}
    hist = {}
    for alpha in g.history_alphas:
        for coupling in ("uncoupled", "coupled"):
            rec = st.rec(history_key("single_span", coupling, alpha))
            m = rec["two_dof"]
            hist[f"{coupling}/{alpha:.2f}"] = {k: m[k] for k in ("steady", "steady_residual", "spans", "speed")}
            plot[f"history/{coupling}/{alpha:.2f}"] = rec["history"]
    two["histories"] = hist
    sweeps: dict[str, Any] = {}
    for layout in ("single_span", "two_span"):
        for coupling in ("uncoupled", "coupled"):
            rows = [st.rec(sweep_key(layout, coupling, a))["two_dof"] for a in g.alphas]
            sweeps[f"{layout}/{coupling}"] = rows
    two["sweeps"] = {"alphas": list(g.alphas), **sweeps}
    # checks: library (uncoupled), ODE (coupled), eigenvalues, rate
    lib = {}
    for layout in ("single_span", "two_span"):
        b = two_dof_beam(layout)
        res = [library_moving_force(b, layout, weight2, a * vc) for a in g.alphas]
        plant = [r["steady"] for r in sweeps[f"{layout}/uncoupled"]]
        keys = ["xi0.5"] if layout == "single_span" else ["xi0.5", "xi1.5"]
        devs = [max(abs(p["max_yg" + ("" if layout == "single_span" else "_" + k)] - r[k] / abs(y_m)) for k in keys)
                for p, r in zip(plant, res)]
        i = int(np.argmax(devs))
        lib[layout] = {"max_yg": [{k: r[k] / abs(y_m) for k in keys} for r in res], "max_abs_deviation": devs[i],
                       "at_alpha": g.alphas[i], "plant_rate_hz": g.sweep_rate}
    two["check_library_uncoupled"] = lib
    ode = []
    for alpha in g.ode_alphas:
        t0 = time.monotonic()
        sags = ode_two_dof_single_span(vehicle, beam1, alpha * vc, g.ode_spans)
        key = history_key("single_span", "coupled", alpha) if alpha in g.history_alphas else \
            sweep_key("single_span", "coupled", alpha)
        plant = [-x for x in st.rec(key)["span_min_midspan"][:g.ode_spans]]
        ode.append({"alpha": alpha, "ode_yg": [s / abs(y_m) for s in sags], "plant_yg": [p / abs(y_m) for p in plant],
                    "plant_rate_hz": 1.0 / st.cfg(key).control_period,
                    "max_abs_deviation": max(abs(a - b) / abs(y_m) for a, b in zip(sags, plant)),
                    "wall_time": time.monotonic() - t0})
    two["check_ode_coupled"] = ode
    two["frozen_eigen"] = {f"{xi:.2f}": frozen_eigen(vehicle, beam1, xi) for xi in (0.0, 0.25, 0.5)}
    if g.rate_check:
        hi = st.rec("check/rate/2dof")["two_dof"]["steady"]
        lo = sweeps["single_span/coupled"][_alpha_index(g, 0.3)]["steady"]
        two["check_rate"] = {"alpha": 0.3, "rate_1000": hi, f"rate_{g.sweep_rate:.0f}": lo,
                             "relative": {k: (lo[k] - hi[k]) / hi[k] for k in hi if k.startswith("max_")}}
    out["two_dof"] = two

    # ---- Figs. 6-9: one car, N magnets
    beam = table1_beam()
    w_car = table1_car_weight()
    static = -static_midspan_deflection(beam, -w_car)
    mag: dict[str, Any] = {"car_weight": w_car, "static_point_sag": static, "steady": {}, "sweep": {},
                           "quasi_static": {}}
    for n in g.magnets + g.magnet_check:
        mag["steady"][str(n)] = st.rec(f"magnets/{n}/steady")["table1"]
        offs = st.cfg(f"magnets/{n}/steady").consist().magnet_offsets
        mag["quasi_static"][str(n)] = quasi_static_max_midspan(beam, offs, np.full(offs.size, w_car / offs.size))
        plot[f"magnets/{n}"] = st.run(f"magnets/{n}/steady")
    for n in g.magnets:
        mag["sweep"][str(n)] = [st.rec(f"magnets/{n}/sweep/{v:.0f}")["table1"] for v in g.magnet_speeds]
    mag["speeds"] = list(g.magnet_speeds)
    out["magnets"] = mag

    # ---- Figs. 10-14: M cars x 8
    cars: dict[str, Any] = {"sweep": {}, "speeds": {}}
    for c in g.cars:
        speeds = sorted({float(k.split("/")[2]) for k in st.records if k.startswith(f"cars/{c}/")}
                        | {float(k.split("/")[2]) for k in st.alias if k.startswith(f"cars/{c}/")})
        cars["speeds"][str(c)] = speeds
        cars["sweep"][str(c)] = [st.rec(f"cars/{c}/{v:.0f}")["table1"] for v in speeds]
        plot[f"cars/{c}"] = st.run(f"cars/{c}/{g.reference_speed:.0f}")
    out["cars"] = cars
    kv_default = load_study_parameters().vehicle_sets["table1"].intercar_stiffness
    inter = {"default_kv": kv_default, "runs": {}}
    for kv in g.intercar:
        m = dict(st.rec(f"intercar/{kv:g}")["table1"])
        m["body_modes_rigid"] = vehicle_body_modes(st.cfg(f"intercar/{kv:g}"))
        inter["runs"][f"{kv:g}"] = m
        plot[f"intercar/{kv:g}"] = st.run(f"intercar/{kv:g}")
    f_span = g.reference_speed / beam.span_length
    inter["mass_controlled"] = {"m_s_omega2_at_span_frequency": load_study_parameters().vehicle_sets["table1"]
                                .vehicle.secondary_mass * (2 * math.pi * f_span) ** 2, "span_frequency_hz": f_span}
    if g.diagnostics:
        inter["diagnosis"] = {k: st.rec(k)["table1"] for k in ("diag/1car/uncoupled", "diag/2cars/kv0/uncoupled")}
    if g.rate_check:
        hi = st.rec("check/rate/table1/1000")["table1"]
        lo = st.rec(f"check/rate/table1/{g.sweep_rate:.0f}")["table1"]
        inter["check_rate"] = {"rate_1000": {"max_sag_m": hi["max_sag_m"], "pkpk_steady_max_g": hi["pkpk_steady_max_g"]},
                               f"rate_{g.sweep_rate:.0f}": {"max_sag_m": lo["max_sag_m"],
                                                            "pkpk_steady_max_g": lo["pkpk_steady_max_g"]}}
    out["intercar"] = inter

    # ---- Figs. 15-17: PSDs
    limit = LimitCurve.load(example_limit_curve_path())
    psd: dict[str, Any] = {"limit_curve": limit.name, "by_cars": {}, "one_car": {}, "two_cars": {}}
    for c in g.cars:
        psd["by_cars"][str(c)] = st.rec(f"cars/{c}/{g.reference_speed:.0f}")["psd"]
    for c, tag in ((1, "one_car"), (2, "two_cars")):
        if c in g.cars:
            for v in g.psd_speeds:
                psd[tag][f"{v:.0f}"] = st.rec(f"cars/{c}/{v:.0f}")["psd"]
    plot["limit"] = limit
    out["psd"] = psd
    out["statements"] = judge(out, g)
    return out


def judge(out: dict[str, Any], g: StudyGrid) -> list[dict[str, Any]]:
    """The study's statements beside our numbers, with a verdict each."""
    rows: list[dict[str, Any]] = []

    def add(key: str, ours: str, verdict: str, why: str = "") -> None:
        rows.append({"key": key, "study": STUDY_STATEMENTS[key], "ours": ours, "verdict": verdict, "why": why})

    two = out["two_dof"]
    h = two["histories"]
    a25, a50 = (f"{a:.2f}" for a in g.history_alphas[:2])
    for key, tag, study_xi in (("fig3_xi_at_max", a25, 0.4), ("fig4_xi_at_max", a50, 0.65)):
        xu, xc = h[f"uncoupled/{tag}"]["steady"]["xi_at_max"], h[f"coupled/{tag}"]["steady"]["xi_at_max"]
        ok = abs(xu - study_xi) <= 0.05
        add(key, f"uncoupled xi = {xu:.2f} (max Y_g {h[f'uncoupled/{tag}']['steady']['max_yg']:.3f}); "
                 f"coupled xi = {xc:.2f} (max Y_g {h[f'coupled/{tag}']['steady']['max_yg']:.3f})",
            "reproduced (uncoupled)" if ok else "not reproduced",
            "the uncoupled maximum sits where the study says; the coupled one moves (coupled vehicle-beam "
            "resonance near v/v_c 0.3, see Fig. 5)")

    def rel(coupling_metric: str, tag: str) -> float:
        u, c = h[f"uncoupled/{tag}"]["steady"][coupling_metric], h[f"coupled/{tag}"]["steady"][coupling_metric]
        return abs(c - u) / abs(u)
    ds = {t: rel("max_ys_acc", t) for t in (a25, a50)}
    dg = {t: rel("max_yg", t) for t in (a25, a50)}
    dp = {t: rel("max_yp_acc", t) for t in (a25, a50)}
    add("fig34_secondary", f"coupled vs uncoupled max |Ydd_s|: {100 * ds[a25]:.0f} % at 0.25, {100 * ds[a50]:.0f} % at 0.5",
        "reproduced" if max(ds.values()) < 0.15 else "not reproduced",
        "with (m_p + m_s) = m L / 2 the vehicle is half the span's mass: coupling changes the body's input, "
        "the body mode on the loaded span (2.6-3.3 Hz, frozen-position eigenvalues) is near the span-passing "
        "frequency v/L = 2.5 Hz at 0.25")
    add("fig34_guideway", f"change of max Y_g by coupling: {100 * dg[a25]:.0f} % at 0.25, {100 * dg[a50]:.0f} % at 0.5",
        "reproduced" if dg[a25] < dg[a50] else "not reproduced",
        "" if dg[a25] < dg[a50] else "at 0.25 the steady state is near the coupled resonance (v/L close to "
        "the body mode on the span), which raises Y_g")
    add("fig34_primary", f"change of max |Ydd_p| by coupling: {100 * dp[a25]:.0f} % at 0.25, {100 * dp[a50]:.0f} % at 0.5",
        "reproduced" if dp[a25] > dp[a50] else "not reproduced")
    sw = two["sweeps"]
    alphas = np.asarray(sw["alphas"])
    su = np.array([r["steady"]["max_yg"] for r in sw["single_span/uncoupled"]])
    sc = np.array([r["steady"]["max_yg"] for r in sw["single_span/coupled"]])
    sc1 = np.array([r["first"]["max_yg"] for r in sw["single_span/coupled"]])
    iu, ic, ic1 = int(np.argmax(su)), int(np.argmax(sc)), int(np.argmax(sc1))
    add("fig5_uncoupled_peak", f"{su[iu]:.3f} at v/v_c = {alphas[iu]:.2f}",
        "reproduced" if abs(su[iu] - 1.7) < 0.05 and abs(alphas[iu] - 0.6) <= 0.1 else "not reproduced",
        "the moving-force problem: the library (Fryba-checked) gives the same to "
        f"{two['check_library_uncoupled']['single_span']['max_abs_deviation']:.1e}")
    ode_dev = max(c["max_abs_deviation"] for c in two["check_ode_coupled"]) if two["check_ode_coupled"] else float("nan")
    add("fig5_coupled_peak", f"steady state: {sc[ic]:.3f} at v/v_c = {alphas[ic]:.2f}, and "
                             f"{sc[_alpha_index(g, 0.4)]:.3f} at 0.40; first span from rest: {sc1[ic1]:.3f} at "
                             f"{alphas[ic1]:.2f}",
        "not reproduced",
        "the coupled plant agrees with an independent ODE solution of the same equations to "
        f"{ode_dev:.1e} (in Y_g); the steady-state peak is a resonance of the body mode on the loaded span "
        f"({two['frozen_eigen']['0.50'][0]['frequency_hz']:.2f} Hz with the load at midspan, "
        f"{two['frozen_eigen']['0.00'][0]['frequency_hz']:.2f} Hz at a support) with the span-passing frequency "
        "v/L, i.e. v/v_c = f/(2 f_1) = 0.26-0.33; nothing in these equations gives 1.5 at 0.4")
    below = alphas < 0.4 - 1e-9
    dev_below = float(np.max(np.abs(sc[below] - su[below]) / su[below])) if below.any() else float("nan")
    add("fig5_agreement", f"largest coupled/uncoupled difference of max Y_g below 0.4: {100 * dev_below:.0f} % "
                          "(steady state)",
        "reproduced" if dev_below < 0.1 else "not reproduced",
        "" if dev_below < 0.1 else "agreement holds only below about 0.2; the resonance at 0.26-0.33 lies in "
        "the range the study calls 'good agreement'")
    tu = np.array([[r["steady"]["max_yg_xi0.5"], r["steady"]["max_yg_xi1.5"]] for r in sw["two_span/uncoupled"]])
    tc = np.array([[r["steady"]["max_yg_xi0.5"], r["steady"]["max_yg_xi1.5"]] for r in sw["two_span/coupled"]])
    lo = alphas < 0.5 - 1e-9
    ratio_lo = float(np.max(tu[lo].max(axis=1) / su[lo])) if lo.any() else float("nan")
    hi = alphas > 0.6 + 1e-9
    ratio_hi = float(np.max(tu[hi].max(axis=1) / su[hi])) if hi.any() else float("nan")
    add("fig5_two_span", f"uncoupled two-span / single-span max Y_g below 0.5: at most {ratio_lo:.2f}; "
                         f"above 0.6 up to {ratio_hi:.2f}",
        "reproduced (below 0.5)" if ratio_lo < 0.8 else "not reproduced",
        "above 0.6 the two-span beam is worse: the load reaches the second span while the beam still rings "
        "from the first (docs/guideway.md)")
    d1 = float(np.mean(np.abs(sc - su) / su))
    d2 = float(np.mean(np.abs(tc.max(axis=1) - tu.max(axis=1)) / tu.max(axis=1)))
    add("fig5_two_span_coupling", f"mean |coupled - uncoupled| / uncoupled of max Y_g: single {100 * d1:.0f} %, "
                                  f"two-span {100 * d2:.0f} %",
        "reproduced" if d2 < 0.8 * d1 else "not reproduced (about equal)" if d2 < 1.2 * d1 else "not reproduced")
    ap = {k: np.array([r["steady"]["max_yp_acc"] for r in sw[k]]) for k in sw if k != "alphas"}
    asx = {k: np.array([r["steady"]["max_ys_acc"] for r in sw[k]]) for k in sw if k != "alphas"}
    frac_p = float(np.mean(ap["two_span/uncoupled"][lo] < ap["single_span/uncoupled"][lo])) if lo.any() else float("nan")
    frac_s = float(np.mean(asx["two_span/uncoupled"][lo] < asx["single_span/uncoupled"][lo])) if lo.any() else float("nan")
    add("fig5_two_span_acc", f"uncoupled, v/v_c < 0.5: two-span primary max below single span at "
                             f"{100 * frac_p:.0f} % of the speeds, secondary at {100 * frac_s:.0f} %",
        "reproduced (below 0.5)" if frac_p >= 0.75 and frac_s >= 0.75 else "partly")

    mag = out["magnets"]
    n_list = [str(n) for n in g.magnets]
    at100 = {n: mag["steady"][n]["max_sag_ratio"] for n in mag["steady"]}
    add("fig67_one_magnet", "max sag / (W L^3 / 48 EI) at 100 m/s: " + ", ".join(f"N={n}: {at100[n]:.3f}" for n in at100)
        + "; quasi-static: " + ", ".join(f"N={n}: {mag['quasi_static'][n] / mag['static_point_sag']:.3f}"
                                         for n in mag["quasi_static"]),
        "reproduced" if all(at100["1"] >= at100[n] for n in at100) else "not reproduced",
        "statically the N loads spread over the car give 0.6875 (N = 2), 0.6406 (4), 0.6289 (8) of the point "
        "load's deflection (influence lines); the limit of a uniform load is 5/8")
    if "4" in mag["sweep"] and "8" in mag["sweep"]:
        v = np.asarray(mag["speeds"])
        s4 = np.array([r["max_sag_m"] for r in mag["sweep"]["4"]])
        s8 = np.array([r["max_sag_m"] for r in mag["sweep"]["8"]])
        d48 = float(np.max(np.abs(s4 - s8)[v > 50] / s8[v > 50])) if (v > 50).any() else float("nan")
        add("fig7_four_eight", f"largest |N=4 - N=8| / N=8 above 50 m/s: {100 * d48:.1f} %",
            "reproduced" if d48 < 0.05 else "not reproduced")
    pp = {n: mag["steady"][n]["pkpk_steady_max_g"] for n in mag["steady"]}
    extra = ""
    if "16" in pp and "8" in pp:
        extra = f"; N = 16 vs 8: {100 * (pp['16'] - pp['8']) / pp['8']:+.0f} %"
    add("fig8_levels", "steady peak-to-peak body acceleration at 100 m/s: "
        + ", ".join(f"N={n}: {pp[n]:.3f} g" for n in pp) + extra,
        "reproduced" if pp["1"] > pp[n_list[-1]] else "not reproduced")

    cars = out["cars"]
    c_list = list(cars["sweep"])
    sag100 = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["max_sag_m"] for c in c_list}
    spread = (max(sag100.values()) - min(sag100.values())) / min(sag100.values())
    grows = []
    for c in c_list:
        s = np.array([r["max_sag_m"] for r in cars["sweep"][c]])
        grows.append(bool(s[-1] > s[0]))
    add("fig1011_cars", "max sag at 100 m/s: " + ", ".join(f"{c} car(s): {1e3 * sag100[c]:.2f} mm" for c in c_list)
        + f" (spread {100 * spread:.1f} %); larger at the highest than at the lowest speed for "
          f"{sum(grows)}/{len(grows)} consists",
        "reproduced" if spread < 0.03 and all(grows) else "partly",
        "car length = span length: every span carries one car's worth of magnets, whatever the train length")
    pk = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["pkpk_steady_g"] for c in c_list}
    single = pk["1"][0]
    multi = max(max(p) for c, p in pk.items() if c != "1") if len(pk) > 1 else float("nan")
    inter = out["intercar"]
    diag = inter.get("diagnosis")
    why = ("the cars' bodies are mass-controlled at the span-passing frequency: m_s (2 pi v/L)^2 = "
           f"{inter['mass_controlled']['m_s_omega2_at_span_frequency']:.2e} N/m >> k_v = 2.26e5 N/m, so the "
           "intercar spring hardly matters; the multicar bodies ride smoother because their spans are loaded "
           "by the neighbouring cars' magnets too (more uniform deflection under each car)")
    if diag:
        d1c = diag["diag/1car/uncoupled"]["pkpk_steady_max_g"]
        d2c = diag["diag/2cars/kv0/uncoupled"]["pkpk_steady_g"]
        why += (f"; uncoupled with k_v = 0 (cars interact only through the beam loads): 1 car {d1c:.3f} g, "
                f"2 cars {d2c[0]:.3f} / {d2c[1]:.3f} g")
    means = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["pkpk_steady_mean_g"] for c in c_list}
    add("fig1213_single_largest", "steady peak-to-peak at 100 m/s [g], per car front to rear: " + "; ".join(
        f"{c} car(s): " + "/".join(f"{x:.3f}" for x in p) for c, p in pk.items()) + "; mean over the cars: "
        + ", ".join(f"{c}: {means[c]:.3f}" for c in c_list) + "; at every speed of Fig. 13 the single car is "
        + ("the largest" if all(cars["sweep"]["1"][cars["speeds"]["1"].index(v)]["pkpk_steady_max_g"]
                                > cars["sweep"][c][i]["pkpk_steady_max_g"]
                                for c in c_list if c != "1" for i, v in enumerate(cars["speeds"][c])
                                if v in cars["speeds"]["1"]) else "not always the largest"),
        "reproduced" if single > multi else "not reproduced", why)
    runs = inter["runs"]
    kvs = sorted(runs, key=float)
    desc = [runs[k]["pkpk_steady_max_g"] for k in kvs]
    mono = all(desc[i] >= desc[i + 1] for i in range(len(desc) - 1))
    add("fig14_kv", "2 cars at 100 m/s, steady peak-to-peak (max over cars) [g]: " + ", ".join(
        f"k_v={float(k):.3g}: {runs[k]['pkpk_steady_max_g']:.4f}" for k in kvs) + "; whole crossing: " + ", ".join(
        f"{float(k):.3g}: {max(runs[k]['pkpk_whole_g']):.4f}" for k in kvs),
        "reproduced" if mono else "not reproduced",
        "" if mono else "between k_v = 0 and 2.26e6 N/m the accelerations change by a few per cent only "
        "(mass-controlled bodies, see Figs. 12-13); a very stiff k_v puts the cars' relative heave mode "
        f"({runs[kvs[-1]]['body_modes_rigid'][-1]['frequency_hz']:.1f} Hz at k_v = {float(kvs[-1]):.3g}) near the "
        "span-passing frequency and raises the rear car's acceleration")
    psd = out["psd"]
    ok_raw = all(car["limit"]["passes"] for r in psd["by_cars"].values() for car in r["cars"])
    ok_band = all(car["limit_bands"]["passes"] for r in psd["by_cars"].values() for car in r["cars"])
    worst = max(car["limit_bands"]["worst_ratio"] for r in psd["by_cars"].values() for car in r["cars"])
    aw = "; ".join(f"{c} car(s): a_w " + "/".join(f"{car['a_w']:.3f}" for car in r["cars"]) + " m/s^2"
                   for c, r in psd["by_cars"].items())
    aw_ok = all(car["a_w"] < 0.315 for r in psd["by_cars"].values() for car in r["cars"])
    add("fig15_criterion", f"ISO 2631-1 a_w (steady, per car): {aw} (all below 0.315, 'not uncomfortable': "
                           f"{aw_ok}); EXAMPLE curve, band check: {'passes' if ok_band else 'fails'} (worst band "
                           f"{worst:.2f} of its allowance); raw PSD below the curve: {ok_raw}",
        "not checkable (no UTACV curve)",
        "the UTACV curve's numbers are not in the study and not shipped; judged with ISO 2631-1 and the example "
        "ISO-derived curve instead. The steady spectra are lines, whose height in g^2/Hz grows with the record "
        "length (resolution); the band check (each third-octave band's mean square against the curve times the "
        "band width, how the example curve is defined) does not depend on it")
    l1 = {c: r["cars"][0]["lines_rms_g"][0] for c, r in psd["by_cars"].items()}
    lm = {c: float(np.sqrt(np.mean([car["lines_rms_g"][0] ** 2 for car in r["cars"]])))
          for c, r in psd["by_cars"].items()}
    bm = {c: r["cars"][0]["body_mode_peak_whole_g2"] for c, r in psd["by_cars"].items()}

    def decreasing(d: dict[str, float]) -> bool:   # strictly, by more than 1 % per added car
        vals = [d[c] or 0.0 for c in c_list]
        return all(vals[i + 1] < 0.99 * vals[i] for i in range(len(vals) - 1))
    dec_front, dec_mean = decreasing(l1), decreasing(lm)
    verdict = ("reproduced" if dec_front else "reproduced for the train (r.m.s. over its cars)" if dec_mean
               else "not reproduced")
    add("fig15_fundamental", "line at v/L = 4 Hz [mg rms], front car: " + ", ".join(
        f"{c} car(s) {1e3 * l1[c]:.2f}" for c in l1) + "; r.m.s. over the train's cars: " + ", ".join(
        f"{c}: {1e3 * lm[c]:.2f}" for c in lm) + "; front car's body-mode (0.5-1.6 Hz) peak over the whole "
        "crossing [g^2/Hz]: " + ", ".join(f"{c}: {bm[c]:.2e}" for c in bm),
        verdict, "'fundamental' read as the first span-passing harmonic v/L (the steady state has only the "
        "lines k v/L); the front car's line drops from 1 to 2 cars and then stays: a car is influenced by "
        "its neighbours' loads on the shared spans, the front car has one neighbour whatever the train length")
    ok = []
    for tag in ("one_car", "two_cars"):
        for v, r in psd[tag].items():
            lines = r["cars"][0]["lines_rms_g"]
            k = int(np.argmax(lines)) + 1
            ok.append(f"{tag} {v} m/s: strongest line k = {k} at {k * r['span_frequency_hz']:.2f} Hz")
    add("fig1617_harmonics", "; ".join(ok), "reproduced", "the lines sit at k v / L (span passing)")
    return rows


# --------------------------------------------------------------------------- output

def _json_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _strip_spectra(psd: dict[str, Any], every: int = 1) -> dict[str, Any]:
    """PSD results for the JSON: spectra up to PSD_F_MAX only."""
    out = {}
    for k, v in psd.items():
        if isinstance(v, dict) and "cars" in v:
            cars = []
            for car in v["cars"]:
                c = dict(car)
                m = c["f"] <= PSD_F_MAX
                mw = c["f_whole"] <= PSD_F_MAX
                c["f"], c["psd_g2"] = c["f"][m][::every], c["psd_g2"][m][::every]
                c["f_whole"], c["psd_whole_g2"] = c["f_whole"][mw][::every], c["psd_whole_g2"][mw][::every]
                cars.append(c)
            out[k] = {**v, "cars": cars}
        elif isinstance(v, dict):
            out[k] = _strip_spectra(v, every)
        else:
            out[k] = v
    return out


def write_json(path: Path, result: dict[str, Any], meta: dict[str, Any]) -> None:
    data = {k: v for k, v in result.items() if k != "_plot"}
    data["psd"] = _strip_spectra(result["psd"])
    data["meta"] = meta
    path.write_text(json.dumps(_json_ready(data), indent=1), encoding="utf-8")


def _fmt(x: float, d: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def _grid_and_legend(axes, **legend) -> None:
    """A light grid and a legend (``legend``: matplotlib legend options) on every panel."""
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(**legend)


def write_figures(out_dir: Path, result: dict[str, Any], grid: StudyGrid) -> list[Path]:
    """The PNG figures (matplotlib, Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plot = result["_plot"]
    paths: list[Path] = []

    def save(fig, name: str) -> None:
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    # Figs. 3-4
    alphas = grid.history_alphas
    fig, axes = plt.subplots(3, len(alphas), figsize=(6 * len(alphas), 8.5), sharex=True, squeeze=False)
    for j, a in enumerate(alphas):
        for coupling, style in (("uncoupled", "--"), ("coupled", "-")):
            h = plot[f"history/{coupling}/{a:.2f}"]
            axes[0, j].plot(h["xi"], h["yg"], style, label=coupling)
            axes[1, j].plot(h["xi_acc"], h["yp_acc"], style, label=coupling)
            axes[2, j].plot(h["xi_acc"], h["ys_acc"], style, label=coupling)
        axes[0, j].set_title(f"Fig. {3 + j}: v/v_c = {a:.2f} (steady state, last span)")
        axes[0, j].set_ylabel("Y_g = w_mid / y_m (sag +)")
        axes[1, j].set_ylabel("primary ydd_p / (omega_1^2 |y_m|)")
        axes[2, j].set_ylabel("secondary ydd_s / (omega_1^2 |y_m|)")
        axes[2, j].set_xlabel("xi_v = v t / L on the last span")
        for ax in axes[:, j]:
            ax.axvspan(0, 1, color="0.93", zorder=0)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    save(fig, "fig03_04_time_histories.png")

    # Fig. 5
    sw = result["two_dof"]["sweeps"]
    al = np.asarray(sw["alphas"])
    lib = result["two_dof"]["check_library_uncoupled"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 10), sharex=True)
    colors = {"uncoupled": "C0", "coupled": "C3"}
    for coupling in ("uncoupled", "coupled"):
        rows = sw[f"single_span/{coupling}"]
        axes[0].plot(al, [r["steady"]["max_yg"] for r in rows], "-o", ms=3, color=colors[coupling],
                     label=f"single span, {coupling}")
        rows2 = sw[f"two_span/{coupling}"]
        axes[0].plot(al, [r["steady"]["max_yg_xi0.5"] for r in rows2], "--s", ms=3, color=colors[coupling],
                     label=f"two-span xi=0.5, {coupling}")
        axes[0].plot(al, [r["steady"]["max_yg_xi1.5"] for r in rows2], ":^", ms=3, color=colors[coupling],
                     label=f"two-span xi=1.5, {coupling}")
        for i, key in ((1, "max_yp_acc"), (2, "max_ys_acc")):
            axes[i].plot(al, [r["steady"][key] for r in rows], "-o", ms=3, color=colors[coupling],
                         label=f"single span, {coupling}")
            axes[i].plot(al, [r["steady"][key] for r in rows2], "--s", ms=3, color=colors[coupling],
                         label=f"two-span, {coupling}")
    axes[0].plot(al, [r["first"]["max_yg"] for r in sw["single_span/coupled"]], "-", color="C1", lw=1,
                 label="single span, coupled, first span (from rest)")
    axes[0].plot(al, [r["xi0.5"] for r in lib["single_span"]["max_yg"]], "kx", ms=5,
                 label="moving-force library (uncoupled check)")
    axes[0].plot([0.6], [1.7], "k*", ms=12, label="study: 1.7 at 0.6 (uncoupled)")
    axes[0].plot([0.4], [1.5], "r*", ms=12, label="study: 1.5 at 0.4 (coupled)")
    axes[0].set_ylabel("max Y_g (steady state)")
    axes[1].set_ylabel("max |ydd_p| / (omega_1^2 |y_m|)")
    axes[2].set_ylabel("max |ydd_s| / (omega_1^2 |y_m|)")
    axes[2].set_xlabel("v / v_c")
    axes[0].set_title("Fig. 5: 2-DOF vehicle, maxima over the last span (single) / last beam (two-span)")
    _grid_and_legend(axes, fontsize=7, ncol=2)
    save(fig, "fig05_max_ratios.png")

    # Figs. 6, 8, 9
    mag = result["magnets"]
    ns = list(grid.magnets) + list(grid.magnet_check)
    fig, axes = plt.subplots(2, 1, figsize=(9, 8))
    span = min(int(crossed_spans(plot[f"magnets/{n}"])[-1]) for n in ns) - 1
    for n in ns:
        run: Run = plot[f"magnets/{n}"]
        t_in = START_TIME + span * run.span_length / run.speed
        axes[0].plot(run.t_state - t_in, 1e3 * run.midspan[:, span], label=f"N = {n}")
        on = run.x_acc >= -run.speed * 0.05
        axes[1].plot(run.t_acc[on] - START_TIME, run.body_acc[on, 0] / G0, lw=0.8, label=f"N = {n}")
    axes[0].set_xlim(-0.1, 0.8)
    axes[0].set_xlabel(f"time since the front magnet entered span {span + 1} [s]")
    axes[0].set_ylabel("midspan deflection [mm] (up +)")
    axes[0].set_title("Fig. 6: one Table 1 car with N magnets at 100 m/s (coupled)")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    axes[1].set_ylabel("body acceleration [g]")
    axes[1].set_title("Fig. 8: car-body acceleration (entry transient, then steady state)")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig06_08_magnets_100ms.png")

    fig, ax = plt.subplots(figsize=(8, 5))
    for i, n in enumerate(grid.magnets):
        ax.plot(mag["speeds"], [1e3 * r["max_sag_m"] for r in mag["sweep"][str(n)]], "-o", ms=3, color=f"C{i}",
                label=f"N = {n}")
        ax.plot([0.0], [1e3 * mag["quasi_static"][str(n)]], "D", color=f"C{i}", ms=6)
    ax.plot([], [], "kD", label="quasi-static (influence lines)")
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("max midspan sag [mm]")
    ax.set_title("Fig. 7: max midspan deflection, one car with N magnets (4 spans, coupled)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "fig07_max_midspan_magnets.png")

    if 8 in ns:
        run = plot["magnets/8"]
        w0, w1 = run.window
        m = (run.t_acc >= w0) & (run.t_acc <= min(w1, w0 + 1.0))
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        axes[0].plot(run.t_acc[m] - w0, run.body_acc[m, 0] / G0)
        axes[0].set_ylabel("body [g]")
        axes[0].set_title("Fig. 9: steady state, one car x 8 magnets at 100 m/s")
        axes[1].plot(run.t_acc[m] - w0, run.magnet_acc[m, 0] / G0, label="magnet 1")
        axes[1].plot(run.t_acc[m] - w0, run.magnet_acc[m, 7] / G0, label="magnet 8")
        axes[1].set_ylabel("magnet [g]")
        axes[1].set_xlabel("time in the steady window [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[1].legend(fontsize=8)
        save(fig, "fig09_car_and_magnets.png")

    # Figs. 10, 12
    cars = result["cars"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 11))
    span = min(int(crossed_spans(plot[f"cars/{c}"])[-1]) for c in grid.cars) - 1
    for c in grid.cars:
        run = plot[f"cars/{c}"]
        t_in = START_TIME + span * run.span_length / run.speed
        axes[0].plot(run.t_state - t_in, 1e3 * run.midspan[:, span], label=f"{c} car(s)")
        on = run.x_acc >= -run.speed * 0.05
        axes[1].plot(run.t_acc[on] - START_TIME, run.body_acc[on, 0] / G0, lw=0.8, label=f"{c} car(s), front car")
    axes[0].set_xlim(-0.1, 0.25 * max(grid.cars) + 0.6)
    axes[0].set_xlabel(f"time since the front magnet entered span {span + 1} [s]")
    axes[0].set_ylabel("midspan deflection [mm] (up +)")
    axes[0].set_title("Fig. 10: midspan deflection, M cars x 8 magnets at 100 m/s")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    axes[1].set_ylabel("front car body acceleration [g]")
    axes[1].set_title("Fig. 12: car-body acceleration at 100 m/s")
    longest = max(grid.cars)
    run = plot[f"cars/{longest}"]
    w0, w1 = run.window
    m = (run.t_acc >= w0) & (run.t_acc <= min(w1, w0 + 1.0))
    for i in range(run.body_acc.shape[1]):
        axes[2].plot(run.t_acc[m] - w0, run.body_acc[m, i] / G0, lw=0.9, label=f"car {i + 1}")
    axes[2].set_xlabel("time in the steady window [s]")
    axes[2].set_ylabel("body acceleration [g]")
    axes[2].set_title(f"Fig. 12: every car of the {longest}-car train, steady state")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig10_12_cars_100ms.png")

    fig, axes = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for i, c in enumerate(grid.cars):
        sp = cars["speeds"][str(c)]
        rows = cars["sweep"][str(c)]
        axes[0].plot(sp, [1e3 * r["max_sag_m"] for r in rows], "-o", ms=3, color=f"C{i}", label=f"{c} car(s)")
        axes[1].plot(sp, [r["pkpk_steady_max_g"] for r in rows], "-o", ms=3, color=f"C{i}",
                     label=f"{c} car(s), max over cars")
        axes[1].plot(sp, [r["pkpk_steady_mean_g"] for r in rows], "--", color=f"C{i}", lw=1)
    axes[0].plot([0.0], [1e3 * mag["quasi_static"].get("8", np.nan)], "kD", label="quasi-static, 8 magnets")
    axes[0].set_ylabel("max midspan sag [mm]")
    axes[0].set_title("Fig. 11: max midspan deflection, M cars x 8 magnets")
    axes[1].set_ylabel("steady peak-to-peak body acc. [g]")
    axes[1].set_title("Fig. 13: steady peak-to-peak car-body acceleration (dashed: mean over the cars)")
    axes[1].set_xlabel("speed [m/s]")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig11_13_cars_speed.png")

    inter = result["intercar"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, kv in enumerate(sorted(inter["runs"], key=float)):
        run = plot[f"intercar/{kv}"]
        on = (run.x_acc >= -run.speed * 0.05) & (run.t_acc <= START_TIME + 5.0)
        for car, ax in enumerate(axes):
            ax.plot(run.t_acc[on] - START_TIME, run.body_acc[on, car] / G0, lw=0.8, color=f"C{i}",
                    label=f"k_v = {float(kv):.3g} N/m")
    axes[0].set_title("Fig. 14: two cars x 8 magnets at 100 m/s, intercar stiffness varied")
    axes[0].set_ylabel("front car [g]")
    axes[1].set_ylabel("rear car [g]")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    _grid_and_legend(axes, fontsize=7)
    save(fig, "fig14_intercar_stiffness.png")

    # Figs. 15-17
    psd = result["psd"]
    limit = plot["limit"]
    fl = np.geomspace(limit.frequency_hz[0], min(limit.frequency_hz[-1], PSD_F_MAX), 200)

    def psd_panel(ax, entries, title, whole=False):
        for lab, r in entries:
            car = r["cars"][0]
            f, p = (car["f_whole"], car["psd_whole_g2"]) if whole else (car["f"], car["psd_g2"])
            m = (f > 0) & (f <= PSD_F_MAX)
            ax.semilogy(f[m], np.maximum(p[m], 1e-16), lw=0.9, label=lab)
        ax.semilogy(fl, limit.limit_at(fl), "k--", lw=1.2, label="EXAMPLE ISO-derived limit (not UTACV)")
        ax.set_ylim(1e-12, 1e-1)
        ax.set_xlim(0, PSD_F_MAX)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("body acceleration PSD [g^2/Hz]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    entries = [(f"{c} car(s)", psd["by_cars"][str(c)]) for c in grid.cars]
    res = psd["by_cars"][str(grid.cars[0])]["resolution_hz"]
    psd_panel(axes[0], entries, f"Fig. 15: front car, steady state, 100 m/s (resolution {res:.2f} Hz)")
    psd_panel(axes[1], entries, "Fig. 15 (whole crossing from entry: body mode excited)", whole=True)
    save(fig, "fig15_psd_cars.png")
    for c, tag, name in ((1, "one_car", "fig16_psd_one_car_speeds.png"), (2, "two_cars", "fig17_psd_two_cars_speeds.png")):
        if psd[tag]:
            fig, ax = plt.subplots(figsize=(8, 5))
            psd_panel(ax, [(f"{v} m/s (v/L = {r['span_frequency_hz']:.1f} Hz)", r) for v, r in psd[tag].items()],
                      f"Fig. {15 + c}: {c} car(s) x 8 magnets, front car, steady state, speeds")
            save(fig, name)
    return paths


def write_summary(path: Path, result: dict[str, Any], grid: StudyGrid, meta: dict[str, Any],
                  figures: list[Path]) -> None:
    two = result["two_dof"]
    lines = [
        "# The study's Section 2.5, Figs. 3-17, recomputed with the plant",
        "",
        f"Mode: **{grid.name}**; {meta['points']} numeric-path runs, {meta['steps']} steps; wall time "
        f"**{meta['wall_time']:.0f} s** ({meta['run_time']:.0f} s for the runs, {meta['analysis_time']:.0f} s "
        f"checks/analysis, {meta['figure_time']:.0f} s figures), CPU time of this process {meta['cpu_time']:.0f} s, "
        f"on {meta['machine']} (load average at the start {meta['load_start']}, at the end {meta['load_end']}). "
        f"The points ran through the parameter sweep (`maglev_bringup.sweep`, {meta['backend']}): {meta['ran']} run "
        f"now ({meta['points_run_time']:.0f} s of point compute, summed over the workers), {meta['reused']} reused "
        f"from `{Path(meta['sweep_dir']).name}/points.jsonl`.",
        "",
        "Every simulated number comes from `maglev_bringup.simulate.simulate` (the plant, beams and loop of the "
        "graph; scenario `crossing`, design `tr06_passive`). Speed sweeps and the Table 1 runs use a "
        f"{grid.sweep_rate:.0f} Hz control rate, the Figs. 3-4 time histories {grid.history_rate:.0f} Hz"
        + (" (rate check below)." if grid.rate_check else "."),
        f"Steady state: a window starts {grid.settle_time} s of crossing after the whole train is on the spans; "
        "the 2-DOF maxima are those of the last span (single) / last two-span beam, and the change from the "
        "previous span/beam is recorded as `steady_residual` in the JSON.",
        "",
        "**Units.** Y_g = w_mid / y_m with y_m = 2 (m_p + m_s) g / (m L omega_1^2) "
        f"= {1e3 * abs(two['y_m']):.3f} mm (sag positive). The study's acceleration ratio ydd / y_m has the unit "
        "1/s^2; we plot the dimensionless ydd / (omega_1^2 |y_m|) "
        f"(omega_1^2 = {two['omega_1'] ** 2:.1f} s^-2), which for (m_p + m_s)/(m L) = 0.5 is exactly ydd / g. "
        "Accelerations are the plant's accelerometer channel: the mean over each control period.",
        "",
        "## The study's statements against the recomputation",
        "",
        "| figure statement (study) | ours | verdict | why |",
        "|---|---|---|---|",
    ]
    for r in result["statements"]:
        lines.append(f"| {r['study']} | {r['ours']} | **{r['verdict']}** | {r['why']} |")
    lines += ["", "## The 2-DOF vehicle (Figs. 3-5)", "",
              "Per-car parameters from Table 1's beam (m L = "
              f"{table1_beam().mass_per_length * table1_beam().span_length:.0f} kg, omega_1 = {two['omega_1']:.3f} rad/s, "
              f"v_c = {two['critical_speed']:.1f} m/s), zeta_n = 2 %, 5 modes single span, {TWO_SPAN_MODES} per "
              "two-span beam:", "",
              "| parameter | value |", "|---|---|"]
    for k, v in two["vehicle_parameters"].items():
        lines.append(f"| {k} | {v:.5g} |")
    lines += ["", "Recomputed ratios: " + ", ".join(f"{k} = {v:.4f}" for k, v in two["ratios"].items()), "",
              "| v/v_c | single unc. max Y_g | single cpl. | single cpl. 1st span | two-span unc. xi 0.5 / 1.5 "
              "| two-span cpl. xi 0.5 / 1.5 | single unc. Ydd_p / Ydd_s | single cpl. Ydd_p / Ydd_s |",
              "|---|---|---|---|---|---|---|---|"]
    sw = two["sweeps"]
    for i, a in enumerate(sw["alphas"]):
        su, sc = sw["single_span/uncoupled"][i], sw["single_span/coupled"][i]
        tu, tc = sw["two_span/uncoupled"][i], sw["two_span/coupled"][i]
        lines.append(f"| {a:.2f} | {_fmt(su['steady']['max_yg'])} | {_fmt(sc['steady']['max_yg'])} | "
                     f"{_fmt(sc['first']['max_yg'])} | {_fmt(tu['steady']['max_yg_xi0.5'])} / "
                     f"{_fmt(tu['steady']['max_yg_xi1.5'])} | {_fmt(tc['steady']['max_yg_xi0.5'])} / "
                     f"{_fmt(tc['steady']['max_yg_xi1.5'])} | {_fmt(su['steady']['max_yp_acc'])} / "
                     f"{_fmt(su['steady']['max_ys_acc'])} | {_fmt(sc['steady']['max_yp_acc'])} / "
                     f"{_fmt(sc['steady']['max_ys_acc'])} |")
    res_max = max(r["steady_residual"]["max_yg"] for k in sw if k != "alphas" for r in sw[k])
    lines += ["", f"Largest steady-state residual of max Y_g (last vs previous span/beam): {res_max:.3f}.", ""]
    gaps = []
    for k in sw:
        if k == "alphas":
            continue
        low = [a for a, r in zip(sw["alphas"], sw[k]) if r["touchdown_steps"] > 0]
        gmin = min(r["min_air_gap"] for r in sw[k])
        gaps.append(f"{k.replace('_', ' ')}: smallest gap {1e3 * gmin:.1f} mm"
                    + (f", negative at v/v_c = {', '.join(f'{a:.2f}' for a in low)}" if low else ""))
    lines += ["Air gap (the plant's nominal 10 mm; the study's 2-DOF model has none, so every study run is made "
              "with `touchdown: continue`, the plant's default would stop it): " + "; ".join(gaps) + ". The magnet "
              "of this nondimensional vehicle (f_p = 16.6 Hz, zeta_p 10 %) does not follow a 10-20 mm beam "
              "deflection within an EMS gap.", "", "Checks:", ""]
    lib = two["check_library_uncoupled"]
    lines.append(f"* uncoupled plant ({grid.sweep_rate:.0f} Hz) vs `moving_force_response` (library, Fryba-checked, "
                 f"h = 1 ms): largest |diff| of max Y_g {lib['single_span']['max_abs_deviation']:.1e} (single, at "
                 f"v/v_c = {lib['single_span']['at_alpha']}), {lib['two_span']['max_abs_deviation']:.1e} (two-span, at "
                 f"{lib['two_span']['at_alpha']}); the plant's peak is sampled every control period and its load "
                 "positions are per period: at 1 kHz the two agree to about 1e-4.")
    for c in two["check_ode_coupled"]:
        lines.append(f"* coupled plant ({c['plant_rate_hz']:.0f} Hz) vs an independent DOP853 solution of the moving "
                     f"2-DOF oscillator, v/v_c = {c['alpha']}: per-span max Y_g "
                     + ", ".join(f"{a:.4f}/{b:.4f}" for a, b in zip(c["plant_yg"], c["ode_yg"]))
                     + f" (plant/ODE), largest |diff| {c['max_abs_deviation']:.1e}.")
    fe = two["frozen_eigen"]
    lines.append("* frozen-position eigenvalues of vehicle + span (lowest mode): " + ", ".join(
        f"load at xi = {xi}: {m[0]['frequency_hz']:.2f} Hz, zeta {m[0]['damping']:.3f} (v/L equal at v/v_c = "
        f"{m[0]['alpha_span_passing']:.3f})" for xi, m in fe.items()) + ".")
    if "check_rate" in two:
        cr = two["check_rate"]
        lines.append(f"* control-rate check at v/v_c = {cr['alpha']} (coupled, single span), {grid.sweep_rate:.0f} Hz "
                     "vs 1 kHz: " + ", ".join(f"{k} {100 * v:+.2f} %" for k, v in cr["relative"].items()) + ".")
    mag = result["magnets"]
    lines += ["", "## One car with N magnets (Figs. 6-9)", "",
              f"Car weight W = {mag['car_weight']:.0f} N (kept for every N), W L^3 / 48 EI = "
              f"{1e3 * mag['static_point_sag']:.2f} mm.", "",
              "| N | quasi-static max sag [mm] | max sag at 100 m/s [mm] | ratio to W L^3/48EI | steady pk-pk body [g] "
              "| whole-crossing pk-pk [g] |", "|---|---|---|---|---|---|"]
    for n, r in mag["steady"].items():
        lines.append(f"| {n} | {1e3 * mag['quasi_static'][n]:.2f} | {1e3 * r['max_sag_m']:.2f} | "
                     f"{r['max_sag_ratio']:.3f} | {r['pkpk_steady_max_g']:.4f} | {max(r['pkpk_whole_g']):.4f} |")
    lines += ["", "Fig. 7, max sag [mm] over speed:", "",
              "| v [m/s] | " + " | ".join(f"N = {n}" for n in mag["sweep"]) + " |",
              "|---" * (1 + len(mag["sweep"])) + "|"]
    for i, v in enumerate(mag["speeds"]):
        lines.append(f"| {v:.0f} | " + " | ".join(f"{1e3 * mag['sweep'][n][i]['max_sag_m']:.2f}"
                                                 for n in mag["sweep"]) + " |")
    t1_gap = min([r["min_air_gap"] for r in mag["steady"].values()]
                 + [r["min_air_gap"] for rows in mag["sweep"].values() for r in rows]
                 + [r["min_air_gap"] for rows in result["cars"]["sweep"].values() for r in rows])
    lines += ["", f"Smallest air gap of all Table 1 runs (nominal 10 mm): {1e3 * t1_gap:.2f} mm."]
    cars = result["cars"]
    lines += ["", "## M cars x 8 magnets (Figs. 10-14)", "",
              "| cars | v [m/s] | max sag [mm] | steady pk-pk per car [g] | whole-crossing pk-pk per car [g] |",
              "|---|---|---|---|---|"]
    for c, rows in cars["sweep"].items():
        for v, r in zip(cars["speeds"][c], rows):
            lines.append(f"| {c} | {v:.0f} | {1e3 * r['max_sag_m']:.2f} | "
                         + "/".join(f"{x:.4f}" for x in r["pkpk_steady_g"]) + " | "
                         + "/".join(f"{x:.4f}" for x in r["pkpk_whole_g"]) + " |")
    inter = result["intercar"]
    lines += ["", "Fig. 14, two cars at 100 m/s:", "",
              "| k_v [N/m] | steady pk-pk front/rear [g] | whole crossing front/rear [g] | body modes on a rigid "
              "guideway [Hz] |", "|---|---|---|---|"]
    for kv, r in sorted(inter["runs"].items(), key=lambda kv: float(kv[0])):
        lines.append(f"| {float(kv):.3g}{' (Table 1, corrected)' if float(kv) == inter['default_kv'] else ''} | "
                     + "/".join(f"{x:.4f}" for x in r["pkpk_steady_g"]) + " | "
                     + "/".join(f"{x:.4f}" for x in r["pkpk_whole_g"]) + " | "
                     + ", ".join(f"{m['frequency_hz']:.3f} (zeta {m['damping']:.2f})" for m in r["body_modes_rigid"])
                     + " |")
    if "diagnosis" in inter:
        d = inter["diagnosis"]
        lines.append("")
        lines.append("Diagnosis (uncoupled beams, so the cars interact only through where their weights sit): "
                     f"1 car {d['diag/1car/uncoupled']['pkpk_steady_max_g']:.4f} g; 2 cars with k_v = 0: "
                     + "/".join(f"{x:.4f}" for x in d["diag/2cars/kv0/uncoupled"]["pkpk_steady_g"]) + " g.")
    if "check_rate" in inter:
        cr = inter["check_rate"]
        lines.append("")
        lines.append(f"Control-rate check (1 car x 8 at 100 m/s): max sag {1e3 * cr['rate_1000']['max_sag_m']:.3f} mm "
                     f"at 1 kHz vs {1e3 * cr[f'rate_{grid.sweep_rate:.0f}']['max_sag_m']:.3f} mm; steady pk-pk "
                     f"{cr['rate_1000']['pkpk_steady_max_g']:.4f} g vs "
                     f"{cr[f'rate_{grid.sweep_rate:.0f}']['pkpk_steady_max_g']:.4f} g.")
    psd = result["psd"]
    lines += ["", "## Ride comfort (Figs. 15-17)", "",
              "No UTACV curve is shipped (its numbers are not in the study; docs/design-toolkit.md): the PSDs are "
              f"drawn against the EXAMPLE curve `{psd['limit_curve']}` and judged with ISO 2631-1 W_k (a_w). The "
              "steady-state spectra are lines at the span-passing harmonics k v/L; a line's height in g^2/Hz is its "
              "mean square divided by the resolution (one Hann segment over the record, resolution "
              f"{psd['by_cars'][str(grid.cars[0])]['resolution_hz']:.3f} Hz), so only a_w and the line r.m.s. are "
              "resolution-free.", "",
              "The band check compares each one-third-octave band's mean square with the curve's level times the "
              "band width (the curve is defined as one band alone reaching a_w = 0.315 m/s^2), which a line passes "
              "or fails at any resolution.", "",
              "| run | car | a_w steady [m/s^2] | band check (worst band / allowance at [Hz]) | raw PSD below curve "
              "(worst ratio at [Hz]) | lines k=1..4 [mg rms] | a_w whole crossing |",
              "|---|---|---|---|---|---|---|"]

    def psd_rows(label, r):
        for i, car in enumerate(r["cars"]):
            lim, band = car["limit"], car["limit_bands"]
            lines.append(f"| {label} | {i + 1} | {car['a_w']:.4f} | {'passes' if band['passes'] else 'FAILS'} "
                         f"({band['worst_ratio']:.2g} at {band['worst_band_hz']:.2f}) | {lim['passes']} "
                         f"({lim['worst_ratio']:.2g} at {lim['worst_frequency_hz']:.2f}) | "
                         + ", ".join(f"{1e3 * x:.2f}" for x in car["lines_rms_g"][:4]) + f" | {car['a_w_whole']:.4f} |")
    for c, r in psd["by_cars"].items():
        psd_rows(f"{c} car(s), 100 m/s", r)
    for tag, c in (("one_car", 1), ("two_cars", 2)):
        for v, r in psd[tag].items():
            if float(v) != grid.reference_speed:
                psd_rows(f"{c} car(s), {v} m/s", r)
    lines += ["", "## Figures", ""] + [f"* `{p.name}`" for p in figures]
    lines += ["", "All numbers: `guideway_study.json`."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def default_progress(done: int, total: int, label: str, elapsed: float) -> None:
    print(f"[guideway_study] {done}/{total} points ({label}), {elapsed:.1f} s elapsed", flush=True)


SWEEP_SUBDIR = "sweep"


def run_study(out_dir: str | Path, quick: bool = False, figures: bool = True, progress: bool = True,
              grid: StudyGrid | None = None, workers: int | None = None, scheduler: str | None = None,
              retry_failed: bool = False) -> tuple[dict[str, Any], list[Path]]:
    """Plan the study, run its points through ``maglev_bringup.sweep.run_sweep`` into
    ``out_dir/sweep`` (a LocalCluster of ``workers`` (default one per core; 0: in this
    process) or the Dask ``scheduler``; points recorded there by an earlier run are
    reused), analyse and write the study into ``out_dir``; returns (result, written paths)."""
    t_start = time.monotonic()
    cpu_start = time.process_time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = grid or (QUICK if quick else FULL)
    load_start = _load()
    st = plan_study(grid)
    st.execute(out_dir / SWEEP_SUBDIR, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
               progress=bool(progress))
    t_runs = time.monotonic() - t_start
    if progress:
        print(f"[guideway_study] {len(st.points)} points done in {t_runs:.1f} s elapsed ({st.outcome.ran} run, "
              f"{st.outcome.skipped} reused); checks and analysis ...", flush=True)
    t0 = time.monotonic()
    result = analyse(st)
    t_analysis = time.monotonic() - t0
    t0 = time.monotonic()
    paths = write_figures(out_dir, result, grid) if figures else []
    t_fig = time.monotonic() - t0
    recs = [st.records[p.key] for p in st.points]
    meta = {"grid": grid.name, "points": len(st.points), "steps": int(sum(r["extra"]["steps"] for r in recs)),
            "run_time": t_runs, "analysis_time": t_analysis, "figure_time": t_fig,
            "wall_time": time.monotonic() - t_start, "cpu_time": time.process_time() - cpu_start,
            "load_start": load_start, "load_end": _load(),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "backend": st.outcome.backend, "ran": st.outcome.ran, "reused": st.outcome.skipped,
            "sweep_dir": str(st.outcome.out),
            "points_run_time": float(sum(r.get("wall_time_s") or 0.0 for r in recs)),
            "per_point": [{"key": p.key, "sweep_key": r["key"], "wall_time": r.get("wall_time_s"),
                           "steps": r["extra"]["steps"]} for p, r in zip(st.points, recs)]}
    json_path = out_dir / JSON_NAME
    write_json(json_path, result, meta)
    summary = out_dir / SUMMARY_NAME
    write_summary(summary, result, grid, meta, paths)
    meta["wall_time"] = time.monotonic() - t_start
    return result, [json_path, summary, *paths, st.outcome.files["summary"]]

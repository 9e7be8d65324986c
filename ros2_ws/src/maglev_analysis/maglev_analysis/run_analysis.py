"""Analyse a recorded run: every number of the report, as data (:class:`RunAnalysis`).

``analyze_run(path)`` computes the step response, the body-acceleration PSD and ride
comfort, the H1 frequency response, loop health, the fault windows and (on a flexible
guideway) the guideway's deflections; ``RunAnalysis.numbers`` is what ``analysis.json``
holds. The outputs are separate: :mod:`.report_writer` (report.md, analysis.json, the
PlotJuggler layout), :mod:`.report_figures` (the PNG figures), :mod:`.report_summary`
(the terminal summary).

M cars x N magnets (``maglev_sim.consist``: magnet j = i * N + n): step metrics for every
magnet's y_p and air gap and every car's y_s, each from the time its own input arrives
(:mod:`.step_analysis`); body-acceleration PSD and ride comfort per car; H1 for the first
and last magnet (y_p from its own y_i) and the first and last car (y_s from the mean y_i
of its magnets). ``analysis.json`` keeps the 2-DOF keys of a single magnet and car
(``step_response.channels``, ``body_acceleration``, ``frequency_response``: the first
magnet / first car) and adds ``step_response.magnets`` / ``.cars``,
``body_acceleration_per_car`` and ``frequency_response_channels``.

A flexible guideway (run config ``guideway.kind`` single_span / two_span) adds
``guideway`` (:mod:`.guideway_analysis`: midspan deflection of every span against the
vehicle position, the closed-form static value, the dynamic amplification per span, the
speed ratio v/v_c, the deflection under the first and last magnet), a "Guideway" section
in report.md and the ``fig_guideway_*.png`` figures; for a rigid guideway ``guideway`` is
null and the report has no such section.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import model
from .bag_reader import Bag, TopicData, read_bag
from .errors import BagError
from .loop_health import loop_health
from .spectra import FrequencyResponseEstimate, Psd, h1_estimate, welch_psd
from .step_analysis import ConsistLayout, StepAnalysis, analyze_step, consist_layout

from maglev_sim.constants import STANDARD_GRAVITY as G0  # PSDs are reported in g^2/Hz
from maglev_sim.topics import EVENTS, SENSORS, STATE
STATIONARY_KINDS = ("roughness", "sine")


@dataclass
class CarPsd:
    """Body-acceleration PSD of one car."""

    car: int
    psd_g2: Psd
    model_g2: np.ndarray | None = None          # 2-DOF analytic PSD
    superposed_g2: np.ndarray | None = None     # 2-DOF with the car's magnet delays (N > 1)


@dataclass
class RunAnalysis:
    """Everything the analysis found; ``numbers`` is the JSON written to analysis.json."""

    bag: Bag
    numbers: dict[str, Any]
    step: StepAnalysis | None = None
    psd_g2: Psd | None = None                   # first car (the 2-DOF key)
    psd_model_g2: np.ndarray | None = None
    h1: dict[str, tuple[FrequencyResponseEstimate, np.ndarray | None]] = field(default_factory=dict)
    limit_curve: Any = None
    psd_band_hz: tuple[float, float] | None = None   # the roughness band the input covers
    notes: list[str] = field(default_factory=list)
    layout: ConsistLayout | None = None
    psd_per_car: list[CarPsd] = field(default_factory=list)
    #: label ("y_p car 1 magnet 1") -> (estimate, model G or None), first/last magnet and car
    h1_channels: dict[str, tuple[FrequencyResponseEstimate, np.ndarray | None]] = field(default_factory=dict)
    #: the flexible guideway (None for a rigid guideway): .guideway_analysis.GuidewayAnalysis
    guideway: Any = None


def _sampling(t: np.ndarray, notes: list[str], what: str) -> float | None:
    if len(t) < 16:
        notes.append(f"{what}: only {len(t)} samples, no spectrum")
        return None
    dt = np.diff(t)
    med = float(np.median(dt))
    if med <= 0:
        notes.append(f"{what}: time stamps do not increase, no spectrum")
        return None
    irregular = float(np.mean(np.abs(dt - med) > 0.01 * med))
    if irregular > 0.001:
        notes.append(f"{what}: {100 * irregular:.2g} % of sample intervals differ from {med:g} s by > 1 %"
                     f" (missing samples?); spectra assume uniform sampling")
    return 1.0 / med


def _band_rms(f: np.ndarray, p: np.ndarray, lo: float, hi: float) -> float:
    m = (f >= lo) & (f <= hi) & np.isfinite(p)
    return float(math.sqrt(np.trapezoid(p[m], f[m]))) if m.sum() > 1 else float("nan")


def _stationary_from(scen: dict[str, Any], last_delay: float = 0.0) -> float:
    """Start [s] of the stationary response: input start at the last magnet + fade-in
    (roughness) + 3 s settling."""
    fade = float(scen.get("fade_in", 0.0) or 0.0) if scen.get("kind") == "roughness" else 0.0
    return float(scen.get("start_time", 0.0) or 0.0) + last_delay + fade + 3.0


def _after(topic: TopicData | None, t0: float) -> TopicData | None:
    """The samples of ``topic`` with stamp >= t0 [s] (the topic itself when t0 <= 0)."""
    if topic is None or t0 <= 0 or not len(topic):
        return topic
    keep = np.nonzero(topic.stamp >= t0)[0]
    return topic.select(keep)


def _cols(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a.reshape(len(a), -1) if a.ndim != 2 else a


def delay_gain(f_hz: np.ndarray, delays_s: list[float]) -> np.ndarray:
    """|mean_n exp(-j w d_n)|^2: how N magnets meeting one input at delays d_n filter it
    on the way to the car body (1 for equal delays)."""
    f = np.asarray(f_hz, dtype=float)
    d = np.asarray(delays_s, dtype=float)
    if d.size == 0:
        return np.ones_like(f)
    h = np.mean(np.exp(-2j * math.pi * f[:, None] * d[None, :]), axis=1)
    return np.abs(h) ** 2


def analyze_run(path: str | Path, limit_curve: str | Path | None = None, bag: Bag | None = None) -> RunAnalysis:
    """Read a run and compute step, PSD/ride comfort, H1 and loop-health results."""
    bag = bag if bag is not None else read_bag(path)
    config = bag.run_config or {}
    scen = config.get("scenario") or {}
    kind = scen.get("kind")
    layout = consist_layout(config, bag)
    numbers: dict[str, Any] = {"bag": _bag_numbers(bag), "run_config": bag.run_config, "consist": layout.as_dict()}
    result = RunAnalysis(bag, numbers, notes=[], layout=layout)
    if model.why_no_model(config):   # an external controller, or a plug-in without a linear model
        result.notes.append(model.why_no_model(config))
    exact = _step_response(result, config, kind)
    stationary_from = _stationary_start(result, scen, kind)
    _spectra(result, config, scen, kind, stationary_from, limit_curve)
    if exact is False and (numbers["body_acceleration"] or numbers["frequency_response"]):
        result.notes.append("PSD and H1 are compared with the 2-DOF model as a reference; the per-car "
                            "'model_superposed' PSD includes the delays of the car's magnets (exact for the "
                            "linear ideal loop without intercar coupling), and a car's H1 uses the mean y_i of its "
                            "magnets as input, for which G_s is exact in that case")
    _guideway(result, config)
    numbers["loop_health"] = loop_health(bag)
    numbers["faults"] = [{"start_s": a, "end_s": b, "fault": label} for a, b, label in fault_windows(bag)]
    numbers["notes"] = result.notes
    return result


def _bag_numbers(bag: Bag) -> dict[str, Any]:
    """The bag's files, completeness, warnings and per-topic message counts."""
    return {"path": str(bag.path), "files": [str(f) for f in bag.files], "complete": bag.complete,
            "warnings": list(bag.warnings),
            "topics": {k: {"messages": len(v), "bulk_decoded": v.n_bulk, "fallback_decoded": v.n_fallback}
                       for k, v in sorted(bag.topics.items())}}


def _step_response(result: RunAnalysis, config: dict[str, Any], kind: str | None) -> bool | None:
    """The step response (``numbers['step_response']``); returns whether the 2-DOF model is
    exact for this consist (None: no model)."""
    bag, notes, layout = result.bag, result.notes, result.layout
    step = analyze_step(bag, bag.run_config)
    result.step = step
    result.numbers["step_response"] = step.as_dict() if step else None
    if step:
        notes.extend(step.notes)
    elif layout.notes:
        notes.extend(layout.notes)
    exact, why = (model.exactness(config, layout.offsets, layout.magnets_per_car, layout.n_cars)
                  if model.has_model(config) else (None, ""))
    if why and not step and kind in STATIONARY_KINDS:
        notes.append(why)
    return exact


def _stationary_start(result: RunAnalysis, scen: dict[str, Any], kind: str | None) -> float:
    """Start [s] of the part of the run the spectra use (``numbers['stationary_from_s']``)."""
    layout = result.layout
    last_delay = max((layout.delay(j) for j in range(layout.n_magnets)), default=0.0)
    stationary_from = _stationary_from(scen, last_delay) if kind in STATIONARY_KINDS else 0.0
    if stationary_from > 0:
        result.notes.append(f"PSD, ride comfort and H1 use t >= {stationary_from:.2f} s (after the input's start"
                            f"{' at the last magnet' if last_delay > 0 else ''}, fade-in and 3 s of settling)")
    result.numbers["stationary_from_s"] = stationary_from
    return stationary_from


def _spectra(result: RunAnalysis, config: dict[str, Any], scen: dict[str, Any], kind: str | None,
             stationary_from: float, limit_curve) -> None:
    """Body-acceleration PSD and ride comfort per car, and the H1 frequency responses
    (y_i -> y_p of the first and last magnet, mean y_i of a car -> y_s of the first and last
    car), on the stationary part of the run only."""
    bag, numbers, notes = result.bag, result.numbers, result.notes
    sensors = _after(bag.topic(SENSORS), stationary_from)
    numbers["body_acceleration"] = None
    numbers["body_acceleration_per_car"] = None
    if sensors is not None and len(sensors) and (kind in STATIONARY_KINDS or kind is None):
        fs = _sampling(sensors.stamp, notes, SENSORS)
        acc = _cols(sensors["body_acceleration"])
        if fs is not None:
            per_car = _body_acceleration(result, config, scen, kind, fs, acc, limit_curve)
            if per_car:
                numbers["body_acceleration"] = per_car[0]
                numbers["body_acceleration_per_car"] = per_car
    elif kind not in STATIONARY_KINDS and kind is not None:
        notes.append(f"scenario '{kind}' is not stationary: no PSD / ride comfort / H1 (they need a "
                     f"roughness or sine run)")
    numbers["frequency_response"] = None
    numbers["frequency_response_channels"] = None
    state = _after(bag.topic(STATE), stationary_from)
    if state is not None and len(state) >= 16 and (kind in STATIONARY_KINDS or kind is None):
        fs = _sampling(state.stamp, [], STATE)
        if fs is not None:
            _frequency_responses(result, config, state, fs)


def _guideway(result: RunAnalysis, config: dict[str, Any]) -> None:
    """The flexible guideway: midspan deflections, static reference, dynamic amplification
    (``numbers['guideway']``, None for a rigid guideway)."""
    from .guideway_analysis import analyze_guideway

    layout = result.layout
    result.numbers["guideway"] = None
    gw = analyze_guideway(result.bag, config, layout.n_cars, layout.magnets_per_car, layout.offsets, layout.speed)
    if gw is not None:
        result.guideway = gw
        result.numbers["guideway"] = gw.as_dict()
        result.notes.extend(gw.notes)

def _body_acceleration(result: RunAnalysis, config: dict[str, Any], scen: dict[str, Any], kind: str | None,
                       fs: float, acc: np.ndarray, limit_curve) -> list[dict[str, Any]]:
    """One entry per car: Welch PSD [g^2/Hz], band, model, ride comfort."""
    notes, layout = result.notes, result.layout
    limit = _load_limit(limit_curve, result)
    pm = None
    band = None
    if model.has_model(config) and model.roughness_of(config) is not None and kind == "roughness":
        try:
            f_probe = welch_psd(acc[:, 0], fs).f_hz if acc.shape[0] >= 16 and np.all(np.isfinite(acc[:, 0])) \
                else None
            if f_probe is not None:
                pm = model.body_acceleration_psd_g2(config, f_probe)
                result.psd_model_g2 = pm
                from maglev_sim.roughness import DEFAULT_F_MAX_HZ, DEFAULT_F_MIN_HZ
                # the band the recorded roughness profile covers (the run's own settings)
                lo = float(scen.get("f_min") or DEFAULT_F_MIN_HZ)
                hi = min(float(scen.get("f_max") or DEFAULT_F_MAX_HZ), fs / 2)
                band = (lo, hi)
                result.psd_band_hz = band
        except Exception as exc:  # noqa: BLE001
            notes.append(f"no analytic PSD: {exc}")
            pm = None
    out: list[dict[str, Any]] = []
    for i in range(min(acc.shape[1], layout.n_cars if layout else acc.shape[1])):
        a = acc[:, i]
        if len(a) < 16 or not np.all(np.isfinite(a)):
            notes.append(f"body acceleration of car {i + 1}: {'NaN/Inf in the record' if len(a) >= 16 else 'too short'}"
                         f"; no PSD")
            continue
        psd = welch_psd(a, fs)
        psd_g = psd.scaled(1.0 / G0**2)
        cp = CarPsd(i, psd_g)
        entry: dict[str, Any] = {
            "car": i, "label": f"car {i + 1}",
            "unit": "g^2/Hz", "fs_hz": fs, "nperseg": psd.nperseg, "segments": psd.n_segments,
            "dof": psd.dof, "confidence": psd.confidence,
            "rms_m_s2": float(np.std(a)), "rms_g": float(np.std(a) / G0),
            "f_hz": psd.f_hz, "psd_g2_hz": psd_g.psd, "lower_g2_hz": psd_g.lower,
            "upper_g2_hz": psd_g.upper}
        if pm is not None and band is not None and len(pm) == len(psd.f_hz):
            lo, hi = band
            cp.model_g2 = pm
            entry["model_psd_g2_hz"] = pm
            meas = _band_rms(psd.f_hz, psd_g.psd, lo, hi)
            pred = _band_rms(psd.f_hz, pm, lo, hi)
            entry["band_rms"] = {"band_hz": [lo, hi], "measured_g": meas, "model_g": pred,
                                 "ratio": meas / pred if pred > 0 else None}
            inside = (psd.f_hz >= lo) & (psd.f_hz <= hi)
            cover = (pm[inside] >= psd_g.lower[inside]) & (pm[inside] <= psd_g.upper[inside])
            entry["model_inside_band_fraction"] = float(np.mean(cover)) if cover.size else None
            delays = [layout.delay(j) for j in layout.magnets_of(i)] if layout else [0.0]
            if max(delays) - min(delays) > 0:
                sp = pm * delay_gain(psd.f_hz, delays)
                cp.superposed_g2 = sp
                entry["model_superposed_psd_g2_hz"] = sp
                pred_s = _band_rms(psd.f_hz, sp, lo, hi)
                entry["band_rms"]["model_superposed_g"] = pred_s
                entry["band_rms"]["ratio_superposed"] = meas / pred_s if pred_s > 0 else None
                cover = (sp[inside] >= psd_g.lower[inside]) & (sp[inside] <= psd_g.upper[inside])
                entry["model_superposed_inside_band_fraction"] = float(np.mean(cover)) if cover.size else None
        entry["ride_comfort"] = _ride_comfort(psd, limit, notes)
        result.psd_per_car.append(cp)
        out.append(entry)
    if result.psd_per_car:
        result.psd_g2 = result.psd_per_car[0].psd_g2
    return out


def _frequency_responses(result: RunAnalysis, config: dict[str, Any], state: TopicData, fs: float) -> None:
    notes, layout = result.notes, result.layout
    yi = _cols(state["guideway_displacement"])
    yp = _cols(state["primary_displacement"])
    ys = _cols(state["secondary_displacement"])
    jobs: list[tuple[str, int, str, np.ndarray, np.ndarray, str]] = []
    for j in layout.shown_magnets():
        if j < yp.shape[1] and j < yi.shape[1]:
            jobs.append(("y_p", j, layout.magnet_label(j), yi[:, j], yp[:, j], f"y_i of {layout.magnet_label(j)}"))
    for i in layout.shown_cars():
        mags = [j for j in layout.magnets_of(i) if j < yi.shape[1]]
        if i < ys.shape[1] and mags:
            x = yi[:, mags].mean(axis=1)
            what = f"y_i of {layout.magnet_label(mags[0])}" if len(mags) == 1 else \
                f"mean y_i of the {len(mags)} magnets of car {i + 1}"
            jobs.append(("y_s", i, layout.car_label(i), x, ys[:, i], what))
    fr: dict[str, Any] = {}
    channels: list[dict[str, Any]] = []
    for name, index, label, x, y, what in jobs:
        if np.std(x) == 0 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            continue
        est = h1_estimate(x, y, fs)
        g = None
        if model.has_model(config):
            try:
                g = model.frequency_responses(config, est.f_hz)[name]
            except Exception as exc:  # noqa: BLE001
                notes.append(f"no model G for {name}: {exc}")
        e: dict[str, Any] = {"channel": name, "index": index, "label": label, "input": what,
                             "f_hz": est.f_hz, "h1_abs": np.abs(est.h), "h1_phase_deg":
                             np.degrees(np.angle(est.h)), "coherence": est.coherence,
                             "nperseg": est.nperseg, "segments": est.n_segments}
        if g is not None:
            e["model_abs"] = np.abs(g)
            e["model_phase_deg"] = np.degrees(np.angle(g))
            # judged where the input has power (a band-limited profile has none
            # above its band) and the output is coherent with it
            excited = est.pxx > 1e-3 * np.max(est.pxx)
            good = (est.coherence > 0.9) & (est.f_hz > 0) & excited
            if good.any():
                rel = np.abs(est.h[good] / g[good] - 1.0)
                e["coherent_band"] = {"coherence_min": 0.9, "input_psd_min_rel": 1e-3,
                                      "bins": int(good.sum()),
                                      "f_min_hz": float(est.f_hz[good].min()),
                                      "f_max_hz": float(est.f_hz[good].max()),
                                      "median_rel_error": float(np.median(rel)),
                                      "max_rel_error": float(np.max(rel))}
        channels.append(e)
        key = f"{name} {label}"
        result.h1_channels[key] = (est, g)
        if index == 0 and name not in fr:
            fr[name] = e
            result.h1[name] = (est, g)
    if fr:
        result.numbers["frequency_response"] = fr
        result.numbers["frequency_response_channels"] = channels


def _load_limit(limit_curve, result: RunAnalysis):
    if limit_curve is None:
        return None
    if result.limit_curve is not None:
        return result.limit_curve
    from maglev_sim.ride_comfort import LimitCurve
    try:
        limit = LimitCurve.load(limit_curve)
    except (OSError, ValueError) as exc:
        raise BagError(f"limit curve {limit_curve}: {exc}") from None
    result.limit_curve = limit
    return limit


def _ride_comfort(psd: Psd, limit, notes: list[str]) -> dict[str, Any] | None:
    try:
        from maglev_sim.ride_comfort import evaluate_ride_comfort
    except ImportError as exc:
        notes.append(f"ride comfort not evaluated: maglev_sim.ride_comfort unavailable ({exc})")
        return None
    pos = psd.f_hz > 0
    try:
        rc = evaluate_ride_comfort(psd.f_hz[pos], psd.psd[pos], limit=limit)
    except Exception as exc:  # noqa: BLE001 - report, do not lose the rest of the analysis
        notes.append(f"ride comfort not evaluated: {exc}")
        return None
    return rc.as_dict()


def fault_windows(bag: Bag) -> list[tuple[float, float | None, str]]:
    """(start [s], end [s] or None, label) of every injected fault, from the run's events."""
    events = bag.topic(EVENTS)
    if events is None:
        return []
    open_: dict[str, float] = {}
    out: list[tuple[float, float | None, str]] = []
    for k in range(len(events)):
        code, detail, t = str(events["code"][k]), str(events["detail"][k]), float(events.stamp[k])
        label = detail.split(" (steps ")[0]
        if code == "fault_start":
            open_[label] = t
        elif code == "fault_end" and label in open_:
            out.append((open_.pop(label), t, label))
    out += [(t, None, label) for label, t in open_.items()]
    return sorted(out)


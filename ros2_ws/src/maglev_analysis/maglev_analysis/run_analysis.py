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

The model beside every recorded number is the run's own M x N loop (:mod:`.model`, from
what the run config says the plant and the controllers used), with each magnet meeting the
input offset_j / speed after the front: the step responses, the PSD of every car
(2 pi A v w^2 |Y_s|^2 of the delayed inputs) and the H1 of every channel (Y / its input:
for a car, Y_s over the mean of its magnets' delayed inputs). ``numbers['model']`` says
what it is and what of the run it leaves out.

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
from .bag_reader import Bag, TopicData, bag_time_span, read_bag
from .errors import BagError
from .loop_health import loop_health
from .spectra import FrequencyResponseEstimate, Psd, h1_estimate, welch_psd
from .step_analysis import ConsistLayout, StepAnalysis, analyze_step, consist_layout

from maglev_sim.constants import STANDARD_GRAVITY as G0  # PSDs are reported in g^2/Hz
from maglev_sim.topics import EVENTS, SENSORS, STATE
STATIONARY_KINDS = ("roughness", "sine")
#: [s] a bag longer than this is analysed in a window unless one is given (a one-hour run at
#: 1 kHz is 3.6 million steps: read whole it would take gigabytes)
LONG_BAG_S = 600.0
#: [s] that default window: the bag's first DEFAULT_WINDOW_S (the start of the run, its step
#: or the fade-in of its roughness, then two minutes of the stationary response: a PSD at
#: 0.061 Hz resolution from 13 segments; the analysis's peak RSS about 330 MB at 1 kHz,
#: scripts/bench_long_bag.py)
DEFAULT_WINDOW_S = 120.0
#: H1 bins with a magnitude-squared coherence below this are not compared with the model
#: (and drawn grey): the output is not explained by the input there
COHERENCE_MIN = 0.9


@dataclass
class CarPsd:
    """Body-acceleration PSD of one car."""

    car: int
    psd_g2: Psd
    model_g2: np.ndarray | None = None          # the run's model, the car's own PSD


@dataclass
class RunAnalysis:
    """Everything the analysis found; ``numbers`` is the JSON written to analysis.json."""

    bag: Bag
    numbers: dict[str, Any]
    step: StepAnalysis | None = None
    psd_g2: Psd | None = None                   # first car (the 2-DOF key)
    psd_model_g2: np.ndarray | None = None      # first car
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
    #: the run's LTI model (.model.LoopModel), None without a vehicle in the run config
    model: Any = None
    #: a pitch run's bag: (car, point) -> (recorded Welch Psd [(m/s^2)^2/Hz], the model's PSD on its bins)
    body_point_psds: dict[tuple[int, str], tuple[Any, np.ndarray]] = field(default_factory=dict)
    #: the same recorded PSDs alone, computed once from the bag's pitch topics (None: not yet)
    bag_body_spectra: dict[tuple[int, str], Any] | None = None


def _sampling(t: np.ndarray, notes: list[str], what: str) -> float | None:
    if len(t) < 16:
        notes.append(f"no spectra from {what}: it has {len(t)} sample(s), a spectrum needs at least 16")
        return None
    dt = np.diff(t)
    med = float(np.median(dt))
    if med <= 0:
        notes.append(f"no spectra from {what}: its time stamps do not increase")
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


def default_window(path: str | Path) -> tuple[tuple[float, float] | None, str]:
    """The window [s] a run is analysed in when none is given, and why: the whole bag (None)
    up to LONG_BAG_S of log time, else its first DEFAULT_WINDOW_S."""
    try:
        first, last = bag_time_span(path)
    except BagError:   # no message, or not a bag at all: reading it whole says exactly what is wrong
        return None, "the whole bag"
    if last - first <= LONG_BAG_S:
        return None, "the whole bag"
    return (first, first + DEFAULT_WINDOW_S), (
        f"the default window for a bag longer than {LONG_BAG_S:g} s: its first {DEFAULT_WINDOW_S:g} s "
        f"(the bag spans {first:.6g} s to {last:.6g} s; --window START:END chooses another, --window all the whole bag)")


def analyze_run(path: str | Path, limit_curve: str | Path | None = None, bag: Bag | None = None,
                window: tuple[float, float] | None | str = "auto") -> RunAnalysis:
    """Read a run and compute step, PSD/ride comfort, H1 and loop-health results.

    Args:
        window: (start, end) [s] of log time: only the messages in [start, end) are analysed
            (read_bag's window; the run's events and config whole); None: the whole bag;
            "auto" (default): the whole bag up to LONG_BAG_S, a longer one in
            :func:`default_window`. ``numbers['bag']['window']`` says which.
    """
    reason = "given"
    if bag is None:
        if isinstance(window, str):
            if window != "auto":
                raise BagError(f"window {window!r}: expected (start, end) in seconds, None (the whole bag) or 'auto'")
            window, reason = default_window(path)
        bag = read_bag(path, window=window)
    config = bag.run_config or {}
    scen = config.get("scenario") or {}
    kind = scen.get("kind")
    layout = consist_layout(config, bag)
    numbers: dict[str, Any] = {"bag": _bag_numbers(bag), "run_config": bag.run_config, "consist": layout.as_dict()}
    result = RunAnalysis(bag, numbers, notes=[], layout=layout)
    if bag.window is not None:
        numbers["bag"]["window"] = {**bag.window, "chosen": reason}
        result.notes.append(window_note(bag.window, reason))
    if model.why_no_model(config):   # an external controller, or a plug-in without a linear model
        result.notes.append(model.why_no_model(config))
    _model(result, config)
    _step_response(result, kind)
    stationary_from = _stationary_start(result, scen, kind)
    _spectra(result, config, scen, kind, stationary_from, limit_curve)
    _guideway(result, config)
    numbers["loop_health"] = loop_health(bag)
    numbers["run_status"] = run_status(bag)
    numbers["faults"] = [{"start_s": a, "end_s": b, "fault": label} for a, b, label in fault_windows(bag)]
    numbers["notes"] = result.notes
    return result


def window_note(window: dict[str, Any], reason: str) -> str:
    """The report's words for an analysed window (Bag.window) and why it was chosen."""
    end = "the end of the bag" if window["end_s"] is None else f"{window['end_s']:.6g} s"
    return (f"analysed window: log time {window['start_s']:.6g} s to {end} (messages in [start, end); the run's "
            f"events and config whole) of a bag spanning {window['bag_start_s']:.6g} s to {window['bag_end_s']:.6g} s"
            + ("" if reason == "given" else f": {reason}"))


def _bag_numbers(bag: Bag) -> dict[str, Any]:
    """The bag's files, completeness, warnings and per-topic message counts."""
    return {"path": str(bag.path), "files": [str(f) for f in bag.files], "complete": bag.complete,
            "warnings": list(bag.warnings), "window": None,
            "topics": {k: {"messages": len(v), "bulk_decoded": v.n_bulk, "fallback_decoded": v.n_fallback}
                       for k, v in sorted(bag.topics.items())}}


def _model(result: RunAnalysis, config: dict[str, Any]) -> None:
    """The run's LTI model (``numbers['model']``; None, with a note, when it cannot be built)."""
    result.numbers["model"] = None
    if not model.has_model(config):
        return
    lay = result.layout
    try:
        lm = model.loop_model(config, lay.n_cars, lay.magnets_per_car)
    except BagError as exc:
        result.notes.append(f"no model: {exc}")
        return
    result.model = lm
    result.numbers["model"] = {"description": lm.description, "exact": lm.exact, "left_out": list(lm.left_out),
                               "body_mode_hz": lm.body_mode_hz(),
                               "delays_s": [lay.delay(j) for j in range(lay.n_magnets)]}


def _step_response(result: RunAnalysis, kind: str | None) -> None:
    """The step response (``numbers['step_response']``)."""
    bag, notes, layout = result.bag, result.notes, result.layout
    step = analyze_step(bag, bag.run_config)
    result.step = step
    result.numbers["step_response"] = step.as_dict() if step else None
    if step:
        notes.extend(step.notes)
    elif layout.notes:
        notes.extend(layout.notes)


def _stationary_start(result: RunAnalysis, scen: dict[str, Any], kind: str | None) -> float:
    """Start [s] of the part of the run the spectra use (``numbers['stationary_from_s']``)."""
    layout = result.layout
    last_delay = max((layout.delay(j) for j in range(layout.n_magnets)), default=0.0)
    stationary_from = _stationary_from(scen, last_delay) if kind in STATIONARY_KINDS else 0.0
    if stationary_from > 0:
        result.notes.append(f"PSD, ride comfort and H1 use t >= {stationary_from:.3g} s ({_why_from(scen, last_delay)})")
    result.numbers["stationary_from_s"] = stationary_from
    return stationary_from


def _why_from(scen: dict[str, Any], last_delay: float) -> str:
    """How the stationary part's start is made up (the words of _stationary_from)."""
    parts = [f"the input's start {float(scen.get('start_time', 0.0) or 0.0):g} s"]
    if last_delay > 0:
        parts.append(f"{last_delay:.3g} s until it reaches the last magnet")
    if scen.get("kind") == "roughness" and scen.get("fade_in"):
        parts.append(f"its fade-in {float(scen['fade_in']):g} s")
    parts.append("3 s of settling")
    return " + ".join(parts)


def _short_run_note(result: RunAnalysis, scen: dict[str, Any], stationary_from: float, t_end: float,
                    fs: float | None) -> str:
    """What a stationary run too short for the spectra misses, and the durations that give them."""
    from .spectra import LOWEST_HZ, nperseg_to_resolve, samples_to_resolve

    layout = result.layout
    last_delay = max((layout.delay(j) for j in range(layout.n_magnets)), default=0.0)
    text = (f"no PSD, ride comfort or H1: they use the stationary part of the run, from {stationary_from:.3g} s "
            f"({_why_from(scen, last_delay)}), and the recording ends at {t_end:.3g} s")
    if fs:
        from .spectra import default_nperseg

        need = samples_to_resolve(fs)
        body = result.model.body_mode_hz() if result.model is not None else None
        one_s = fs / default_nperseg(int(round(fs)), fs)
        text += (f"; a run of more than {stationary_from + 16 / fs:.3g} s gives them, coarsely (a 1 s stationary part "
                 f"has its lowest PSD bin at {one_s:.3g} Hz), one of at least {stationary_from + need / fs:.3g} s "
                 f"resolves down to {fs / nperseg_to_resolve(fs):.3g} Hz"
                 + (f", below half the body mode ({body:.2f} Hz)" if body else f" (below {LOWEST_HZ:g} Hz)"))
    return text


def _spectra(result: RunAnalysis, config: dict[str, Any], scen: dict[str, Any], kind: str | None,
             stationary_from: float, limit_curve) -> None:
    """Body-acceleration PSD and ride comfort per car, and the H1 frequency responses
    (y_i -> y_p of the first and last magnet, mean y_i of a car -> y_s of the first and last
    car), on the stationary part of the run only."""
    bag, numbers, notes = result.bag, result.numbers, result.notes
    sensors = _after(bag.topic(SENSORS), stationary_from)
    numbers["body_acceleration"] = None
    numbers["body_acceleration_per_car"] = None
    numbers["frequency_response"] = None
    numbers["frequency_response_channels"] = None
    whole = bag.topic(SENSORS) if bag.topic(SENSORS) is not None else bag.topic(STATE)
    if kind in STATIONARY_KINDS and whole is not None and len(whole) and (sensors is None or len(sensors) < 16):
        period = config.get("control_period")
        fs = 1.0 / float(period) if period else None
        text = _short_run_note(result, scen, stationary_from, float(whole.stamp[-1]), fs)
        notes.append(text)
        numbers["spectra_missing"] = {"stationary_from_s": stationary_from, "recording_ends_s": float(whole.stamp[-1]),
                                      "text": text}
        return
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
    rough = model.roughness_of(config) if result.model is not None and kind == "roughness" else None
    if rough is not None and acc.shape[0] >= 16 and np.all(np.isfinite(acc[:, 0])):
        from maglev_sim.roughness import DEFAULT_F_MAX_HZ, DEFAULT_F_MIN_HZ

        f_probe = welch_psd(acc[:, 0], fs).f_hz
        pm = model.body_acceleration_psd_g2(result.model, rough, f_probe, _delays(layout))
        result.psd_model_g2 = pm[:, 0]
        # the band the recorded roughness profile covers (the run's own settings)
        lo = float(scen.get("f_min") or DEFAULT_F_MIN_HZ)
        hi = min(float(scen.get("f_max") or DEFAULT_F_MAX_HZ), fs / 2)
        band = (lo, hi)
        result.psd_band_hz = band
    out: list[dict[str, Any]] = []
    for i in range(min(acc.shape[1], layout.n_cars if layout else acc.shape[1])):
        a = acc[:, i]
        if len(a) < 16 or not np.all(np.isfinite(a)):
            notes.append(f"no PSD of car {i + 1}: its body acceleration "
                         + ("has NaN/Inf in the stationary part" if len(a) >= 16 else
                            f"has {len(a)} sample(s) in the stationary part, a PSD needs at least 16"))
            continue
        psd = welch_psd(a, fs)
        psd_g = psd.scaled(1.0 / G0**2)
        cp = CarPsd(i, psd_g)
        body = result.model.body_mode_hz() if result.model is not None else None
        lowest = float(psd.f_hz[1]) if len(psd.f_hz) > 1 else float("nan")
        entry: dict[str, Any] = {
            "car": i, "label": f"car {i + 1}",
            "unit": "g^2/Hz", "fs_hz": fs, "nperseg": psd.nperseg, "segments": psd.n_segments,
            "dof": psd.dof, "confidence": psd.confidence, "record_s": len(a) / fs,
            "resolution_hz": fs / psd.nperseg, "lowest_bin_hz": lowest, "body_mode_hz": body,
            "body_mode_resolved": None if body is None else bool(lowest <= body / 2),
            "rms_m_s2": float(np.std(a)), "rms_g": float(np.std(a) / G0),
            "f_hz": psd.f_hz, "psd_g2_hz": psd_g.psd, "lower_g2_hz": psd_g.lower,
            "upper_g2_hz": psd_g.upper}
        if pm is not None and band is not None and pm.shape[0] == len(psd.f_hz) and i < pm.shape[1]:
            lo, hi = band
            cp.model_g2 = pm[:, i]
            entry["model_psd_g2_hz"] = pm[:, i]
            meas = _band_rms(psd.f_hz, psd_g.psd, lo, hi)
            pred = _band_rms(psd.f_hz, pm[:, i], lo, hi)
            entry["band_rms"] = {"band_hz": [lo, hi], "measured_g": meas, "model_g": pred,
                                 "ratio": meas / pred if pred > 0 else None}
            inside = (psd.f_hz >= lo) & (psd.f_hz <= hi)
            cover = (pm[inside, i] >= psd_g.lower[inside]) & (pm[inside, i] <= psd_g.upper[inside])
            entry["model_inside_band_fraction"] = float(np.mean(cover)) if cover.size else None
            if result.model.pitch:
                entry["body_points"] = _body_points(result, rough, psd.f_hz, band, i)
        if i == 0 and entry["body_mode_resolved"] is False:
            from .spectra import FEWEST_SEGMENTS, nperseg_to_resolve, samples_to_resolve

            need = samples_to_resolve(fs)
            notes.append(f"PSD: its lowest bin is {lowest:.3g} Hz ({psd.n_segments} segments of {psd.nperseg} "
                         f"samples: the stationary part is {len(a) / fs:.3g} s), above half the body mode "
                         f"({body:.2f} Hz): the body mode is not resolved; a run of at least "
                         f"{float(result.numbers.get('stationary_from_s') or 0.0) + need / fs:.3g} s resolves it "
                         f"(lowest bin {fs / nperseg_to_resolve(fs):.3g} Hz, "
                         f"{FEWEST_SEGMENTS} segments)")
        entry["ride_comfort"] = _ride_comfort(psd, limit, notes)
        result.psd_per_car.append(cp)
        out.append(entry)
    if result.psd_per_car:
        result.psd_g2 = result.psd_per_car[0].psd_g2
    return out


def _body_points(result: RunAnalysis, rough, f_hz: np.ndarray, band: tuple[float, float], car: int
                 ) -> dict[str, Any]:
    """A pitch run's car ``car``: the model's roughness-band r.m.s. [m/s^2] at the body's centre,
    front and rear end (model.body_point_psd), beside the recorded r.m.s. of the run's
    body_points.json (maglev_numeric.simulate.write_body_points) where the run directory has one."""
    import json

    lo, hi = band
    out: dict[str, Any] = {"band_hz": [lo, hi], "model_m_s2": {}, "recorded_m_s2": {}}
    for point in ("centre", "front", "rear"):
        pm = model.body_point_psd(result.model, rough, f_hz, _delays(result.layout), point)[:, car]
        out["model_m_s2"][point] = _band_rms(f_hz, pm, lo, hi)
    recorded = _bag_body_point_spectra(result)   # the bag's own pitch topics (graph and numeric bags alike)
    if recorded:
        out["recorded_bag_m_s2"] = {}
        for point in ("centre", "front", "rear"):
            psd = recorded.get((car, point))
            if psd is None:
                continue
            pm = model.body_point_psd(result.model, rough, psd.f_hz, _delays(result.layout), point)[:, car]
            result.body_point_psds[(car, point)] = (psd, pm)
            out["recorded_bag_m_s2"][point] = _band_rms(psd.f_hz, psd.psd, lo, hi)
            inside = (psd.f_hz >= lo) & (psd.f_hz <= hi)
            cover = (pm[inside] >= psd.lower[inside]) & (pm[inside] <= psd.upper[inside])
            out.setdefault("model_inside_band_fraction", {})[point] = float(np.mean(cover)) if cover.size else None
    path = Path(result.bag.path).parent / "body_points.json"
    try:
        doc = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else {}
    except (OSError, ValueError) as exc:
        result.notes.append(f"body_points.json beside the bag unreadable ({exc}): the model's body points alone")
        doc = {}
    for row in doc.get("points") or []:
        if row.get("car") == car and row.get("point") in out["model_m_s2"]:
            out["recorded_m_s2"][row["point"]] = row.get("rms_m_s2")
    return out


def _bag_body_point_spectra(result: RunAnalysis) -> dict[tuple[int, str], Any]:
    """(car, point) -> the Welch PSD of the acceleration at each body point from the bag's pitch
    topics (maglev_analysis.body_points), over the spectra's stationary part; {} when the bag has
    none (a bag recorded before the pitch topics, or a window without them). Computed once."""
    if result.bag_body_spectra is not None:
        return result.bag_body_spectra
    from maglev_sim import topics as _topics

    from .body_points import bag_pitch_arrays, body_point_spectra

    spectra: dict[tuple[int, str], Any] = {}
    if _topics.PITCH_STATE in result.bag.topics:
        try:
            arrays = bag_pitch_arrays(result.bag)
            period = float((result.bag.run_config or {})["control_period"])
            start = float(result.numbers.get("stationary_from_s") or 0.0)
            if int(np.sum(arrays["time"] > start)) >= 16:
                spectra = body_point_spectra(arrays, period, start)
        except (ValueError, KeyError) as exc:
            result.notes.append(f"the body points' PSD from the bag's pitch topics: not computed ({exc})")
    result.bag_body_spectra = spectra
    return spectra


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
    cache: dict[str, Any] = {}
    for name, index, label, x, y, what in jobs:
        if np.std(x) == 0 or not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            continue
        est = h1_estimate(x, y, fs)
        g = None
        if result.model is not None:
            g = _model_h1(result, name, index, est.f_hz, cache)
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
            good = (est.coherence > COHERENCE_MIN) & (est.f_hz > 0) & excited
            if good.any():
                rel = np.abs(est.h[good] / g[good] - 1.0)
                e["coherent_band"] = {"coherence_min": COHERENCE_MIN, "input_psd_min_rel": 1e-3,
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


def _delays(layout) -> np.ndarray:
    """[s] after the front magnet at which each magnet meets the input."""
    return np.array([layout.delay(j) for j in range(layout.n_magnets)])


def _model_h1(result: RunAnalysis, name: str, index: int, f_hz: np.ndarray, cache: dict[str, Any]) -> np.ndarray:
    """The model's H1 of a channel under inputs that are one profile met at each magnet's
    delay: y_p of magnet j over its own y_i, y_s of car i over the mean y_i of its magnets."""
    layout = result.layout
    d = _delays(layout)
    key = f_hz.tobytes()
    if cache.get("key") != key:
        cache["key"], cache["resp"] = key, result.model.frequency_response(f_hz, d)
    resp = cache["resp"]
    s = 2j * math.pi * np.asarray(f_hz, dtype=float)
    if name == "y_p":
        return resp["y_p"][:, index] / np.exp(-s * d[index])
    mags = list(layout.magnets_of(index))
    return resp["y_s"][:, index] / np.mean(np.exp(-s[:, None] * d[None, mags]), axis=1)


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
    """ISO 2631-1 and Sperling figures of a PSD [(m/s^2)^2/Hz], and the limit curve's verdict
    (a limit curve that does not overlap the PSD is named in a note; the rest stays)."""
    from maglev_sim.ride_comfort import evaluate_ride_comfort

    pos = psd.f_hz > 0
    if pos.sum() < 2:
        notes.append(f"ride comfort not evaluated: the PSD has {int(pos.sum())} bin(s) above 0 Hz, the weighted "
                     f"r.m.s. needs at least 2")
        return None
    f, p = psd.f_hz[pos], psd.psd[pos]
    if limit is not None:
        inside = (f >= limit.frequency_hz[0]) & (f <= limit.frequency_hz[-1])
        if not inside.any():
            notes.append(f"limit curve {limit.name!r} not checked: it covers {limit.frequency_hz[0]:g}–"
                         f"{limit.frequency_hz[-1]:g} Hz, the PSD {f[0]:.3g}–{f[-1]:.3g} Hz")
            limit = None
    try:
        rc = evaluate_ride_comfort(f, p, limit=limit)
    except ValueError as exc:  # noqa: BLE001 - say so, do not lose the rest of the analysis
        notes.append(f"ride comfort not evaluated: the PSD cannot be weighted ({exc})")
        return None
    return rc.as_dict()


def _summary_json(bag: Bag) -> dict[str, Any] | None:
    """The run's summary.json beside its bag/ (a run directory of run_graph.py / simulate.py), or None."""
    import json

    path = Path(bag.path)
    for d in (path.parent, path.parent.parent):
        f = d / "summary.json"
        if f.is_file() and (d / "bag").exists():
            try:
                doc = json.loads(f.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                return None
            return doc if isinstance(doc, dict) else None
    return None


def run_status(bag: Bag) -> dict[str, Any]:
    """How the run ended, from its events (``run_finished`` with its exit code and steps, and
    the loop's stop event: touchdown, divergence) and summary.json when it is beside the bag."""
    import json

    from maglev_sim.exit_codes import LOOP_STOPS, ExitCode, STOP_EVENTS, meaning

    events = bag.topic(EVENTS)
    out: dict[str, Any] = {"finished": False, "stopped_by_loop": False, "exit_code": None, "steps": None,
                           "time_s": None, "stop_event": None, "reason": None}
    if events is not None:
        for k in range(len(events)):
            code, detail = str(events["code"][k]), str(events["detail"][k])
            if code in STOP_EVENTS and out["stop_event"] is None:
                out.update(stop_event=code, reason=detail, stop_step=int(events["step"][k]),
                           stop_time_s=float(events.stamp[k]))
            elif code == "run_finished":
                out.update(finished=True, time_s=float(events.stamp[k]), steps=int(events["step"][k]))
                try:
                    doc = json.loads(detail)
                    out["exit_code"] = int(doc.get("exit_code", 0))
                    out["steps"] = int(doc.get("steps", out["steps"]))
                except (ValueError, TypeError, AttributeError):
                    pass
    summary = _summary_json(bag)
    if summary is not None:
        out["summary_exit_code"] = summary.get("exit_code")
        out["steps_planned"] = summary.get("steps_planned")
        if summary.get("steady"):   # simulate.py --steady (maglev_numeric.steady)
            out["steady"] = {k: v for k, v in summary["steady"].items() if k != "map_matrix"}
        if out["exit_code"] is None and summary.get("exit_code") is not None:
            out["exit_code"] = int(summary["exit_code"])
    cfg = bag.run_config or {}
    if out.get("steps_planned") is None and cfg.get("duration") and cfg.get("control_period"):
        out["steps_planned"] = int(round(float(cfg["duration"]) / float(cfg["control_period"])))
    code = out["exit_code"]
    if code is not None:
        try:
            out["exit_name"] = ExitCode(code).name.lower()
        except ValueError:
            out["exit_name"] = None
        out["exit_meaning"] = meaning(code)
        out["stopped_by_loop"] = code in LOOP_STOPS
    return out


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


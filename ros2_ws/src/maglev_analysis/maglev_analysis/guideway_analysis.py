"""The flexible guideway of a recorded run: midspan deflection of every span against the
vehicle's position, its static value under the vehicle's weight, the dynamic amplification.

Only for runs whose run config has ``guideway.kind`` single_span or two_span
(``maglev_sim.guideway_coupling``; docs/guideway.md). Up positive: a weight deflects a
span downwards (w < 0); amplitudes are compared as |w|.

From the recording (``/maglev/guideway``: front magnet's position along the line and the
midspan deflection of every span; ``/maglev/state``: ``beam_deflection`` under each
magnet):

- per span i (spans from x = i L to (i + 1) L): w_i(t) against the front magnet's position
  x_f and against xi = (x_f - i L) / L; max |w_i| with the time, x_f and xi of the peak; the
  largest upward value and the largest |w_i| after the last magnet left the span (free
  vibration);
- the deflection under the first and the last magnet (``beam_deflection``) against that
  magnet's own position.

Computed independently of the recording, from the run config only:

- the static weight each magnet puts on the guideway, W_j = (m_p + m_s / N) g0 (m_p per
  magnet from ``vehicle``, m_s per car, N magnets per car; maglev_sim.guideway_coupling);
- the static midspan deflection of each span under the train's weights at every vehicle
  position, by superposition of closed-form static influence lines
  (:func:`simply_supported_influence`: a b (L^2 - a^2 - b^2) / (6 EI L) form;
  :func:`two_span_influence`: the two-span continuous beam by the force method, the
  simply supported 2L beam made continuous over its middle support), and its maximum over
  vehicle position (a fine grid refined by a bounded scalar search). With one magnet this
  is P L^3 / (48 EI) (single span) or 23 P L^3 / (1536 EI) (two-span beam);
- the dynamic amplification factor per span, max |w_i| / max |static w_i|;
- the speed ratio alpha = v / v_c, v_c = 2 f_1 L, f_1 the fundamental frequency of a span
  (``BeamParameters.critical_speed``); v from the recorded front position;
- the moving-force reference: the same weights crossing the same line as constant forces
  (``maglev_sim.guideway.moving_force_response``, the uncoupled problem, modal series with
  the run's modes and damping). For an uncoupled run the recording must equal it (the
  relative deviation is reported as a check of the plant); for a coupled run the
  difference is the vehicle-guideway interaction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.topics import GUIDEWAY, SENSORS, STATE

from .bag_reader import Bag, TopicData

FLEXIBLE_KINDS = ("single_span", "two_span")
#: grid points per span length for the static maximum over vehicle position (then refined)
STATIC_GRID_PER_SPAN = 1000


# --------------------------------------------------------------------------- closed forms

def simply_supported_influence(x: Any, a: Any, length: float, stiffness: float) -> np.ndarray:
    """Static deflection [m per N] at x of a simply supported beam of ``length`` [m] and
    bending stiffness EI = ``stiffness`` [N m^2] under a unit force at a, in the force's
    direction (>= 0). x, a: positions from the left support (broadcast); 0 outside the beam.

    For x <= a, b = length - a: b x (length^2 - b^2 - x^2) / (6 EI length), and symmetric
    (Maxwell) for x > a. Under the load (x = a) this is a b (L^2 - a^2 - b^2) / (6 EI L),
    at midspan under a midspan load L^3 / (48 EI).
    """
    x = np.asarray(x, dtype=float)
    a = np.asarray(a, dtype=float)
    lo, hi = np.minimum(x, a), np.maximum(x, a)
    b = length - hi
    g = b * lo * (length ** 2 - b ** 2 - lo ** 2) / (6.0 * stiffness * length)
    inside = (x >= 0) & (x <= length) & (a >= 0) & (a <= length)
    return np.where(inside, g, 0.0)


def two_span_influence(x: Any, a: Any, span_length: float, stiffness: float) -> np.ndarray:
    """Static deflection [m per N] at x of a two-span continuous beam (supports at 0, L, 2L,
    L = ``span_length``) under a unit force at a, in the force's direction (negative where
    the beam lifts, i.e. on the other span). x, a: local positions in [0, 2L]; 0 outside.

    Force method: the simply supported beam of length 2L (influence g) plus the middle
    support's reaction R = g(L, a) / g(L, L) that makes w(L) = 0:
        delta(x, a) = g(x, a) - g(x, L) g(L, a) / g(L, L),   g(L, L) = L^3 / (6 EI).
    At a span's midspan under a load there: 23 L^3 / (1536 EI).
    """
    x = np.asarray(x, dtype=float)
    a = np.asarray(a, dtype=float)
    ell = 2.0 * span_length
    g = simply_supported_influence(x, a, ell, stiffness)
    g_xl = simply_supported_influence(x, span_length, ell, stiffness)
    g_la = simply_supported_influence(span_length, a, ell, stiffness)
    g_ll = span_length ** 3 / (6.0 * stiffness)
    return g - g_xl * g_la / g_ll


def influence(layout: str, x: Any, a: Any, span_length: float, stiffness: float) -> np.ndarray:
    """Static influence [m per N] of one beam of ``layout`` at local x under a unit force at
    local a (both on the same beam)."""
    if layout == "single_span":
        return simply_supported_influence(x, a, span_length, stiffness)
    if layout == "two_span":
        return two_span_influence(x, a, span_length, stiffness)
    raise ValueError(f"layout {layout!r}: expected one of {FLEXIBLE_KINDS}")


def static_line_deflection(layout: str, span_length: float, stiffness: float, n_spans: int,
                           at: np.ndarray, loads: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Static deflection [m, up +] at global positions ``at`` (..., P) of a line of
    ``n_spans`` spans (x = 0 .. K L) under downward weights [N] (n,) at global positions
    ``loads`` (..., n); a load deflects only the beam it is on (off the line: nothing)."""
    beam_length = span_length * (2 if layout == "two_span" else 1)
    line = n_spans * span_length
    at = np.asarray(at, dtype=float)
    loads = np.asarray(loads, dtype=float)
    n_beams = n_spans if layout == "single_span" else n_spans // 2

    def beam_of(x: np.ndarray) -> np.ndarray:
        on = (x >= 0) & (x <= line)
        return np.where(on, np.minimum(np.floor(x / beam_length), n_beams - 1), -1)

    ba, bl = beam_of(at), beam_of(loads)
    xa = at - np.maximum(ba, 0) * beam_length
    xl = loads - np.maximum(bl, 0) * beam_length
    same = (ba[..., :, None] == bl[..., None, :]) & (ba[..., :, None] >= 0)
    g = influence(layout, xa[..., :, None], xl[..., None, :], span_length, stiffness)
    return -(np.where(same, g, 0.0) * np.asarray(weights, dtype=float)).sum(axis=-1)


def static_weights(config: Mapping[str, Any], n_magnets: int, magnets_per_car: int) -> np.ndarray | None:
    """W_j = (m_p + m_s / N) g0 [N] per magnet from the run config's per-magnet ``vehicle``
    (m_s per car); None without a vehicle."""
    veh = config.get("vehicle") or {}
    try:
        mp = np.broadcast_to(np.asarray(veh["primary_mass"], dtype=float).reshape(-1), (n_magnets,)) \
            if np.size(veh["primary_mass"]) in (1, n_magnets) else None
        ms = np.asarray(veh["secondary_mass"], dtype=float).reshape(-1)
    except (KeyError, TypeError, ValueError):
        return None
    if mp is None:
        return None
    n_cars = max(n_magnets // max(magnets_per_car, 1), 1)
    if ms.size == 1:
        ms = np.full(n_magnets, float(ms[0]))
    elif ms.size == n_cars:
        ms = np.repeat(ms, magnets_per_car)
    else:
        return None
    return (mp + ms / magnets_per_car) * G0


# --------------------------------------------------------------------------- result

@dataclass
class GuidewayAnalysis:
    """The flexible guideway of one run (numbers in :meth:`as_dict`, curves for figures)."""

    kind: str
    coupling: str
    n_spans: int
    span_length: float
    stiffness: float
    beam: dict[str, Any]
    fundamental_frequency: float
    critical_speed: float
    speed: float | None
    speed_config: float | None
    weights: np.ndarray
    offsets: np.ndarray
    time: np.ndarray                         # (T,) [s] of /maglev/guideway (or /maglev/state)
    front: np.ndarray                        # (T,) [m] front magnet's position along the line
    midspan: np.ndarray                      # (T, K) [m]
    static_midspan: np.ndarray               # (T, K) [m] static value at the recorded positions
    spans: list[dict[str, Any]]
    magnets: list[dict[str, Any]]            # first and last magnet (without the curves)
    magnet_curves: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    reference_midspan: np.ndarray | None = None   # (T, K) moving-force reference at the recorded times
    reference: dict[str, Any] | None = None
    source: str = GUIDEWAY
    notes: list[str] = field(default_factory=list)
    vehicle: dict[str, Any] | None = None          # air gap and body acceleration during the run
    static_modal: dict[str, Any] | None = None     # the static value of the run's truncated modal series
    study: dict[str, Any] | None = None            # Section 2.5's normalisation: Y_g by y_m, acceleration ratios

    @property
    def speed_ratio(self) -> float | None:
        return None if not self.speed else self.speed / self.critical_speed

    def amplification(self) -> np.ndarray:
        return np.array([s["amplification"] if s["amplification"] is not None else np.nan for s in self.spans])

    def xi(self, span: int) -> np.ndarray:
        """(x_f - span L) / L over the recording."""
        return (self.front - span * self.span_length) / self.span_length

    def as_dict(self) -> dict[str, Any]:
        amp = self.amplification()
        ok = np.isfinite(amp)
        total = float(self.weights.sum())
        single = self.kind == "single_span"
        one_load = total * self.span_length ** 3 / self.stiffness * (1 / 48 if single else 23 / 1536)
        return {
            "kind": self.kind, "coupling": self.coupling, "n_spans": self.n_spans, "span_length_m": self.span_length,
            "beam": self.beam, "fundamental_frequency_hz": self.fundamental_frequency,
            "critical_speed_m_s": self.critical_speed, "speed_m_s": self.speed,
            "speed_config_m_s": self.speed_config, "speed_ratio": self.speed_ratio,
            "source": self.source,
            "static_weights_n": self.weights, "total_weight_n": total,
            "magnet_offsets_m": self.offsets,
            "static_reference": {
                "method": ("closed-form static influence lines (single span: simply supported; two_span: "
                           "continuous two-span beam by the force method), superposed over the magnets' "
                           "weights (m_p + m_s/N) g0 and maximised over the vehicle position"),
                "whole_weight_at_midspan_m": -one_load,
                "whole_weight_at_midspan_formula": "P L^3/(48 EI)" if single else "23 P L^3/(1536 EI)"},
            "spans": self.spans,
            "amplification": None if not ok.any() else {
                "max": float(amp[ok].max()), "min": float(amp[ok].min()), "mean": float(amp[ok].mean()),
                "span_of_max": int(np.flatnonzero(ok)[np.argmax(amp[ok])]),
                "over_spans": [int(i) for i in np.flatnonzero(ok)]},
            "spans_not_reached": [s["span"] for s in self.spans if not s.get("reached", True)],
            "spans_partly_crossed": [s["span"] for s in self.spans if s.get("reached") and not s.get("crossed")],
            "max_abs_midspan_m": None if not ok.any() else
            float(max(s["max_abs_m"] for s in self.spans if s["max_abs_m"] is not None)),
            "static_max_abs_midspan_m": float(max(s["static_max_abs_m"] for s in self.spans)),
            "static_modal_series": self.static_modal,
            "study_normalisation": self.study,
            "under_magnets": self.magnets,
            "vehicle": self.vehicle,
            "moving_force_reference": self.reference,
            "notes": self.notes,
        }


# --------------------------------------------------------------------------- analysis

def _guideway_config(config: Mapping[str, Any]) -> dict[str, Any] | None:
    g = config.get("guideway")
    if not isinstance(g, Mapping) or g.get("kind") not in FLEXIBLE_KINDS:
        return None
    return dict(g)


def _beam_parameters(g: Mapping[str, Any]):
    from maglev_sim.guideway import BeamParameters

    b = g.get("beam") or {}
    return BeamParameters(span_length=float(b["span_length"]), bending_stiffness=float(b["bending_stiffness"]),
                          mass_per_length=float(b["mass_per_length"]), modal_damping=float(b["modal_damping"]),
                          n_modes=int(b.get("n_modes", 5)))


def static_max_midspan(layout: str, span_length: float, stiffness: float, offsets: Any, weights: Any,
                       span: int = 0, n_spans: int | None = None) -> tuple[float, float]:
    """(max |static midspan deflection| [m] of ``span`` over the vehicle's position, the front
    magnet's position [m] where it is reached): the weights ``weights`` [N, > 0 down] at
    ``offsets`` [m] behind the front magnet rolled over the line by the closed-form influence
    lines (a fine grid, then a bounded scalar search). One weight P: P L^3 / 48 EI (single
    span); on a two-span beam 0.25 % above the 23 P L^3 / 1536 EI of the load at midspan
    (the largest midspan sag is with the load a little off midspan). The static reference of
    :func:`dynamic_amplification`. ``n_spans``: spans of the line the influence lines see
    (default: one beam, 1 or 2 spans; every beam of the line is the same)."""
    per_beam = 2 if layout == "two_span" else 1
    return _static_max(layout, span_length, stiffness, span, per_beam if n_spans is None else n_spans,
                       np.asarray(offsets, dtype=float).reshape(-1), np.asarray(weights, dtype=float).reshape(-1))


def dynamic_amplification(max_abs_midspan: float, layout: str, span_length: float, stiffness: float,
                          offsets: Any, weights: Any) -> float | None:
    """The dynamic amplification factor: max |midspan deflection| [m] / the largest static
    midspan deflection under the same weights at their own offsets, rolled over the span
    (:func:`static_max_midspan`; the spans of a two-span beam are mirror images, so the
    maximum over the beam's spans is span 0's). For one magnet the classical
    max |w| / (P L^3 / 48 EI); for a car whose magnets spread over a span the static value
    is the influence-line sum (161/256 of the concentrated weight's for 8 magnets over 25 m),
    and for a train of cars of span length each span carries one car's worth. None when the
    static value is 0. Used by the bag analysis (per span), ``maglev_sweeps.metrics``
    and the guideway study."""
    static, _ = static_max_midspan(layout, span_length, stiffness, offsets, weights)
    return float(max_abs_midspan) / static if static > 0 else None


def _max_abs_on_grid(value, grid: np.ndarray, span_length: float) -> tuple[float, float]:
    """(max |value(x)|, x) [m]: the grid's maximum refined by a bounded search between its
    neighbours (``value`` maps an array of positions to deflections)."""
    from scipy.optimize import minimize_scalar

    n = len(grid)
    w = np.abs(value(grid))
    k = int(np.argmax(w))
    dx = grid[1] - grid[0] if n > 1 else span_length
    res = minimize_scalar(lambda s: -abs(float(value(np.array([s]))[0])),
                          bounds=(grid[max(k - 1, 0)], grid[min(k + 1, n - 1)]), method="bounded",
                          options={"xatol": 1e-9 * dx})
    if -res.fun > w[k]:
        return float(-res.fun), float(res.x)
    return float(w[k]), float(grid[k])


def _static_max(layout: str, span_length: float, stiffness: float, span: int, n_spans: int,
                offsets: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """(max |static midspan deflection| of ``span`` over vehicle position, the front
    position where it is reached) [m]."""
    per_beam = 2 if layout == "two_span" else 1
    beam_start = (span // per_beam) * per_beam * span_length
    beam_end = beam_start + per_beam * span_length
    mid = np.array([span * span_length + 0.5 * span_length])
    lo, hi = beam_start, beam_end + float(offsets.max(initial=0.0))
    n = int(math.ceil((hi - lo) / span_length * STATIC_GRID_PER_SPAN)) + 1
    grid = np.linspace(lo, hi, n)

    def value(xf: np.ndarray) -> np.ndarray:
        loads = xf[:, None] - offsets[None, :]
        return static_line_deflection(layout, span_length, stiffness, n_spans, np.broadcast_to(mid, (len(xf), 1)),
                                      loads, weights)[:, 0]

    return _max_abs_on_grid(value, grid, span_length)


def _static_under_magnet_max(layout: str, span_length: float, stiffness: float, j: int,
                             offsets: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """(max |static deflection under magnet j| while it crosses a beam, its position there)."""
    beam_length = span_length * (2 if layout == "two_span" else 1)
    n_spans = 2 if layout == "two_span" else 1
    n = int(math.ceil(beam_length / span_length * STATIC_GRID_PER_SPAN)) + 1
    grid = np.linspace(0.0, beam_length, n)

    def value(xj: np.ndarray) -> np.ndarray:
        loads = xj[:, None] + offsets[j] - offsets[None, :]
        return static_line_deflection(layout, span_length, stiffness, n_spans, xj[:, None], loads, weights)[:, 0]

    return _max_abs_on_grid(value, grid, span_length)


def _steps(topic: TopicData) -> np.ndarray:
    return np.asarray(topic["step"], dtype=np.int64) if "step" in topic.fields else np.arange(len(topic))


def _speed_from(t: np.ndarray, x: np.ndarray) -> tuple[float | None, float | None]:
    """(speed, entry time) fitted to x = v (t - t_entry)."""
    ok = np.isfinite(t) & np.isfinite(x)
    if ok.sum() < 2 or np.ptp(t[ok]) <= 0:
        return None, None
    v, c = np.polyfit(t[ok], x[ok], 1)
    if not (np.isfinite(v) and v > 0):
        return None, None
    return float(v), float(-c / v)


def analyze_guideway(bag: Bag, config: Mapping[str, Any] | None, n_cars: int, magnets_per_car: int,
                     offsets: np.ndarray, speed_config: float | None, reference: bool = True
                     ) -> GuidewayAnalysis | None:
    """The guideway analysis of a run, or None when the run config's guideway is rigid
    (or absent). Raises nothing for a damaged record: what cannot be computed is a note."""
    config = config or {}
    g = _guideway_config(config)
    if g is None:
        return None
    notes: list[str] = []
    kind = str(g["kind"])
    try:
        params = _beam_parameters(g)
    except KeyError as exc:
        notes.append(f"no guideway analysis: the run config's guideway.beam has no {exc.args[0]!r}")
        return None
    except (TypeError, ValueError) as exc:
        notes.append(f"no guideway analysis: the run config's guideway.beam is not valid ({exc})")
        return None
    L, EI = params.span_length, params.bending_stiffness
    n_spans = int(g.get("spans") or 1)
    n_magnets = n_cars * magnets_per_car
    offsets = np.asarray(offsets, dtype=float).reshape(-1)
    if offsets.size != n_magnets:
        offsets = np.zeros(n_magnets)
    weights = static_weights(config, n_magnets, magnets_per_car)
    if weights is None:
        notes.append("guideway: the run config has no per-magnet vehicle masses; the static reference "
                     "uses zero weights")
        weights = np.zeros(n_magnets)
    # ---------------------------------------------------------------- the recording
    gw = bag.topic(GUIDEWAY)
    state = bag.topic(STATE)
    source = GUIDEWAY
    if gw is not None and len(gw) and "midspan_deflection" in gw.fields:
        t = gw.stamp
        front = np.asarray(gw["front_position"], dtype=float)
        mid = np.asarray(gw["midspan_deflection"], dtype=float).reshape(len(gw), -1)
        steps = _steps(gw)
        if mid.shape[1] != n_spans:
            notes.append(f"guideway: {GUIDEWAY} has {mid.shape[1]} spans, the run config {n_spans}; "
                         f"the recorded number is used")
            n_spans = mid.shape[1]
    elif state is not None and len(state) and "midspan_deflection" in state.fields and \
            "loaded_spans" in state.fields:
        source = STATE
        notes.append(f"guideway: no {GUIDEWAY} topic; midspan deflections from {STATE}, known only "
                     "while a span is loaded")
        t = state.stamp
        steps = _steps(state)
        mid = np.full((len(state), n_spans), np.nan)
        spans_rec = np.asarray(state["loaded_spans"], dtype=float).reshape(len(state), -1)
        vals = np.asarray(state["midspan_deflection"], dtype=float).reshape(len(state), -1)
        for c in range(min(spans_rec.shape[1], vals.shape[1])):
            ok = np.isfinite(spans_rec[:, c]) & (spans_rec[:, c] >= 0) & (spans_rec[:, c] < n_spans)
            mid[np.flatnonzero(ok), spans_rec[ok, c].astype(int)] = vals[ok, c]
        entry = float(g.get("entry_time", 0.0) or 0.0)
        if not speed_config:
            notes.append("guideway: no speed in the run config and no recorded front position; no analysis")
            return None
        front = speed_config * (t - entry)
    else:
        notes.append(f"guideway: the run has a flexible guideway but the bag has no {GUIDEWAY} and no "
                     f"midspan deflections in {STATE}")
        return None
    speed, entry = _speed_from(t, front)
    if speed is None:
        speed = speed_config
    elif speed_config and abs(speed - speed_config) > 1e-3 * speed_config:
        notes.append(f"guideway: the recorded front position moves at {speed:.6g} m/s, the run config says "
                     f"{speed_config:.6g} m/s; the recorded speed is used")
    # ---------------------------------------------------------------- static reference
    static_max: dict[int, tuple[float, float]] = {}
    per_beam = 2 if kind == "two_span" else 1
    for s in range(per_beam):  # every beam of the line is the same: one computation per span of a beam
        static_max[s] = static_max_midspan(kind, L, EI, offsets, weights, span=s)
    loads = front[:, None] - offsets[None, :]
    mids = (np.arange(n_spans) + 0.5) * L
    static_rec = np.column_stack([static_line_deflection(kind, L, EI, n_spans, np.full((len(front), 1), m),
                                                         loads, weights)[:, 0] for m in mids]) \
        if len(front) else np.zeros((0, n_spans))
    # ---------------------------------------------------------------- per span
    last_off = float(offsets.max(initial=0.0))
    spans: list[dict[str, Any]] = []
    for i in range(n_spans):
        w = mid[:, i]
        smax, sx = static_max[i % per_beam]
        sx += (i // per_beam) * per_beam * L
        e: dict[str, Any] = {"span": i, "start_m": i * L, "static_max_abs_m": smax,
                                 "static_peak_front_position_m": sx, "static_peak_xi": (sx - i * L) / L}
        ok = np.isfinite(w)
        # reached: the front magnet got onto the span; crossed: the last magnet left it
        reached = bool(len(front) and np.nanmax(front) >= i * L)
        crossed = bool(len(front) and np.nanmax(front) - last_off > (i + 1) * L)
        e.update({"reached": reached, "crossed": crossed})
        if not ok.any() or not reached:
            e.update({"max_abs_m": None, "amplification": None})
            if ok.any():     # the span's own record while no magnet was on it (a neighbour's load)
                e["max_abs_before_reached_m"] = float(np.max(np.abs(w[ok])))
            spans.append(e)
            continue
        k = int(np.flatnonzero(ok)[np.argmax(np.abs(w[ok]))])
        # on the span: some magnet is on it (front on or past its start, the last not yet past its end)
        on = ok & (front >= i * L) & (front - last_off <= (i + 1) * L)
        ko = int(np.flatnonzero(on)[np.argmax(np.abs(w[on]))]) if on.any() else None
        left = (front - last_off) > (i + 1) * L      # every magnet beyond the span's end
        # the whole train has crossed the span's beam (free vibration of that beam)
        beam_end = ((i // per_beam) + 1) * per_beam * L
        free = ((front - last_off) > beam_end) & ok
        e.update({
            "max_abs_m": float(abs(w[k])), "peak_m": float(w[k]), "peak_time_s": float(t[k]),
            "peak_front_position_m": float(front[k]), "peak_xi": float((front[k] - i * L) / L),
            "min_m": float(np.nanmin(w)), "max_m": float(np.nanmax(w)),
            "amplification": float(abs(w[k]) / smax) if smax > 0 else None,
            "last_magnet_left_at_s": float(t[np.argmax(left)]) if left.any() else None,
            "free_vibration_max_abs_m": float(np.max(np.abs(w[free]))) if free.any() else None,
            "max_abs_with_free_vibration_m": float(abs(w[k])),
            "max_abs_on_span_m": None if ko is None else float(abs(w[ko])),
            "peak_xi_on_span": None if ko is None else float((front[ko] - i * L) / L),
            "peak_time_on_span_s": None if ko is None else float(t[ko]),
            "amplification_with_free_vibration": float(abs(w[k]) / smax) if smax > 0 else None,
            "amplification_on_span": float(abs(w[ko]) / smax) if smax > 0 and ko is not None else None,
            "samples": int(ok.sum())})
        spans.append(e)
    # ---------------------------------------------------------------- under the magnets
    magnets: list[dict[str, Any]] = []
    curves: dict[int, dict[str, np.ndarray]] = {}
    if state is not None and len(state) and "beam_deflection" in state.fields:
        bd = np.asarray(state["beam_deflection"], dtype=float).reshape(len(state), -1)
        # align /maglev/state to the front position by step index
        st_steps = _steps(state)
        pos = {int(s): r for r, s in enumerate(steps)}
        rows = np.array([pos.get(int(s), -1) for s in st_steps])
        have = rows >= 0
        for j in sorted({0, n_magnets - 1}):
            if j >= bd.shape[1] or not have.any():
                continue
            w = bd[have, j]
            xj = front[rows[have]] - offsets[j]
            ok = np.isfinite(w)
            if not ok.any():
                continue
            smax, sx = _static_under_magnet_max(kind, L, EI, j, offsets, weights)
            static_j = static_line_deflection(kind, L, EI, n_spans, xj[:, None], xj[:, None] + offsets[j]
                                              - offsets[None, :], weights)[:, 0]
            k = int(np.flatnonzero(ok)[np.argmax(np.abs(w[ok]))])
            car, n = divmod(j, magnets_per_car)
            magnets.append({"magnet": j, "label": f"car {car + 1} magnet {n + 1}", "offset_m": float(offsets[j]),
                            "max_abs_m": float(abs(w[k])), "peak_m": float(w[k]),
                            "peak_time_s": float(state.stamp[have][k]), "peak_position_m": float(xj[k]),
                            "static_max_abs_m": smax, "static_peak_local_position_m": sx,
                            "amplification": float(abs(w[k]) / smax) if smax > 0 else None})
            curves[j] = {"position": xj, "w": w, "static": static_j}
    else:
        notes.append(f"guideway: {STATE} has no beam_deflection; no deflection under the magnets")
    vehicle = _vehicle_response(bag, config, n_magnets, n_cars, magnets_per_car)
    result = GuidewayAnalysis(
        kind=kind, coupling=str(g.get("coupling", "coupled")), n_spans=n_spans, span_length=L, stiffness=EI,
        beam=params.as_dict(), fundamental_frequency=params.fundamental_frequency,
        critical_speed=params.critical_speed, speed=speed, speed_config=speed_config, weights=weights,
        offsets=offsets, time=t, front=front, midspan=mid, static_midspan=static_rec, spans=spans,
        magnets=magnets, magnet_curves=curves, source=source, notes=notes, vehicle=vehicle)
    result.study = _study_normalisation(bag, params, spans, weights, front, t, last_off, magnets_per_car)
    result.static_modal = _static_modal_series(params, kind, offsets, weights, static_max)
    if reference and speed and entry is not None:
        _moving_force_reference(result, params, entry)
    return result


def _moving_force_reference(result: GuidewayAnalysis, params, entry_time: float) -> None:
    """The constant weights crossing the line (maglev_sim.guideway.moving_force_response)
    at the recorded times; per span its amplification and, for uncoupled runs, the
    recording's deviation from it."""
    from maglev_sim.guideway import moving_force_response

    t = result.time
    if len(t) < 2:
        return
    h = float(np.median(np.diff(t)))
    tau_end = float(t[-1] - entry_time)
    if not (h > 0 and tau_end > 0):
        return
    try:
        ref = moving_force_response(params, -result.weights, result.speed, n_spans=result.n_spans,
                                    layout=result.kind, start_positions=-result.offsets, time_step=h,
                                    duration=tau_end + 0.5 * h)
    except Exception as exc:  # noqa: BLE001 - a reference, never the reason a report fails
        result.notes.append(f"guideway: no moving-force reference: it could not be computed for this run "
                            f"({exc.__class__.__name__}: {exc})")
        return
    tau = t - entry_time
    mid = np.column_stack([np.interp(tau, ref.time, ref.midspan[:, i], left=0.0)
                           for i in range(result.n_spans)])
    result.reference_midspan = mid
    per_span = []
    for i, s in enumerate(result.spans):
        m = float(np.max(np.abs(mid[:, i])))
        e: dict[str, Any] = {"span": i, "max_abs_m": m,
                             "amplification": m / s["static_max_abs_m"] if s["static_max_abs_m"] > 0
                             and s.get("reached", True) else None}
        w = result.midspan[:, i]
        ok = np.isfinite(w)
        if ok.any() and m > 0:
            e["max_abs_deviation_m"] = float(np.max(np.abs(w[ok] - mid[ok, i])))
            e["relative_deviation"] = e["max_abs_deviation_m"] / m
        per_span.append(e)
    rel = [e["relative_deviation"] for e in per_span if e.get("relative_deviation") is not None]
    result.reference = {
        "method": ("maglev_sim.guideway.moving_force_response: the weights W_j as constant forces at the run's "
                   f"speed, {params.n_modes} modes per beam, modal damping {params.modal_damping:g}, first-order "
                   f"hold, step {h:g} s; entry at {entry_time:.6g} s"),
        "spans": per_span,
        "max_relative_deviation": max(rel) if rel else None,
        "meaning": ("uncoupled run: the beams carry exactly these forces, so the deviation checks the plant's "
                    "beam integration" if result.coupling == "uncoupled" else
                    "coupled run: the difference from the recording is the vehicle-guideway interaction "
                    "(dynamic magnet forces)")}


def _static_modal_series(params, kind: str, offsets: np.ndarray, weights: np.ndarray,
                         static_max: dict[int, tuple[float, float]]) -> dict[str, Any] | None:
    """The static midspan deflection of the run's own truncated modal series (n_modes per
    beam, sum_n phi_n(mid) phi_n(a) F / (M_n omega_n^2)) at the vehicle position of the exact
    static maximum, against the exact value: how far the recorded (modal) deflection can
    be from the closed form for truncation alone (docs/guideway.md, Truncation)."""
    from maglev_sim.guideway import BeamModes

    try:
        modes = BeamModes(params, kind)
    except Exception:  # noqa: BLE001
        return None
    L = params.span_length
    flex = 1.0 / (modes.modal_masses * modes.omegas ** 2)
    out = []
    for s, (exact, xf) in static_max.items():
        loads = xf - offsets
        on = (loads >= 0) & (loads <= modes.beam_length)
        phi_mid = modes.shapes(np.array([(s + 0.5) * L]))[0]
        phi_a = modes.shapes(loads[on])
        w = -float(((phi_a * flex) @ phi_mid * weights[on]).sum())
        out.append({"span_of_beam": s, "modal_m": w, "exact_m": -exact,
                    "ratio": abs(w) / exact if exact > 0 else None})
    return {"n_modes": params.n_modes, "at_static_peak": out,
            "note": "static midspan deflection of the run's modal series at the position of the exact static "
                    "maximum; ratio = modal / exact (1 - ratio: the truncation bias of the recorded deflection)"}


def _study_normalisation(bag: Bag, params, spans: list[dict[str, Any]], weights: np.ndarray, front: np.ndarray,
                         t: np.ndarray, last_off: float, magnets_per_car: int) -> dict[str, Any]:
    """Section 2.5's normalisation of the run (Figs. 3-5), for any consist: y_m = 2 P / (m L
    omega_1^2) = 2 P L^3 / (pi^4 EI) with P the consist's whole weight (= 96/pi^4 of P L^3 /
    48 EI), and per span Y_g = max |w| / y_m on the span (while a magnet is on it) and
    including the free vibration after it, the xi_v = (x_f - span start) / L of the maximum
    on the span, and the acceleration ratios max |d2y_p/dt2| (first magnet) and max |d2y_s/dt2|
    (first car) / (omega_1^2 y_m) while the front magnet is on the span (/maglev/sensors)."""
    from maglev_sim.guideway import study_reference_deflection

    total = float(weights.sum())
    y_m = abs(study_reference_deflection(params, total))
    w1 = 2.0 * math.pi * params.fundamental_frequency
    a_ref = w1 ** 2 * y_m
    L = params.span_length
    sensors = bag.topic(SENSORS)
    acc: dict[str, np.ndarray] = {}
    x_acc = np.zeros(0)
    if sensors is not None and len(sensors) and len(t) > 1:
        x_acc = np.interp(sensors.stamp, t, front, left=np.nan, right=np.nan)
        for name, field_ in (("magnet", "magnet_acceleration"), ("body", "body_acceleration")):
            if field_ in sensors.fields:
                acc[name] = np.asarray(sensors[field_], dtype=float).reshape(len(sensors), -1)[:, 0]
    rows = []
    for e in spans:
        i = e["span"]
        row: dict[str, Any] = {"span": i}
        for tag in ("on_span", "with_free_vibration"):
            m = e.get(f"max_abs_{tag}_m")
            row[f"y_g_{tag}"] = None if m is None or y_m == 0 else m / y_m
        row["xi_v_at_max_on_span"] = e.get("peak_xi_on_span")
        on = (x_acc >= i * L) & (x_acc < (i + 1) * L)
        for name, a in acc.items():
            ok = on & np.isfinite(a)
            row[f"{name}_acceleration_ratio"] = float(np.max(np.abs(a[ok])) / a_ref) if ok.any() and a_ref > 0 \
                else None
        rows.append(row)
    return {"y_m_m": y_m, "y_m_formula": "2 P L^3/(pi^4 EI) = 2 P/(m L omega_1^2), P the consist's whole weight",
            "y_m_over_pl3_48ei": 96.0 / math.pi ** 4, "acceleration_reference_m_s2": a_ref,
            "acceleration_reference_formula": "omega_1^2 y_m",
            "acceleration_of": {"magnet": "the first magnet (d2y_p/dt2, /maglev/sensors magnet_acceleration)",
                                "body": "the first car (d2y_s/dt2, /maglev/sensors body_acceleration)"},
            "on_span": "while some magnet is on the span; with_free_vibration: also after the last magnet left it",
            "spans": rows}


def _vehicle_response(bag: Bag, config: Mapping[str, Any], n_magnets: int, n_cars: int,
                      magnets_per_car: int) -> dict[str, Any] | None:
    """Minimum air gap of the first and last magnet (and of all) and max |body acceleration|
    of the first and last car over the run.

    The air gap is the recorded ground truth, nominal_air_gap + y_p - y_i (``/maglev/state``,
    which holds the step the loop stopped at: a touchdown's last record, whose sample was
    never sent); the sensed ``air_gap`` of ``/maglev/sensors`` only without a state (it ends
    a step earlier on a touchdown, and carries the sensor model's noise)."""
    sensors, state = bag.topic(SENSORS), bag.topic(STATE)
    have_state = state is not None and len(state) and "primary_displacement" in state.fields \
        and "guideway_displacement" in state.fields
    if not have_state and (sensors is None or not len(sensors)):
        return None
    out: dict[str, Any] = {"min_air_gap_limit_m": config.get("min_air_gap")}
    if have_state:
        g0 = float(config.get("nominal_air_gap") or 0.0)
        gap = g0 + np.asarray(state["primary_displacement"], dtype=float).reshape(len(state), -1) \
            - np.asarray(state["guideway_displacement"], dtype=float).reshape(len(state), -1)
        t_gap = state.stamp
        out["air_gap_source"] = f"{STATE} (ground truth: nominal_air_gap + y_p - y_i)"
    else:
        gap = np.asarray(sensors["air_gap"], dtype=float).reshape(len(sensors), -1) \
            if "air_gap" in sensors.fields else np.zeros((0, 0))
        t_gap = sensors.stamp
        out["air_gap_source"] = f"{SENSORS} air_gap (sensed)"
    acc = np.asarray(sensors["body_acceleration"], dtype=float).reshape(len(sensors), -1) \
        if sensors is not None and len(sensors) and "body_acceleration" in sensors.fields else np.zeros((0, 0))
    t_acc = sensors.stamp if sensors is not None and len(sensors) else np.zeros(0)
    mags = []
    for j in sorted({0, n_magnets - 1}):
        if j < gap.shape[1] and np.isfinite(gap[:, j]).any():
            k = int(np.nanargmin(gap[:, j]))
            car, n = divmod(j, magnets_per_car)
            mags.append({"magnet": j, "label": f"car {car + 1} magnet {n + 1}", "min_air_gap_m": float(gap[k, j]),
                         "at_s": float(t_gap[k])})
    cars = []
    for i in sorted({0, n_cars - 1}):
        if i < acc.shape[1] and np.isfinite(acc[:, i]).any():
            k = int(np.nanargmax(np.abs(acc[:, i])))
            cars.append({"car": i, "label": f"car {i + 1}", "max_abs_body_acceleration_m_s2": float(abs(acc[k, i])),
                         "max_abs_body_acceleration_g": float(abs(acc[k, i]) / G0), "at_s": float(t_acc[k])})
    out["magnets"] = mags
    out["cars"] = cars
    if gap.size and np.isfinite(gap).any():
        k, j = np.unravel_index(int(np.nanargmin(gap)), gap.shape)
        out["min_air_gap_all_m"] = float(gap[k, j])
        out["min_air_gap_magnet"] = int(j)
        out["min_air_gap_at_s"] = float(t_gap[k])
        out["touched_down"] = bool(gap[k, j] < 0.0)
        lim = config.get("min_air_gap")
        if lim is not None:
            out["below_limit"] = bool(gap[k, j] < float(lim))
    return out

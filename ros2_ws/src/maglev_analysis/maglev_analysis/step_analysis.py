"""Step response of a recorded run per channel (every magnet's y_p and air gap, every
car's y_s) against the model.

The scenario's y_i steps by ``amplitude`` [m] at ``start_time`` [s] under the front
magnet; magnet j meets it ``offset_j / speed`` later (``magnet_offsets`` and
``scenario.roughness.speed`` of the run config), car i when its front magnet does. Every
channel is measured from the time its own input arrives and normalised by the amplitude,
so it compares with the 2-DOF model's unit-step response (:mod:`.model`). Metrics follow
``maglev_sim.step_metrics`` (overshoot [%], peak time [s], 5 % settling time [s], steady
state [m/m]); the recording's steady state is the mean of its last 5 % (the run must be
long enough to settle), the model's is its DC gain; the value before the step is the
mean before ``start_time``. The air-gap deviation y_p - y_i jumps to -1 at the step (y_p
cannot jump), so its step is measured from -1.

Indexing (``maglev_sim.consist``): magnet j = i * N + n for car i, magnet n of that car.
``StepAnalysis.channels`` holds the first magnet's y_p and air gap and the first car's
y_s under the 2-DOF names (``y_p``, ``y_s``, ``air_gap``); ``magnets`` and ``cars`` hold
every channel.

For a car with distributed magnets the body sees the N inputs one after the other; in the
linear ideal loop (per-magnet values and laws = car values / N, car-level skyhook, no
intercar coupling) the body follows the 2-DOF G_s driven by the mean of its magnets'
inputs exactly, so each car's y_s is also compared with that superposition of delayed
2-DOF responses (``deviation['superposed_*']``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from maglev_sim.step_metrics import StepMetrics, step_metrics
from maglev_sim.topics import SENSORS, STATE
from .bag_reader import Bag
from . import model

METRIC_NAMES = ("overshoot", "peak_time", "settling_time", "steady_state")
MAGNET_CHANNELS = ("y_p", "air_gap")
CAR_CHANNELS = ("y_s",)
#: |y - y_before| / amplitude above which a magnet's y_p counts as having met the step
ARRIVAL_THRESHOLD = 0.01


# ----------------------------------------------------------------------------- consist
@dataclass(frozen=True)
class ConsistLayout:
    """The consist of a recorded run as the analysis needs it."""

    n_cars: int
    magnets_per_car: int
    offsets: np.ndarray          # [m] behind the front magnet, per magnet (length M*N)
    speed: float | None          # [m/s] vehicle speed; None when unknown
    notes: tuple[str, ...] = ()

    @property
    def n_magnets(self) -> int:
        return self.n_cars * self.magnets_per_car

    @property
    def single(self) -> bool:
        return self.n_magnets == 1

    def car_of(self, j: int) -> int:
        return j // self.magnets_per_car

    def magnets_of(self, i: int) -> range:
        return range(i * self.magnets_per_car, (i + 1) * self.magnets_per_car)

    def delay(self, j: int) -> float:
        """[s] after the front magnet at which magnet j meets the input."""
        if not self.speed:
            return 0.0
        return float(self.offsets[j]) / self.speed

    def car_delay(self, i: int) -> float:
        """[s] at which car i's front magnet meets the input."""
        return min(self.delay(j) for j in self.magnets_of(i))

    def magnet_label(self, j: int) -> str:
        """'car i magnet n' (1-based for people)."""
        return f"car {self.car_of(j) + 1} magnet {j % self.magnets_per_car + 1}"

    @staticmethod
    def car_label(i: int) -> str:
        return f"car {i + 1}"

    def shown_magnets(self) -> list[int]:
        """First and last magnet (one index for a single magnet)."""
        return sorted({0, self.n_magnets - 1})

    def shown_cars(self) -> list[int]:
        return sorted({0, self.n_cars - 1})

    def as_dict(self) -> dict[str, Any]:
        return {"n_cars": self.n_cars, "magnets_per_car": self.magnets_per_car, "n_magnets": self.n_magnets,
                "magnet_offsets_m": self.offsets.tolist(), "speed_m_s": self.speed,
                "delays_s": [self.delay(j) for j in range(self.n_magnets)]}


def consist_layout(config: Mapping[str, Any] | None, bag: Bag | None = None) -> ConsistLayout:
    """M, N, magnet offsets and speed from the run config, checked against the recorded
    array widths (a bag without a consist in its config: widths of /maglev/state)."""
    config = config or {}
    notes: list[str] = []
    consist = config.get("consist") or {}
    widths = _array_widths(bag)
    m = _int(consist.get("n_cars")) or _int(config.get("n_cars"))
    n = _int(consist.get("magnets_per_car"))
    total = _int(config.get("n_magnets"))
    if m is None:
        m = widths.get("cars") or 1
    if n is None:
        total = total or widths.get("magnets") or m
        n = total // m if total % m == 0 else 1
    wm, wc = widths.get("magnets"), widths.get("cars")
    if (wm is not None and wm != m * n) or (wc is not None and wc != m):
        notes.append(f"the run config describes {m} car(s) x {n} magnet(s) but the bag records "
                     f"{wm} magnet(s) and {wc} car(s); the recorded widths are used")
        m = wc or m
        wm = wm or m * n
        m, n = (m, wm // m) if wm % m == 0 else (1, wm)
    offsets = config.get("magnet_offsets")
    try:
        off = np.asarray(offsets if offsets is not None else np.zeros(m * n), dtype=float).reshape(-1)
    except (TypeError, ValueError):
        off = np.zeros(0)
    if off.size != m * n or not np.all(np.isfinite(off)):
        if offsets is not None:
            notes.append(f"run config magnet_offsets {offsets!r} do not fit {m * n} magnet(s): every magnet "
                         f"is taken to meet the input at the same time")
        off = np.zeros(m * n)
    speed = None
    rough = (config.get("scenario") or {}).get("roughness") or {}
    try:
        speed = float(rough.get("speed")) if rough.get("speed") is not None else None
    except (TypeError, ValueError):
        speed = None
    if speed is not None and not (np.isfinite(speed) and speed > 0):
        speed = None
    if speed is None and np.any(off > 0):
        notes.append("the run config gives no vehicle speed (scenario.roughness.speed): the magnets' input "
                     "delays are unknown and taken as 0")
    return ConsistLayout(m, n, off, speed, tuple(notes))


def _int(x: Any) -> int | None:
    try:
        v = int(x)
    except (TypeError, ValueError):
        return None
    return v if v >= 1 else None


def _array_widths(bag: Bag | None) -> dict[str, int]:
    if bag is None:
        return {}
    state = bag.topic(STATE)
    if state is not None and len(state):
        out = {}
        for key, name in (("magnets", "primary_displacement"), ("cars", "secondary_displacement")):
            a = state.fields.get(name)
            if a is not None and a.ndim == 2:
                out[key] = int(a.shape[1])
        return out
    sensors = bag.topic(SENSORS)
    if sensors is not None and len(sensors):
        out = {}
        for key, name in (("magnets", "air_gap"), ("cars", "body_acceleration")):
            a = sensors.fields.get(name)
            if a is not None and a.ndim == 2:
                out[key] = int(a.shape[1])
        return out
    return {}


# ---------------------------------------------------------------------------- results
@dataclass
class ChannelStep:
    """One channel: recorded (normalised) response, metrics, model and deviation."""

    channel: str                  # y_p, y_s or air_gap
    t: np.ndarray                 # [s] since this channel's input arrived
    y: np.ndarray                 # recorded response / amplitude
    measured: StepMetrics
    predicted: StepMetrics | None = None
    t_model: np.ndarray | None = None
    y_model: np.ndarray | None = None
    deviation: dict[str, float | None] = field(default_factory=dict)
    index: int = 0                # magnet index (y_p, air_gap) or car index (y_s)
    label: str = ""
    arrival: float = 0.0          # [s] run time at which its input arrives
    arrival_measured: float | None = None   # [s] first sample past ARRIVAL_THRESHOLD (y_p)
    y_superposed: np.ndarray | None = None  # y_s: superposed delayed 2-DOF responses at t

    def as_dict(self) -> dict[str, Any]:
        out = {"measured": self.measured.as_dict(),
               "predicted": self.predicted.as_dict() if self.predicted else None,
               "deviation": self.deviation, "index": self.index, "label": self.label,
               "arrival_s": self.arrival}
        if self.arrival_measured is not None:
            out["arrival_measured_s"] = self.arrival_measured
        return out


@dataclass
class StepAnalysis:
    amplitude: float
    start_time: float
    source: str                         # "run_config" or "detected from y_i"
    channels: dict[str, ChannelStep]    # first magnet's y_p / air_gap, first car's y_s
    notes: list[str] = field(default_factory=list)
    layout: ConsistLayout | None = None
    magnets: list[dict[str, ChannelStep]] = field(default_factory=list)   # per magnet j
    cars: list[dict[str, ChannelStep]] = field(default_factory=list)      # per car i
    model_exact: bool | None = None

    def all_channels(self, name: str) -> list[ChannelStep]:
        """Every channel of one kind (y_p / air_gap per magnet, y_s per car), in index order."""
        groups = self.cars if name in CAR_CHANNELS else self.magnets
        return [g[name] for g in groups if name in g]

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"amplitude_m": self.amplitude, "start_time_s": self.start_time,
                               "source": self.source,
                               "channels": {k: v.as_dict() for k, v in self.channels.items()},
                               "notes": self.notes, "model_exact": self.model_exact}
        lay = self.layout
        if lay is not None:
            out["consist"] = lay.as_dict()
            out["magnets"] = [{"index": j, "car": lay.car_of(j), "magnet": j % lay.magnets_per_car,
                               "label": lay.magnet_label(j), "offset_m": float(lay.offsets[j]),
                               "arrival_s": self.start_time + lay.delay(j),
                               "channels": {k: v.as_dict() for k, v in g.items()}}
                              for j, g in enumerate(self.magnets)]
            out["cars"] = [{"index": i, "label": lay.car_label(i), "magnets": list(lay.magnets_of(i)),
                            "arrival_s": self.start_time + lay.car_delay(i),
                            "channels": {k: v.as_dict() for k, v in g.items()}}
                           for i, g in enumerate(self.cars)]
            out["summary"] = self.spread()
        return out

    def spread(self) -> dict[str, Any]:
        """Per channel kind: min / max of each metric over the channels, and the largest
        deviation from the model."""
        out: dict[str, Any] = {}
        for name in (*MAGNET_CHANNELS, *CAR_CHANNELS):
            chans = self.all_channels(name)
            if not chans:
                continue
            e: dict[str, Any] = {"count": len(chans)}
            for key in METRIC_NAMES:
                vals = [getattr(c.measured, key) for c in chans]
                vals = [v for v in vals if v is not None and np.isfinite(v)]
                e[key] = {"min": min(vals), "max": max(vals)} if vals else None
            devs = [c.deviation.get("response_max_abs") for c in chans]
            devs = [d for d in devs if d is not None]
            e["response_max_abs_worst"] = max(devs) if devs else None
            out[name] = e
        return out


# --------------------------------------------------------------------------- channels
def _detect_step(t: np.ndarray, y_i: np.ndarray) -> tuple[float, float] | None:
    """(start time [s], amplitude [m]) of a step in y_i, or None if y_i does not step."""
    if len(y_i) < 3:
        return None
    y0, y1 = float(y_i[0]), float(np.median(y_i[-max(1, len(y_i) // 20):]))
    amp = y1 - y0
    if amp == 0.0 or np.max(np.abs(y_i - y0)) > 1.5 * abs(amp):
        return None
    k = int(np.argmax(np.abs(y_i - y0) > 0.5 * abs(amp)))
    return float(t[k]), amp


def _columns(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return a.reshape(len(a), -1) if a.ndim != 2 else a


def step_channels(bag: Bag, nominal_air_gap: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Time [s] and y_p, air-gap deviation, y_i [m] per magnet (columns) and y_s per car."""
    state = bag.topic(STATE)
    sensors = bag.topic(SENSORS)
    if state is not None and len(state):
        t = state.stamp
        ch = {"y_p": _columns(state["primary_displacement"]), "y_s": _columns(state["secondary_displacement"]),
              "y_i": _columns(state["guideway_displacement"])}
        if sensors is not None and len(sensors) == len(state) and np.array_equal(sensors["step"], state["step"]) \
                and _columns(sensors["air_gap"]).shape == ch["y_p"].shape:
            ch["air_gap"] = _columns(sensors["air_gap"]) - nominal_air_gap
        else:
            ch["air_gap"] = ch["y_p"] - ch["y_i"]
        return t, ch
    if sensors is not None and len(sensors):
        return sensors.stamp, {"air_gap": _columns(sensors["air_gap"]) - nominal_air_gap,
                               "y_i": _columns(sensors["guideway_deflection"])}
    return np.zeros(0), {}


def _superposed(t: np.ndarray, tm: np.ndarray, ym: np.ndarray, delays: list[float]) -> np.ndarray:
    """Mean over ``delays`` of the unit response ``ym(tm)`` started ``delay`` later, at t."""
    out = np.zeros_like(t, dtype=float)
    for d in delays:
        out += np.where(t >= d, np.interp(t - d, tm, ym), 0.0)
    return out / max(1, len(delays))


def analyze_step(bag: Bag, config: Mapping[str, Any] | None) -> StepAnalysis | None:
    """Step analysis of a run, or None when the run has no step input."""
    config = config or {}
    scen = config.get("scenario") or {}
    t, ch = step_channels(bag, float(config.get("nominal_air_gap", 0.0) or 0.0))
    if len(t) < 3:
        return None
    notes: list[str] = []
    if scen.get("kind") == "step":
        amp, t0, source = float(scen["amplitude"]), float(scen.get("start_time", 0.0)), "run_config"
    elif scen.get("kind") in (None, "") and "y_i" in ch:
        found = _detect_step(t, ch["y_i"][:, 0])
        if found is None:
            return None
        (t0, amp), source = found, "detected from y_i"
        notes.append("no step scenario in the run config: step detected from the recorded y_i")
    else:
        return None
    if amp == 0.0:
        notes.append("step amplitude is 0: nothing to normalise by")
        return StepAnalysis(amp, t0, source, {}, notes)
    layout = consist_layout(config, bag)
    notes.extend(layout.notes)
    widths = {"y_p": layout.n_magnets, "air_gap": layout.n_magnets, "y_s": layout.n_cars}
    for name in list(ch):
        if name in widths and ch[name].shape[1] != widths[name]:
            notes.append(f"{name}: {ch[name].shape[1]} recorded column(s), the consist has {widths[name]}; "
                         f"only the first {min(widths[name], ch[name].shape[1])} analysed")
    before = t < t0 - 1e-9
    window = float(t[-1] - t0) if t[-1] > t0 else 0.0
    prediction = None
    exact = None
    if model.has_model(config):
        try:
            prediction = model.unit_step_prediction(config, max(window, 1e-3))
        except Exception as exc:  # noqa: BLE001 - the prediction is optional; say why it is missing
            notes.append(f"no model prediction: {exc}")
        exact, why = model.exactness(config, layout.offsets, layout.magnets_per_car, layout.n_cars)
        if why:
            notes.append(why)
    if config.get("design") == "active_primary_semiactive_secondary" and config.get("semi_active", True):
        notes.append("the model's secondary is the ideal (linear) skyhook; the run's semi-active "
                     "damper clips it, so y_s may deviate")
    predicted: dict[str, StepMetrics] = {}
    if prediction is not None:
        tm, ym, ss = prediction
        for name in (*MAGNET_CHANNELS, *CAR_CHANNELS):
            predicted[name] = model.predicted_step_metrics(tm, ym[name], ss[name], name)
    short: dict[str, list[str]] = {}
    late: list[str] = []
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0

    def one(name: str, col: np.ndarray, index: int, label: str, arrival: float) -> ChannelStep | None:
        y = col / amp
        pre = float(np.mean(y[before])) if before.any() else 0.0
        after = t >= arrival - 1e-9
        tt = t[after] - arrival
        ya = y[after]
        try:
            measured = step_metrics(tt, ya, initial=pre + model.step_initial(name))
        except ValueError as exc:
            notes.append(f"{name} {label}: no step metrics ({exc})")
            return None
        cs = ChannelStep(name, tt, ya, measured, index=index, label=label, arrival=arrival)
        if name == "y_p":
            moved = np.nonzero(np.abs(y - pre) > ARRIVAL_THRESHOLD)[0]
            if moved.size:
                cs.arrival_measured = float(t[moved[0]])
                if period > 0 and not (-1e-9 < cs.arrival_measured - arrival <= 3 * period + 1e-9):
                    late.append(f"{label} at {cs.arrival_measured:.6g} s (expected {arrival:.6g} s)")
        if prediction is not None:
            tm, ym, _ = prediction
            cs.t_model, cs.y_model = tm, ym[name]
            cs.predicted = predicted[name]
            cs.deviation = _deviation(measured, cs.predicted)
            y_at = np.interp(tt, tm, ym[name]) + pre
            cs.deviation["response_rms"] = float(np.sqrt(np.mean((ya - y_at) ** 2)))
            cs.deviation["response_max_abs"] = float(np.max(np.abs(ya - y_at)))
            w = float(tt[-1]) if tt.size else 0.0
            if not np.isfinite(cs.predicted.settling_time) or cs.predicted.settling_time > 0.9 * w:
                short.setdefault(name, []).append(label)
        return cs

    magnets: list[dict[str, ChannelStep]] = []
    for j in range(layout.n_magnets):
        group: dict[str, ChannelStep] = {}
        for name in MAGNET_CHANNELS:
            if name in ch and j < ch[name].shape[1]:
                cs = one(name, ch[name][:, j], j, layout.magnet_label(j), t0 + layout.delay(j))
                if cs is not None:
                    group[name] = cs
        magnets.append(group)
    cars: list[dict[str, ChannelStep]] = []
    for i in range(layout.n_cars):
        group = {}
        if "y_s" in ch and i < ch["y_s"].shape[1]:
            cs = one("y_s", ch["y_s"][:, i], i, layout.car_label(i), t0 + layout.car_delay(i))
            if cs is not None:
                group["y_s"] = cs
                delays = [layout.delay(j) - layout.car_delay(i) for j in layout.magnets_of(i)]
                if prediction is not None and max(delays) > 0:
                    tm, ym, _ = prediction
                    pre = float(np.mean(ch["y_s"][before, i] / amp)) if before.any() else 0.0
                    cs.y_superposed = _superposed(cs.t, tm, ym["y_s"], delays) + pre
                    err = cs.y - cs.y_superposed
                    cs.deviation["superposed_response_rms"] = float(np.sqrt(np.mean(err ** 2)))
                    cs.deviation["superposed_response_max_abs"] = float(np.max(np.abs(err)))
        cars.append(group)
    if late:
        notes.append(f"y_p of {len(late)} magnet(s) met the step more than 3 control periods away from "
                     f"start_time + offset/speed (magnet_offsets or speed of the run config wrong?): "
                     + "; ".join(late[:4]) + (" ..." if len(late) > 4 else ""))
    for name, labels in short.items():
        which = labels[0] if len(labels) == 1 and layout.single else \
            f"{len(labels)} channel(s) ({labels[0]}{' ... ' + labels[-1] if len(labels) > 1 else ''})"
        notes.append(f"{name}: the recording after the step is shorter than the model's settling for {which}; "
                     f"its steady state is not reached")
    if layout.n_magnets > 1 and any(c.get("y_s") is not None and c["y_s"].y_superposed is not None for c in cars):
        notes.append("car y_s is also compared with the 2-DOF response to the mean of its magnets' delayed "
                     "inputs (the superposition, exact for the linear ideal loop without intercar coupling): "
                     "deviation 'superposed_response_max_abs'")
    channels: dict[str, ChannelStep] = {}
    for name in MAGNET_CHANNELS:
        if magnets and name in magnets[0]:
            channels[name] = magnets[0][name]
    if cars and "y_s" in cars[0]:
        channels["y_s"] = cars[0]["y_s"]
    channels = {k: channels[k] for k in model.STEP_CHANNELS if k in channels}
    return StepAnalysis(amp, t0, source, channels, notes, layout, magnets, cars, exact)


def _deviation(m: StepMetrics, p: StepMetrics) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for key in METRIC_NAMES:
        a, b = getattr(m, key), getattr(p, key)
        out[key] = None if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) else float(a - b)
    return out

"""Step response of a recorded run per channel (every magnet's y_p and air gap, every
car's y_s) against the model of the run (:mod:`.model`).

The scenario's y_i steps by ``amplitude`` [m] at ``start_time`` [s] under the front
magnet; magnet j meets it ``offset_j / speed`` later (``magnet_offsets`` and
``scenario.roughness.speed`` of the run config), car i when its front magnet does. Every
channel is measured from the time its own input arrives and normalised by the amplitude.
Metrics follow ``maglev_sim.step_metrics`` (overshoot [%], peak time [s], 5 % settling
time [s], steady state [m/m]); the value before the step is the mean before
``start_time``. The air-gap deviation y_p - y_i jumps to -1 at the step (y_p cannot
jump), so its step is measured from -1.

The model is the run's own M x N loop driven by the same delayed steps, so it predicts
every channel (``LoopModel.left_out`` says when it is only a reference). The recording
ends where the run ended, so the comparison uses the recorded window only:

- ``measured``: the recording's metrics, its steady state the mean of its last 5 %;
- ``predicted``: the model's metrics over the same window, with the same definitions (the
  deviation is ``measured - predicted``);
- ``predicted_complete``: the model's metrics of the whole response (steady state = its
  final value), what the channel would show if the run were long enough;
- ``not_available``: the metrics the window cannot give, with the reason: overshoot,
  settling time and steady state need the final value, i.e. the model settled before the
  last 5 % of the window; the peak time needs the model's peak inside it. A channel whose
  input arrives after the recording ends (or too late for three samples) is listed with
  ``missing`` saying so.

Indexing (``maglev_sim.consist``): magnet j = i * N + n for car i, magnet n of that car.
``StepAnalysis.channels`` holds the first magnet's y_p and air gap and the first car's
y_s under the 2-DOF names (``y_p``, ``y_s``, ``air_gap``); ``magnets`` and ``cars`` hold
every channel.

The input's arrival is checked on the recording: the scenario's irregularity under magnet
j (the state's y_i less the flexible beam's deflection) must step within a control period
of start_time + offset_j / speed. (y_p itself moves earlier on a coupled consist or
guideway: the car body, the intercar coupling and the beams carry the other magnets'
steps to it, so its first motion is no test of the offsets.)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from maglev_sim.step_metrics import StepMetrics, step_metrics
from maglev_sim.topics import SENSORS, STATE
from .bag_reader import Bag
from .errors import BagError
from . import model

METRIC_NAMES = ("overshoot", "peak_time", "settling_time", "steady_state")
MAGNET_CHANNELS = ("y_p", "air_gap")
CAR_CHANNELS = ("y_s",)
#: |y - y_before| / amplitude above which a magnet's y_p counts as having moved
ARRIVAL_THRESHOLD = 0.01
#: fraction of the step the recorded input must have made to count as arrived
INPUT_ARRIVAL_FRACTION = 0.5
#: the recording's steady state is the mean of this last fraction of its samples (maglev_sim.step_metrics)
TAIL_FRACTION = 0.05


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
    measured: StepMetrics | None  # None: no metrics (``missing`` says why)
    predicted: StepMetrics | None = None           # the model over the recorded window
    t_model: np.ndarray | None = None              # the model over the recorded window
    y_model: np.ndarray | None = None
    deviation: dict[str, float | None] = field(default_factory=dict)
    index: int = 0                # magnet index (y_p, air_gap) or car index (y_s)
    label: str = ""
    arrival: float = 0.0          # [s] run time at which its input arrives
    arrival_measured: float | None = None   # [s] y_p: first sample past ARRIVAL_THRESHOLD
    input_arrival_measured: float | None = None   # [s] first sample where the recorded input made half the step
    predicted_complete: StepMetrics | None = None   # the model's whole response (final value = DC gain)
    not_available: dict[str, str] = field(default_factory=dict)   # metric -> why the window cannot give it
    missing: str | None = None    # why the channel has no metrics
    window: float = 0.0           # [s] recorded after the input's arrival

    def available(self, key: str) -> bool:
        return self.measured is not None and key not in self.not_available

    def as_dict(self) -> dict[str, Any]:
        out = {"measured": self.measured.as_dict() if self.measured else None,
               "predicted": self.predicted.as_dict() if self.predicted else None,
               "predicted_complete": self.predicted_complete.as_dict() if self.predicted_complete else None,
               "deviation": self.deviation, "not_available": self.not_available, "index": self.index,
               "label": self.label, "arrival_s": self.arrival, "window_s": self.window}
        if self.missing is not None:
            out["missing"] = self.missing
        if self.arrival_measured is not None:
            out["arrival_measured_s"] = self.arrival_measured
        if self.input_arrival_measured is not None:
            out["input_arrival_measured_s"] = self.input_arrival_measured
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
    model_description: str = ""
    model_left_out: tuple[str, ...] = ()
    end_time: float = 0.0               # [s] the recording's last sample

    def all_channels(self, name: str) -> list[ChannelStep]:
        """Every channel of one kind (y_p / air_gap per magnet, y_s per car), in index order."""
        groups = self.cars if name in CAR_CHANNELS else self.magnets
        return [g[name] for g in groups if name in g]

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"amplitude_m": self.amplitude, "start_time_s": self.start_time,
                               "source": self.source, "end_time_s": self.end_time,
                               "channels": {k: v.as_dict() for k, v in self.channels.items()},
                               "notes": self.notes, "model_exact": self.model_exact,
                               "model": {"description": self.model_description,
                                         "left_out": list(self.model_left_out)} if self.model_description else None}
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
        """Per channel kind: how many channels (and how many without metrics), min / max of
        each recorded metric over the channels that have it, and the largest deviation from
        the model."""
        out: dict[str, Any] = {}
        for name in (*MAGNET_CHANNELS, *CAR_CHANNELS):
            chans = self.all_channels(name)
            if not chans:
                continue
            have = [c for c in chans if c.measured is not None]
            e: dict[str, Any] = {"count": len(chans), "without_metrics": len(chans) - len(have)}
            for key in METRIC_NAMES:
                vals = [getattr(c.measured, key) for c in have]
                vals = [v for v in vals if v is not None and np.isfinite(v)]
                e[key] = {"min": min(vals), "max": max(vals)} if vals else None
                e[f"{key}_not_available"] = sum(1 for c in have if key in c.not_available)
            devs = [c.deviation.get("response_max_abs") for c in have]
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
    """Time [s] and y_p, air-gap deviation, y_i [m] per magnet (columns), y_s per car, and
    the scenario's irregularity per magnet (``input``: y_i less the flexible beam's deflection)."""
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
        beam = state.fields.get("beam_deflection")
        beam = _columns(beam) if beam is not None and beam.size else None
        ch["input"] = ch["y_i"] - beam if beam is not None and beam.shape == ch["y_i"].shape \
            and np.all(np.isfinite(beam)) else ch["y_i"]
        return t, ch
    if sensors is not None and len(sensors):
        yi = _columns(sensors["guideway_deflection"])
        return sensors.stamp, {"air_gap": _columns(sensors["air_gap"]) - nominal_air_gap, "y_i": yi, "input": yi}
    return np.zeros(0), {}


@dataclass
class _Prediction:
    """The model's response to the run's delayed unit steps on a fine grid."""

    t: np.ndarray                       # [s] since the front magnet's input arrived
    y: dict[str, np.ndarray]            # y_p, y_s (time x channel)
    steady: dict[str, np.ndarray]       # final values per channel


def _predict(lm: model.LoopModel, delays: np.ndarray, window: float) -> _Prediction:
    """The response over the recorded window, and on to every channel's settling (the
    complete metrics)."""
    horizon = max(window, float(delays.max(initial=0.0)) + lm.settle_horizon())
    dt = max(lm.grid_step(window), horizon / 200_000.0)
    t, y = lm.step_response(delays, horizon, dt=dt)
    return _Prediction(t, {"y_p": y["y_p"], "y_s": y["y_s"]}, lm.steady_state())


def _no_metrics_reason(tt: np.ndarray, ya: np.ndarray, arrival: float, t_end: float) -> str | None:
    """Why a channel's recording after its input's arrival gives no step metrics (None: it does)."""
    if tt.size < 3:
        return (f"its input arrives at {arrival:.4g} s, " + ("after the recording ends" if arrival > t_end else
                f"{max(t_end - arrival, 0.0) * 1e3:.3g} ms before the recording ends (fewer than 3 samples)")
                + f" at {t_end:.4g} s")
    if not np.all(np.isfinite(ya)):
        return "the recording has NaN/Inf after the input's arrival"
    return None


def _availability(pc: StepMetrics | None, measured: StepMetrics, window: float) -> dict[str, str]:
    """The metrics the recorded window cannot give, and why (see the module doc)."""
    out: dict[str, str] = {}
    if pc is not None:
        ts = pc.settling_time
        if not np.isfinite(ts) or ts > (1.0 - TAIL_FRACTION) * window:
            why = (f"not settled within the recording: the model settles "
                   + (f"{ts:.3g} s" if np.isfinite(ts) else "later") + f" after the step, the recording ends "
                   f"{window:.3g} s after it")
            for key in ("overshoot", "settling_time", "steady_state"):
                out[key] = why
        if pc.peak_time is not None and pc.peak_time > window:
            out["peak_time"] = (f"the model peaks {pc.peak_time:.3g} s after the step, after the recording ends "
                                f"({window:.3g} s after it)")
        return out
    if not np.isfinite(measured.settling_time):
        for key in ("overshoot", "settling_time", "steady_state"):
            out[key] = "not settled within the recording"
    if measured.peak_time is not None and measured.peak_time >= window * (1.0 - 1e-9):
        out["peak_time"] = "the largest value is the recording's last sample"
    return out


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
        notes.append("the step's amplitude is 0: there is no step to measure the response of")
        return StepAnalysis(amp, t0, source, {}, notes)
    layout = consist_layout(config, bag)
    notes.extend(layout.notes)
    widths = {"y_p": layout.n_magnets, "air_gap": layout.n_magnets, "y_s": layout.n_cars}
    for name in list(ch):
        if name in widths and ch[name].shape[1] != widths[name]:
            notes.append(f"{name}: {ch[name].shape[1]} recorded column(s), the consist has {widths[name]}; "
                         f"only the first {min(widths[name], ch[name].shape[1])} analysed")
    t_end = float(t[-1])
    before = t < t0 - 1e-9
    delays = np.array([layout.delay(j) for j in range(layout.n_magnets)])
    prediction: _Prediction | None = None
    lm = None
    if model.has_model(config):
        try:
            lm = model.loop_model(config, layout.n_cars, layout.magnets_per_car)
            prediction = _predict(lm, delays, max(t_end - t0, 1e-3))
        except BagError as exc:
            notes.append(f"no model prediction: {exc}")
        except (ValueError, np.linalg.LinAlgError) as exc:
            notes.append(f"no model prediction: the run's closed loop could not be simulated ({exc})")
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0

    def one(name: str, col: np.ndarray, index: int, label: str, arrival: float, lag: float) -> ChannelStep:
        y = col / amp
        pre = float(np.mean(y[before])) if before.any() else 0.0
        after = t >= arrival - 1e-9
        tt = t[after] - arrival
        ya = y[after]
        window = max(t_end - arrival, 0.0)
        why = _no_metrics_reason(tt, ya, arrival, t_end)
        measured = None
        if why is None:
            try:
                measured = step_metrics(tt, ya, initial=pre + model.step_initial(name))
            except ValueError:
                why = "the response does not move from its value before the step"
        cs = ChannelStep(name, tt, ya, measured, index=index, label=label, arrival=arrival, missing=why,
                         window=window)
        if name == "y_p":
            moved = np.nonzero(np.abs(y - pre) > ARRIVAL_THRESHOLD)[0]
            if moved.size:
                cs.arrival_measured = float(t[moved[0]])
        if prediction is not None:
            key = "y_s" if name == "y_s" else "y_p"
            col_m = prediction.y[key][:, index]
            sel = prediction.t >= lag - 1e-12
            tm = prediction.t[sel] - lag
            ym = col_m[sel] - (1.0 if name == "air_gap" else 0.0)
            steady = float(prediction.steady[key][index]) - (1.0 if name == "air_gap" else 0.0)
            try:
                cs.predicted_complete = step_metrics(tm, ym, steady_state=steady, initial=model.step_initial(name))
            except ValueError:
                cs.predicted_complete = None
            inside = tm <= window + 1e-9
            cs.t_model, cs.y_model = tm[inside], ym[inside]
            if measured is not None and inside.sum() >= 3:
                try:
                    cs.predicted = step_metrics(tm[inside], ym[inside], initial=model.step_initial(name),
                                                tail_fraction=TAIL_FRACTION)
                except ValueError:
                    cs.predicted = None
                if cs.predicted is not None:
                    cs.deviation = _deviation(measured, cs.predicted)
                y_at = np.interp(tt, tm, ym) + pre
                cs.deviation["response_rms"] = float(np.sqrt(np.mean((ya - y_at) ** 2)))
                cs.deviation["response_max_abs"] = float(np.max(np.abs(ya - y_at)))
        if measured is not None:
            cs.not_available = _availability(cs.predicted_complete, measured, window)
        return cs

    magnets: list[dict[str, ChannelStep]] = []
    late: list[str] = []
    for j in range(layout.n_magnets):
        group: dict[str, ChannelStep] = {}
        arrival = t0 + layout.delay(j)
        for name in MAGNET_CHANNELS:
            if name in ch and j < ch[name].shape[1]:
                group[name] = one(name, ch[name][:, j], j, layout.magnet_label(j), arrival, delays[j])
        if "input" in ch and j < ch["input"].shape[1] and group:
            u = ch["input"][:, j] / amp
            u0 = float(np.mean(u[before])) if before.any() else 0.0
            made = np.nonzero(np.abs(u - u0) > INPUT_ARRIVAL_FRACTION)[0]
            if made.size:
                at = float(t[made[0]])
                for cs in group.values():
                    cs.input_arrival_measured = at
                if period > 0 and abs(at - arrival) > period + 1e-9:
                    late.append(f"{layout.magnet_label(j)} at {at:.6g} s (expected {arrival:.6g} s)")
            elif arrival <= t_end - period:
                late.append(f"{layout.magnet_label(j)} never (expected at {arrival:.6g} s)")
        magnets.append(group)
    cars: list[dict[str, ChannelStep]] = []
    for i in range(layout.n_cars):
        group = {}
        if "y_s" in ch and i < ch["y_s"].shape[1]:
            group["y_s"] = one("y_s", ch["y_s"][:, i], i, layout.car_label(i), t0 + layout.car_delay(i),
                               layout.car_delay(i))
        cars.append(group)
    if late:
        notes.append(f"the recorded input of {len(late)} magnet(s) did not step within one control period of "
                     f"start_time + offset / speed (are magnet_offsets or the speed of the run config wrong?): "
                     + "; ".join(late[:4]) + (" ..." if len(late) > 4 else ""))
    notes.extend(_channel_notes(magnets, cars, layout, t_end))
    channels: dict[str, ChannelStep] = {}
    for name in MAGNET_CHANNELS:
        if magnets and name in magnets[0]:
            channels[name] = magnets[0][name]
    if cars and "y_s" in cars[0]:
        channels["y_s"] = cars[0]["y_s"]
    channels = {k: channels[k] for k in model.STEP_CHANNELS if k in channels}
    out = StepAnalysis(amp, t0, source, channels, notes, layout, magnets, cars, None, end_time=t_end)
    if lm is not None:
        out.model_exact, out.model_description, out.model_left_out = lm.exact, lm.description, lm.left_out
    return out


def _span(labels: list[str]) -> str:
    return labels[0] if len(labels) == 1 else f"{labels[0]} … {labels[-1]}"


def _channel_notes(magnets: list[dict[str, ChannelStep]], cars: list[dict[str, ChannelStep]],
                   layout: ConsistLayout, t_end: float) -> list[str]:
    """Plain statements of the channels without metrics and of the metrics the window cannot give."""
    notes: list[str] = []
    groups = [("y_p and air gap", [g.get("y_p") or g.get("air_gap") for g in magnets if g], "magnet"),
              ("y_s", [g["y_s"] for g in cars if "y_s" in g], "car")]
    for what, chans, unit in groups:
        gone = [c for c in chans if c is not None and c.measured is None]
        late = [c for c in gone if c.t.size < 3]
        if late:
            a, b = late[0].arrival, late[-1].arrival
            notes.append(f"{what} of {len(late)} {unit}(s) ({_span([c.label for c in late])}): no step metrics: "
                         f"{'its input arrives' if len(late) == 1 else 'their inputs arrive'} at "
                         + (f"{a:.4g} s" if a == b else f"{a:.4g}–{b:.4g} s")
                         + (", after" if a > t_end else ", less than 3 samples before")
                         + f" the recording ends at {t_end:.4g} s")
        for c in gone:
            if c.t.size >= 3:
                notes.append(f"{what} of {c.label}: no step metrics: {c.missing}")
    for name in (*MAGNET_CHANNELS, *CAR_CHANNELS):
        chans = [c for c in (g.get(name) for g in (cars if name in CAR_CHANNELS else magnets)) if c is not None]
        short = [c for c in chans if c.measured is not None and "steady_state" in c.not_available]
        if short:
            which = "" if layout.single else \
                f" ({len(short)} of {len(chans)} channel(s), {_span([c.label for c in short])}; the first)"
            notes.append(f"{name}{which}: overshoot, settling time and steady state not available: "
                         f"{short[0].not_available['steady_state']}; recorded and model are compared over the "
                         f"recorded window")
        late_peak = [c for c in chans if c.measured is not None and "peak_time" in c.not_available]
        if late_peak:
            which = "" if layout.single else \
                f" ({len(late_peak)} of {len(chans)} channel(s), {_span([c.label for c in late_peak])}; the first)"
            notes.append(f"{name}{which}: peak time not available: {late_peak[0].not_available['peak_time']}")
    return notes


def _deviation(m: StepMetrics, p: StepMetrics) -> dict[str, float | None]:
    out: dict[str, float | None] = {}
    for key in METRIC_NAMES:
        a, b = getattr(m, key), getattr(p, key)
        out[key] = None if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)) else float(a - b)
    return out

"""Fault injection at the seams of the control loop (no rclpy).

A schedule of faults (``faults:`` in a run config, or ``--faults FILE.yaml``) is a list of
mappings, each with a ``kind``, a window ``start``..``end`` in steps (or ``start_time`` /
``end_time`` in seconds; no end: to the end of the run) and the kind's own keys. The loop
applies them where the hardware would fail:

sensors (``ControlLoop.read``; ``channel`` one of air_gap, magnet_acceleration,
body_acceleration, guideway_deflection, and with pitch pitch_rate, body_acceleration_front,
body_acceleration_rear (per car); ``index`` a magnet/car, default every one):
    sensor_stuck       the channel holds its value at the fault's start (or ``value``)
    sensor_bias        + ``value`` [channel unit]
    sensor_drift       + ``rate`` [unit/s] x time since the start
    sensor_dropout     ``mode: nan`` (the value is NaN) or ``mode: no_sample`` (no sample
                       is sent at all: the controllers get nothing that step)
    sensor_noise       + white noise of ``std`` [unit] (seeded by ``seed``)
    sensor_saturation  clipped to [``low``, ``high``]
    sensor_delay       the channel reports its value of ``steps`` steps earlier
actuators (``ControlLoop.write``, the forces the plant gets; ``actuator`` primary |
secondary, ``index`` a magnet/link, default every one):
    actuator_loss        zero force
    actuator_stuck       the force applied at the fault's start, held
    actuator_saturation  clipped to +-``limit`` [N]
    actuator_lag         first-order lag of ``time_constant`` [s] on the force
    er_field_loss        the ER damper loses its field: no controlled force (secondary;
                         the passive dampers of the suspension remain)
messages (``ControlLoop.offer``, the commands the plant receives; ``controller`` primary |
secondary):
    command_drop       the commands are lost
    command_delay      each command arrives ``steps`` steps late (then it answers an old
                       step: counted stale)
    command_duplicate  each command arrives twice
    command_reorder    commands arrive in swapped pairs (one step late, then the newer)
    command_corrupt    ``mode: length`` (one force too many) or ``mode: nan``
    controller_silent  the controller answers nothing
    controller_restart the controller is killed at the start and restarted at the end
                       (the graph kills and restarts its process; the numeric path
                       silences it and starts a fresh controller): state lost
the recorder (graph only):
    recorder_restart   the recorder process is killed at the start (SIGKILL) and a new one
                       started at the end, recording into a second bag directory ``bag_1/``
                       beside ``bag/``; the numeric path records on (nothing to kill)
Every fault's start and end is an event (``fault_start`` / ``fault_end``, the detail names
the fault) on /maglev/events and in summary.json.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .parameters import ParameterError, did_you_mean, short_repr
from .sensors import ALL_CHANNELS, CHANNELS, PITCH_CHANNELS


SENSOR_KINDS = ("sensor_stuck", "sensor_bias", "sensor_drift", "sensor_dropout", "sensor_noise",
                "sensor_saturation", "sensor_delay")
ACTUATOR_KINDS = ("actuator_loss", "actuator_stuck", "actuator_saturation", "actuator_lag", "er_field_loss")
MESSAGE_KINDS = ("command_drop", "command_delay", "command_duplicate", "command_reorder", "command_corrupt",
                 "controller_silent", "controller_restart")
SYSTEM_KINDS = ("recorder_restart",)   # acted on by the graph runner (maglev_bringup.graph_runner)
FAULT_KINDS = SENSOR_KINDS + ACTUATOR_KINDS + MESSAGE_KINDS + SYSTEM_KINDS

# the keys each kind takes besides kind / start / end / start_time / end_time
_KEYS: dict[str, dict[str, Any]] = {
    "sensor_stuck": {"channel": None, "index": None, "value": None},
    "sensor_bias": {"channel": None, "index": None, "value": 0.0},
    "sensor_drift": {"channel": None, "index": None, "rate": 0.0},
    "sensor_dropout": {"channel": None, "index": None, "mode": "nan"},
    "sensor_noise": {"channel": None, "index": None, "std": 0.0, "seed": 0},
    "sensor_saturation": {"channel": None, "index": None, "low": -math.inf, "high": math.inf},
    "sensor_delay": {"channel": None, "index": None, "steps": 1},
    "actuator_loss": {"actuator": None, "index": None},
    "actuator_stuck": {"actuator": None, "index": None},
    "actuator_saturation": {"actuator": None, "index": None, "limit": None},
    "actuator_lag": {"actuator": None, "index": None, "time_constant": None},
    "er_field_loss": {"index": None},
    "command_drop": {"controller": None},
    "command_delay": {"controller": None, "steps": 1},
    "command_duplicate": {"controller": None},
    "command_reorder": {"controller": None},
    "command_corrupt": {"controller": None, "mode": "nan"},
    "controller_silent": {"controller": None},
    "controller_restart": {"controller": None},
    "recorder_restart": {},
}
_REQUIRED = {"channel", "actuator", "controller", "limit", "time_constant"}
_WINDOW = ("kind", "start", "end", "start_time", "end_time")


@dataclass
class Fault:
    """One scheduled fault: ``kind`` over steps [start, end) with its parameters."""

    kind: str
    start: int
    end: int | None
    params: dict[str, Any] = field(default_factory=dict)

    def active(self, step: int) -> bool:
        return self.start <= step and (self.end is None or step < self.end)

    def label(self) -> str:
        target = {k: v for k, v in self.params.items() if k in ("channel", "actuator", "controller", "index")
                  and v is not None}
        extra = {k: v for k, v in self.params.items() if k not in target and v is not None}
        return " ".join([self.kind] + [str(d) for d in (target, extra) if d])

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "start": self.start, "end": self.end, **self.params}


def _nearest(value: str, options: Sequence[str]) -> str:
    return did_you_mean(value, options)


def parse_faults(raw: Any, control_period: float, n_steps: int, n_magnets: int, n_cars: int,
                 where: str = "faults", pitch: bool = False) -> list[Fault]:
    """Validate a fault schedule (a list of mappings; ``pitch``: the run has the pitch sensors,
    maglev_sim.sensors.PITCH_CHANNELS). Raises ParameterError naming the entry."""
    if raw is None:
        return []
    if not isinstance(raw, (list, tuple)):
        raise ParameterError(f"{where}: expected a list of faults (mappings with a 'kind'), got {type(raw).__name__}")
    faults = []
    for i, entry in enumerate(raw):
        at = f"{where}[{i}]"
        if not isinstance(entry, Mapping):
            raise ParameterError(f"{at}: expected a mapping with 'kind', got {short_repr(entry)}")
        kind = entry.get("kind")
        if kind not in FAULT_KINDS:
            raise ParameterError(f"{at}: kind = {short_repr(kind)}: expected one of {list(FAULT_KINDS)}"
                                 + _nearest(str(kind), FAULT_KINDS))
        allowed = _KEYS[kind]
        for key in entry:
            if key not in allowed and key not in _WINDOW:
                raise ParameterError(f"{at} ({kind}): unknown key {short_repr(key)}" + _nearest(str(key), [*allowed, *_WINDOW])
                                     + f"; expected some of {sorted([*allowed, *_WINDOW])}")
        start = _step(entry, "start", "start_time", control_period, at, default=0)
        end = _step(entry, "end", "end_time", control_period, at, default=None)
        if end is not None and end <= start:
            raise ParameterError(f"{at} ({kind}): end step {end} <= start step {start}: expected a later end")
        if n_steps > 0 and start >= n_steps:
            raise ParameterError(f"{at} ({kind}): starts at step {start} (t = {start * control_period:g} s), after "
                                 f"the run's last step {n_steps - 1} (t = {(n_steps - 1) * control_period:g} s): "
                                 "expected a start within the run")
        params = {k: entry.get(k, d) for k, d in allowed.items()}
        for key in _REQUIRED & set(allowed):
            if params[key] is None:
                raise ParameterError(f"{at} ({kind}): '{key}' is required")
        _check_params(kind, params, at, n_magnets, n_cars, pitch)
        faults.append(Fault(kind, start, end, params))
    return faults


def _step(entry: Mapping[str, Any], key: str, time_key: str, period: float, at: str, default):
    if key in entry and time_key in entry:
        raise ParameterError(f"{at}: give '{key}' (step) or '{time_key}' (s), not both")
    if key in entry:
        v = entry[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise ParameterError(f"{at}: {key} = {short_repr(v)}: expected a step index (integer >= 0)")
        return v
    if time_key in entry:
        v = entry[time_key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ParameterError(f"{at}: {time_key} = {short_repr(v)}: expected a time >= 0 s")
        return int(round(v / period))
    return default


def _check_params(kind: str, p: dict[str, Any], at: str, n_magnets: int, n_cars: int, pitch: bool = False) -> None:
    if "channel" in p:
        if p["channel"] in PITCH_CHANNELS and not pitch:
            raise ParameterError(f"{at} ({kind}): channel = {short_repr(p['channel'])} in a run without pitch: expected "
                                 f"one of {list(CHANNELS)} (the pitch sensors need pitch: true)")
        if p["channel"] not in ALL_CHANNELS:
            raise ParameterError(f"{at} ({kind}): channel = {short_repr(p['channel'])}: expected one of "
                                 f"{list(ALL_CHANNELS if pitch else CHANNELS)}"
                                 + _nearest(str(p["channel"]), ALL_CHANNELS if pitch else CHANNELS))
    if "actuator" in p and p["actuator"] not in ("primary", "secondary"):
        raise ParameterError(f"{at} ({kind}): actuator = {short_repr(p['actuator'])}: expected 'primary' or 'secondary'")
    if "controller" in p and p["controller"] not in ("primary", "secondary"):
        raise ParameterError(f"{at} ({kind}): controller = {short_repr(p['controller'])}: expected 'primary' or 'secondary'")
    if p.get("index") is not None:
        width = n_cars if p.get("channel") in ("body_acceleration", *PITCH_CHANNELS) else n_magnets
        idx = p["index"]
        if isinstance(idx, bool) or not isinstance(idx, int) or not 0 <= idx < width:
            raise ParameterError(f"{at} ({kind}): index = {short_repr(idx)}: expected an integer in [0, {width - 1}]")
    for key in ("value", "rate", "std", "low", "high", "limit", "time_constant"):
        v = p.get(key)
        if v is None:
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise ParameterError(f"{at} ({kind}): {key} = {short_repr(v)}: expected a number")
        if key in ("std", "limit", "time_constant") and not (v >= 0 if key == "std" else v > 0):
            raise ParameterError(f"{at} ({kind}): {key} = {short_repr(v)}: expected a value {'>= 0' if key == 'std' else '> 0'}")
    if "steps" in p and (isinstance(p["steps"], bool) or not isinstance(p["steps"], int) or p["steps"] < 1):
        raise ParameterError(f"{at} ({kind}): steps = {short_repr(p['steps'])}: expected an integer >= 1")
    if kind == "sensor_dropout" and p["mode"] not in ("nan", "no_sample"):
        raise ParameterError(f"{at} ({kind}): mode = {short_repr(p['mode'])}: expected 'nan' or 'no_sample'")
    if kind == "command_corrupt" and p["mode"] not in ("nan", "length"):
        raise ParameterError(f"{at} ({kind}): mode = {short_repr(p['mode'])}: expected 'nan' or 'length'")
    if kind == "sensor_saturation" and not p["low"] < p["high"]:
        raise ParameterError(f"{at} ({kind}): low = {p['low']} >= high = {p['high']}: expected low < high")


class FaultInjector:
    """Applies a schedule at the loop's seams; see the module docstring."""

    def __init__(self, faults: Sequence[Fault], control_period: float) -> None:
        self.faults = list(faults)
        self.period = control_period
        self._state: dict[int, Any] = {}       # per fault: stuck values, delay lines, lag states
        self._rng = {i: np.random.default_rng(f.params.get("seed", 0)) for i, f in enumerate(self.faults)
                     if f.kind == "sensor_noise"}
        self._held: list[tuple[int, str, int, np.ndarray]] = []   # (release step, channel, step, forces)
        self._reorder: dict[str, tuple[int, np.ndarray] | None] = {}

    def __bool__(self) -> bool:
        return bool(self.faults)

    # ------------------------------------------------------------------ schedule
    def transitions(self, step: int) -> list[tuple[str, Fault]]:
        """('fault_start' | 'fault_end', fault) of the faults that start or end at ``step``."""
        out = []
        for f in self.faults:
            if f.start == step:
                out.append(("fault_start", f))
            if f.end is not None and f.end == step:
                out.append(("fault_end", f))
        return out

    def restarts(self, step: int) -> list[tuple[str, str]]:
        """('kill' | 'start', 'primary' | 'secondary' | 'recorder') of the process restarts
        due at ``step``."""
        out = []
        for f in self.faults:
            if f.kind in ("controller_restart", "recorder_restart"):
                who = f.params.get("controller", "recorder")
                if f.start == step:
                    out.append(("kill", who))
                if f.end is not None and f.end == step:
                    out.append(("start", who))
        return out

    # ------------------------------------------------------------------ sensors
    def sensors(self, step: int, channels: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
        """The sample's channels with the active sensor faults applied, or None (no sample)."""
        out = channels
        copied = False
        for i, f in enumerate(self.faults):
            if f.kind not in SENSOR_KINDS:
                continue
            ch = f.params["channel"]
            if f.kind == "sensor_delay":   # the delay line runs from the start of the run
                line = self._state.setdefault(i, [])
                line.append(channels[ch].copy())
                if len(line) > f.params["steps"] + 1:
                    line.pop(0)
            if not f.active(step):
                continue
            if f.kind == "sensor_dropout" and f.params["mode"] == "no_sample":
                return None
            if not copied:
                out = {k: np.array(v, dtype=float) for k, v in channels.items()}
                copied = True
            sel = slice(None) if f.params["index"] is None else f.params["index"]
            v = out[ch]
            if f.kind == "sensor_stuck":
                if i not in self._state:
                    self._state[i] = v.copy() if f.params["value"] is None else np.full(v.shape, float(f.params["value"]))
                v[sel] = self._state[i][sel]
            elif f.kind == "sensor_bias":
                v[sel] += f.params["value"]
            elif f.kind == "sensor_drift":
                v[sel] += f.params["rate"] * (step - f.start) * self.period
            elif f.kind == "sensor_dropout":
                v[sel] = math.nan
            elif f.kind == "sensor_noise":
                v[sel] += f.params["std"] * self._rng[i].standard_normal(v[sel].shape)
            elif f.kind == "sensor_saturation":
                v[sel] = np.clip(v[sel], f.params["low"], f.params["high"])
            elif f.kind == "sensor_delay":
                v[sel] = self._state[i][0][sel]   # ``steps`` samples ago (the oldest kept until then)
        return out

    # ------------------------------------------------------------------ messages
    def commands(self, step: int, channel: str, command_step: int, forces) -> list[tuple[int, Any]]:
        """What of a command (answering ``command_step``, arriving during ``step``) reaches
        the plant now: a list of (step, forces) to offer, possibly empty."""
        out: list[tuple[int, Any]] = [(command_step, forces)]
        for f in self.faults:
            if f.kind not in MESSAGE_KINDS or f.params["controller"] != channel or not f.active(step):
                continue
            if f.kind in ("command_drop", "controller_silent", "controller_restart"):
                return []
            if f.kind == "command_delay":
                self._held.append((step + f.params["steps"], channel, command_step, np.asarray(forces, dtype=float)))
                return []
            if f.kind == "command_duplicate":
                out = out + out
            elif f.kind == "command_reorder":
                prev = self._reorder.get(channel)
                if prev is None:
                    self._reorder[channel] = (command_step, np.asarray(forces, dtype=float))
                    return []
                self._reorder[channel] = None
                out = [(command_step, forces), prev]
            elif f.kind == "command_corrupt":
                arr = np.array(forces, dtype=float)
                arr = np.append(arr, 0.0) if f.params["mode"] == "length" else np.full(arr.shape, math.nan)
                out = [(command_step, arr)]
        return out

    def released(self, step: int) -> list[tuple[str, int, np.ndarray]]:
        """Delayed commands that arrive at ``step``: (channel, step answered, forces)."""
        due = [h for h in self._held if h[0] <= step]
        self._held = [h for h in self._held if h[0] > step]
        return [(ch, k, fr) for _, ch, k, fr in due]

    # ------------------------------------------------------------------ actuators
    def actuators(self, step: int, f_p: np.ndarray, f_s: np.ndarray, last: tuple[np.ndarray, np.ndarray]
                  ) -> tuple[np.ndarray, np.ndarray]:
        """The forces the actuators deliver with the active actuator faults (``last``: the
        forces applied over the previous step)."""
        out = {"primary": f_p, "secondary": f_s}
        copied = set()
        for i, f in enumerate(self.faults):
            if f.kind not in ACTUATOR_KINDS:
                continue
            which = "secondary" if f.kind == "er_field_loss" else f.params["actuator"]
            if f.kind == "actuator_lag" and i not in self._state:
                self._state[i] = np.array(last[0 if which == "primary" else 1], dtype=float)
            if not f.active(step):
                if f.kind == "actuator_lag":   # the lag state follows the command outside the window
                    self._state[i] = np.array(out[which], dtype=float)
                continue
            if which not in copied:
                out[which] = np.array(out[which], dtype=float)
                copied.add(which)
            v = out[which]
            sel = slice(None) if f.params["index"] is None else f.params["index"]
            if f.kind in ("actuator_loss", "er_field_loss"):
                v[sel] = 0.0
            elif f.kind == "actuator_stuck":
                if i not in self._state:
                    self._state[i] = np.array(last[0 if which == "primary" else 1], dtype=float)
                v[sel] = self._state[i][sel]
            elif f.kind == "actuator_saturation":
                v[sel] = np.clip(v[sel], -f.params["limit"], f.params["limit"])
            elif f.kind == "actuator_lag":
                alpha = 1.0 - math.exp(-self.period / f.params["time_constant"])
                state = self._state[i]
                state[sel] += alpha * (v[sel] - state[sel])
                v[sel] = state[sel]
        return out["primary"], out["secondary"]

"""Sensor models: what the gap sensor and the accelerometers report.

Accelerometers report the mean acceleration over the control period by default (see
maglev_sim.plant.Plant.sense). With pitch the pitch-rate gyro and the accelerometers at the
body's ends (PITCH_CHANNELS) have the same model; a run without pitch has none of them. Each channel has an optional white-noise standard deviation and a constant bias, and all
channels share an optional transport delay of ``delay_steps`` control steps. Defaults are
ideal. Noise is drawn from a generator seeded with ``seed``: runs are reproducible.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from .parameters import ParameterError, short_repr

CHANNELS = ("air_gap", "magnet_acceleration", "body_acceleration", "guideway_deflection")
#: the pitch sensors of a run with pitch (BodyPitchSensors, per car): the gyro and the body's end
#: accelerometers (the centre's is ``body_acceleration``); noise, bias, delay and faults as above
PITCH_CHANNELS = ("pitch_rate", "body_acceleration_front", "body_acceleration_rear")
ALL_CHANNELS = CHANNELS + PITCH_CHANNELS


@dataclass(frozen=True)
class SensorConfig:
    """Noise std [channel unit], bias [channel unit] per channel; delay in control steps."""

    air_gap_noise: float = 0.0                 # [m]
    air_gap_bias: float = 0.0                  # [m]
    magnet_acceleration_noise: float = 0.0     # [m/s^2]
    magnet_acceleration_bias: float = 0.0      # [m/s^2]
    body_acceleration_noise: float = 0.0       # [m/s^2]
    body_acceleration_bias: float = 0.0        # [m/s^2]
    guideway_deflection_noise: float = 0.0     # [m]
    guideway_deflection_bias: float = 0.0      # [m]
    pitch_rate_noise: float = 0.0              # [rad/s] (pitch only)
    pitch_rate_bias: float = 0.0               # [rad/s]
    body_acceleration_front_noise: float = 0.0   # [m/s^2] (pitch only)
    body_acceleration_front_bias: float = 0.0    # [m/s^2]
    body_acceleration_rear_noise: float = 0.0    # [m/s^2] (pitch only)
    body_acceleration_rear_bias: float = 0.0     # [m/s^2]
    delay_steps: int = 0
    seed: int = 1
    accelerometer: str = "mean"                # mean (boxcar anti-aliased) | instantaneous

    def __post_init__(self) -> None:
        for ch in ALL_CHANNELS:
            for kind in ("noise", "bias"):
                name = f"{ch}_{kind}"
                v = getattr(self, name)
                if not isinstance(v, (int, float)) or not math.isfinite(v) or (kind == "noise" and v < 0):
                    raise ParameterError(f"sensors.{name} = {short_repr(v)}: expected a finite number"
                                         + (" >= 0" if kind == "noise" else ""))
        if self.accelerometer not in ("mean", "instantaneous"):
            raise ParameterError(f"sensors.accelerometer = {short_repr(self.accelerometer)}: expected 'mean' or "
                                 "'instantaneous'")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ParameterError(f"sensors.seed = {short_repr(self.seed)}: expected an integer >= 0")
        if not isinstance(self.delay_steps, int) or self.delay_steps < 0:
            raise ParameterError(f"sensors.delay_steps = {short_repr(self.delay_steps)}: expected an integer >= 0")

    @property
    def ideal(self) -> bool:
        return self.delay_steps == 0 and all(
            getattr(self, f"{ch}_{k}") == 0.0 for ch in ALL_CHANNELS for k in ("noise", "bias"))

    def as_dict(self, pitch: bool = True) -> dict:
        """Every setting; ``pitch=False`` leaves out the pitch channels' (a heave-only run's run
        config lists only the channels it has, as before the pitch sensors existed)."""
        d = asdict(self)
        if not pitch:
            for ch in PITCH_CHANNELS:
                d.pop(f"{ch}_noise"), d.pop(f"{ch}_bias")
        return d


class SensorModel:
    """Applies noise, bias and delay to true channel values (dict of arrays)."""

    def __init__(self, config: SensorConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._queue: deque[dict[str, np.ndarray]] = deque()
        self._ideal = config.ideal

    def measure(self, truth: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        c = self.config
        if self._ideal:
            return truth
        out = {}
        for ch in ALL_CHANNELS:
            if ch not in truth:   # the pitch channels: a run with pitch only
                continue
            noise, bias = getattr(c, f"{ch}_noise"), getattr(c, f"{ch}_bias")
            v = truth[ch] + bias
            if noise > 0.0:
                v = v + noise * self._rng.standard_normal(v.shape)
            out[ch] = v
        self._queue.append(out)
        if len(self._queue) > c.delay_steps:
            return self._queue.popleft()
        return self._queue[0]  # until the pipe fills, repeat the oldest sample

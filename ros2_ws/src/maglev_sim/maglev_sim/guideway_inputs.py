"""Guideway input scenarios: what the magnet sees of the guideway, y_i(t) and dy_i/dt.

Kinds (all displacements up positive, SI):
    step       y_i = amplitude for t >= start_time, else 0                      [m]
    sine       y_i = amplitude sin(2 pi frequency (t - start_time)) for t >= start_time
    bump       one raised-cosine bump of height ``amplitude`` and duration ``width`` [s]
               starting at start_time: y_i = amplitude (1 - cos(2 pi tau / width)) / 2
    crossing   no irregularity (y_i = 0): the run is the vehicle crossing the flexible
               guideway's spans (maglev_sim.guideway_coupling), whose deflection is the input
    roughness  random profile with S(w) = A v / w^2 (Eq. 44) over [f_min, f_max],
               drawn reproducibly from ``seed`` (maglev_sim.roughness.roughness_profile),
               shifted to start at 0 and faded in over ``fade_in`` seconds with a raised
               cosine (the profile's variance is large at long wavelengths: switching it
               on abruptly would be a step of centimetres). Analyses of the stationary
               part skip ``stationary_after()`` seconds.

Magnet j sits ``magnet_offsets[j]`` metres behind the first magnet, so it sees the same
profile ``offset / speed`` seconds later.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.fft

from .parameters import ParameterError, RoughnessParameters
from .roughness import DEFAULT_F_MAX_HZ, DEFAULT_F_MIN_HZ, roughness_profile

SCENARIO_KINDS = ("step", "sine", "bump", "roughness", "crossing")


@dataclass(frozen=True)
class ScenarioConfig:
    """A guideway input scenario; see the module docstring for the kinds."""

    kind: str = "step"
    amplitude: float = 1.0e-3          # [m] step height / sine amplitude / bump height
    start_time: float = 0.0            # [s]
    frequency: float = 1.0             # [Hz] sine only
    width: float = 0.2                 # [s] bump duration
    roughness: RoughnessParameters = field(
        default_factory=lambda: RoughnessParameters(amplitude=1.0e-6, speed=100.0))
    seed: int = 0                      # roughness only
    f_min: float = DEFAULT_F_MIN_HZ    # [Hz] roughness band
    f_max: float = DEFAULT_F_MAX_HZ    # [Hz]
    fade_in: float = 2.0               # [s] roughness only

    def stationary_after(self, settle: float = 3.0) -> float:
        """Time [s] after which the response to this input is stationary (sine, roughness)."""
        return self.start_time + (self.fade_in if self.kind == "roughness" else 0.0) + settle

    def __post_init__(self) -> None:
        if self.kind not in SCENARIO_KINDS:
            raise ParameterError(f"scenario.kind = {self.kind!r}: expected one of {SCENARIO_KINDS}")
        for name in ("amplitude", "start_time", "frequency", "width", "f_min", "f_max", "fade_in"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"scenario.{name} = {value!r}: expected a finite number")
        if self.start_time < 0:
            raise ParameterError(f"scenario.start_time = {self.start_time}: expected >= 0 s")
        if self.kind == "sine" and self.frequency <= 0:
            raise ParameterError(f"scenario.frequency = {self.frequency}: expected > 0 Hz")
        if self.kind == "bump" and self.width <= 0:
            raise ParameterError(f"scenario.width = {self.width}: expected > 0 s")
        if self.kind == "roughness" and not 0 < self.f_min < self.f_max:
            raise ParameterError(f"scenario.f_min/f_max = {self.f_min}/{self.f_max}: expected 0 < f_min < f_max")
        if self.fade_in < 0:
            raise ParameterError(f"scenario.fade_in = {self.fade_in}: expected >= 0 s")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"scenario.seed = {self.seed!r}: expected an integer >= 0")

    def as_dict(self) -> dict:
        return asdict(self)


class GuidewayInput:
    """y_i(t), dy_i/dt(t) per magnet for a scenario.

    Args:
        config: the scenario.
        duration: run length [s] (the roughness profile is drawn for it).
        magnet_offsets: distance of each magnet behind the first [m].
        dt: sample spacing of the roughness profile [s] (linearly interpolated).
    """

    def __init__(self, config: ScenarioConfig, duration: float, magnet_offsets: np.ndarray,
                 dt: float = 1.0e-4) -> None:
        self.config = config
        self.offsets = np.asarray(magnet_offsets, dtype=float)
        speed = config.roughness.speed
        self.delays = self.offsets / speed if speed > 0 else np.zeros_like(self.offsets)
        self._profile: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        if config.kind == "roughness":
            # the profile must be long enough to resolve its lowest frequency
            length = max(duration + float(np.max(self.delays, initial=0.0)) + 10 * dt,
                         2.0 / config.f_min)
            # ... padded to a length the FFT does fast: a 30 s run needs 300,010 samples (prime
            # factor 229: 37 ms per inverse FFT), it gets 303,750 = 2 * 3^5 * 5^4 (10 ms)
            length = scipy.fft.next_fast_len(int(math.ceil(length / dt)), real=True) * dt
            self._profile = roughness_profile(length, dt, config.roughness, config.seed,
                                              f_min_hz=config.f_min, f_max_hz=config.f_max)

    def sample(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(y_i [m], dy_i/dt [m/s]) under every magnet at time t [s].

        ``t`` may be a column of times (shape (N, 1)): the result is then N x magnets.
        """
        tau = t - self.config.start_time - self.delays
        c = self.config
        if c.kind == "crossing":
            y = np.zeros(np.broadcast(tau).shape)
            return y, y.copy()
        if c.kind == "step":
            y = np.where(tau >= 0.0, c.amplitude, 0.0)
            return y, np.zeros_like(y)
        if c.kind == "sine":
            w = 2.0 * math.pi * c.frequency
            on = tau >= 0.0
            return (np.where(on, c.amplitude * np.sin(w * tau), 0.0),
                    np.where(on, c.amplitude * w * np.cos(w * tau), 0.0))
        if c.kind == "bump":
            w = 2.0 * math.pi / c.width
            on = (tau >= 0.0) & (tau <= c.width)
            return (np.where(on, 0.5 * c.amplitude * (1.0 - np.cos(w * tau)), 0.0),
                    np.where(on, 0.5 * c.amplitude * w * np.sin(w * tau), 0.0))
        assert self._profile is not None
        t_p, y_p, dy_p = self._profile
        first = float(np.min(tau)) if np.size(tau) else 0.0
        if first >= c.fade_in and first >= 0.0:   # all past the start and the fade-in: w = 1, dw = 0 exactly
            return np.interp(tau, t_p, y_p) - y_p[0], np.interp(tau, t_p, dy_p)
        tq = np.maximum(tau, 0.0)
        on = tau >= 0.0
        r = np.interp(tq, t_p, y_p) - y_p[0]
        dr = np.interp(tq, t_p, dy_p)
        if c.fade_in > 0:
            x = np.clip(tq / c.fade_in, 0.0, 1.0)
            w = 0.5 * (1.0 - np.cos(math.pi * x))
            dw = np.where(x < 1.0, 0.5 * math.pi / c.fade_in * np.sin(math.pi * x), 0.0)
            return np.where(on, w * r, 0.0), np.where(on, w * dr + dw * r, 0.0)
        return np.where(on, r, 0.0), np.where(on, dr, 0.0)

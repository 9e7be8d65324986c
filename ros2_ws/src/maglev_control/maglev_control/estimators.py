"""State estimates a controller forms from the channels the hardware has.

Primary (magnet absolute displacement y_p, what the lag-lead law acts on):
    gap_guideway   y_p = (air_gap - nominal_air_gap) + guideway_deflection   (exact for ideal
                   sensors: air_gap = g0 + y_p - y_i, guideway_deflection = y_i)
    complementary  2nd-order complementary filter: the gap/guideway position at low
                   frequency, the double-integrated magnet accelerometer above the
                   crossover frequency (rejects gap-sensor noise; note that a step in y_i
                   is an impulse in the accelerometer that a sampled sensor misses)
Secondary (body absolute velocity v_s, what the skyhook acts on):
    integration of the body accelerometer, with an optional wash-out (first-order
    high-pass at ``washout_hz``) against accelerometer bias drift:
      rectangular  v_k = v_{k-1} + T a_k, exact for the plant's default accelerometer,
                   which reports the mean acceleration over the period (delta-velocity / T)
      trapezoidal  v_k = v_{k-1} + T (a_k + a_{k-1})/2, for instantaneous samples; it
                   leaves a velocity offset of T/2 times any jump in a at a sample instant
                   (a guideway step), which a pure integrator keeps forever
"""
from __future__ import annotations

import math

import numpy as np

from maglev_sim.parameters import ParameterError

PRIMARY_ESTIMATORS = ("gap_guideway", "complementary")


class PositionEstimator:
    """Estimate y_p [m] per magnet from gap [m], guideway [m], magnet acceleration [m/s^2]."""

    def __init__(self, method: str, dt: float, nominal_air_gap: float, n: int,
                 crossover_hz: float = 5.0) -> None:
        if method not in PRIMARY_ESTIMATORS:
            raise ParameterError(f"estimator = {method!r}: expected one of {PRIMARY_ESTIMATORS}")
        if method == "complementary" and not (math.isfinite(crossover_hz) and crossover_hz > 0):
            raise ParameterError(f"estimator_crossover_hz = {crossover_hz!r}: expected > 0 Hz")
        self.method, self.dt, self.g0 = method, dt, nominal_air_gap
        w = 2.0 * math.pi * crossover_hz
        self._k1, self._k2 = 2.0 * w, w * w   # critically damped error dynamics
        self._y = np.zeros(n)
        self._v = np.zeros(n)
        self._started = False

    def update(self, air_gap: np.ndarray, guideway: np.ndarray, magnet_acc: np.ndarray) -> np.ndarray:
        measured = air_gap - self.g0 + guideway
        if self.method == "gap_guideway":
            return measured
        if not self._started:
            self._y[:] = measured
            self._started = True
            return self._y.copy()
        e = measured - self._y
        self._v += self.dt * (magnet_acc + self._k2 * e)
        self._y += self.dt * (self._v + self._k1 * e)
        return self._y.copy()


INTEGRATORS = ("rectangular", "trapezoidal")


class VelocityIntegrator:
    """Velocity [m/s] from acceleration samples [m/s^2] (see the module docstring)."""

    def __init__(self, dt: float, n: int, washout_hz: float = 0.0, method: str = "rectangular") -> None:
        if not (math.isfinite(washout_hz) and washout_hz >= 0):
            raise ParameterError(f"velocity_washout_hz = {washout_hz!r}: expected a finite value >= 0 Hz")
        if method not in INTEGRATORS:
            raise ParameterError(f"integrator = {method!r}: expected one of {INTEGRATORS}")
        self.method = method
        self.dt = dt
        self.leak = math.exp(-2.0 * math.pi * washout_hz * dt)   # per-step factor of the wash-out
        self._v = np.zeros(n)
        self._a_prev: np.ndarray | None = None

    @property
    def at_rest(self) -> bool:
        """No sample integrated yet (velocity zero, no previous sample)."""
        return self._a_prev is None and not np.any(self._v)

    @property
    def velocity(self) -> np.ndarray:
        """The integrated velocity now [m/s] (a copy)."""
        return self._v.copy()

    def update(self, acceleration: np.ndarray) -> np.ndarray:
        if self.method == "rectangular":
            self._v = self.leak * self._v + self.dt * np.asarray(acceleration, dtype=float)
            return self._v.copy()
        if self._a_prev is None:
            self._a_prev = np.array(acceleration, dtype=float)
            return self._v.copy()
        self._v = self.leak * self._v + 0.5 * self.dt * (acceleration + self._a_prev)
        self._a_prev = np.array(acceleration, dtype=float)
        return self._v.copy()

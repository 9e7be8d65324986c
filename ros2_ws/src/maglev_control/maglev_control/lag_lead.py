"""Lag-lead primary suspension law of Section 3.5 (Fig. 32).

Continuous law, acting on the magnet's absolute displacement y_p [m]:

    F_p(s) = -K (s + a) / (s + b) * Y_p(s)      K [N/m], a, b [1/s]

The study's values are a = 5 1/s, b = 120 1/s, K = 2.7e8 N/m. ``LagLeadFilter`` is the
same law discretised at the control period for the controller node.
"""
from __future__ import annotations

import math

import control
import numpy as np

from maglev_sim.parameters import ParameterError, PrimaryControlParameters

DISCRETISATIONS = ("tustin", "zoh", "matched")


def lag_lead_tf(p: PrimaryControlParameters) -> control.TransferFunction:
    """C(s) = K (s + a)/(s + b): force per metre of y_p (the feedback sign is applied outside)."""
    return control.tf([p.gain, p.gain * p.zero], [1.0, p.pole])


def discrete_coefficients(p: PrimaryControlParameters, dt: float, method: str) -> tuple[float, float, float]:
    """(b0, b1, a1) of C(z) = (b0 + b1 z^-1)/(1 + a1 z^-1) for C(s) = K (s + a)/(s + b).

    tustin:  s -> (2/dt)(z - 1)/(z + 1)
    zoh:     C(s) = K [1 + (a - b)/(s + b)], the first-order part sampled with a hold
    matched: zero exp(-a dt), pole exp(-b dt), DC gain K a / b kept
    """
    k, a, b = p.gain, p.zero, p.pole
    if method == "tustin":
        w = 2.0 / dt
        return k * (w + a) / (w + b), k * (a - w) / (w + b), (b - w) / (w + b)
    pole = math.exp(-b * dt)
    if method == "zoh":
        return k, k * ((a - b) / b * (1.0 - pole) - pole), -pole
    zero = math.exp(-a * dt)
    kd = k * a / b * (1.0 - pole) / (1.0 - zero)
    return kd, -kd * zero, -pole


class LagLeadFilter:
    """Discrete first-order filter u[k] = -C(z) y[k], one instance per actuator.

    The filter is direct-feedthrough: ``update(y_k)`` returns the force for sample k.

    Args:
        p: law parameters.
        dt: control period [s] (> 0).
        method: "tustin" (bilinear, default), "zoh" or "matched" (pole/zero matching).
        n: None for one scalar filter, or the number of actuators: ``update`` then takes
            and returns arrays of n values, each an independent filter (element by
            element the same arithmetic as the scalar filter).
    """

    def __init__(self, p: PrimaryControlParameters, dt: float, method: str = "tustin",
                 n: int | None = None) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ParameterError(f"control period dt = {dt!r}: expected a finite value > 0 s")
        if method not in DISCRETISATIONS:
            raise ParameterError(f"discretisation = {method!r}: expected one of {DISCRETISATIONS}")
        self.params, self.dt, self.method = p, dt, method
        self._b0, self._b1, self._a1 = discrete_coefficients(p, dt, method)
        self._y_prev = 0.0 if n is None else np.zeros(n)
        self._u_prev = 0.0 if n is None else np.zeros(n)

    @property
    def coefficients(self) -> tuple[float, float, float]:
        """(b0, b1, a1) of C(z) = (b0 + b1 z^-1)/(1 + a1 z^-1)."""
        return self._b0, self._b1, self._a1

    def reset(self, y0: float = 0.0) -> None:
        """Start at rest at displacement y0 [m] (steady state of the filter)."""
        dc = (self._b0 + self._b1) / (1.0 + self._a1)
        self._y_prev = y0
        self._u_prev = dc * y0

    def update(self, y):
        """Feed y_p[k] [m] (float, or array of n); return the force F_p[k] [N] = -C(z) y_p."""
        u = self._b0 * y + self._b1 * self._y_prev - self._a1 * self._u_prev
        self._y_prev, self._u_prev = y, u
        return -u

"""The two controllers as plain classes: sensor sample in, force commands out.

The nodes in ``*_node.py`` only wire these to topics. Both validate each sample (array
lengths, finite values) and raise :class:`SensorSampleError` naming what is wrong; the
node then answers nothing for that step, which the plant counts and handles.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from maglev_sim.constants import NOMINAL_AIR_GAP
from maglev_sim.finite import all_finite
from maglev_sim.parameters import ParameterError, PrimaryControlParameters, SecondaryControlParameters

from .estimators import PositionEstimator, VelocityIntegrator
from .lag_lead import LagLeadFilter
from .skyhook import clip_semi_active, skyhook_force


class SensorSampleError(ValueError):
    """A sensor sample cannot be used (wrong length, NaN/Inf)."""


def check_channel(name: str, values, expected_len: int) -> np.ndarray:
    """Return ``values`` as an array after checking its length and finiteness."""
    arr = np.asarray(values, dtype=float)
    if arr.shape != (expected_len,):
        raise SensorSampleError(f"{name}: expected {expected_len} value(s), got {arr.size}")
    if not all_finite(arr):
        raise SensorSampleError(f"{name}: contains NaN/Inf: {arr.tolist()}")
    return arr


def _check_period_and_count(control_period: float, count_name: str, count: int) -> None:
    """Both controllers: a finite control period > 0 s and at least one actuator."""
    if not (math.isfinite(control_period) and control_period > 0):
        raise ParameterError(f"control_period = {control_period!r}: expected a finite value > 0 s")
    if not isinstance(count, int) or count < 1:
        raise ParameterError(f"{count_name} = {count!r}: expected an integer >= 1")


@dataclass(frozen=True)
class PrimaryControllerConfig:
    """Primary controller settings (control law + estimator + discretisation)."""

    law: PrimaryControlParameters
    control_period: float = 1.0e-3      # [s]
    nominal_air_gap: float = NOMINAL_AIR_GAP  # [m]
    estimator: str = "gap_guideway"
    estimator_crossover_hz: float = 5.0  # [Hz] complementary estimator only
    discretisation: str = "tustin"
    n_magnets: int = 1

    def __post_init__(self) -> None:
        _check_period_and_count(self.control_period, "n_magnets", self.n_magnets)

    def as_dict(self) -> dict:
        return asdict(self)


class PrimaryController:
    """Lag-lead on the estimated y_p, one filter per magnet (``law`` is per magnet)."""

    def __init__(self, config: PrimaryControllerConfig) -> None:
        self.config = config
        n = config.n_magnets
        self.estimator = PositionEstimator(config.estimator, config.control_period,
                                           config.nominal_air_gap, n, config.estimator_crossover_hz)
        self.filter = LagLeadFilter(config.law, config.control_period, config.discretisation, n=n)

    def update(self, air_gap, magnet_acceleration, guideway_deflection) -> np.ndarray:
        """Force per magnet [N] for one sensor sample. Raises SensorSampleError."""
        n = self.config.n_magnets
        gap = check_channel("air_gap", air_gap, n)
        acc = check_channel("magnet_acceleration", magnet_acceleration, n)
        guide = check_channel("guideway_deflection", guideway_deflection, n)
        return self.filter.update(self.estimator.update(gap, guide, acc))


@dataclass(frozen=True)
class SecondaryControllerConfig:
    """Secondary (skyhook) controller settings."""

    law: SecondaryControlParameters
    control_period: float = 1.0e-3     # [s]
    nominal_air_gap: float = NOMINAL_AIR_GAP  # [m]
    semi_active: bool = False          # clip to what a passive damper can do
    velocity_washout_hz: float = 0.0   # [Hz]
    integrator: str = "rectangular"    # rectangular (mean accelerometer) | trapezoidal
    n_cars: int = 1
    n_magnets: int = 1                 # M * N: one secondary link (actuator) per magnet

    def __post_init__(self) -> None:
        _check_period_and_count(self.control_period, "n_cars", self.n_cars)
        _check_period_and_count(self.control_period, "n_magnets", self.n_magnets)
        if self.n_magnets % self.n_cars:
            raise ParameterError(f"n_magnets = {self.n_magnets} is not a multiple of n_cars = {self.n_cars}: "
                                 "expected the same number of magnets on every car")

    def as_dict(self) -> dict:
        return asdict(self)


class SecondaryController:
    """Skyhook per car on its integrated body accelerometer, acting through the car's N
    secondary links (each link 1/N of the car's force), optionally semi-active clipped
    per link on that link's relative velocity."""

    def __init__(self, config: SecondaryControllerConfig) -> None:
        self.config = config
        self.body_velocity = VelocityIntegrator(config.control_period, config.n_cars,
                                                config.velocity_washout_hz, config.integrator)
        per_car = config.n_magnets // config.n_cars
        self._car = np.repeat(np.arange(config.n_cars), per_car)   # car of each link (maglev_sim.consist)
        self.share = 1.0 / per_car        # each link's part of its car's force
        self._y_p_prev: np.ndarray | None = None

    def fresh(self) -> bool:
        """No sample seen yet."""
        return self._y_p_prev is None and self.body_velocity.at_rest

    def scalar_state(self) -> tuple[float, float | None]:
        """(integrated body velocity [m/s], last estimated magnet displacement [m] or None) of a
        1-car, 1-link controller on the rectangular integrator."""
        v = self.body_velocity.velocity
        if v.size != 1 or self.config.n_magnets != 1:
            raise ParameterError(f"scalar_state: the controller has {v.size} car(s) and {self.config.n_magnets} "
                                 "link(s), expected 1 and 1")
        return float(v[0]), None if self._y_p_prev is None else float(self._y_p_prev[0])

    def resume(self, body_velocity: float, y_p_prev: float | None) -> None:
        """Set the state of a 1-car, 1-link controller (a loop resumed from elsewhere):
        integrated body velocity [m/s], last estimated magnet displacement [m] or None."""
        self.body_velocity.set_velocity([body_velocity])
        self._y_p_prev = None if y_p_prev is None else np.array([y_p_prev])

    def update(self, body_acceleration, air_gap=None, guideway_deflection=None) -> np.ndarray:
        """Force per secondary link [N] on the body (reaction on the bogie). Raises SensorSampleError."""
        c = self.config
        acc = check_channel("body_acceleration", body_acceleration, c.n_cars)
        v_s = self.body_velocity.update(acc)
        force = skyhook_force(v_s, c.law.skyhook_damping)
        if self.share != 1.0:
            force = force * self.share
        force = force[self._car] if c.n_magnets != c.n_cars else force
        if c.semi_active:
            gap = check_channel("air_gap", air_gap, c.n_magnets)
            guide = check_channel("guideway_deflection", guideway_deflection, c.n_magnets)
            y_p = gap - c.nominal_air_gap + guide
            v_p = np.zeros_like(y_p) if self._y_p_prev is None else (y_p - self._y_p_prev) / c.control_period
            self._y_p_prev = y_p
            force = clip_semi_active(force, v_s[self._car] - v_p)
        return force

"""The two controllers as plain classes: sensor sample in, force commands out.

The nodes in ``*_node.py`` only wire these to topics. Both validate each sample (array
lengths, finite values) and raise :class:`SensorSampleError` naming what is wrong; the
node then answers nothing for that step, which the plant counts and handles.
"""
from __future__ import annotations

import math
from math import isfinite
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from maglev_sim.constants import NOMINAL_AIR_GAP
from maglev_sim.finite import all_finite
from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, SecondaryControlParameters,
                                   check_period)

from .estimators import PositionEstimator, VelocityIntegrator
from .lag_lead import LagLeadFilter
from .skyhook import clip_semi_active, skyhook_force


#: the secondary skyhook laws (SecondaryControllerConfig.skyhook): heave on each car's centre
#: velocity; with pitch, local per link or modal (heave + pitch gains)
SKYHOOKS = ("heave", "local", "modal")


def modal_share(link_levers) -> np.ndarray:
    """The modal skyhook's sharing rule: N x 2 matrix S taking a car's heave force F [N] and
    pitch moment M [N m] to its N link forces f = S [F; M], the least-norm forces with
    sum f = F and sum x_n f = M: S = A^T (A A^T)^-1, A = [1 ... 1; x_1 ... x_N] (x_n [m])."""
    x = np.asarray(link_levers, dtype=float)
    a = np.vstack([np.ones_like(x), x])
    return a.T @ np.linalg.inv(a @ a.T)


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
    check_period(control_period)
    if not isinstance(count, int) or count < 1:
        raise ParameterError(f"{count_name} = {count!r}: expected an integer >= 1")


@dataclass(frozen=True)
class PrimaryControllerConfig:
    """Primary controller settings (control law + estimator + discretisation)."""

    law: PrimaryControlParameters
    control_period: float               # [s] (the run's 1 / control_rate)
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

    def answer(self, sample: Any) -> np.ndarray:
        """Force per magnet [N] for a whole sensor sample (anything with the SuspensionSensors
        fields: the message, maglev_sim.plant.SensorSample, maglev_sim.cdr_wire.WireSensors)."""
        return self.update(sample.air_gap, sample.magnet_acceleration, sample.guideway_deflection)

    def reset(self) -> None:
        """Back to the state before the first sample (estimator and filter at rest)."""
        self.__init__(self.config)

    # the law's state between samples, for the repetitive state of a crossing (maglev_numeric.steady;
    # the loop-state protocol: docs/control-laws.md, "The repetitive state")
    linear = True

    def _loop_blocks(self) -> list[tuple[str, float]]:
        """(name, scale) of each per-magnet block: the lag-lead filter's memory and, with the
        complementary estimator, its position and velocity estimates."""
        blocks = [("lag_lead_input_previous", 1e-3), ("lag_lead_output_previous", abs(self.filter.coefficients[0])
                                                       * 1e-3 or 1.0)]
        if self.estimator.method == "complementary":
            blocks += [("estimator_position", 1e-3), ("estimator_velocity", 1e-2)]
        return blocks

    @property
    def LOOP_STATE(self) -> tuple[str, ...]:   # noqa: N802 (the protocol's name)
        """[m, N (, m, m/s)] per magnet."""
        n = self.config.n_magnets
        return tuple(f"{name}[{j}]" for name, _ in self._loop_blocks() for j in range(n))

    def loop_scales(self) -> list[float]:
        """A size of each state: 1 mm, the filter's answer to it, 1 cm/s."""
        return [scale for _, scale in self._loop_blocks() for _ in range(self.config.n_magnets)]

    def loop_state(self) -> list[float]:
        """The filter's last input [m] and output [N] per magnet (, the complementary
        estimator's position [m] and velocity [m/s] estimates), in LOOP_STATE order."""
        n = self.config.n_magnets
        f, e = self.filter, self.estimator
        parts = [np.broadcast_to(f._y_prev, (n,)), np.broadcast_to(f._u_prev, (n,))]
        if e.method == "complementary":
            parts += [e._y, e._v]
        return np.concatenate(parts).tolist()

    def set_loop_state(self, values) -> None:
        """Set what ``loop_state`` gives. Raises ParameterError (a wrong number of values)."""
        n = self.config.n_magnets
        z = np.asarray(values, dtype=float).ravel()
        if z.size != len(self._loop_blocks()) * n:
            raise ParameterError(f"{type(self).__name__} loop state: {z.size} values, expected "
                                 f"{len(self._loop_blocks()) * n} ({', '.join(self.LOOP_STATE)})")
        self.filter._y_prev, self.filter._u_prev = z[:n].copy(), z[n:2 * n].copy()
        if self.estimator.method == "complementary":
            self.estimator._y[:], self.estimator._v[:] = z[2 * n:3 * n], z[3 * n:]
            self.estimator._started = True


class _Channels(NamedTuple):
    """A sensor sample's channels without its step and stamp (what ``update`` is given)."""

    air_gap: Any
    magnet_acceleration: Any
    guideway_deflection: Any
    body_acceleration: Any


def scalar_channel(name: str, values) -> float:
    """The one value of a one-element channel after checking its length and finiteness
    (``check_channel`` for a single actuator, on a float)."""
    if type(values) is list and len(values) == 1 and isfinite(values[0]):
        return values[0]
    return float(check_channel(name, values, 1)[0])


class ScalarPrimaryController(PrimaryController):
    """The primary controller of one magnet with the gap/guideway estimator, on floats: the
    same arithmetic as ``PrimaryController`` in the same order (bit-identical), without
    one-element arrays; forces come as a one-element list. ``make_primary`` chooses it."""

    def __init__(self, config: PrimaryControllerConfig) -> None:
        if config.n_magnets != 1 or config.estimator != "gap_guideway":
            raise ParameterError("ScalarPrimaryController: expected one magnet and the gap_guideway estimator")
        super().__init__(config)
        self.filter = LagLeadFilter(config.law, config.control_period, config.discretisation)
        self._b0, self._b1, self._a1 = self.filter.coefficients
        self._y_prev = self._u_prev = 0.0   # the filter's state (LagLeadFilter.update's, on floats)
        self._g0 = config.nominal_air_gap

    def update(self, air_gap, magnet_acceleration, guideway_deflection) -> list[float]:
        return self.answer(_Channels(air_gap, magnet_acceleration, guideway_deflection, None))

    def answer(self, sample: Any) -> list[float]:
        air_gap, acc_p, guideway = sample.air_gap, sample.magnet_acceleration, sample.guideway_deflection
        try:
            (gap,), (acc,), (guide,) = air_gap, acc_p, guideway
        except (TypeError, ValueError):
            gap = acc = guide = math.nan   # not one value each: the checks below name the channel
        if not isfinite(gap + acc + guide):   # NaN/Inf (or the above, or a sum past the float range): say which
            gap = scalar_channel("air_gap", air_gap)
            scalar_channel("magnet_acceleration", acc_p)
            guide = scalar_channel("guideway_deflection", guideway)
        y = gap - self._g0 + guide   # the gap/guideway estimate of y_p (PositionEstimator's)
        u = self._b0 * y + self._b1 * self._y_prev - self._a1 * self._u_prev   # LagLeadFilter.update
        self._y_prev, self._u_prev = y, u
        return [-u]

    # the law's state between samples, for the repetitive state of a crossing (maglev_numeric.steady)
    LOOP_STATE = ("lag_lead_input_previous", "lag_lead_output_previous")   # [m, N]
    linear = True

    def loop_state(self) -> list[float]:
        """The lag-lead filter's memory (its last input y [m] and output u [N])."""
        return [self._y_prev, self._u_prev]

    def set_loop_state(self, values) -> None:
        self._y_prev, self._u_prev = (float(x) for x in values)

    def loop_scales(self) -> list[float]:
        """A size of each state [m, N]: 1 mm and the filter's answer to it (finite differences)."""
        return [1e-3, abs(self._b0) * 1e-3 or 1.0]


@dataclass(frozen=True)
class SecondaryControllerConfig:
    """Secondary (skyhook) controller settings."""

    law: SecondaryControlParameters
    control_period: float              # [s] (the run's 1 / control_rate)
    nominal_air_gap: float = NOMINAL_AIR_GAP  # [m]
    semi_active: bool = False          # clip to what a passive damper can do
    velocity_washout_hz: float = 0.0   # [Hz]
    integrator: str = "rectangular"    # rectangular (mean accelerometer) | trapezoidal
    n_cars: int = 1
    n_magnets: int = 1                 # M * N: one secondary link (actuator) per magnet
    skyhook: str = "heave"             # SKYHOOKS; local and modal read the pitch-rate gyro
    link_levers: tuple[float, ...] = ()   # x_n [m] of a car's N links ahead of its centre (local, modal)
    pitch_damping: float = 0.0         # c_theta [N m s/rad] per car (modal)

    def __post_init__(self) -> None:
        _check_period_and_count(self.control_period, "n_cars", self.n_cars)
        _check_period_and_count(self.control_period, "n_magnets", self.n_magnets)
        if self.n_magnets % self.n_cars:
            raise ParameterError(f"n_magnets = {self.n_magnets} is not a multiple of n_cars = {self.n_cars}: "
                                 "expected the same number of magnets on every car")
        if self.skyhook not in SKYHOOKS:
            raise ParameterError(f"skyhook = {self.skyhook!r}: expected one of {list(SKYHOOKS)}")
        if self.skyhook != "heave":
            per_car = self.n_magnets // self.n_cars
            levers = tuple(float(x) for x in self.link_levers)
            if len(levers) != per_car or len(set(levers)) < 2 or not all(map(isfinite, levers)):
                raise ParameterError(f"link_levers = {list(self.link_levers)} with skyhook = {self.skyhook!r}: "
                                     f"expected {per_car} finite positions [m] of a car's links ahead of its centre, "
                                     "at least two of them different")
            object.__setattr__(self, "link_levers", levers)
            if not (isfinite(self.pitch_damping) and self.pitch_damping >= 0):
                raise ParameterError(f"pitch_damping = {self.pitch_damping!r}: expected a finite value >= 0 N m s/rad")

    def as_dict(self) -> dict:
        return asdict(self)


class SecondaryController:
    """Skyhook per car on its integrated body accelerometer, acting through the car's N
    secondary links (each link 1/N of the car's force), optionally semi-active clipped
    per link on that link's relative velocity.

    With pitch (``skyhook`` local or modal) the body's pitch rate omega [rad/s] comes from the
    sample's ``pitch_rate`` gyro, its heave velocity v_s from the integrated accelerometer at
    its centre, and link n at x_n ahead of the centre:
        local  f_n = -(c_sky / N) (v_s + x_n omega)            (a skyhook at each link)
        modal  F = -c_sky v_s, M = -c_theta omega;  f = A^T (A A^T)^-1 [F; M],  A = [1 ... 1; x_1 ... x_N]
               (the least-norm link forces of that heave force and pitch moment)
    The semi-active clipping then acts on each link's v_s + x_n omega - v_p.
    """

    def __init__(self, config: SecondaryControllerConfig) -> None:
        self.config = config
        self.body_velocity = VelocityIntegrator(config.control_period, config.n_cars,
                                                config.velocity_washout_hz, config.integrator)
        per_car = config.n_magnets // config.n_cars
        self._car = np.repeat(np.arange(config.n_cars), per_car)   # car of each link (maglev_sim.consist)
        self.share = 1.0 / per_car        # each link's part of its car's force
        self._y_p_prev: np.ndarray | None = None
        self._pitch = config.skyhook != "heave"
        if self._pitch:
            x = np.asarray(config.link_levers)
            self._lever = np.tile(x, config.n_cars)                     # x_n of each link [m]
            self._modal_share = modal_share(x)                          # N x 2: [F, M] -> link forces

    def fresh(self) -> bool:
        """No sample seen yet."""
        return self._y_p_prev is None and self.body_velocity.at_rest

    def update(self, body_acceleration, air_gap=None, guideway_deflection=None, pitch_rate=None) -> np.ndarray:
        """Force per secondary link [N] on the body (reaction on the bogie). Raises SensorSampleError."""
        c = self.config
        acc = check_channel("body_acceleration", body_acceleration, c.n_cars)
        v_s = self.body_velocity.update(acc)
        if self._pitch:
            if pitch_rate is None:
                raise SensorSampleError(f"pitch_rate: none in the sample, expected {c.n_cars} value(s) (the "
                                        f"{c.skyhook} skyhook needs each car's pitch-rate gyro)")
            return self._pitch_forces(v_s, check_channel("pitch_rate", pitch_rate, c.n_cars), air_gap,
                                      guideway_deflection)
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

    def _pitch_forces(self, v_s: np.ndarray, omega: np.ndarray, air_gap, guideway_deflection) -> np.ndarray:
        """The local / modal skyhook's link forces [N] (class docstring)."""
        c = self.config
        v_link = v_s[self._car] + self._lever * omega[self._car]      # body velocity at each link [m/s]
        if c.skyhook == "local":
            force = -c.law.skyhook_damping * self.share * v_link
        else:
            modal = np.column_stack([-c.law.skyhook_damping * v_s, -c.pitch_damping * omega])   # M x 2
            force = (modal @ self._modal_share.T).reshape(-1)
        if c.semi_active:
            force = clip_semi_active(force, v_link - self._magnet_velocity(air_gap, guideway_deflection))
        return force

    def _magnet_velocity(self, air_gap, guideway_deflection) -> np.ndarray:
        """v_p per magnet [m/s]: the difference of the gap/guideway estimate of y_p (0 at the first sample)."""
        c = self.config
        gap = check_channel("air_gap", air_gap, c.n_magnets)
        guide = check_channel("guideway_deflection", guideway_deflection, c.n_magnets)
        y_p = gap - c.nominal_air_gap + guide
        v_p = np.zeros_like(y_p) if self._y_p_prev is None else (y_p - self._y_p_prev) / c.control_period
        self._y_p_prev = y_p
        return v_p

    def answer(self, sample: Any) -> np.ndarray:
        """Force per secondary link [N] for a whole sensor sample (see PrimaryController.answer)."""
        if self._pitch:
            return self.update(sample.body_acceleration, sample.air_gap, sample.guideway_deflection,
                               getattr(sample, "pitch_rate", None))
        return self.update(sample.body_acceleration, sample.air_gap, sample.guideway_deflection)

    def reset(self) -> None:
        """Back to the state before the first sample (velocity integrator at rest)."""
        self.__init__(self.config)

    # the law's state between samples, for the repetitive state of a crossing (maglev_numeric.steady;
    # the loop-state protocol: docs/control-laws.md, "The repetitive state")
    @property
    def linear(self) -> bool:
        """False for the semi-active (clipped) skyhook."""
        return not self.config.semi_active

    def _loop_blocks(self) -> list[tuple[str, int, float]]:
        """(name, size, scale): the integrated body velocity per car, the trapezoidal rule's last
        sample, semi-active the last magnet-position estimate per link."""
        c = self.config
        blocks = [("body_velocity", c.n_cars, 1e-2)]
        if self.body_velocity.method == "trapezoidal":
            blocks.append(("body_acceleration_previous", c.n_cars, 1e-2 / c.control_period))
        if c.semi_active:
            blocks.append(("magnet_position_previous", c.n_magnets, 1e-3))
        return blocks

    @property
    def LOOP_STATE(self) -> tuple[str, ...]:   # noqa: N802 (the protocol's name)
        """[m/s (, m/s^2) (, m)]."""
        return tuple(f"{name}[{i}]" for name, size, _ in self._loop_blocks() for i in range(size))

    def loop_scales(self) -> list[float]:
        """A size of each state: 1 cm/s, its change over one period, 1 mm."""
        return [scale for _, size, scale in self._loop_blocks() for _ in range(size)]

    def loop_state(self) -> list[float]:
        """The integrated body velocity per car [m/s] (, the trapezoidal rule's last body
        acceleration [m/s^2]) (, semi-active, the last magnet-position estimate per link [m];
        0 before the first sample), in LOOP_STATE order."""
        c, b = self.config, self.body_velocity
        parts = [b._v]
        if b.method == "trapezoidal":
            parts.append(np.zeros(c.n_cars) if b._a_prev is None else b._a_prev)
        if c.semi_active:
            parts.append(np.zeros(c.n_magnets) if self._y_p_prev is None else self._y_p_prev)
        return np.concatenate([np.asarray(p, dtype=float) for p in parts]).tolist()

    def set_loop_state(self, values) -> None:
        """Set what ``loop_state`` gives. Raises ParameterError (a wrong number of values)."""
        z = np.asarray(values, dtype=float).ravel()
        blocks = self._loop_blocks()
        if z.size != sum(size for _, size, _ in blocks):
            raise ParameterError(f"{type(self).__name__} loop state: {z.size} values, expected "
                                 f"{sum(size for _, size, _ in blocks)} ({', '.join(self.LOOP_STATE)})")
        i = 0
        for name, size, _ in blocks:
            v, i = z[i:i + size].copy(), i + size
            if name == "body_velocity":
                self.body_velocity._v = v
            elif name == "body_acceleration_previous":
                self.body_velocity._a_prev = v
            else:
                self._y_p_prev = v


class ScalarSecondaryController(SecondaryController):
    """The skyhook of one car on one link with the rectangular integrator, on floats: the
    same arithmetic as ``SecondaryController`` in the same order (bit-identical), forces as a
    one-element list. ``make_secondary`` chooses it."""

    def __init__(self, config: SecondaryControllerConfig) -> None:
        if config.n_cars != 1 or config.n_magnets != 1 or config.integrator != "rectangular":
            raise ParameterError("ScalarSecondaryController: expected one car, one link and the rectangular "
                                 "integrator")
        super().__init__(config)
        self._v = 0.0
        self._leak, self._dt = self.body_velocity.leak, self.body_velocity.dt
        self._c = config.law.skyhook_damping
        self._semi = config.semi_active
        self._yp_prev: float | None = None

    def fresh(self) -> bool:
        return self._yp_prev is None and self._v == 0.0

    def update(self, body_acceleration, air_gap=None, guideway_deflection=None) -> list[float]:
        return self.answer(_Channels(air_gap, None, guideway_deflection, body_acceleration))

    def answer(self, sample: Any) -> list[float]:
        body_acceleration = sample.body_acceleration
        try:
            (acc,) = body_acceleration
        except (TypeError, ValueError):
            acc = math.nan
        if not isfinite(acc):   # not one finite value: the check names what is wrong
            acc = scalar_channel("body_acceleration", body_acceleration)
        v = self._v = self._leak * self._v + self._dt * acc
        force = -self._c * v
        if self._semi:
            c = self.config
            gap = scalar_channel("air_gap", sample.air_gap)
            guide = scalar_channel("guideway_deflection", sample.guideway_deflection)
            y_p = gap - c.nominal_air_gap + guide
            v_p = 0.0 if self._yp_prev is None else (y_p - self._yp_prev) / c.control_period
            self._yp_prev = y_p
            if not force * (v - v_p) < 0.0:
                force = 0.0
        return [force]

    # the law's state between samples, for the repetitive state of a crossing (maglev_numeric.steady)
    @property
    def LOOP_STATE(self) -> tuple[str, ...]:   # [m/s] (, [m])
        return ("body_velocity", "magnet_position_previous") if self._semi else ("body_velocity",)

    @property
    def linear(self) -> bool:
        """False for the semi-active (clipped) skyhook."""
        return not self._semi

    def loop_state(self) -> list[float]:
        """The integrated body velocity [m/s] and, semi-active, the last magnet-position estimate
        [m] (0 before the first sample)."""
        if not self._semi:
            return [self._v]
        return [self._v, 0.0 if self._yp_prev is None else self._yp_prev]

    def set_loop_state(self, values) -> None:
        values = [float(x) for x in values]
        self._v = values[0]
        if self._semi:
            self._yp_prev = values[1]

    def loop_scales(self) -> list[float]:
        return [1e-2, 1e-3] if self._semi else [1e-2]

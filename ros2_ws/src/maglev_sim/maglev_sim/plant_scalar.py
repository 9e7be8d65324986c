"""The 2-DOF plant (one car, one magnet) on plain Python floats: ``Plant``'s interface, 10x less overhead.

With one magnet and one car every array of ``maglev_sim.plant.Plant`` has one element, and
a numpy call on it costs more in overhead than in arithmetic. :class:`ScalarPlant` is the
same plant (the same matrices, the same guideway-input blocks, the same update
``affine4``) stepping its four states as floats and handing out its channels as
one-element lists. Every value is the element-wise operation the array code performs, in
the same order, so the results are bit-identical to ``Plant`` (tests/test_parity.py and the numeric path's
bit-identity tests hold the two against each other).

``maglev_sim.plant_setup.build_loop`` chooses it when it applies (``applies``): one car
with one magnet on a rigid guideway, ideal actuators, ideal sensors, the mean
accelerometer and no fault schedule (sensor and actuator models and faults work on
arrays); every other run gets ``Plant``.
"""
from __future__ import annotations

from math import isfinite
from typing import Any

import numpy as np

from .finite import all_finite
from .plant import BLOCK_STEPS, Plant, PlantTruth, SensorSample, affine4
from .parameters import ParameterError

_new = tuple.__new__


def set_state(plant: Plant, attribute: str, value: Any) -> None:
    """Store a float plant's state (``attribute``: how it keeps it) and drop what was derived
    from the old one: the cached outputs, and the current step's channels once the plant is
    built (``_o`` exists). ScalarPlant and FlexibleScalarPlant's ``x`` setters."""
    setattr(plant, attribute, value)
    plant._cache_step = -1
    if hasattr(plant, "_o"):
        plant._refresh()


def applies(n_magnets: int, n_cars: int, flexible: bool, ideal_actuators: bool, ideal_sensors: bool,
            accelerometer: str, faults: bool) -> bool:
    """True if a run with these settings may use ScalarPlant."""
    return (n_magnets == 1 and n_cars == 1 and not flexible and ideal_actuators and ideal_sensors
            and accelerometer == "mean" and not faults)


class ScalarPlant(Plant):
    """Plant of one car on one magnet, rigid guideway, ideal actuators (see the module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not (self.scalar and self.ideal):
            raise ParameterError("ScalarPlant: expected one car, one magnet, a rigid guideway and ideal actuators")
        self._xs = [0.0, 0.0, 0.0, 0.0]               # y_p, y_s, v_p, v_s about equilibrium [m, m/s]
        self._vp_prev = self._vs_prev = 0.0           # velocities one step earlier (rest before t = 0)
        self._start = -2 * BLOCK_STEPS
        self._yi: list[float] = []
        self._dyi: list[float] = []
        self._out: list[list[float]] = []
        self._xu: list[list[float]] = []
        self._r = 0
        self._o: tuple[float, float, float, float, float, float] = (0.0,) * 6
        self._refresh()

    # the state as an array, for what reads it so (Plant.channel, tests)
    @property
    def x(self) -> np.ndarray:
        return np.array(self._xs)

    @x.setter
    def x(self, value: np.ndarray) -> None:
        set_state(self, "_xs", [float(v) for v in np.asarray(value, dtype=float).ravel()])

    def _refresh(self) -> None:
        """The current step's row of the input block and (y_i, dy_i, y_p, y_s, v_p, v_s) from the state."""
        k = self.step_index
        if not (self._start <= k < self._start + BLOCK_STEPS):
            start, b = self.input_block(k)
            self._start = start
            self._yi = b["y_i"][:, 0].tolist()
            self._dyi = b["dy_i"][:, 0].tolist()
            self._out = b["out_u"][:, :4].tolist()
            self._xu = b["x_u"].tolist()
        r = self._r = k - self._start
        o, x = self._out[r], self._xs
        self._o = (self._yi[r], self._dyi[r], x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3])

    def sense(self, accelerometer: str = "mean") -> SensorSample:
        if accelerometer != "mean":
            return super().sense(accelerometer)
        y_i, _, y_p, _, v_p, v_s = self._o
        T = self.period
        k = self.step_index
        # tuple.__new__: the named tuple without its Python-level constructor (the hot path)
        return _new(SensorSample, (k, k * T, [self.nominal_air_gap + y_p - y_i], [(v_p - self._vp_prev) / T],
                                   [(v_s - self._vs_prev) / T], [y_i], None))

    def truth(self) -> PlantTruth:
        y_i, dy_i, y_p, y_s, v_p, v_s = self._o
        return _new(PlantTruth, ([y_i], [dy_i], [y_p], [v_p], [y_s], [v_s], self.f_p, self.f_s, None, None, None))

    def max_displacement(self) -> float:
        x = self._xs
        return max(abs(x[0]), abs(x[1]))

    def advance(self, f_p_command: Any, f_s_command: Any) -> None:
        if len(f_p_command) != 1 or len(f_s_command) != 1:
            super()._check_command("primary", f_p_command)
            super()._check_command("secondary", f_s_command)
        fp, fs = f_p_command[0], f_s_command[0]
        if type(fp) is not float or type(fs) is not float:   # (a law on floats gives floats)
            fp, fs = float(fp), float(fs)
        if not isfinite(fp + fs) and not (isfinite(fp) and isfinite(fs)):   # (the sum: one test when finite)
            raise FloatingPointError(
                f"non-finite force command while advancing to step {self.step_index + 1} "
                f"(t = {self.time:.6f} s): f_p = {[fp]}, f_s = {[fs]}")
        o = self._o
        self._vp_prev, self._vs_prev = o[4], o[5]
        x = affine4(self._phi4, self._gf4, self._xs, self._xu[self._r], fp, fs)
        # a law's one-element list of floats is kept as it is (no copy: nothing changes it in place)
        self.f_p = self.f_p_cmd = f_p_command if type(f_p_command) is list and f_p_command[0] is fp else [fp]
        self.f_s = self.f_s_cmd = f_s_command if type(f_s_command) is list and f_s_command[0] is fs else [fs]
        if not isfinite(x[0] + x[1] + x[2] + x[3]) and not all(map(isfinite, x)):
            raise FloatingPointError(
                f"plant state is not finite at step {self.step_index + 1} (t = {self.time + self.period:.6f} s): "
                f"x = {x}, last forces f_p = {[fp]}, f_s = {[fs]}")
        self._xs = x
        k = self.step_index = self.step_index + 1
        r = k - self._start
        if r >= BLOCK_STEPS:   # the next input block (_refresh does the rest)
            self._refresh()
            return
        self._r = r
        o = self._out[r]
        self._o = (self._yi[r], self._dyi[r], x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3])

    # Plant's array path reads these: keep them true for channel('a_p') and friends
    def _now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._f_last = np.array([float(self.f_p[0]), float(self.f_s[0])])
        self._v_prev = (np.array([self._vp_prev]), np.array([self._vs_prev]))
        return super()._now()


assert all_finite  # (kept importable for callers that check vectors of this plant)

"""The 2-DOF plant (one car, one magnet) on the flexible guideway, stepping on floats.

The flexible guideway's step is a compiled kernel (maglev_sim.guideway_kernel); what is
left per step is the plant's own bookkeeping, and with one magnet and one car every numpy
call on a one-element array costs more than the arithmetic (the same reason as
maglev_sim.plant_scalar for the rigid guideway). :class:`FlexibleScalarPlant` is
``Plant`` with a beam, held (ideal) forces, ideal sensors and the mean accelerometer: it
calls the guideway's kernel directly on its state array (``FlexibleGuideway.step`` without
its argument handling: the same kernel, the same arrays, so the same numbers) and hands out
its channels as one-element lists, as ScalarPlant does.

``maglev_sim.plant_setup.build_loop`` chooses it when ``applies``; every other flexible
run gets ``Plant``.
"""
from __future__ import annotations

from math import isfinite
from typing import Any

import numpy as np

from .plant import BLOCK_STEPS, Plant, PlantTruth, SensorSample
from .parameters import ParameterError
from .plant_scalar import set_state

_new = tuple.__new__


def applies(n_magnets: int, n_cars: int, flexible: bool, ideal_actuators: bool, ideal_sensors: bool,
            accelerometer: str, faults: bool) -> bool:
    """True if a run with these settings may use FlexibleScalarPlant."""
    return (n_magnets == 1 and n_cars == 1 and flexible and ideal_actuators and ideal_sensors
            and accelerometer == "mean" and not faults)


class FlexibleScalarPlant(Plant):
    """Plant of one car on one magnet on a flexible guideway, ideal actuators (module docstring)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.beam is None or self.n_magnets != 1 or self.n_cars != 1 or not self.ideal:
            raise ParameterError("FlexibleScalarPlant: expected one car, one magnet, a flexible guideway and "
                                 "ideal actuators")
        g = self.beam
        self._sc = g._scheme(self.period, self.substeps)
        self._fpa = np.zeros(1)
        self._fsa = np.zeros(1)
        self._wbuf = np.zeros(1)                      # w and its rate under the magnet after a step
        self._ratebuf = np.zeros(1)
        self._entry = g.config.entry_time
        self._vp_prev = self._vs_prev = 0.0           # velocities one step earlier (rest before t = 0)
        self._start = -2 * BLOCK_STEPS
        self._o: tuple[float, ...] = (0.0,) * 7
        self._refresh()

    # the state: one array the kernel updates in place
    @property
    def x(self) -> np.ndarray:
        return self._xk

    @x.setter
    def x(self, value: np.ndarray) -> None:
        set_state(self, "_xk", np.array(value, dtype=float).ravel())

    def _refresh(self) -> None:
        """The current step's block row and (y_i, dy_i, y_p, y_s, v_p, v_s, w) from the state."""
        k = self.step_index
        if not (self._start <= k < self._start + BLOCK_STEPS):
            start, b = self.input_block(k)
            self._start = start
            self._blk = b
            self._yi = b["y_i"][:, 0].tolist()
            self._dyi = b["dy_i"][:, 0].tolist()
            self._out = b["out_u"][:, :4].tolist()
        self._outputs(self._xk.tolist())

    def _outputs(self, x: list[float]) -> None:
        r = self.step_index - self._start
        w, rate, _ = self.beam._outputs(self.step_index * self.period)
        w0, rate0 = float(w[0]), float(rate[0])
        o = self._out[r]
        self._o = (self._yi[r] + w0, self._dyi[r] + rate0, x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3], w0)

    def sense(self, accelerometer: str = "mean") -> SensorSample:
        if accelerometer != "mean":
            return super().sense(accelerometer)
        y_i, _, y_p, _, v_p, v_s, _ = self._o
        T = self.period
        k = self.step_index
        return _new(SensorSample, (k, k * T, [self.nominal_air_gap + y_p - y_i], [(v_p - self._vp_prev) / T],
                                   [(v_s - self._vs_prev) / T], [y_i]))

    def truth(self) -> PlantTruth:
        y_i, dy_i, y_p, y_s, v_p, v_s, w = self._o
        return _new(PlantTruth, ([y_i], [dy_i], [y_p], [v_p], [y_s], [v_s], self.f_p, self.f_s, [w]))

    def max_displacement(self) -> float:
        x = self._xk
        return max(abs(float(x[0])), abs(float(x[1])))

    def advance(self, f_p_command: Any, f_s_command: Any) -> None:
        if len(f_p_command) != 1 or len(f_s_command) != 1:
            super()._check_command("primary", f_p_command)
            super()._check_command("secondary", f_s_command)
        fp, fs = float(f_p_command[0]), float(f_s_command[0])
        k = self.step_index
        if not isfinite(fp + fs) and not (isfinite(fp) and isfinite(fs)):
            raise FloatingPointError(
                f"non-finite force command while advancing to step {k + 1} "
                f"(t = {self.time:.6f} s): f_p = {[fp]}, f_s = {[fs]}")
        o = self._o
        self._vp_prev, self._vs_prev = o[4], o[5]
        b, r = self._blk, k - self._start
        r1 = b["y_i"][r + 1] if r + 1 < BLOCK_STEPS else self.guideway.sample(self.time + self.period)[0]
        self._fpa[0], self._fsa[0] = fp, fs
        T = self.period
        self.beam._step_held(self._sc, self._xk, k * T, (k + 1) * T, b["y_mid"][r], b["y_i"][r], r1, self._fpa,
                             self._fsa, self._wbuf, self._ratebuf)
        x = self._xk.tolist()
        self.f_p = self.f_p_cmd = [fp]
        self.f_s = self.f_s_cmd = [fs]
        if not isfinite(x[0] + x[1] + x[2] + x[3]) and not all(map(isfinite, x)):
            raise FloatingPointError(
                f"plant state is not finite at step {k + 1} (t = {self.time + self.period:.6f} s): "
                f"x = {x}, last forces f_p = {[fp]}, f_s = {[fs]}")
        self.step_index = k + 1
        if k + 1 - self._start >= BLOCK_STEPS:
            self._refresh()
        else:
            w0, rate0 = float(self._wbuf[0]), float(self._ratebuf[0])
            r += 1
            o = self._out[r]
            self._o = (self._yi[r] + w0, self._dyi[r] + rate0, x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3], w0)

    # the loop's state at a sample, for the repetitive state of a crossing (maglev_numeric.steady)
    LOOP_STATE = ("y_p", "y_s", "v_p", "v_s", "v_p_previous", "v_s_previous")   # [m, m, m/s, m/s, m/s, m/s]
    linear = True

    def loop_scales(self) -> list[float]:
        """A size of each state (1 mm, 1 cm/s): the finite differences' steps, the residual's units."""
        return [1e-3, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2]

    def loop_state(self) -> list[float]:
        """The vehicle's state and the velocities one sample earlier (the mean accelerometer's
        memory), in LOOP_STATE order; the beams are not in it (their own arrays)."""
        return self._xk.tolist() + [self._vp_prev, self._vs_prev]

    def set_loop_state(self, values: Any) -> None:
        """Set what ``loop_state`` gives (the beams untouched); the outputs follow."""
        v = [float(x) for x in values]
        if len(v) != len(self.LOOP_STATE):
            raise ParameterError(f"FlexibleScalarPlant state: {len(v)} values, expected {len(self.LOOP_STATE)} "
                                 f"({', '.join(self.LOOP_STATE)})")
        self._vp_prev, self._vs_prev = v[4], v[5]
        self.x = v[:4]

    def advance_partial(self, f_p_command: Any, f_s_command: Any, duration: float) -> None:
        """Advance vehicle and beams over ``duration`` [s] (0 < duration < period) from the
        current step with held forces, exactly as a period is stepped (the same kernel, the
        same substeps per step): the last, partial period of a span time that is not a whole
        number of periods. The plant is left between samples (its step index unchanged): only
        ``loop_state`` and the beams are meaningful afterwards."""
        if not 0.0 < duration < self.period:
            raise ParameterError(f"advance_partial: duration = {duration!r} s, expected 0 < duration < "
                                 f"{self.period:g} s (the control period)")
        k, S = self.step_index, self.substeps
        t0 = k * self.period
        o = self._o
        self._fpa[0], self._fsa[0] = float(f_p_command[0]), float(f_s_command[0])
        r_mid = self.guideway.sample((t0 + (np.arange(S) + 0.5) * duration / S)[:, None])[0].reshape(S, -1)
        r0, r1 = self.guideway.sample(t0)[0], self.guideway.sample(t0 + duration)[0]
        sc = self.beam._schemes.get((duration, S)) or self.beam._scheme(duration, S)
        self.beam._step_held(sc, self._xk, t0, t0 + duration, np.ascontiguousarray(r_mid),
                             np.ascontiguousarray(r0), np.ascontiguousarray(r1), self._fpa, self._fsa, self._wbuf,
                             self._ratebuf)
        self._vp_prev, self._vs_prev = o[4], o[5]

    # Plant's array path reads these: keep them true for channel('a_p') and friends
    def _now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._f_last = np.array([float(self.f_p[0]), float(self.f_s[0])])
        self._v_prev = (np.array([self._vp_prev]), np.array([self._vs_prev]))
        return super()._now()

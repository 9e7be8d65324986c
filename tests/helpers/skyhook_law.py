"""The heave skyhook as a plug-in law (docs/control-laws.md), for tests/test_steady_consist.py:
per car v = v + T a_s (the integrated mean body accelerometer [m/s]), per link f = -(c_sky / N) v
[N]. ``SkyhookLaw`` implements the loop-state protocol (its state: v per car), so steady: exact
accepts it; ``SkyhookLawWithoutState`` is the same law without it."""
from __future__ import annotations

import numpy as np


class SkyhookLawWithoutState:
    """f_link = -(c_sky / N) v_car (module docstring)."""

    PARAMETERS = {"c_sky": (0.0, "skyhook damping per car [N s/m]")}

    def __init__(self, context, params: dict) -> None:
        self.period, self.cars, self.per_car = context.control_period, context.n_cars, context.magnets_per_car
        self.c_sky = params["c_sky"]
        self.velocity = np.zeros(self.cars)

    def reset(self) -> None:
        self.velocity = np.zeros(self.cars)

    def update(self, sample) -> np.ndarray:
        self.velocity = self.velocity + self.period * sample.body_acceleration
        return np.repeat(-self.c_sky * self.velocity / self.per_car, self.per_car)


class SkyhookLaw(SkyhookLawWithoutState):
    """The same law with the loop-state protocol (maglev_numeric.steady)."""

    linear = True

    @property
    def LOOP_STATE(self) -> tuple[str, ...]:   # noqa: N802 (the protocol's name)
        return tuple(f"body_velocity[{i}]" for i in range(self.cars))

    def loop_scales(self) -> list[float]:
        return [1e-2] * self.cars   # [m/s]

    def loop_state(self) -> list[float]:
        return self.velocity.tolist()

    def set_loop_state(self, values) -> None:
        self.velocity = np.array(values, dtype=float)

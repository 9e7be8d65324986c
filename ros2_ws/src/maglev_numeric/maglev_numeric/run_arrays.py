"""A numeric run's output in memory: one row per step (no bag needed; what sweeps read).

:class:`StateArrays` holds the ground truth after each completed step (the /maglev/state
fields, maglev_sim.step_batch.STATE_ARRAYS, plus the loop statuses and, on a flexible
guideway, the beam's), :class:`SensorArrays` each step's sensor sample (the
SuspensionSensors channels, maglev_sim.sensors.CHANNELS). The step objects are kept for
``CHUNK`` steps and then moved into the preallocated arrays field by field (one numpy
conversion per field and chunk instead of one per value and step).
"""
from __future__ import annotations

from itertools import chain
from operator import attrgetter
from typing import Any, Callable

import numpy as np

from maglev_sim.loop import SensorSample, StepRecord
from maglev_sim.sensors import CHANNELS
from maglev_sim.step_batch import STATE_ARRAYS

CHUNK = 1024   # steps kept as objects before they go into the arrays
#: PlantTruth attribute of each state array that comes from the truth (the others: the commands)
_TRUTH = {"guideway_displacement": "y_i", "guideway_velocity": "dy_i", "primary_displacement": "y_p",
          "primary_velocity": "v_p", "secondary_displacement": "y_s", "secondary_velocity": "v_s",
          "primary_force": "f_p", "secondary_force": "f_s"}
_COMMANDS = {"primary_force_command": "f_p_command", "secondary_force_command": "f_s_command"}


class _Rows:
    """Preallocated arrays, filled a chunk of step objects at a time by ``getters``."""

    def __init__(self, arrays: dict[str, np.ndarray], getters: dict[str, Callable[[Any], Any]]) -> None:
        self.arrays = arrays
        self.getters = getters
        self.count = 0               # rows in the arrays
        self._pending: list[Any] = []
        self.keep = self._pending.append

    def flush(self) -> None:
        items = self._pending
        if not items:
            return
        i, n = self.count, len(items)
        self._derived(i, n, items)
        for name, get in self.getters.items():
            target = self.arrays[name][i:i + n]
            values = list(map(get, items))
            first = values[0]
            if type(first) is list:     # a law or plant on floats: one flat conversion
                target[...] = np.fromiter(chain.from_iterable(values), float, n * len(first)).reshape(target.shape)
            elif isinstance(first, np.ndarray):
                target[...] = np.stack(values).reshape(target.shape) if first.ndim else np.asarray(values)
            else:
                target[...] = np.fromiter(values, target.dtype, n) if target.ndim == 1 else values
        items.clear()
        self.count += n

    def _derived(self, i: int, n: int, items: list[Any]) -> None:
        """Fields computed from the items as a whole (none here)."""

    def trimmed(self) -> dict[str, np.ndarray]:
        self.flush()
        return {k: v[:self.count] for k, v in self.arrays.items()}


class StateArrays(_Rows):
    """Ground truth after each completed step; arrays (steps, width).

    Args:
        n_magnets, n_cars, n_steps: the consist's M*N and M, the planned steps.
        n_spans: spans of a flexible guideway's line (0: rigid).
        period: control period T [s] (the state after step k is at (k + 1) T).
    """

    def __init__(self, n_magnets: int, n_cars: int, n_steps: int, n_spans: int = 0, period: float = 0.0) -> None:
        self.n_spans = n_spans
        width = {"magnet": n_magnets, "car": n_cars, "link": n_magnets}
        arrays: dict[str, np.ndarray] = {"step": np.zeros(n_steps, dtype=np.int64), "time": np.zeros(n_steps)}
        arrays.update({name: np.zeros((n_steps, width[kind])) for name, kind in STATE_ARRAYS})
        self.period = period
        getters: dict[str, Callable[[Any], Any]] = {}
        getters.update({name: attrgetter(f"truth.{attr}") for name, attr in _TRUTH.items()})
        getters.update({name: attrgetter(attr) for name, attr in _COMMANDS.items()})
        if n_spans:
            arrays["beam_deflection"] = np.zeros((n_steps, n_magnets))
            arrays["midspan_deflection_all"] = np.zeros((n_steps, n_spans))
            arrays["front_position"] = np.zeros(n_steps)
            getters["beam_deflection"] = attrgetter("truth.beam_deflection")
            getters["midspan_deflection_all"] = attrgetter("guideway.midspan")
            getters["front_position"] = attrgetter("guideway.front_position")
        arrays["primary_status"] = np.zeros(n_steps, dtype=np.uint8)
        arrays["secondary_status"] = np.zeros(n_steps, dtype=np.uint8)
        super().__init__(arrays, getters)

    def _derived(self, i: int, n: int, items: list[Any]) -> None:
        """step, time and the statuses of rows i..i+n (the state after step k: k + 1, (k + 1) T)."""
        a = self.arrays
        step = np.fromiter(map(attrgetter("step"), items), np.int64, n) + 1
        a["step"][i:i + n] = step
        a["time"][i:i + n] = step * self.period
        statuses = np.array(list(map(attrgetter("statuses"), items)), dtype=np.uint8).reshape(n, 2)
        a["primary_status"][i:i + n] = statuses[:, 0]
        a["secondary_status"][i:i + n] = statuses[:, 1]

    def add(self, rec: StepRecord) -> None:
        """Step ``rec.step`` done (its record: the state after it)."""
        self.keep(rec)
        if len(self._pending) >= CHUNK:
            self.flush()


class SensorArrays(_Rows):
    """Each step's sensor sample (as sent to the controllers); arrays (steps, width)."""

    def __init__(self, n_steps: int, n_magnets: int, n_cars: int) -> None:
        width = {"body_acceleration": n_cars}
        arrays: dict[str, np.ndarray] = {"step": np.zeros(n_steps, dtype=np.int64), "time": np.zeros(n_steps)}
        arrays.update({ch: np.zeros((n_steps, width.get(ch, n_magnets))) for ch in CHANNELS})
        super().__init__(arrays, {name: attrgetter(name) for name in arrays})

    def add(self, s: SensorSample) -> None:
        self.keep(s)
        if len(self._pending) >= CHUNK:
            self.flush()

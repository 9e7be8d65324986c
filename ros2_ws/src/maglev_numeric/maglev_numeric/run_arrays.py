"""A numeric run's output in memory: one row per step (no bag needed; what sweeps read).

:class:`StateArrays` holds the ground truth after each completed step (the /maglev/state
fields, maglev_sim.step_batch.STATE_ARRAYS, plus the loop statuses and, on a flexible
guideway, the beam's; the rest of the loop status and the loaded spans beside them, for the bag), :class:`SensorArrays` each step's sensor sample (the
SuspensionSensors channels, maglev_sim.sensors.CHANNELS). The step records and samples
(named tuples) are kept for ``CHUNK`` steps, then transposed and moved into the
preallocated arrays field by field: one numpy conversion per field and chunk instead of
one per value and step.
"""
from __future__ import annotations

from itertools import chain
from typing import Any, Sequence

import numpy as np

from maglev_sim.loop import StepRecord
from maglev_sim.plant import PlantTruth, SensorSample
from maglev_sim.sensors import CHANNELS
from maglev_sim.step_batch import STATE_ARRAYS

CHUNK = 1024   # steps kept as objects before they go into the arrays
#: the PlantTruth field of each state array that comes from the truth (the others: the commands)
_TRUTH = {"guideway_displacement": "y_i", "guideway_velocity": "dy_i", "primary_displacement": "y_p",
          "primary_velocity": "v_p", "secondary_displacement": "y_s", "secondary_velocity": "v_s",
          "primary_force": "f_p", "secondary_force": "f_s"}
_COMMANDS = {"primary_force_command": "f_p_command", "secondary_force_command": "f_s_command"}
_STATUS_VALUES = ("primary_round_trip", "secondary_round_trip", "step_wall_time", "deadline_missed")
_RECORD = StepRecord._fields
_TRUTH_FIELDS = PlantTruth._fields
_SAMPLE = SensorSample._fields


def _fill(target: np.ndarray, values: Sequence[Any]) -> None:
    """Rows of per-step vectors (lists of floats, or arrays) into ``target`` (n, width)."""
    first = values[0]
    if type(first) is list:     # a law or plant on floats: one flat conversion
        if len(first) == 1 and target.shape[1:] == (1,):   # one value per step (the 2-DOF): 2x faster
            target[:, 0] = [v[0] for v in values]
        else:
            target[...] = np.fromiter(chain.from_iterable(values), float, target.size).reshape(target.shape)
    elif isinstance(first, np.ndarray) and first.ndim:
        target[...] = np.stack(values).reshape(target.shape)
    else:
        target[...] = np.asarray(values, dtype=target.dtype).reshape(target.shape)


class _Rows:
    """Preallocated arrays filled a chunk of named tuples at a time."""

    def __init__(self, arrays: dict[str, np.ndarray]) -> None:
        self.arrays = arrays
        self.count = 0               # rows in the arrays
        self._pending: list[Any] = []

    def flush(self) -> None:
        items = self._pending
        if not items:
            return
        i, n = self.count, len(items)
        self._store(i, n, list(zip(*items)))
        items.clear()
        self.count += n

    def _store(self, i: int, n: int, columns: list[tuple]) -> None:   # pragma: no cover - abstract
        raise NotImplementedError

    def trimmed(self) -> dict[str, np.ndarray]:
        self.flush()
        return {k: v[:self.count] for k, v in self.arrays.items()}


class StateArrays(_Rows):
    """Ground truth after each completed step; arrays (steps, width).

    Args:
        n_magnets, n_cars, n_steps: the consist's M*N and M, the planned steps.
        n_spans: spans of a flexible guideway's line (0: rigid).
        period: control period T [s] (the state after step k is at (k + 1) T).
        pitch: the car bodies pitch: also ``pitch`` [rad] and ``pitch_rate`` [rad/s] per car
            (nose-up positive; maglev_sim.vehicle), from the truth's theta and omega.
    """

    def __init__(self, n_magnets: int, n_cars: int, n_steps: int, n_spans: int = 0, period: float = 0.0,
                 pitch: bool = False) -> None:
        self.n_spans = n_spans
        self.pitch = pitch
        self.period = period
        width = {"magnet": n_magnets, "car": n_cars, "link": n_magnets}
        arrays: dict[str, np.ndarray] = {"step": np.zeros(n_steps, dtype=np.int64), "time": np.zeros(n_steps)}
        arrays.update({name: np.zeros((n_steps, width[kind])) for name, kind in STATE_ARRAYS})
        if pitch:
            arrays["pitch"] = np.zeros((n_steps, n_cars))
            arrays["pitch_rate"] = np.zeros((n_steps, n_cars))
        if n_spans:
            arrays["beam_deflection"] = np.zeros((n_steps, n_magnets))
            arrays["midspan_deflection_all"] = np.zeros((n_steps, n_spans))
            arrays["front_position"] = np.zeros(n_steps)
        arrays["primary_status"] = np.zeros(n_steps, dtype=np.uint8)
        arrays["secondary_status"] = np.zeros(n_steps, dtype=np.uint8)
        #: the rest of each step's loop status (LoopStatus; for the bag, not in ``trimmed()``: the
        #: numeric path has no wall clock, so round trips and cycle times are NaN)
        self.loop_status = {name: np.zeros(n_steps, dtype=np.bool_ if name == "deadline_missed" else np.float64)
                            for name in _STATUS_VALUES}
        #: each step's loaded spans (flexible guideway; ragged, so a list of arrays; for the bag)
        self.loaded_spans: list[np.ndarray] = []
        super().__init__(arrays)

    def add(self, rec: StepRecord) -> None:
        """Step ``rec.step`` done (its record: the state after it)."""
        pending = self._pending
        pending.append(rec)
        if len(pending) >= CHUNK:
            self.flush()

    def _store(self, i: int, n: int, columns: list[tuple]) -> None:
        a, rows = self.arrays, slice(i, i + n)
        col = dict(zip(_RECORD, columns))
        step = np.fromiter(col["step"], np.int64, n) + 1          # the state after step k: k + 1, (k + 1) T
        a["step"][rows] = step
        a["time"][rows] = step * self.period
        statuses = np.array(col["statuses"], dtype=np.uint8).reshape(n, 2)
        a["primary_status"][rows], a["secondary_status"][rows] = statuses[:, 0], statuses[:, 1]
        trips, st = np.array(col["round_trips"], dtype=np.float64).reshape(n, 2), self.loop_status
        st["primary_round_trip"][rows], st["secondary_round_trip"][rows] = trips[:, 0], trips[:, 1]
        st["step_wall_time"][rows] = col["wall_time"]
        st["deadline_missed"][rows] = col["deadline_missed"]
        truth = dict(zip(_TRUTH_FIELDS, zip(*col["truth"])))
        for name, field in _TRUTH.items():
            _fill(a[name][rows], truth[field])
        for name, field in _COMMANDS.items():
            _fill(a[name][rows], col[field])
        if self.pitch:
            _fill(a["pitch"][rows], truth["theta"])
            _fill(a["pitch_rate"][rows], truth["omega"])
        if self.n_spans:
            _fill(a["beam_deflection"][rows], truth["beam_deflection"])
            snapshots = col["guideway"]
            _fill(a["midspan_deflection_all"][rows], [g.midspan for g in snapshots])
            a["front_position"][rows] = [g.front_position for g in snapshots]
            self.loaded_spans.extend(g.spans for g in snapshots)


class SensorArrays(_Rows):
    """Each step's sensor sample (as sent to the controllers); arrays (steps, width); with
    ``pitch`` also each car's ``pitch_rate`` gyro [rad/s] and ``body_acceleration_front`` / ``_rear``
    [m/s^2] (the accelerometers at the body's ends)."""

    def __init__(self, n_steps: int, n_magnets: int, n_cars: int, pitch: bool = False) -> None:
        width = {"body_acceleration": n_cars}
        arrays: dict[str, np.ndarray] = {"step": np.zeros(n_steps, dtype=np.int64), "time": np.zeros(n_steps)}
        arrays.update({ch: np.zeros((n_steps, width.get(ch, n_magnets))) for ch in CHANNELS})
        if pitch:   # the gyro and the body's end accelerometers (BodyPitchSensors)
            for name in ("pitch_rate", "body_acceleration_front", "body_acceleration_rear"):
                arrays[name] = np.zeros((n_steps, n_cars))
        super().__init__(arrays)

    def add(self, s: SensorSample) -> None:
        pending = self._pending
        pending.append(s)
        if len(pending) >= CHUNK:
            self.flush()

    def _store(self, i: int, n: int, columns: list[tuple]) -> None:
        rows = slice(i, i + n)
        for name, values in zip(_SAMPLE, columns):
            if name in self.arrays:   # pitch_rate, the end accelerometers: with pitch only
                _fill(self.arrays[name][rows], values)

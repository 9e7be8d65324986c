"""The consist: how many cars, how many magnets per car, where they sit, how cars couple.

One description used by every layer (parameters, plant, sensors, messages, controllers,
analysis, report). Section 2.2 of the study (Eqs. 1-12, Figs. 1-2): M cars, each carried
by N magnets (bogies) through N secondary links; neighbouring car bodies coupled by an
intercar spring k_v and damper c_v. M = N = 1 is the 2-DOF vehicle of Section 3.

Indexing (the one convention of every per-magnet / per-car array in the project):
    magnet index  j = i * N + n   for car i = 0..M-1 (front to rear), magnet n = 0..N-1
                                  of that car (front to rear)
    car index     i = 0..M-1
    link index    = magnet index (secondary link j joins magnet j to its car)
Positions are distances behind the train's front [m]; magnet j sees the guideway input
``offset_j / speed`` seconds after the front magnet (offsets are measured from the
front-most magnet, so the first magnet has offset 0 and delay 0).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .parameters import ParameterError, short_repr


def default_magnet_positions(magnets_per_car: int, car_length: float) -> tuple[float, ...]:
    """Magnets spread evenly along a car: centre of each of N equal segments [m from car front]."""
    return tuple((n + 0.5) * car_length / magnets_per_car for n in range(magnets_per_car))


@dataclass(frozen=True)
class Consist:
    """M cars x N magnets.

    Attributes:
        n_cars: M >= 1.
        magnets_per_car: N >= 1.
        car_length: distance from one car's front to the next car's front [m] (> 0).
        magnet_positions: N distances of each magnet behind its car's front [m], each in
            [0, car_length]; empty means evenly spread (``default_magnet_positions``).
        intercar_stiffness: k_v [N/m] between neighbouring car bodies (>= 0).
        intercar_damping: c_v [N s/m] between neighbouring car bodies (>= 0).
        pitch: each car body also pitches about its centre of mass (maglev_sim.vehicle;
            needs N >= 2 magnets at two or more positions).
        body_length: l_b, the car body's length [m] (> 0 with ``pitch``): its ends, where the
            intercar coupling acts and the end accelerations are taken, lie l_b/2 ahead of and
            behind its centre of mass, which sits car_length/2 behind the car's front.
        pitch_inertia: J [kg m^2] of a car body about its centre of mass (0: a uniform body's
            m_s l_b^2 / 12, ``maglev_sim.vehicle.pitch_inertia``).
    """

    n_cars: int = 1
    magnets_per_car: int = 1
    car_length: float = 25.0
    magnet_positions: tuple[float, ...] = field(default_factory=tuple)
    intercar_stiffness: float = 0.0
    intercar_damping: float = 0.0
    pitch: bool = False
    body_length: float = 0.0
    pitch_inertia: float = 0.0

    def __post_init__(self) -> None:
        for name in ("n_cars", "magnets_per_car"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ParameterError(f"consist.{name} = {short_repr(value)}: expected an integer >= 1")
        if not isinstance(self.pitch, bool):
            raise ParameterError(f"consist.pitch = {short_repr(self.pitch)}: expected true or false")
        for name in ("car_length", "intercar_stiffness", "intercar_damping", "body_length", "pitch_inertia"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"consist.{name} = {short_repr(value)}: expected a finite number")
            object.__setattr__(self, name, float(value))
        if self.car_length <= 0:
            raise ParameterError(f"consist.car_length = {short_repr(self.car_length)}: expected > 0 m")
        for name in ("intercar_stiffness", "intercar_damping", "body_length", "pitch_inertia"):
            if getattr(self, name) < 0:
                raise ParameterError(f"consist.{name} = {getattr(self, name)!r}: expected >= 0")
        positions = tuple(self.magnet_positions) if self.magnet_positions is not None else ()
        if not positions:
            positions = default_magnet_positions(self.magnets_per_car, self.car_length)
        try:
            positions = tuple(float(p) for p in positions)
        except (TypeError, ValueError):
            raise ParameterError(f"consist.magnet_positions = {short_repr(self.magnet_positions)}: "
                                 "expected a list of numbers [m]") from None
        if len(positions) != self.magnets_per_car:
            raise ParameterError(f"consist.magnet_positions has {len(positions)} value(s) but "
                                 f"magnets_per_car = {self.magnets_per_car}: expected one position per "
                                 "magnet of a car (or none for evenly spread magnets)")
        if not all(math.isfinite(p) and 0.0 <= p <= self.car_length for p in positions):
            raise ParameterError(f"consist.magnet_positions = {list(positions)}: expected values in "
                                 f"[0, car_length = {self.car_length}] m")
        object.__setattr__(self, "magnet_positions", positions)
        if self.pitch:
            if self.magnets_per_car < 2:
                raise ParameterError(f"pitch with magnets_per_car = {self.magnets_per_car}: expected at least 2 "
                                     "magnets per car (on one magnet the car body's pitch is unsupported)")
            if len(set(positions)) < 2:
                raise ParameterError(f"pitch with every magnet at {positions[0]} m behind the car's front: expected "
                                     "magnets at two or more positions (else the car body's pitch is unsupported)")
            if self.body_length <= 0:
                raise ParameterError(f"consist.body_length = {short_repr(self.body_length)} with pitch: expected "
                                     "the car body's length > 0 m")

    # ----------------------------------------------------------------- derived indexing
    @property
    def n_magnets(self) -> int:
        """M * N: length of every per-magnet (and per-link) array."""
        return self.n_cars * self.magnets_per_car

    @property
    def magnet_car(self) -> np.ndarray:
        """Car index of each magnet (length M*N)."""
        return np.repeat(np.arange(self.n_cars), self.magnets_per_car)

    @property
    def magnet_positions_along_train(self) -> np.ndarray:
        """Distance of each magnet behind the train's front [m] (length M*N)."""
        car = self.magnet_car
        return car * self.car_length + np.tile(np.asarray(self.magnet_positions), self.n_cars)

    @property
    def magnet_offsets(self) -> np.ndarray:
        """Distance of each magnet behind the front-most magnet [m] (first entry 0)."""
        x = self.magnet_positions_along_train
        return x - float(np.min(x))

    @property
    def link_levers(self) -> np.ndarray:
        """x_n of each secondary link (length M*N) [m]: its distance ahead of its car body's
        centre of mass (car_length/2 behind the car's front), forward positive; link j moves
        with y_s + x_j theta of its car (pitch, maglev_sim.vehicle)."""
        return np.tile(0.5 * self.car_length - np.asarray(self.magnet_positions), self.n_cars)

    def magnet_label(self, j: int) -> str:
        """'car i magnet n' label of magnet j (1-based for people)."""
        return f"car {j // self.magnets_per_car + 1} magnet {j % self.magnets_per_car + 1}"

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["magnet_positions"] = list(self.magnet_positions)
        return out

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], where: str = "consist") -> "Consist":
        known = {"n_cars", "magnets_per_car", "car_length", "magnet_positions", "intercar_stiffness",
                 "intercar_damping", "pitch", "body_length", "pitch_inertia"}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ParameterError(f"{where}: unknown key(s) {unknown}; expected some of {sorted(known)}")
        kwargs = dict(values)
        if "magnet_positions" in kwargs:
            kwargs["magnet_positions"] = tuple(kwargs["magnet_positions"] or ())
        return cls(**kwargs)


def check_array(name: str, values: Sequence[float] | np.ndarray, expected: int, what: str) -> np.ndarray:
    """``values`` as a float array of length ``expected`` (one per ``what``), or ParameterError."""
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.size != expected:
        raise ParameterError(f"{name}: {arr.size} value(s), expected {expected} (one per {what})")
    return arr

"""Actuator hardware models of the plant: what force the vehicle really gets.

Primary: electro-hydraulic actuator (Fig. 31) between magnet and guideway side, in
parallel with k_p and c_p. Modelled as the servo-valve's first-order lag of bandwidth
``bandwidth_hz`` (tau = 1/(2 pi f_bw)) on the commanded force, a force limit, and a
stroke limit on the primary deflection y_p - y_i: at the end stop it cannot push further.

Secondary: ER-fluid semi-active damper (Fig. 41) between bogie and car body. A damper can
only dissipate: the realised force opposes the relative velocity v_rel = v_s - v_p. The
field-controlled part follows its command with a lag of ``time_constant`` (ms range, the
fluid's response), limited to ``max_force`` in magnitude, plus the zero-field viscous
force -c0 v_rel that is always there.

``model: ideal`` realises the commanded force exactly (the study's assumption).
Force sign conventions: see maglev_sim.vehicle.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .parameters import ParameterError, short_repr

ACTUATOR_MODELS = {"primary": ("ideal", "electrohydraulic"), "secondary": ("ideal", "er_damper")}


def _number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _positive(owner: str, name: str, value: float) -> None:
    if not _number(value) or value <= 0:
        raise ParameterError(f"{owner}.{name} = {short_repr(value)}: expected a finite value > 0")


@dataclass(frozen=True)
class PrimaryActuatorConfig:
    """Electro-hydraulic primary actuator (or ideal)."""

    model: str = "ideal"
    bandwidth_hz: float = 100.0     # servo-valve bandwidth [Hz]
    force_limit: float = 1.0e6      # |F| max [N]
    stroke_limit: float = 0.02      # |y_p - y_i| max [m]

    def __post_init__(self) -> None:
        if self.model not in ACTUATOR_MODELS["primary"]:
            raise ParameterError(f"primary_actuator.model = {short_repr(self.model)}: expected one of "
                                 f"{ACTUATOR_MODELS['primary']}")
        for name in ("bandwidth_hz", "force_limit", "stroke_limit"):
            _positive("primary_actuator", name, getattr(self, name))

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SecondaryActuatorConfig:
    """ER-fluid semi-active secondary damper (or ideal force source)."""

    model: str = "ideal"
    time_constant: float = 2.0e-3   # ER fluid response [s]
    max_force: float = 5.0e4        # field-controlled |F| max [N]
    zero_field_damping: float = 1.0e3  # c0 [N s/m], viscous force with no field

    def __post_init__(self) -> None:
        if self.model not in ACTUATOR_MODELS["secondary"]:
            raise ParameterError(f"secondary_actuator.model = {short_repr(self.model)}: expected one of "
                                 f"{ACTUATOR_MODELS['secondary']}")
        for name in ("time_constant", "max_force"):
            _positive("secondary_actuator", name, getattr(self, name))
        if not _number(self.zero_field_damping) or self.zero_field_damping < 0:
            raise ParameterError(f"secondary_actuator.zero_field_damping = {short_repr(self.zero_field_damping)}: "
                                 "expected a finite value >= 0")

    def as_dict(self) -> dict:
        return asdict(self)


class PrimaryActuator:
    """Per-magnet electro-hydraulic actuators; ``force(cmd, stroke, h)`` each substep."""

    def __init__(self, config: PrimaryActuatorConfig, n: int) -> None:
        self.config = config
        self.state = np.zeros(n)  # realised force [N]

    @property
    def ideal(self) -> bool:
        return self.config.model == "ideal"

    def reset(self) -> None:
        self.state[:] = 0.0

    def force(self, command: np.ndarray, stroke: np.ndarray, h: float) -> np.ndarray:
        """Realised force [N] over the next substep of length h [s]."""
        if self.ideal:
            self.state[:] = command
            return self.state.copy()
        c = self.config
        alpha = 1.0 - math.exp(-2.0 * math.pi * c.bandwidth_hz * h)
        target = np.clip(command, -c.force_limit, c.force_limit)
        self.state += alpha * (target - self.state)
        out = self.state.copy()
        # end stop: no force that drives the stroke further beyond its limit
        at_stop = (np.abs(stroke) >= c.stroke_limit) & (out * stroke > 0.0)
        out[at_stop] = 0.0
        return out


class SecondaryActuator:
    """Per-car ER-fluid dampers; ``force(cmd, v_rel, h)`` each substep."""

    def __init__(self, config: SecondaryActuatorConfig, n: int) -> None:
        self.config = config
        self.state = np.zeros(n)  # field-controlled force [N]

    @property
    def ideal(self) -> bool:
        return self.config.model == "ideal"

    def reset(self) -> None:
        self.state[:] = 0.0

    def force(self, command: np.ndarray, relative_velocity: np.ndarray, h: float) -> np.ndarray:
        """Realised force on the body [N] (and its reaction on the bogie) over h [s]."""
        if self.ideal:
            self.state[:] = command
            return self.state.copy()
        c = self.config
        alpha = 1.0 - math.exp(-h / c.time_constant)
        target = np.clip(command, -c.max_force, c.max_force)
        self.state += alpha * (target - self.state)
        field_part = np.where(self.state * relative_velocity < 0.0, self.state, 0.0)
        return field_part - c.zero_field_damping * relative_velocity

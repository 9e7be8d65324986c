"""The model library's predictions for a recorded run's parameters.

Builds the closed loop of ``maglev_control.designs.closed_loop`` (input y_i; outputs
y_p, y_s, v_p, v_s, a_p, a_s, f_p, f_s) from the run config's vehicle and control
parameters, and derives from it what the analysis compares the recording with. Imported
lazily so that reading bags needs only numpy and rosbags.

The model is the 2-DOF car of Section 3: the car-level vehicle values
(``vehicle_per_car`` of the run config when present, else ``vehicle``: for M = N = 1
both are the same) with the car-level laws (``primary_control``, ``secondary_control``).
For a car whose N magnets sit at one position it is exact for every magnet and the car
body (the N magnets move as one); with distributed magnets each magnet meets the input at
its own time and the 2-DOF response is a reference, not an exact prediction
(:func:`exactness`).
"""
from __future__ import annotations

import json
import math
from typing import Any, Mapping

import numpy as np

from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, RoughnessParameters,
                          SecondaryControlParameters, VehicleParameters)
from maglev_sim.step_metrics import StepMetrics, step_metrics
from .errors import BagError

STEP_CHANNELS = ("y_p", "y_s", "air_gap")


def vehicle_key(config: Mapping[str, Any]) -> str:
    """The run config section with the car-level 2-DOF vehicle: ``vehicle_per_car`` if
    present (M x N runs record the per-magnet values in ``vehicle``), else ``vehicle``."""
    return "vehicle_per_car" if config.get("vehicle_per_car") else "vehicle"


def has_model(config: Mapping[str, Any] | None) -> bool:
    """Whether the run config carries a vehicle to build the model from, and a model of every
    law that ran (``why_no_model``)."""
    return bool(config) and bool(config.get("vehicle_per_car") or config.get("vehicle")) and not why_no_model(config)


def why_no_model(config: Mapping[str, Any] | None) -> str:
    """'' when every controller of the run has a known linear model, else why not: an external
    controller (docs/controller-protocol.md), or a plug-in law that supplies none (docs/control-laws.md)."""
    for channel, entry in ((config or {}).get("controllers") or {}).items():
        kind = (entry or {}).get("kind")
        if kind == "external":
            return (f"no model is known for this run: the {channel} controller is external (a node outside the "
                    f"project on {entry.get('topic', 'its command topic')}), so the recording is shown without a "
                    "model")
        if kind == "plugin" and not entry.get("linear_model"):
            return (f"no model is known for this run: the {channel} law is the plug-in {entry.get('law')}, which "
                    "supplies no linear model (linear_model(), docs/control-laws.md), so the recording is shown "
                    "without a model")
    return ""


def exactness(config: Mapping[str, Any], offsets: np.ndarray, magnets_per_car: int, n_cars: int) -> tuple[bool, str]:
    """(exact, why): whether the 2-DOF model predicts every channel of this consist exactly
    (each channel measured from its own input's arrival) in the linear, ideal case.

    Exact when the magnets of each car sit at one position (they move as one magnet) and
    the cars are not coupled (or there is one car); otherwise a reference.
    """
    offsets = np.asarray(offsets, dtype=float).reshape(n_cars, magnets_per_car)
    spread = float(np.max(np.ptp(offsets, axis=1))) if offsets.size else 0.0
    consist = config.get("consist") or {}
    coupled = n_cars > 1 and (float(consist.get("intercar_stiffness") or 0.0) > 0
                              or float(consist.get("intercar_damping") or 0.0) > 0)
    if magnets_per_car > 1 and spread > 1e-9:
        return False, (f"the {magnets_per_car} magnets of a car are distributed over {spread:.4g} m, so each "
                       f"meets the input at its own time and the car body sees the sum: the 2-DOF model "
                       f"(Section 3, car-level values and laws) is a reference, not an exact prediction "
                       f"(for a car with all magnets at one position it is exact)")
    if coupled:
        return False, ("the cars are coupled (intercar spring/damper): the 2-DOF model of one car is a "
                       "reference, not an exact prediction")
    if magnets_per_car > 1:
        return True, (f"the {magnets_per_car} magnets of each car sit at one position: they move as one, and "
                      f"the 2-DOF model (car-level values and laws) is exact for every magnet and car")
    return True, ""


def run_parameters(config: Mapping[str, Any]) -> tuple[VehicleParameters, PrimaryControlParameters | None,
                                                       SecondaryControlParameters | None]:
    """Vehicle and control parameters recorded in a run config.

    Raises:
        BagError: a section is missing or invalid (the message names it).
    """
    key = vehicle_key(config)
    try:
        vehicle = VehicleParameters.from_mapping(config[key], where=f"run_config.{key}")
        pc = config.get("primary_control")
        sc = config.get("secondary_control")
        primary = PrimaryControlParameters.from_mapping(pc, where="run_config.primary_control") if pc else None
        secondary = (SecondaryControlParameters.from_mapping(sc, where="run_config.secondary_control")
                     if sc else None)
    except KeyError as exc:
        raise BagError(f"run_config: section {exc} missing; cannot build the model") from None
    except (ParameterError, TypeError) as exc:
        raise BagError(f"run_config: {exc}") from None
    return vehicle, primary, secondary


def roughness_of(config: Mapping[str, Any]) -> RoughnessParameters | None:
    """Roughness (A, v) of the run's scenario, or None."""
    r = (config.get("scenario") or {}).get("roughness")
    if not r:
        return None
    try:
        return RoughnessParameters.from_mapping(r, where="run_config.scenario.roughness")
    except (ParameterError, TypeError) as exc:
        raise BagError(f"run_config: {exc}") from None


def closed_loop_of(config: Mapping[str, Any]):
    """python-control StateSpace of the run's 2-DOF closed loop (input y_i), built from the
    car-level vehicle (:func:`vehicle_key`) and laws; cached per parameter set."""
    controllers = config.get("controllers") or {}
    key = json.dumps([config.get(vehicle_key(config)), config.get("primary_control"),
                      config.get("secondary_control"), controllers], sort_keys=True, default=str)
    sys = _CLOSED_LOOPS.get(key)
    if sys is None:
        from maglev_control.designs import closed_loop
        from maglev_control.law_models import run_closed_loop

        if any((c or {}).get("kind") == "plugin" for c in controllers.values()):   # a plug-in's own linear model
            per_car = int((config.get("consist") or {}).get("magnets_per_car") or 1)
            sys = run_closed_loop(*run_parameters(config), controllers, per_car)
        else:
            sys = closed_loop(*run_parameters(config))
        if len(_CLOSED_LOOPS) > 16:
            _CLOSED_LOOPS.clear()
        _CLOSED_LOOPS[key] = sys
    return sys


_CLOSED_LOOPS: dict[str, Any] = {}


def _fine_grid(sys, t_end: float) -> np.ndarray:
    poles = np.asarray(sys.poles())
    stable = poles.real[poles.real < 0]
    slowest = float(np.min(np.abs(stable))) if stable.size else 1.0
    fastest = float(np.max(np.abs(poles))) if poles.size else 1.0
    dt = min(1.0 / (2000.0 * slowest), 0.02 / fastest, t_end / 2000.0)
    return np.arange(0.0, t_end + dt / 2, dt)


def unit_step_prediction(config: Mapping[str, Any], t_end: float) -> tuple[np.ndarray, dict[str, np.ndarray], dict[str, float]]:
    """Model unit-step responses of y_p, y_s and the air gap (y_p - y_i) on a fine grid.

    Returns:
        t [s], responses per channel [m per m of step], steady states (DC gains).
    """
    import control

    sys = closed_loop_of(config)
    t = _fine_grid(sys, t_end)
    resp = control.step_response(sys, T=t)
    out = np.asarray(resp.outputs)
    labels = list(sys.output_labels)
    y = {"y_p": np.squeeze(out[labels.index("y_p")]), "y_s": np.squeeze(out[labels.index("y_s")])}
    y["air_gap"] = y["y_p"] - 1.0
    dc = np.asarray(control.dcgain(sys)).reshape(-1)
    ss = {"y_p": float(dc[labels.index("y_p")]), "y_s": float(dc[labels.index("y_s")])}
    ss["air_gap"] = ss["y_p"] - 1.0
    return t, y, ss


def step_initial(channel: str) -> float:
    """Value of the unit-step response right after the step: the air gap jumps by -1."""
    return -1.0 if channel == "air_gap" else 0.0


def predicted_step_metrics(t: np.ndarray, y: np.ndarray, steady: float, channel: str) -> StepMetrics:
    return step_metrics(t, y, steady_state=steady, initial=step_initial(channel))


def body_acceleration_psd_g2(config: Mapping[str, Any], f_hz: np.ndarray) -> np.ndarray | None:
    """Analytic one-sided body-acceleration PSD [g^2/Hz] under the run's roughness."""
    from maglev_control.designs import body_acceleration_psd

    rough = roughness_of(config)
    if rough is None:
        return None
    f = np.asarray(f_hz, dtype=float)
    out = np.full(f.shape, np.nan)
    pos = f > 0
    out[pos] = body_acceleration_psd(closed_loop_of(config), f[pos], rough, unit="g2")
    return out


def frequency_responses(config: Mapping[str, Any], f_hz: np.ndarray) -> dict[str, np.ndarray]:
    """Model G_p = Y_p/Y_i and G_s = Y_s/Y_i (complex) at f [Hz]."""
    sys = closed_loop_of(config)
    resp = np.asarray(sys(1j * 2.0 * math.pi * np.asarray(f_hz, dtype=float)))
    labels = list(sys.output_labels)
    return {"y_p": resp[labels.index("y_p"), 0, :], "y_s": resp[labels.index("y_s"), 0, :]}

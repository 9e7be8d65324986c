"""The two controllers from flat settings (no rclpy): one builder for the nodes and for
the numeric loop (maglev_bringup.simulate), so both run the identical law.

``*_parameter_spec()`` are the (name, default, description) of each controller's ROS
parameters (defaults from the study file); ``make_*(values)`` builds the controller (on
floats for one magnet / one car, maglev_control.controllers.Scalar*); a controller's
``answer(sample)`` takes anything with the SuspensionSensors fields (the message itself,
maglev_sim.plant.SensorSample, maglev_sim.cdr_wire.WireSensors) and returns the forces,
or raises SensorSampleError for a sample it cannot use.
"""
from __future__ import annotations

from typing import Any


from maglev_sim.constants import NOMINAL_AIR_GAP
from maglev_sim.parameters import PrimaryControlParameters, SecondaryControlParameters, load_study_parameters

from .controllers import (PrimaryController, PrimaryControllerConfig, ScalarPrimaryController,
                          ScalarSecondaryController, SecondaryController, SecondaryControllerConfig)

ParamSpec = list[tuple[str, Any, str]]


def primary_parameter_spec() -> ParamSpec:
    law = load_study_parameters().primary_control
    return [
        ("gain", law.gain, "K [N/m] per magnet of F = -K (s + a)/(s + b) y_p (0 = passive)"),
        ("zero", law.zero, "a [1/s]"),
        ("pole", law.pole, "b [1/s]"),
        ("control_period", 1.0e-3, "T [s], the period the law is discretised at"),
        ("nominal_air_gap", NOMINAL_AIR_GAP, "air gap at equilibrium [m]"),
        ("estimator", "gap_guideway", "gap_guideway | complementary"),
        ("estimator_crossover_hz", 5.0, "complementary estimator crossover [Hz]"),
        ("discretisation", "tustin", "tustin | zoh | matched"),
        ("n_magnets", 1, "number of magnets M*N (array length)"),
    ]


def secondary_parameter_spec() -> ParamSpec:
    law = load_study_parameters().secondary_control
    return [
        ("skyhook_damping", law.skyhook_damping, "c_sky [N s/m] per car of F = -c_sky v_s (0 = passive)"),
        ("control_period", 1.0e-3, "T [s]"),
        ("nominal_air_gap", NOMINAL_AIR_GAP, "air gap at equilibrium [m]"),
        ("semi_active", False, "clip the force to what a passive (ER) damper can produce"),
        ("velocity_washout_hz", 0.0, "high-pass of the integrated body accelerometer [Hz] (0 = none)"),
        ("integrator", "rectangular", "rectangular (mean accelerometer) | trapezoidal (instantaneous)"),
        ("n_cars", 1, "number of cars M (array length of the body accelerometers)"),
        ("n_magnets", 1, "number of magnets M*N (array length of gap channels and of the commands)"),
    ]


def with_defaults(spec: ParamSpec, values: dict[str, Any]) -> dict[str, Any]:
    """The spec's defaults overridden by ``values`` (what declaring ROS parameters gives)."""
    out = {name: default for name, default, _ in spec}
    out.update({k: v for k, v in values.items() if k in out})
    return out


def make_primary(values: dict[str, Any]) -> PrimaryController:
    """The primary controller of these parameters (one magnet, gap/guideway estimator: on floats)."""
    p = with_defaults(primary_parameter_spec(), values)
    law = PrimaryControlParameters(gain=p["gain"], zero=p["zero"], pole=p["pole"])
    config = PrimaryControllerConfig(
        law=law, control_period=p["control_period"], nominal_air_gap=p["nominal_air_gap"],
        estimator=p["estimator"], estimator_crossover_hz=p["estimator_crossover_hz"],
        discretisation=p["discretisation"], n_magnets=p["n_magnets"])
    scalar = config.n_magnets == 1 and config.estimator == "gap_guideway"
    return (ScalarPrimaryController if scalar else PrimaryController)(config)


def make_secondary(values: dict[str, Any]) -> SecondaryController:
    """The secondary controller of these parameters (one car on one link, rectangular: on floats)."""
    p = with_defaults(secondary_parameter_spec(), values)
    config = SecondaryControllerConfig(
        law=SecondaryControlParameters(skyhook_damping=p["skyhook_damping"]),
        control_period=p["control_period"], nominal_air_gap=p["nominal_air_gap"],
        semi_active=p["semi_active"], velocity_washout_hz=p["velocity_washout_hz"],
        integrator=p["integrator"], n_cars=p["n_cars"], n_magnets=p["n_magnets"])
    scalar = config.n_cars == 1 and config.n_magnets == 1 and config.integrator == "rectangular"
    return (ScalarSecondaryController if scalar else SecondaryController)(config)

"""The two controllers from flat settings (no rclpy): one builder for the nodes and for
the numeric loop (maglev_bringup.simulate), so both run the identical law.

``*_parameter_spec()`` are the (name, default, description) of each controller's ROS
parameters (defaults from the study file); ``make_*(values)`` builds the controller (on
floats for one magnet / one car, maglev_control.controllers.Scalar*); a controller's
``answer(sample)`` takes anything with the SuspensionSensors fields (the message itself,
maglev_sim.plant.SensorSample, maglev_sim.cdr_wire.WireSensors) and returns the forces,
or raises SensorSampleError for a sample it cannot use. With ``law`` set (a plug-in,
maglev_control.plugins: ``law``, ``law_path``, ``law_params``) the builder returns that law
wrapped in a ``PluginController`` instead of the lag-lead / skyhook.
"""
from __future__ import annotations

from typing import Any


from maglev_sim.parameters import PrimaryControlParameters, SecondaryControlParameters

from .law_params import primary_node_defaults, secondary_node_defaults
from .controllers import (PrimaryController, PrimaryControllerConfig, ScalarPrimaryController,
                          ScalarSecondaryController, SecondaryController, SecondaryControllerConfig)
from .plugins import LawContext, PluginController, check_parameters, load, locate

ParamSpec = list[tuple[str, Any, str]]


def primary_parameter_spec() -> ParamSpec:
    """(name, default, description) of the primary controller's parameters: the default run's
    (maglev_control.law_params.primary_node_defaults) and its own."""
    return primary_node_defaults() + [
        ("estimator_crossover_hz", 5.0, "complementary estimator crossover [Hz]"),
        ("n_cars", 1, "number of cars M (a plug-in law's context)"),
    ] + LAW_SPEC


#: the node parameters naming a plug-in law (its own parameters are declared as law_params.NAME)
LAW_SPEC: ParamSpec = [
    ("law", "", "a plug-in control law, module:Class or /path/file.py:Class ('' = the project's law; "
                "docs/control-laws.md)"),
    ("law_path", "", "the directory the plug-in's module is imported from ('' = the current directory and sys.path)"),
]


def secondary_parameter_spec() -> ParamSpec:
    """(name, default, description) of the secondary controller's parameters: the default run's
    (maglev_control.law_params.secondary_node_defaults) and its own."""
    return secondary_node_defaults() + [
        ("velocity_washout_hz", 0.0, "high-pass of the integrated body accelerometer [Hz] (0 = none)"),
    ] + [entry for entry in PITCH_SPEC if entry[0] not in {name for name, _, _ in secondary_node_defaults()}] \
        + LAW_SPEC


#: the secondary node's pitch parameters (issue 24; set by maglev_control.law_params for a run with
#: pitch, so a heave-only run's parameters are as before)
PITCH_SPEC: ParamSpec = [
    ("pitch", False, "the car bodies pitch: pair each sample with the /maglev/pitch_sensors of its step"),
    ("skyhook", "heave", "heave | local | modal (local and modal need pitch; docs/conventions.md)"),
    ("link_levers", [0.0], "local / modal skyhook: x_n [m] of a car's N links ahead of its centre"),
    ("pitch_skyhook_damping", 0.0, "modal skyhook: c_theta [N m s/rad] per car"),
]


def with_defaults(spec: ParamSpec, values: dict[str, Any]) -> dict[str, Any]:
    """The spec's defaults overridden by ``values`` (what declaring ROS parameters gives)."""
    out = {name: default for name, default, _ in spec}
    out.update({k: v for k, v in values.items() if k in out})
    return out


def law_class(values: dict[str, Any]) -> type:
    """The plug-in class named by ``law`` / ``law_path``. Raises PluginError."""
    return load(locate(values["law"], values.get("law_path", ""), where="parameter law"), where="parameter law")


def make_plugin(channel: str, values: dict[str, Any]) -> PluginController:
    """The plug-in law of ``values`` (node parameters: law, law_path, law_params, the period, the
    consist) behind the controller interface."""
    cls = law_class(values)
    params = check_parameters(cls, values["law"], values.get("law_params") or {}, "parameter law_params")
    n_cars = int(values.get("n_cars", 1))
    context = LawContext(channel, float(values["control_period"]), float(values["nominal_air_gap"]), n_cars,
                         int(values["n_magnets"]) // max(1, n_cars))
    return PluginController(cls, values["law"], context, params)


def make_primary(values: dict[str, Any]) -> PrimaryController | PluginController:
    """The primary controller of these parameters (one magnet, gap/guideway estimator: on floats;
    a plug-in law when ``law`` is set)."""
    if values.get("law"):
        return make_plugin("primary", with_defaults(primary_parameter_spec(), values) | {
            "law_params": values.get("law_params") or {}})
    p = with_defaults(primary_parameter_spec(), values)
    law = PrimaryControlParameters(gain=p["gain"], zero=p["zero"], pole=p["pole"])
    config = PrimaryControllerConfig(
        law=law, control_period=p["control_period"], nominal_air_gap=p["nominal_air_gap"],
        estimator=p["estimator"], estimator_crossover_hz=p["estimator_crossover_hz"],
        discretisation=p["discretisation"], n_magnets=p["n_magnets"])
    scalar = config.n_magnets == 1 and config.estimator == "gap_guideway"
    return (ScalarPrimaryController if scalar else PrimaryController)(config)


def make_secondary(values: dict[str, Any]) -> SecondaryController | PluginController:
    """The secondary controller of these parameters (one car on one link, rectangular: on floats;
    a plug-in law when ``law`` is set)."""
    if values.get("law"):
        return make_plugin("secondary", with_defaults(secondary_parameter_spec(), values) | {
            "law_params": values.get("law_params") or {}})
    p = with_defaults(secondary_parameter_spec(), values)
    config = SecondaryControllerConfig(
        law=SecondaryControlParameters(skyhook_damping=p["skyhook_damping"]),
        control_period=p["control_period"], nominal_air_gap=p["nominal_air_gap"],
        semi_active=p["semi_active"], velocity_washout_hz=p["velocity_washout_hz"],
        integrator=p["integrator"], n_cars=p["n_cars"], n_magnets=p["n_magnets"],
        # the pitch skyhook (issue 24): in the values only with pitch (law_params._pitch_skyhook)
        skyhook=values.get("skyhook", "heave"), link_levers=tuple(values.get("link_levers", ())),
        pitch_damping=float(values.get("pitch_skyhook_damping", 0.0)))
    scalar = config.n_cars == 1 and config.n_magnets == 1 and config.integrator == "rectangular"
    return (ScalarSecondaryController if scalar else SecondaryController)(config)

"""The control laws' run parameters, declared once, and the controller nodes' parameters of a run (no rclpy).

``LAW_PARAMS`` are the run parameters this package owns (the design, the estimator and
integrator, the discretisation, gain overrides, and the plug-in laws that replace the
design's: ``primary_law`` / ``secondary_law`` with their ``*_law_params``,
maglev_control.plugins, docs/control-laws.md); ``maglev_bringup.graph_config.RunConfig``
is made of them with the plant side's (maglev_sim.run_params) and the orchestration's.
:class:`LawRun` resolves a run's laws; :func:`primary_node_parameters` and
:func:`secondary_node_parameters` map a run onto the controller nodes' ROS parameters,
and the nodes declare what they give the default run (``*_node_defaults``), so a node's
defaults are the run's.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from maglev_sim.consist import Consist
from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, SecondaryControlParameters,
                                   VehicleParameters, load_study_parameters, short_repr)
from maglev_sim.run_params import PLANT_PARAMS, NodeSpec, Param, PlantRun
from maglev_sim.topics import COMMAND_TOPICS

from .designs import DESIGN_NAMES, get_design
from .controllers import SKYHOOKS
from .estimators import INTEGRATORS, PRIMARY_ESTIMATORS
from .lag_lead import DISCRETISATIONS
from .plugins import LAW_CHANNELS, LawContext, PluginError, PluginSource, build_law, check_parameters, load, locate

DESIGN_PARAM = Param("design", "active_primary_semiactive_secondary", "suspension design", choices=DESIGN_NAMES)
LAW_PARAMS: tuple[Param, ...] = (
    DESIGN_PARAM,
    Param("semi_active", False, "clip the skyhook to what the ER damper can do"),
    Param("estimator", "gap_guideway", "primary position estimator", choices=PRIMARY_ESTIMATORS),
    Param("discretisation", "tustin", "lag-lead discretisation", choices=DISCRETISATIONS),
    Param("integrator", "rectangular", "secondary velocity integrator", choices=INTEGRATORS),
    Param("primary_gain", None, "override the lag-lead gain K (per car)", "N/m", minimum=0.0, kind=float),
    Param("skyhook_damping", None, "override the skyhook damping c_sky (per car)", "N s/m", minimum=0.0,
          kind=float),
    Param("skyhook", None, "secondary skyhook: heave (each car's c_sky on its centre's velocity, 1/N per link), "
                           "local (each link's c_sky/N on the body's velocity at the link, y_s' + x_n theta'), or "
                           "modal (c_sky on heave, pitch_skyhook_damping on pitch, shared over the links); local and "
                           "modal need pitch (default: local with pitch, heave without)", choices=SKYHOOKS, kind=str),
    Param("pitch_skyhook_damping", None, "modal skyhook: c_theta per car of M = -c_theta theta' (default: "
                                         "(c_sky/N) sum x_n^2, the local law's)", "N m s/rad", minimum=0.0, kind=float),
    Param("primary_law", "", "a plug-in law for the primary instead of the design's lag-lead: module:Class or "
                             "path/to/file.py:Class (docs/control-laws.md)"),
    Param("primary_law_params", {}, "the primary plug-in's parameters (its PARAMETERS; --primary-law-param "
                                    "NAME=VALUE)", kind=dict, cli="--primary-law-param"),
    Param("secondary_law", "", "a plug-in law for the secondary instead of the design's skyhook: module:Class or "
                               "path/to/file.py:Class (docs/control-laws.md)"),
    Param("secondary_law_params", {}, "the secondary plug-in's parameters (its PARAMETERS; --secondary-law-param "
                                      "NAME=VALUE)", kind=dict, cli="--secondary-law-param"),
)
PROJECT_LAWS = {"primary": "lag_lead", "secondary": "skyhook"}   # maglev_control.controllers


@dataclass(frozen=True)
class PluginLaw:
    """A run's plug-in law of one channel: where it is, its class, its parameter values."""

    source: PluginSource
    cls: type
    params: dict[str, Any]


class LawRun:
    """What follows from a run's law values (a base class of the run configurations: it reads
    the LAW_PARAMS and PLANT_PARAMS attributes of ``self``)."""

    def check_laws(self) -> None:
        """Check each law value against its declaration, and each plug-in's module, class and
        parameters (maglev_control.plugins). Raises ParameterError."""
        for p in LAW_PARAMS:
            setattr(self, p.name, p.check(getattr(self, p.name)))
        pitch = bool(getattr(self, "pitch", False))
        if self.skyhook in ("local", "modal") and not pitch:
            raise ParameterError(f"skyhook = {self.skyhook!r} without pitch: expected skyhook: heave (or pitch: true; "
                                 "a heave-only car body has one velocity for all its links)")
        if self.pitch_skyhook_damping is not None and self.resolved_skyhook() != "modal":
            raise ParameterError(f"pitch_skyhook_damping = {short_repr(self.pitch_skyhook_damping)} with skyhook = "
                                 f"{self.resolved_skyhook()!r}: expected skyhook: modal (the only law that uses it)")
        for channel in LAW_CHANNELS:
            self.plugin(channel)

    def resolved_skyhook(self) -> str:
        """The secondary skyhook of the run: the ``skyhook`` set, else local with pitch, heave without."""
        return resolve_skyhook(self.skyhook, bool(getattr(self, "pitch", False)))

    def law_kind(self, channel: str) -> str:
        """'external' (a node the project does not start), 'plugin' or 'project' (the design's law)."""
        if channel in (getattr(self, "external", None) or ()):
            return "external"
        return "plugin" if getattr(self, f"{channel}_law") else "project"

    def plugin(self, channel: str) -> PluginLaw | None:
        """The channel's plug-in law (found, imported and its parameters checked once), or None."""
        cache = self.__dict__.setdefault("_plugins", {})
        text, given = getattr(self, f"{channel}_law"), getattr(self, f"{channel}_law_params")
        key = (text, repr(sorted(given.items())))
        if cache.get(channel, (None,))[0] == key:
            return cache[channel][1]
        if not text:
            if given:
                raise ParameterError(f"{channel}_law_params = {short_repr(given)} without {channel}_law: expected "
                                     f"{channel}_law: module:Class (the plug-in law these parameters are for)")
            law = None
        else:
            source = locate(text, where=f"{channel}_law")
            cls = load(source, where=f"{channel}_law")
            law = PluginLaw(source, cls, check_parameters(cls, source.text, given, f"{channel}_law_params"))
        cache[channel] = (key, law)
        return law

    def law_context(self, channel: str) -> LawContext:
        """What a plug-in law of this run is built for."""
        c = self.consist()
        return LawContext(channel, self.control_period, self.nominal_air_gap, c.n_cars, c.magnets_per_car)

    def check_plugins(self) -> None:
        """Build each plug-in law once for this run (its constructor and reset may raise) and check
        its optional linear model. Raises PluginError."""
        for channel in LAW_CHANNELS:
            self.plugin_model(channel)

    def plugin_model(self, channel: str) -> dict[str, Any] | None:
        """The plug-in's linear model as plain data (maglev_control.law_models), None without one."""
        law = self.plugin(channel)
        if law is None:
            return None
        from .law_models import model_document

        where = f"{channel}_law = {short_repr(law.source.text)}: linear_model()"
        instance = build_law(law.cls, law.source.text, self.law_context(channel), law.params, f"{channel}_law")
        method = getattr(instance, "linear_model", None)
        if method is None:
            return None
        try:
            model = method()
        except Exception as err:  # noqa: BLE001 - the user's code
            raise PluginError(f"{where} raised {type(err).__name__}: {err}: expected its linear model, or no "
                              "linear_model method") from None
        try:
            return model_document(model, where)
        except ParameterError as err:
            raise PluginError(str(err)) from None

    def project_laws(self) -> tuple[VehicleParameters, PrimaryControlParameters | None,
                                    SecondaryControlParameters | None]:
        """``control_laws`` with only the project's own laws: a channel run by a plug-in or an
        external controller has None (what the stability check and the run config hold)."""
        vehicle, primary, secondary = self.control_laws()
        return (vehicle, primary if self.law_kind("primary") == "project" else None,
                secondary if self.law_kind("secondary") == "project" else None)

    def controllers_document(self) -> dict[str, dict[str, Any]]:
        """What runs each channel (the run config's ``controllers``): the project's law, a plug-in
        (its identity, parameters and linear model, if it has one) or an external node."""
        out: dict[str, dict[str, Any]] = {}
        for channel in LAW_CHANNELS:
            kind = self.law_kind(channel)
            if kind == "external":
                out[channel] = {"kind": kind, "topic": COMMAND_TOPICS[channel]}
            elif kind == "plugin":
                law = self.plugin(channel)
                out[channel] = {"kind": kind, **law.source.identity(), "law_path": law.source.root,
                                "parameters": dict(law.params), "linear_model": self.plugin_model(channel)}
            else:
                out[channel] = {"kind": kind, "law": PROJECT_LAWS[channel]}
        return out

    def control_laws(self) -> tuple[VehicleParameters, PrimaryControlParameters | None,
                                    SecondaryControlParameters | None]:
        """(vehicle per car, primary law or None, secondary law or None) of the design + overrides."""
        design = get_design(self.design)
        primary, secondary = design.primary, design.secondary
        study = load_study_parameters()
        if self.primary_gain is not None:
            primary = (primary or study.primary_control).replace(gain=self.primary_gain)
        if self.skyhook_damping is not None:
            secondary = (secondary or study.secondary_control).replace(skyhook_damping=self.skyhook_damping)
        vehicle = design.vehicle if self.vehicle == "table2" else self.vehicle_set().vehicle
        if self.vehicle != "table2" and self.design == "passive_adjustment":
            raise ParameterError("design 'passive_adjustment' places the TR06 (table2) poles: expected "
                                 "vehicle = table2 with it")
        return self.vehicle_override(vehicle), primary, secondary

    def node_laws(self) -> tuple[PrimaryControlParameters, SecondaryControlParameters]:
        """The laws the controller nodes run (a design without one: that law with gain 0, passive)."""
        _, primary, secondary = self.control_laws()
        study = load_study_parameters()
        return (primary or study.primary_control.replace(gain=0.0),
                secondary or study.secondary_control.replace(skyhook_damping=0.0))


def primary_node_parameters(run: Any, law: PrimaryControlParameters, consist: Consist) -> dict[str, Any]:
    """The primary controller node's run parameters: the per-car law shared out over the N
    magnets of a car (docs/conventions.md), the period, the estimator; a plug-in's (``plugin_node_parameters``)."""
    return {"gain": law.gain / consist.magnets_per_car, "zero": law.zero, "pole": law.pole,
            "control_period": run.control_period, "nominal_air_gap": run.nominal_air_gap,
            "estimator": run.estimator, "discretisation": run.discretisation, "executor": run.executor,
            "n_magnets": consist.n_magnets, **plugin_node_parameters(run, "primary", consist)}


def secondary_node_parameters(run: Any, law: SecondaryControlParameters, consist: Consist) -> dict[str, Any]:
    """The secondary controller node's run parameters (c_sky per car); a plug-in's (``plugin_node_parameters``)."""
    return {"skyhook_damping": law.skyhook_damping, "control_period": run.control_period,
            "nominal_air_gap": run.nominal_air_gap, "semi_active": run.semi_active, "integrator": run.integrator,
            "executor": run.executor, "n_cars": consist.n_cars, "n_magnets": consist.n_magnets,
            **_pitch_skyhook(run, law, consist), **plugin_node_parameters(run, "secondary", consist)}


def _pitch_skyhook(run: Any, law: SecondaryControlParameters, consist: Consist) -> dict[str, Any]:
    """With pitch, ``pitch`` (the node reads the pitch sensors) and the pitch skyhook's settings (local /
    modal, the links' levers x_n [m], c_theta [N m s/rad]); none without pitch (so a heave-only run's
    parameters are as before)."""
    kind = run.resolved_skyhook() if hasattr(run, "resolved_skyhook") else "heave"
    pitch = {"pitch": True} if getattr(run, "pitch", False) else {}   # the node pairs the pitch sensors
    if kind == "heave":
        return pitch
    levers = consist.link_levers[:consist.magnets_per_car]
    c_theta = pitch_skyhook_damping(law.skyhook_damping, levers, run.pitch_skyhook_damping)
    return {**pitch, "skyhook": kind, "link_levers": [float(x) for x in levers],
            "pitch_skyhook_damping": float(c_theta)}


def resolve_skyhook(skyhook: str | None, pitch: bool) -> str:
    """The secondary skyhook of a run: ``skyhook`` when set, else local with pitch, heave without."""
    if skyhook is not None:
        return skyhook
    return "local" if pitch else "heave"


def pitch_skyhook_damping(skyhook_damping: float, levers: np.ndarray, given: float | None = None) -> float:
    """c_theta [N m s/rad] of the modal skyhook: ``given``, else (c_sky / N) sum x_n^2 over a
    car's N link levers x_n [m] (c_sky [N s/m] per car), the local law's pitch damping."""
    if given is not None:
        return given
    levers = np.asarray(levers, dtype=float)
    return skyhook_damping / levers.size * float(np.sum(levers ** 2))


def plugin_node_parameters(run: Any, channel: str, consist: Consist) -> dict[str, Any]:
    """A plug-in's part of its controller node's parameters: ``law`` (module:Class, a file made
    absolute), ``law_path`` (the directory its module was found under), ``law_params``; none
    without a plug-in (the node's own defaults, maglev_control.controller_setup)."""
    law = run.plugin(channel) if hasattr(run, "plugin") else None
    if law is None:
        return {}
    out = {"law": law.source.text, "law_path": law.source.root, "law_params": dict(law.params)}
    if channel == "primary":
        out["n_cars"] = consist.n_cars
    return out


#: descriptions of the controller node parameters that are not run parameters of the same name
_NODE_HELP = {
    "gain": "K [N/m] per magnet of F = -K (s + a)/(s + b) y_p (0 = passive)", "zero": "a [1/s]", "pole": "b [1/s]",
    "control_period": "control period T [s] (1 / control_rate), the period the law is discretised at",
    "skyhook_damping": "c_sky [N s/m] per car of F = -c_sky v_s (0 = passive)",
    "n_magnets": "number of magnets M*N (array length of gap channels and of the commands)",
    "n_cars": "number of cars M (array length of the body accelerometers)",
}
_PARAM = {p.name: p for p in PLANT_PARAMS + LAW_PARAMS}

ControllerRunConfig = dataclasses.make_dataclass(
    "ControllerRunConfig", [p.dataclass_field() for p in PLANT_PARAMS + LAW_PARAMS], bases=(PlantRun, LawRun),
    namespace={"__post_init__": lambda self: (self.check_plant(), self.check_laws()), "__module__": __name__,
               "__doc__": "The plant side and the laws of a run (what the controller nodes' defaults come from)."})


def _spec(values: dict[str, Any]) -> NodeSpec:
    return [(name, value, _NODE_HELP.get(name) or _PARAM[name].help + _PARAM[name].unit_text())
            for name, value in values.items()]


def primary_node_defaults() -> NodeSpec:
    """(name, default, description) of the primary node's run parameters: the default run's."""
    run = ControllerRunConfig()
    return _spec(primary_node_parameters(run, run.node_laws()[0], run.consist()))


def secondary_node_defaults() -> NodeSpec:
    """(name, default, description) of the secondary node's run parameters: the default run's."""
    run = ControllerRunConfig()
    return _spec(secondary_node_parameters(run, run.node_laws()[1], run.consist()))

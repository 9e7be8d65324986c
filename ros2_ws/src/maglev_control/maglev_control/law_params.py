"""The control laws' run parameters, declared once, and the controller nodes' parameters of a run (no rclpy).

``LAW_PARAMS`` are the run parameters this package owns (the design, the estimator and
integrator, the discretisation, gain overrides); ``maglev_bringup.graph_config.RunConfig``
is made of them with the plant side's (maglev_sim.run_params) and the orchestration's.
:class:`LawRun` resolves a run's laws; :func:`primary_node_parameters` and
:func:`secondary_node_parameters` map a run onto the controller nodes' ROS parameters,
and the nodes declare what they give the default run (``*_node_defaults``), so a node's
defaults are the run's.
"""
from __future__ import annotations

import dataclasses
from typing import Any

from maglev_sim.consist import Consist
from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, SecondaryControlParameters,
                                   VehicleParameters, load_study_parameters)
from maglev_sim.run_params import PLANT_PARAMS, NodeSpec, Param, PlantRun

from .designs import DESIGN_NAMES, get_design
from .estimators import INTEGRATORS, PRIMARY_ESTIMATORS
from .lag_lead import DISCRETISATIONS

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
)


class LawRun:
    """What follows from a run's law values (a base class of the run configurations: it reads
    the LAW_PARAMS and PLANT_PARAMS attributes of ``self``)."""

    def check_laws(self) -> None:
        """Check each law value against its declaration. Raises ParameterError."""
        for p in LAW_PARAMS:
            setattr(self, p.name, p.check(getattr(self, p.name)))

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
        if self.vehicle_parameters:
            vehicle = vehicle.replace(**self.vehicle_parameters)
        return vehicle, primary, secondary

    def node_laws(self) -> tuple[PrimaryControlParameters, SecondaryControlParameters]:
        """The laws the controller nodes run (a design without one: that law with gain 0, passive)."""
        _, primary, secondary = self.control_laws()
        study = load_study_parameters()
        return (primary or study.primary_control.replace(gain=0.0),
                secondary or study.secondary_control.replace(skyhook_damping=0.0))


def primary_node_parameters(run: Any, law: PrimaryControlParameters, consist: Consist) -> dict[str, Any]:
    """The primary controller node's run parameters: the per-car law shared out over the N
    magnets of a car (docs/conventions.md), the period, the estimator."""
    return {"gain": law.gain / consist.magnets_per_car, "zero": law.zero, "pole": law.pole,
            "control_period": run.control_period, "nominal_air_gap": run.nominal_air_gap,
            "estimator": run.estimator, "discretisation": run.discretisation, "executor": run.executor,
            "n_magnets": consist.n_magnets}


def secondary_node_parameters(run: Any, law: SecondaryControlParameters, consist: Consist) -> dict[str, Any]:
    """The secondary controller node's run parameters (c_sky per car)."""
    return {"skyhook_damping": law.skyhook_damping, "control_period": run.control_period,
            "nominal_air_gap": run.nominal_air_gap, "semi_active": run.semi_active, "integrator": run.integrator,
            "executor": run.executor, "n_cars": consist.n_cars, "n_magnets": consist.n_magnets}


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

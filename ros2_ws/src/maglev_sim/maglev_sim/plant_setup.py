"""The plant side of a run from flat settings (no rclpy): one builder for every runner.

The plant node declares ``parameter_spec()`` as ROS parameters and hands their values to
``build_loop``; ``maglev_bringup.simulate`` hands it the same values (the plant section of
the run's resolved node parameters, ``maglev_bringup.graph_config.node_parameters``). So
the graph and the numeric path build the identical plant, sensors and loop.

Values are SI and per magnet / per secondary link (``vehicle.*``: the orchestrator shares
a per-car parameter set out over the N magnets, see docs/conventions.md).
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from typing import Any, Callable

from .actuators import PrimaryActuatorConfig, SecondaryActuatorConfig
from .consist import Consist
from .guideway import BeamParameters
from .guideway_coupling import FlexibleGuideway, GuidewayConfig
from .guideway_inputs import GuidewayInput, ScenarioConfig
from .faults import Fault, parse_faults
from .loop import ControlLoop, Event, LoopSettings
from .parameters import ParameterError, RoughnessParameters, VehicleParameters, check_period
from . import plant_flexible, plant_scalar
from .plant import Plant
from .plant_flexible import FlexibleScalarPlant
from .plant_scalar import ScalarPlant
from .sensors import SensorConfig, SensorModel
from .loop_messages import LoopMessages
from .loop_output import LoopOutput, Send
from .step_batch import StepBatcher
from .run_params import PLANT_PARAM, plant_node_defaults
from .topics import CONTROLLER_PROTOCOL, RUN_CONFIG_FORMAT

ParamSpec = list[tuple[str, Any, str]]


def parameter_spec() -> ParamSpec:
    """(name, default, description) of the plant's physics and loop settings: the default
    run's values (maglev_sim.run_params.plant_node_defaults) and the plant's own settings."""
    return plant_node_defaults() + [
        ("dead_after", 0, "consecutive missed steps after which a controller is declared dead "
                          "(0: 3 in lockstep, 100 = 100 periods in realtime)"),
    ]


def section(values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The ``prefix.*`` entries of a flat mapping, without the prefix."""
    return {k[len(prefix) + 1:]: v for k, v in values.items() if k.startswith(prefix + ".")}


@dataclass
class PlantSetup:
    """Everything the plant side of a run is made of, validated."""

    values: dict[str, Any]
    consist: Consist
    vehicle: VehicleParameters
    scenario: ScenarioConfig
    primary: PrimaryActuatorConfig
    secondary: SecondaryActuatorConfig
    sensors: SensorConfig
    n_steps: int
    guideway: GuidewayConfig
    faults: list[Fault]

    @property
    def mode(self) -> str:
        return self.values["mode"]

    @property
    def design(self) -> str:
        """The design's name as the orchestrator's run config names it ('' when none does)."""
        text = self.values.get("run_config") or ""
        try:
            doc = json.loads(text) if text else {}
        except json.JSONDecodeError:
            return ""
        return str(doc.get("design", "")) if isinstance(doc, dict) else ""

    def run_config_fields(self) -> dict[str, Any]:
        """The plant's part of the run configuration published on /maglev/run_config."""
        p = self.values
        return {
            "design": self.design, "mode": p["mode"], "duration": p["duration"],
            "control_period": p["control_period"], "substeps": p["substeps"],
            "nominal_air_gap": p["nominal_air_gap"], "min_air_gap": p["min_air_gap"],
            "n_magnets": self.consist.n_magnets, "n_cars": self.consist.n_cars,
            "consist": self.consist.as_dict(),
            "magnet_offsets": self.consist.magnet_offsets.tolist(),
            "vehicle": self.vehicle.as_dict(), "scenario": self.scenario.as_dict(),
            "primary_actuator": self.primary.as_dict(), "secondary_actuator": self.secondary.as_dict(),
            "sensors": self.sensors.as_dict(pitch=self.consist.pitch),
            "guideway": {"kind": self.guideway.kind, "coupling": self.guideway.coupling,
                         "spans": self.guideway.n_spans, "entry_time": self.guideway.entry_time,
                         "beam": self.guideway.beam.as_dict()},
            "faults": [f.as_dict() for f in self.faults], "touchdown": p["touchdown"],
        }

    def resolved_physics(self) -> dict[str, Any]:
        """Every physical value the plant runs with (what summary.json's ``physics`` records):
        the orchestrator's resolved vehicle set and override reading (its run config's
        ``resolved``, if any) with the plant's own vehicle per magnet, consist and beam over it."""
        text = self.values.get("run_config") or ""
        try:
            doc = json.loads(text) if text else {}
        except json.JSONDecodeError:
            doc = {}
        out = dict(doc.get("resolved") or {}) if isinstance(doc, dict) else {}
        out.update({"vehicle_per_magnet": self.vehicle.as_dict(), "consist": self.consist.as_dict(),
                    "guideway": self.guideway.kind, "coupling": self.guideway.coupling,
                    "spans": self.guideway.n_spans, "beam": self.guideway.beam.as_dict()})
        return out

    def run_config_document(self) -> dict[str, Any]:
        """What /maglev/run_config carries: the orchestrator's part (parameter ``run_config``,
        JSON) with the plant's resolved values (``run_config_fields``) over it."""
        text = self.values.get("run_config") or ""
        try:
            cfg = json.loads(text) if text else {}
        except json.JSONDecodeError as err:
            raise ParameterError(f"parameter 'run_config': not valid JSON ({err.msg} at {err.pos})") from None
        if not isinstance(cfg, dict):
            raise ParameterError("parameter 'run_config': expected a JSON object")
        cfg.setdefault("format", RUN_CONFIG_FORMAT)
        cfg["controller_protocol"] = CONTROLLER_PROTOCOL   # what this plant speaks (docs/controller-protocol.md)
        cfg.update(self.run_config_fields())
        cfg.setdefault("primary_control", None)
        cfg.setdefault("secondary_control", None)
        return cfg


#: plant parameters that are run parameters of the same name, checked by their declaration
_RUN_VALUES = ("mode", "duration", "substeps", "nominal_air_gap", "min_air_gap", "command_timeout", "touchdown",
               "clock_every", "batch_steps", "executor")


def make_setup(values: dict[str, Any]) -> PlantSetup:
    """Validate flat plant settings (``parameter_spec`` names). Raises ParameterError."""
    p = dict(values)
    for name in _RUN_VALUES:   # the run parameter's own check (maglev_sim.run_params)
        p[name] = PLANT_PARAM[name].check(p[name], where="parameter ")
    if p["duration"] is None:
        raise ParameterError("parameter duration = None: expected a finite number > 0 [s]")
    p["control_period"] = check_period(p["control_period"], "parameter control_period")
    if not isinstance(p["dead_after"], int) or p["dead_after"] < 0:
        raise ParameterError(f"parameter 'dead_after' = {p['dead_after']!r}: expected an integer >= 0")
    if p["dead_after"] == 0:
        p["dead_after"] = 3 if p["mode"] == "lockstep" else 100
    consist = Consist.from_mapping(section(p, "consist"), where="parameter consist")
    vehicle = VehicleParameters.from_mapping(section(p, "vehicle"), where="parameter vehicle")
    scn = section(p, "scenario")
    scenario = ScenarioConfig(
        kind=scn["kind"], amplitude=scn["amplitude"], start_time=scn["start_time"],
        frequency=scn["frequency"], width=scn["width"], seed=scn["seed"], f_min=scn["f_min"],
        f_max=scn["f_max"], fade_in=scn["fade_in"],
        roughness=RoughnessParameters(amplitude=scn["roughness_amplitude"], speed=scn["speed"]))
    primary = PrimaryActuatorConfig(**section(p, "primary_actuator"))
    secondary = SecondaryActuatorConfig(**section(p, "secondary_actuator"))
    sensors = SensorConfig(**section(p, "sensors"))
    n_steps = int(round(p["duration"] / p["control_period"]))
    gw = section(p, "guideway")
    beam = BeamParameters.from_mapping({k: gw[k] for k in ("span_length", "bending_stiffness", "mass_per_length",
                                                           "modal_damping", "n_modes")}, where="parameter guideway")
    guideway = GuidewayConfig(kind=gw["kind"], coupling=gw["coupling"], n_spans=gw["spans"], beam=beam,
                              entry_time=scenario.start_time)
    if guideway.flexible and sensors.accelerometer != "mean":
        raise ParameterError("parameter 'sensors.accelerometer' = 'instantaneous' with a flexible guideway: "
                             "expected 'mean' (the instantaneous sample is not modelled on beams)")
    if scenario.kind == "crossing" and not guideway.flexible:
        raise ParameterError("scenario 'crossing' on guideway.kind = 'rigid': expected single_span or two_span "
                             "(a rigid guideway has nothing to cross)")
    try:
        raw_faults = json.loads(p["faults"]) if isinstance(p["faults"], str) else p["faults"]
    except json.JSONDecodeError as err:
        raise ParameterError(f"parameter 'faults': not valid JSON ({err.msg} at {err.pos})") from None
    faults = parse_faults(raw_faults, p["control_period"], n_steps, consist.n_magnets, consist.n_cars,
                          pitch=consist.pitch)
    return PlantSetup(p, consist, vehicle, scenario, primary, secondary, sensors, n_steps, guideway, faults)


def build_output(setup: PlantSetup, send: Send, messages: LoopMessages, source: str,
                 publish_state: bool = True) -> LoopOutput:
    """The run's LoopOutput (:func:`output_settings`) sending through ``send``."""
    return LoopOutput(send, messages, source=source, publish_state=publish_state, **output_settings(setup))


def output_settings(setup: PlantSetup) -> dict[str, Any]:
    """What a run's output is made of: its StepBatcher (batches of ``batch_steps``), /clock
    every ``clock_every`` steps, the beam (span length, modes) of a flexible guideway or None, the
    pitch topics or not (the consist's ``pitch``)."""
    p, c, g = setup.values, setup.consist, setup.guideway
    return {"batcher": StepBatcher(p["batch_steps"], p["control_period"], c.n_magnets, c.n_cars, g.flexible),
            "clock_every": p["clock_every"], "beam": (g.beam.span_length, g.beam.n_modes) if g.flexible else None,
            "pitch": c.pitch}


def build_loop(setup: PlantSetup, on_event: Callable[[Event], None] | None = None,
               clock: Callable[[], float] | None = time.monotonic) -> ControlLoop:
    """The plant, its sensors and the control loop of a run at step 0 (``clock=None``: no
    wall clock, the numeric path)."""
    p = setup.values
    guideway = GuidewayInput(setup.scenario, p["duration"] + p["control_period"], setup.consist.magnet_offsets,
                             dt=min(1.0e-4, p["control_period"] / 2))
    beam = (FlexibleGuideway(setup.guideway, setup.vehicle, setup.consist, setup.scenario.roughness.speed)
            if setup.guideway.flexible else None)
    c = setup.consist
    scalar = plant_scalar.applies(c.n_magnets, c.n_cars, beam is not None, setup.primary.model == "ideal"
                                  and setup.secondary.model == "ideal", setup.sensors.ideal,
                                  setup.sensors.accelerometer, bool(setup.faults))
    flexible_scalar = plant_flexible.applies(c.n_magnets, c.n_cars, beam is not None, setup.primary.model == "ideal"
                                             and setup.secondary.model == "ideal", setup.sensors.ideal,
                                             setup.sensors.accelerometer, bool(setup.faults))
    kind = ScalarPlant if scalar else FlexibleScalarPlant if flexible_scalar else Plant
    plant = kind(setup.vehicle, guideway, p["control_period"], p["substeps"], setup.primary, setup.secondary,
                 p["nominal_air_gap"], consist=setup.consist, beam=beam)
    settings = LoopSettings(n_steps=setup.n_steps, mode=p["mode"], design=setup.design,
                            min_air_gap=p["min_air_gap"], dead_after=p["dead_after"],
                            accelerometer=setup.sensors.accelerometer, faults=setup.faults,
                            touchdown=p["touchdown"], physics=setup.resolved_physics())
    return ControlLoop(plant, SensorModel(setup.sensors), settings, on_event=on_event, clock=clock)


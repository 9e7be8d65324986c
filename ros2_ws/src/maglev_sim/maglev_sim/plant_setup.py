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
import math
import time
from dataclasses import dataclass
from typing import Any, Callable

from .actuators import PrimaryActuatorConfig, SecondaryActuatorConfig
from .consist import Consist, default_magnet_positions
from .constants import MIN_AIR_GAP, NOMINAL_AIR_GAP
from .guideway import BeamParameters, load_beam_parameters
from .guideway_coupling import FlexibleGuideway, GuidewayConfig
from .guideway_inputs import GuidewayInput, ScenarioConfig
from .faults import Fault, parse_faults
from .loop import TOUCHDOWN_MODES, ControlLoop, Event, LoopSettings
from .pacing import MODES
from .parameters import ParameterError, RoughnessParameters, VehicleParameters, load_study_parameters
from . import plant_scalar
from .plant import Plant
from .plant_scalar import ScalarPlant
from .sensors import SensorConfig, SensorModel
from .loop_messages import LoopMessages
from .loop_output import LoopOutput, Send
from .step_batch import DEFAULT_BATCH_STEPS, StepBatcher, check_batch_steps
from .topics import RUN_CONFIG_FORMAT

ParamSpec = list[tuple[str, Any, str]]


def parameter_spec() -> ParamSpec:
    """(name, default, description) of the plant's physics and loop settings."""
    study = load_study_parameters()
    v, r = study.vehicle, study.roughness
    pa, sa, sc, sn, cs = (PrimaryActuatorConfig(), SecondaryActuatorConfig(), ScenarioConfig(), SensorConfig(),
                          Consist())
    spec: ParamSpec = [
        ("design", "tr06_passive", "name of the design this run uses (recorded only)"),
        ("mode", "lockstep", "lockstep | realtime"),
        ("duration", 3.0, "simulated duration [s]"),
        ("control_period", 1.0e-3, "control period T [s]"),
        ("substeps", 10, "plant integration steps per control period"),
        ("nominal_air_gap", NOMINAL_AIR_GAP, "air gap at equilibrium [m]"),
        ("min_air_gap", MIN_AIR_GAP, "air-gap safety limit [m]: below it an event is recorded"),
        ("command_timeout", 2.0, "lockstep: wall time to wait for a command before fallback [s]"),
        ("dead_after", 0, "consecutive missed steps after which a controller is declared dead "
                          "(0: 3 in lockstep, 100 = 100 periods in realtime)"),
        ("faults", "[]", "fault schedule, JSON list of faults (maglev_sim.faults; '[]' = none)"),
        ("touchdown", "stop", "air gap < 0: stop (exit 6) | continue (no contact model; reported)"),
        ("clock_every", 10, "publish /clock on every this many steps (for tools; the loop keys on the step index)"),
        ("batch_steps", DEFAULT_BATCH_STEPS, "steps per /maglev/state_batch and /maglev/loop_status_batch message"),
        ("run_config", "", "JSON of the orchestrator's run configuration, published on /maglev/run_config"),
        ("consist.n_cars", cs.n_cars, "cars M"),
        ("consist.magnets_per_car", cs.magnets_per_car, "magnets per car N"),
        ("consist.car_length", cs.car_length, "car front to next car front [m]"),
        ("consist.magnet_positions", list(default_magnet_positions(1, cs.car_length)),
         "position of each magnet behind its car's front [m], N values"),
        ("consist.intercar_stiffness", cs.intercar_stiffness, "k_v [N/m]"),
        ("consist.intercar_damping", cs.intercar_damping, "c_v [N s/m]"),
    ]
    spec += [(f"vehicle.{k}", float(val), "per magnet / per link (SI)") for k, val in v.as_dict().items()]
    beam = load_beam_parameters()
    spec += [
        ("guideway.kind", "rigid", "rigid | single_span | two_span"),
        ("guideway.coupling", "coupled", "coupled | uncoupled (the beam carries only the moving weights)"),
        ("guideway.spans", 1, "spans K of the line (even for two_span); the front magnet reaches "
                              "x = 0 at scenario.start_time"),
    ]
    spec += [(f"guideway.{k}", val, "Bernoulli-Euler span (SI), Table 1") for k, val in beam.as_dict().items()]
    spec += [
        ("scenario.kind", sc.kind, "step | sine | bump | roughness | crossing"),
        ("scenario.amplitude", sc.amplitude, "step height / sine amplitude / bump height [m]"),
        ("scenario.start_time", 0.1, "input starts at this time [s]"),
        ("scenario.frequency", sc.frequency, "sine frequency [Hz]"),
        ("scenario.width", sc.width, "bump duration [s]"),
        ("scenario.roughness_amplitude", r.amplitude, "roughness A [m] (Eq. 44)"),
        ("scenario.speed", r.speed, "vehicle speed v [m/s]: roughness spectrum and magnet delays"),
        ("scenario.seed", sc.seed, "roughness random seed"),
        ("scenario.f_min", sc.f_min, "roughness band low edge [Hz]"),
        ("scenario.f_max", sc.f_max, "roughness band high edge [Hz]"),
        ("scenario.fade_in", sc.fade_in, "roughness raised-cosine fade-in [s]"),
    ]
    spec += [(f"primary_actuator.{k}", val, "electro-hydraulic actuator (SI)") for k, val in pa.as_dict().items()]
    spec += [(f"secondary_actuator.{k}", val, "ER damper (SI)") for k, val in sa.as_dict().items()]
    spec += [(f"sensors.{k}", val, "sensor model (SI)") for k, val in sn.as_dict().items()]
    return spec


def section(values: dict[str, Any], prefix: str) -> dict[str, Any]:
    """The ``prefix.*`` entries of a flat mapping, without the prefix."""
    return {k[len(prefix) + 1:]: v for k, v in values.items() if k.startswith(prefix + ".")}


def flatten(nested: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1} (the ROS parameter-file nesting, undone)."""
    out: dict[str, Any] = {}
    for k, v in nested.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, name + "."))
        else:
            out[name] = v
    return out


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

    def run_config_fields(self) -> dict[str, Any]:
        """The plant's part of the run configuration published on /maglev/run_config."""
        p = self.values
        return {
            "design": p["design"], "mode": p["mode"], "duration": p["duration"],
            "control_period": p["control_period"], "substeps": p["substeps"],
            "nominal_air_gap": p["nominal_air_gap"], "min_air_gap": p["min_air_gap"],
            "n_magnets": self.consist.n_magnets, "n_cars": self.consist.n_cars,
            "consist": self.consist.as_dict(),
            "magnet_offsets": self.consist.magnet_offsets.tolist(),
            "vehicle": self.vehicle.as_dict(), "scenario": self.scenario.as_dict(),
            "primary_actuator": self.primary.as_dict(), "secondary_actuator": self.secondary.as_dict(),
            "sensors": self.sensors.as_dict(),
            "guideway": {"kind": self.guideway.kind, "coupling": self.guideway.coupling,
                         "spans": self.guideway.n_spans, "entry_time": self.guideway.entry_time,
                         "beam": self.guideway.beam.as_dict()},
            "faults": [f.as_dict() for f in self.faults], "touchdown": p["touchdown"],
        }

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
        cfg.update(self.run_config_fields())
        cfg.setdefault("primary_control", None)
        cfg.setdefault("secondary_control", None)
        return cfg


def make_setup(values: dict[str, Any]) -> PlantSetup:
    """Validate flat plant settings (``parameter_spec`` names). Raises ParameterError."""
    p = dict(values)
    if p["mode"] not in MODES:
        raise ParameterError(f"parameter 'mode' = {p['mode']!r}: expected one of {MODES}")
    for name in ("duration", "control_period", "command_timeout"):
        if isinstance(p[name], bool) or not isinstance(p[name], (int, float)) \
                or not (math.isfinite(p[name]) and p[name] > 0):
            raise ParameterError(f"parameter '{name}' = {p[name]!r}: expected a finite value > 0")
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
    if isinstance(p["clock_every"], bool) or not isinstance(p["clock_every"], int) or p["clock_every"] < 1:
        raise ParameterError(f"parameter 'clock_every' = {p['clock_every']!r}: expected an integer >= 1 [steps]")
    try:
        check_batch_steps(p["batch_steps"])
    except ValueError as err:
        raise ParameterError(str(err)) from None
    if p["touchdown"] not in TOUCHDOWN_MODES:
        raise ParameterError(f"parameter 'touchdown' = {p['touchdown']!r}: expected one of {TOUCHDOWN_MODES}")
    try:
        raw_faults = json.loads(p["faults"]) if isinstance(p["faults"], str) else p["faults"]
    except json.JSONDecodeError as err:
        raise ParameterError(f"parameter 'faults': not valid JSON ({err.msg} at {err.pos})") from None
    faults = parse_faults(raw_faults, p["control_period"], n_steps, consist.n_magnets, consist.n_cars)
    return PlantSetup(p, consist, vehicle, scenario, primary, secondary, sensors, n_steps, guideway, faults)


def build_output(setup: PlantSetup, send: Send, messages: LoopMessages, source: str,
                 publish_state: bool = True) -> LoopOutput:
    """The run's LoopOutput (batches of ``batch_steps``, /clock every ``clock_every``, the
    guideway's state on a flexible guideway) sending through ``send``."""
    p, c, g = setup.values, setup.consist, setup.guideway
    batcher = StepBatcher(p["batch_steps"], p["control_period"], c.n_magnets, c.n_cars, g.flexible)
    beam = (g.beam.span_length, g.beam.n_modes) if g.flexible else None
    return LoopOutput(send, messages, batcher, p["clock_every"], source, beam=beam, publish_state=publish_state)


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
    plant = (ScalarPlant if scalar else Plant)(setup.vehicle, guideway, p["control_period"], p["substeps"],
                                               setup.primary, setup.secondary, p["nominal_air_gap"],
                                               consist=setup.consist, beam=beam)
    settings = LoopSettings(n_steps=setup.n_steps, mode=p["mode"], design=p["design"],
                            min_air_gap=p["min_air_gap"], dead_after=p["dead_after"],
                            accelerometer=setup.sensors.accelerometer, faults=setup.faults,
                            touchdown=p["touchdown"])
    return ControlLoop(plant, SensorModel(setup.sensors), settings, on_event=on_event, clock=clock)


"""Run parameters declared once: the declaration type, and the plant side's parameters (no rclpy).

A :class:`Param` is one run parameter: name, default, unit, help and check. Each package
declares the parameters it owns: this module the plant side's (``PLANT_PARAMS``: scenario,
timing, vehicle set and consist, guideway, hardware and sensor models, loop settings),
maglev_control the laws' (``maglev_control.law_params``), maglev_bringup the
orchestration's. ``maglev_bringup.graph_config.RunConfig`` is made of all of them; its
YAML keys and CLI flags come from these declarations, and so do the plant node's ROS
parameters: :func:`plant_node_parameters` maps a run onto them, and the node declares
the values it gives the default run (``plant_node_defaults``). No two defaults can differ.

:class:`PlantRun` holds what follows from the plant side's values (the consist, the span,
the default duration of a crossing, ...) and their cross checks; RunConfig has it as a
base class, and so has ``PlantRunConfig`` (the plant side alone, for the node's defaults).
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable

from .actuators import PrimaryActuatorConfig, SecondaryActuatorConfig
from .consist import Consist
from .constants import MIN_AIR_GAP, NOMINAL_AIR_GAP
from .guideway import BeamParameters, load_beam_parameters
from .guideway_coupling import COUPLINGS, GUIDEWAY_KINDS
from .guideway_inputs import SCENARIO_KINDS, ScenarioConfig
from .loop import TOUCHDOWN_MODES
from .pacing import MODES
from .parameters import ParameterError, VehicleParameters, did_you_mean, load_study_parameters, short_repr
from .sensors import SensorConfig
from .step_batch import DEFAULT_BATCH_STEPS
from .topics import BAG_LAYOUTS, DEFAULT_BAG_LAYOUT

#: default duration [s] of each scenario (crossing: until the train has left the last span)
DEFAULT_DURATION = {"step": 3.0, "sine": 5.0, "bump": 3.0, "roughness": 30.0}
CROSSING_SETTLE = 0.5   # [s] simulated after the last magnet left the last span
MAX_STEPS = 1e15        # steps a run may count (a step index is a uint64; 1e15 steps is 30 years at 1 kHz)
EXECUTORS = ("events", "single")
_KIND_WORDS = {float: "a number", int: "an integer", bool: "true or false", str: "a string", dict: "a mapping",
               list: "a list"}


@dataclass(frozen=True)
class Param:
    """One run parameter (SI units; rates in Hz).

    Args:
        name: the YAML key and (with '-' for '_') the ``--flag``.
        default: default value (None: resolved from the study or the scenario).
        help: one line for --help, the node parameter's description and the docs.
        unit: SI unit ('' for none).
        choices: allowed values.
        minimum: lowest allowed value (``exclusive``: the value must exceed it).
        kind: the value's type (float, int, bool, str, list, dict); default: type(default).
        cli: 'auto' (a --flag), None (YAML only), or a custom flag handled in maglev_bringup.cli.
    """

    name: str
    default: Any
    help: str
    unit: str = ""
    choices: tuple | None = None
    minimum: float | None = None
    exclusive: bool = False
    kind: type | None = None
    cli: str | None = "auto"

    def __post_init__(self) -> None:
        if self.kind is None:
            object.__setattr__(self, "kind", type(self.default))

    @property
    def metadata(self) -> dict[str, Any]:
        return {"help": self.help, "unit": self.unit, "choices": self.choices, "minimum": self.minimum,
                "exclusive": self.exclusive, "kind": self.kind, "cli": self.cli}

    def dataclass_field(self) -> tuple[str, Any, Any]:
        """(name, type, field) for ``dataclasses.make_dataclass``."""
        default = self.default
        if isinstance(default, (dict, list)):
            f = field(default_factory=lambda: type(default)(default), metadata=self.metadata)
        else:
            f = field(default=default, metadata=self.metadata)
        return self.name, Any, f

    def unit_text(self) -> str:
        return f" [{self.unit}]" if self.unit else ""

    def check(self, value: Any, where: str = "") -> Any:
        """Coerce and check one value against the declaration; returns the value to keep.
        Raises ParameterError naming ``where + name``, the value and what was expected."""
        kind, name = self.kind, f"{where}{self.name}"
        if value is None:
            if self.default is None:      # None means "resolved from the study or the scenario"
                return None
            what = _KIND_WORDS.get(kind, getattr(kind, "__name__", str(kind)))
            raise ParameterError(f"{name} = null: expected {what}{self.unit_text()} (leave the key out for the "
                                 "default)")
        value = _check_kind(name, kind, value, self.unit_text())
        if self.choices is not None and value not in self.choices:
            raise ParameterError(f"{name} = {short_repr(value)}: expected one of {list(self.choices)}"
                                 + did_you_mean(str(value), [str(c) for c in self.choices]))
        low = self.minimum
        if low is not None and (value < low or (self.exclusive and value == low)):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a value {'>' if self.exclusive else '>='} "
                                 f"{low}{self.unit_text()}")
        return value


def _check_kind(name: str, kind: type, value: Any, unit: str) -> Any:
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a number{unit}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a finite number{unit}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{name} = {short_repr(value)}: expected an integer")
    elif kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {short_repr(value)}: expected true or false")
    elif kind is str:
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a string")
    elif kind is dict:
        if not isinstance(value, dict):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a mapping")
    elif kind is list:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{name} = {short_repr(value)}: expected a list")
        value = list(value)
    return value


def check_section(name: str, values: dict, cls: type) -> None:
    """A nested section (primary_actuator, secondary_actuator, sensors): unknown keys are
    named with the nearest valid key, bad values by the section's own check."""
    known = [f.name for f in dataclasses.fields(cls)]
    for key in values:
        if key not in known:
            raise ParameterError(f"{name}: unknown key {short_repr(key)}" + did_you_mean(str(key), known)
                                 + f"; expected some of {known}")
    try:
        cls(**values)
    except TypeError as err:  # e.g. a value the section's arithmetic cannot take
        raise ParameterError(f"{name} = {short_repr(values)}: {err}") from None


_STUDY = load_study_parameters()
VEHICLE_SETS = tuple(_STUDY.vehicle_sets)   # table2 (TR06, Section 3), table1 (Section 2)

PLANT_PARAMS: tuple[Param, ...] = (
    Param("scenario", "step", "guideway input", choices=SCENARIO_KINDS, cli=None),
    Param("duration", None, "simulated seconds (default: step 3, sine 5, bump 3, roughness 30, crossing: until "
                            "the train left the last span + 0.5)", "s", minimum=0.0, exclusive=True, kind=float),
    Param("mode", "lockstep", "loop closure", choices=MODES),
    Param("control_rate", 1000.0, "control rate", "Hz", minimum=0.0, exclusive=True),
    Param("substeps", 10, "plant integration steps per control period", minimum=1),
    Param("amplitude", 1.0e-3, "step height / sine amplitude / bump height", "m"),
    Param("start_time", 0.1, "the input starts at", "s", minimum=0.0),
    Param("frequency", 1.0, "sine frequency", "Hz", minimum=0.0, exclusive=True),
    Param("width", 0.2, "bump duration", "s", minimum=0.0, exclusive=True),
    Param("roughness", None, "roughness amplitude A of Eq. 44 (default: the study's 1e-6)", "m", minimum=0.0,
          exclusive=True, kind=float),
    Param("speed", None, "vehicle speed v: roughness spectrum and each magnet's input delay (default: the "
                         "study's 100)", "m/s", minimum=0.0, exclusive=True, kind=float),
    Param("seed", 0, "roughness seed", minimum=0),
    Param("fade_in", 2.0, "roughness raised-cosine fade-in", "s", minimum=0.0),
    Param("nominal_air_gap", NOMINAL_AIR_GAP, "air gap at equilibrium", "m", minimum=0.0, exclusive=True),
    Param("min_air_gap", MIN_AIR_GAP, "air-gap safety limit (an event below it)", "m", minimum=0.0),
    Param("vehicle", "table2", "vehicle parameter set: table2 (TR06, Sec. 3), table1 (Sec. 2, Table 1) or "
                               "section25 (the 2-DOF of Figs. 3-5, built from the beam: (m_p + m_s)/mL 0.5, m_p/m_s "
                               "0.1, w_1/w_p 0.3, w_s/w_p 0.25, zeta_p 10 %, zeta_s 25 %, zeta_n 2 %)",
          choices=VEHICLE_SETS),
    Param("vehicle_parameters", {}, "override values of the vehicle set: primary_mass, secondary_mass, "
                                    "primary_damping, secondary_damping, primary_stiffness, secondary_stiffness "
                                    "(SI) and values_per: car (the car's totals) or magnet (each magnet's / link's "
                                    "at this run's N); values_per may be left out only for a per-car set at N = 1",
          kind=dict, cli=None),
    Param("cars", 1, "cars M", minimum=1),
    Param("magnets_per_car", 1, "magnets per car N", minimum=1),
    Param("car_length", None, "car front to next car front (default: the vehicle set's)", "m", minimum=0.0,
          exclusive=True, kind=float),
    Param("magnet_positions", None, "N positions of the magnets behind the car's front (default: evenly "
                                    "spread)", "m", kind=list, cli=None),
    Param("intercar_stiffness", None, "k_v between neighbouring cars (default: the set's)", "N/m", minimum=0.0,
          kind=float),
    Param("intercar_damping", None, "c_v between neighbouring cars (default: the set's)", "N s/m", minimum=0.0,
          kind=float),
    Param("pitch", False, "car bodies pitch as well as heave (needs magnets at two or more positions per car; "
                          "docs/conventions.md)"),
    Param("body_length", None, "pitch: the car body's length l_b (default: the vehicle set's vehicle length l, "
                               "25 m for both study sets)", "m", minimum=0.0, exclusive=True, kind=float),
    Param("pitch_inertia", None, "pitch: J of a car body about its centre of mass (default: a uniform body's "
                                 "m_s l_b^2 / 12)", "kg m^2", minimum=0.0, exclusive=True, kind=float),
    Param("guideway", "rigid", "guideway: rigid, or flexible Bernoulli-Euler spans (Section 2.3)",
          choices=GUIDEWAY_KINDS),
    Param("coupling", "coupled", "flexible guideway: coupled, or uncoupled (the beams carry the moving weights "
                                 "only)", choices=COUPLINGS),
    Param("spans", 4, "flexible guideway: spans K of the line (even for two_span); the front magnet reaches the "
                      "first span at start_time", minimum=1),
    Param("span_length", None, "span length L (default: Table 1's)", "m", minimum=0.0, exclusive=True, kind=float),
    Param("bending_stiffness", None, "beam EI (default: Table 1's)", "N m^2", minimum=0.0, exclusive=True,
          kind=float),
    Param("mass_per_length", None, "beam mass per length m (default: Table 1's)", "kg/m", minimum=0.0,
          exclusive=True, kind=float),
    Param("modal_damping", None, "beam modal damping zeta_n (default: Table 1's 0.03; section25's 0.02)", "",
          minimum=0.0, kind=float),
    Param("beam_modes", None, "modes per beam (default 5, as the study)", minimum=1, kind=int),
    Param("faults", [], "fault schedule: a list of faults (maglev_sim.faults: kind, start/end steps or "
                        "start_time/end_time, target and parameters)", kind=list, cli="--faults"),
    Param("touchdown", "stop", "air gap below zero: stop the run (exit 6), or continue (no contact model: the "
                               "negative gap is reported)", choices=TOUCHDOWN_MODES),
    Param("primary_actuator", {}, "PrimaryActuatorConfig fields", kind=dict, cli="--primary-actuator"),
    Param("secondary_actuator", {}, "SecondaryActuatorConfig fields", kind=dict, cli="--secondary-actuator"),
    Param("sensors", {}, "SensorConfig fields", kind=dict, cli="--sensor-noise"),
    Param("command_timeout", 2.0, "lockstep: wall time to wait for a command before fallback", "s", minimum=0.0,
          exclusive=True),
    Param("executor", "events", "rclpy executor", choices=EXECUTORS),
    Param("record", True, "record the bag", cli=None),
    Param("bag_layout", DEFAULT_BAG_LAYOUT, "what the bag holds of the ground truth and the loop status: per_step, one "
                                    "/maglev/state and /maglev/loop_status message per step (expanded from the "
                                    "batches that travel on the wire; Foxglove and PlotJuggler plot them as they "
                                    "are), or batched, the /maglev/state_batch and /maglev/loop_status_batch "
                                    "messages as they travel (docs/viewing-bags.md)", choices=BAG_LAYOUTS),
    Param("max_bag_size", 0, "split the bag like ros2 bag record --max-bag-size: a file ends once it holds this many "
                             "bytes, the next message starts <bag>_<n+1>.mcap (0: one file; docs/viewing-bags.md)",
          "B", minimum=0),
    Param("max_bag_duration", 0.0, "split the bag like ros2 bag record --max-bag-duration: a message this long or "
                                   "longer after its file's first (bag time, the simulation's) starts the next file "
                                   "(0: one file)", "s", minimum=0.0),
    Param("min_free_disk_mb", 200.0, "disk guard: once the free space where the bag is written falls below this, "
                                     "the recorder asks the plant to stop the run cleanly (event disk_low, exit 7; "
                                     "checked about once a second; 0: no guard; 1 MB = 10^6 bytes)", "MB",
          minimum=0.0),
    Param("clock_every", 10, "publish /clock on every this many steps (tools only: the lockstep handshake keys on "
                             "the step index in the messages)", "steps", minimum=1),
    Param("batch_steps", DEFAULT_BATCH_STEPS, "steps of ground truth and loop status per message "
                                             "(/maglev/state_batch, /maglev/loop_status_batch; 1: a message per "
                                             "step)", "steps", minimum=1),
)
PLANT_PARAM = {p.name: p for p in PLANT_PARAMS}


class PlantRun:
    """What follows from the plant side's run values (a base class of every run configuration:
    it reads the PLANT_PARAMS attributes of ``self``)."""

    @property
    def control_period(self) -> float:
        """T [s] = 1 / control_rate."""
        return 1.0 / self.control_rate

    def vehicle_speed(self) -> float:
        return _STUDY.roughness.speed if self.speed is None else self.speed

    def roughness_amplitude(self) -> float:
        return _STUDY.roughness.amplitude if self.roughness is None else self.roughness

    def vehicle_set(self):
        """The run's VehicleSet (a set built from the beam, section25, on this run's beam)."""
        vs = _STUDY.vehicle_sets[self.vehicle]
        if vs.from_beam is None:
            return vs
        b = self.beam()
        return vs.on_beam(b.span_length, b.bending_stiffness, b.mass_per_length)

    def beam(self) -> BeamParameters:
        """The span's BeamParameters (Table 1's, with this run's overrides; a vehicle set built
        from the beam brings its own default zeta_n)."""
        b = load_beam_parameters()
        ratios = _STUDY.vehicle_sets[self.vehicle].from_beam if self.vehicle in _STUDY.vehicle_sets else None
        damping = self.modal_damping if self.modal_damping is not None or ratios is None else ratios.modal_damping
        changes = {k: v for k, v in (("span_length", self.span_length), ("bending_stiffness", self.bending_stiffness),
                                     ("mass_per_length", self.mass_per_length),
                                     ("modal_damping", damping), ("n_modes", self.beam_modes))
                   if v is not None}
        return b.replace(**changes) if changes else b

    def vehicle_override(self, vehicle: VehicleParameters) -> VehicleParameters:
        """``vehicle`` (in the set's reading) with ``vehicle_parameters`` applied, read as its
        ``values_per`` says (VehicleSet.override). Raises ParameterError."""
        if not self.vehicle_parameters:
            return vehicle
        return self.vehicle_set().override(vehicle, self.vehicle_parameters, self.magnets_per_car)

    def resolved_physics(self, vehicle_per_car: VehicleParameters | None = None) -> dict[str, Any]:
        """Every value the run's physics uses, resolved (no None): the vehicle set and how its
        values are read, the vehicle per car (the set's reading) and per magnet / link, the
        consist and the beam (modes, damping). ``vehicle_per_car``: the design's (default the
        set's with the override)."""
        vs = self.vehicle_set()
        car = vehicle_per_car if vehicle_per_car is not None else self.vehicle_override(vs.vehicle)
        out = {"vehicle_set": self.vehicle, "values_per": vs.values_per, "reference_magnets": vs.reference_magnets,
               "vehicle_set_values": car.as_dict(),
               "vehicle_per_magnet": vs.per_magnet(self.magnets_per_car, car).as_dict(),
               "consist": self.consist().as_dict(), "guideway": self.guideway, "coupling": self.coupling,
               "spans": int(self.spans), "beam": self.beam().as_dict()}
        if vs.from_beam is not None:
            out["built_from_beam"] = vs.from_beam.as_dict()
        return out

    def consist(self) -> Consist:
        """The run's consist (defaults from the vehicle set)."""
        vs = self.vehicle_set()
        return Consist(n_cars=self.cars, magnets_per_car=self.magnets_per_car,
                       car_length=vs.car_length if self.car_length is None else self.car_length,
                       magnet_positions=tuple(self.magnet_positions or ()),
                       intercar_stiffness=vs.intercar_stiffness if self.intercar_stiffness is None
                       else self.intercar_stiffness,
                       intercar_damping=vs.intercar_damping if self.intercar_damping is None
                       else self.intercar_damping,
                       pitch=self.pitch, body_length=(vs.car_length if self.body_length is None else
                                                      self.body_length) if self.pitch else 0.0,
                       pitch_inertia=(self.pitch_inertia or 0.0) if self.pitch else 0.0)

    def crossing_duration(self) -> float:
        """[s] until the last magnet left the last span, plus CROSSING_SETTLE."""
        c = self.consist()
        length = self.spans * self.beam().span_length + float(c.magnet_offsets.max())
        return self.start_time + length / self.vehicle_speed() + CROSSING_SETTLE

    def check_plant(self) -> None:
        """Check each plant-side value against its declaration, then how they fit together;
        resolve the default duration. Raises ParameterError."""
        for p in PLANT_PARAMS:
            setattr(self, p.name, p.check(getattr(self, p.name)))
        if self.scenario == "crossing" and self.guideway == "rigid":
            raise ParameterError("scenario 'crossing' with guideway = 'rigid': expected --guideway single_span or "
                                 "two_span (a rigid guideway has nothing to cross)")
        if self.guideway == "two_span" and self.spans % 2:
            raise ParameterError(f"spans = {self.spans} with guideway = 'two_span': expected an even number "
                                 "(each two-span beam has two spans)")
        self.beam()
        if self.vehicle_parameters:
            known = [f.name for f in dataclasses.fields(VehicleParameters)] + ["values_per"]
            for key in self.vehicle_parameters:
                if key not in known:
                    raise ParameterError(f"vehicle_parameters: unknown key {short_repr(key)}"
                                         + did_you_mean(str(key), sorted(known))
                                         + f"; expected some of {sorted(known)}")
            values = {k: v for k, v in self.vehicle_parameters.items() if k != "values_per"}
            try:
                self.vehicle_set().vehicle.replace(**values)  # validates the values
            except ParameterError as err:   # named as the run parameter that holds it
                raise ParameterError(str(err).replace("VehicleParameters.", "vehicle_parameters.", 1)) from None
            self.vehicle_override(self.vehicle_set().vehicle)   # values_per given where the readings differ
        if self.duration is None:
            self.duration = (self.crossing_duration() if self.scenario == "crossing"
                             else DEFAULT_DURATION[self.scenario])
        if self.faults:
            from .faults import parse_faults
            c = self.consist()
            steps = self.duration * self.control_rate
            parse_faults(self.faults, self.control_period, int(round(steps)) if math.isfinite(steps) else 0,
                         c.n_magnets, c.n_cars, pitch=c.pitch)
        for key, cls in (("primary_actuator", PrimaryActuatorConfig), ("secondary_actuator", SecondaryActuatorConfig),
                         ("sensors", SensorConfig)):
            check_section(key, getattr(self, key), cls)
        self.consist()
        if self.min_air_gap >= self.nominal_air_gap:
            raise ParameterError(f"min_air_gap = {short_repr(self.min_air_gap)} m: expected less than nominal_air_gap = "
                                 f"{short_repr(self.nominal_air_gap)} m (the safety limit lies below the air gap at rest)")
        steps = self.duration * self.control_rate
        if not math.isfinite(steps) or steps > MAX_STEPS:
            raise ParameterError(f"duration = {self.duration:g} s at control_rate = {self.control_rate:g} Hz is "
                                 f"{steps:.3g} steps: expected a run of at most {MAX_STEPS:.0e} steps")
        if round(steps) < 1:
            raise ParameterError(f"duration = {short_repr(self.duration)} s: expected at least one control period "
                                 f"({self.control_period:g} s at control_rate = {self.control_rate:g} Hz)")


PlantRunConfig = dataclasses.make_dataclass(
    "PlantRunConfig", [p.dataclass_field() for p in PLANT_PARAMS], bases=(PlantRun,),
    namespace={"__post_init__": lambda self: self.check_plant(), "__module__": __name__,
               "__doc__": "The plant side of a run alone (PLANT_PARAMS; what the plant node's defaults come from)."})


# ------------------------------------------------------------------ the plant node's parameters
#: plant node parameters that are not run parameters: (name, default, description)
NodeSpec = list[tuple[str, Any, str]]


def plant_node_parameters(run: PlantRun, vehicle: VehicleParameters, run_config: str = "") -> dict[str, Any]:
    """The plant node's parameters of a run (nested as in params.yaml): its timing and loop
    settings, ``consist.*``, ``vehicle.*`` (``vehicle``: per magnet / link, resolved by the
    caller from the design and the set), ``scenario.*``, ``guideway.*``, the hardware and
    sensor models, and the orchestrator's ``run_config`` JSON."""
    consist = run.consist()
    return {
        "mode": run.mode, "duration": float(run.duration), "control_period": run.control_period,
        "substeps": int(run.substeps), "nominal_air_gap": run.nominal_air_gap, "min_air_gap": run.min_air_gap,
        "command_timeout": run.command_timeout, "run_config": run_config, "executor": run.executor,
        "faults": json.dumps(run.faults), "touchdown": run.touchdown, "clock_every": int(run.clock_every),
        "batch_steps": int(run.batch_steps),
        "consist": {**consist.as_dict(), "magnet_positions": [float(x) for x in consist.magnet_positions]},
        "vehicle": vehicle.as_dict(),
        "scenario": {"kind": run.scenario, "amplitude": run.amplitude, "start_time": run.start_time,
                     "frequency": run.frequency, "width": run.width, "roughness_amplitude": run.roughness_amplitude(),
                     "speed": run.vehicle_speed(), "seed": int(run.seed), "fade_in": float(run.fade_in),
                     "f_min": ScenarioConfig.f_min, "f_max": ScenarioConfig.f_max},
        "primary_actuator": PrimaryActuatorConfig(**run.primary_actuator).as_dict(),
        "secondary_actuator": SecondaryActuatorConfig(**run.secondary_actuator).as_dict(),
        "sensors": SensorConfig(**run.sensors).as_dict(),
        "guideway": {"kind": run.guideway, "coupling": run.coupling, "spans": int(run.spans), **run.beam().as_dict()},
    }


#: the description of each plant node parameter: the run parameter it comes from, or its own
_NODE_HELP: dict[str, str | Callable[[str], str]] = {
    "control_period": "control period T [s] (1 / control_rate)",
    "run_config": "JSON of the orchestrator's run configuration, published on /maglev/run_config",
    "faults": "fault schedule, JSON list of faults (maglev_sim.faults; '[]' = none)",
    "consist.n_cars": "cars M", "consist.magnets_per_car": "magnets per car N",
    "consist.magnet_positions": "position of each magnet behind its car's front [m], N values",
    "scenario.kind": "step | sine | bump | roughness | crossing",
    "scenario.roughness_amplitude": "roughness A [m] (Eq. 44)",
    "scenario.f_min": "roughness band low edge [Hz]", "scenario.f_max": "roughness band high edge [Hz]",
    "guideway.kind": "rigid | single_span | two_span", "guideway.n_modes": "modes per beam",
}
_SECTION_HELP = {"vehicle": "per magnet / per link (SI)", "primary_actuator": "electro-hydraulic actuator (SI)",
                 "secondary_actuator": "ER damper (SI)", "sensors": "sensor model (SI)",
                 "guideway": "Bernoulli-Euler span (SI), Table 1"}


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


def plant_node_defaults() -> NodeSpec:
    """(name, default, description) of the plant node's run-derived parameters: the values
    ``plant_node_parameters`` gives the default run (PlantRunConfig()), so the node's
    defaults are the run's."""
    run = PlantRunConfig()
    vehicle = run.vehicle_set().per_magnet(run.magnets_per_car)
    out: NodeSpec = []
    for name, value in flatten(plant_node_parameters(run, vehicle)).items():
        out.append((name, value, _describe(name)))
    return out


def _describe(name: str) -> str:
    if name in _NODE_HELP:
        return _NODE_HELP[name]
    section, _, leaf = name.rpartition(".")
    source = PLANT_PARAM.get(leaf) if section in ("", "scenario", "consist", "guideway") else None
    if source is not None:
        return source.help + source.unit_text()
    return _SECTION_HELP.get(section, name)

"""A run as data: design, scenario, consist, rates, hardware and sensor models, and the
ROS parameter files the nodes get (no rclpy).

``RunConfig`` is the one declaration of every run parameter: each field carries its
default, unit, help text and check in its metadata (``run_param``). From it come the
YAML ``--config`` keys (the field names), the CLI flags of run_graph.py and simulate.py
(maglev_bringup.cli), the validation, and, through ``node_parameters(cfg)`` (the only
place where run settings become node settings), the ``params.yaml`` of a run.

Per-car and per-magnet values: the control laws (K of the lag-lead, c_sky of the
skyhook) and a vehicle set with ``values_per: car`` (Table 2) describe one car; with N
magnets per car, node_parameters shares the primary law, masses, springs and dampers out
equally over the N magnets/links (docs/conventions.md). M = N = 1 is Section 3 exactly.
"""
from __future__ import annotations

import dataclasses
import difflib
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from maglev_control.designs import DESIGN_NAMES, get_design
from maglev_control.estimators import PRIMARY_ESTIMATORS, INTEGRATORS
from maglev_control.lag_lead import DISCRETISATIONS
from maglev_sim.actuators import PrimaryActuatorConfig, SecondaryActuatorConfig
from maglev_sim.consist import Consist
from maglev_sim.constants import MIN_AIR_GAP, NOMINAL_AIR_GAP
from maglev_sim.guideway import load_beam_parameters
from maglev_sim.guideway_coupling import COUPLINGS, GUIDEWAY_KINDS
from maglev_sim.guideway_inputs import SCENARIO_KINDS
from maglev_sim.pacing import MODES
from maglev_sim.parameters import ParameterError, load_study_parameters
from maglev_sim.sensors import SensorConfig
from maglev_sim.step_batch import DEFAULT_BATCH_STEPS
from maglev_sim.topics import RUN_CONFIG_FORMAT

NODE_NAMES = {"plant": "maglev_plant", "primary": "maglev_primary_controller",
              "secondary": "maglev_secondary_controller", "recorder": "maglev_recorder",
              "foxglove": "maglev_foxglove_bridge"}
DEFAULT_DURATION = {"step": 3.0, "sine": 5.0, "bump": 3.0, "roughness": 30.0}   # crossing: crossing_duration()
CROSSING_SETTLE = 0.5   # [s] simulated after the last magnet left the last span
VEHICLE_SETS = ("table2", "table1")


def run_param(default: Any, help: str, unit: str = "", choices: tuple | None = None, minimum: float | None = None,
              exclusive: bool = False, kind: type | None = None, cli: str | None = "auto") -> Any:
    """A dataclass field with the parameter's declaration in its metadata.

    Args:
        default: default value (None: resolved from the study or the scenario).
        help: one line for --help and the docs.
        unit: SI unit ('' for none).
        choices: allowed values.
        minimum: lowest allowed value (``exclusive``: the value must exceed it).
        kind: the value's type (float, int, bool, str, list, dict); default: type(default).
        cli: 'auto' (a --flag), None (YAML only), or a custom flag handled in maglev_bringup.cli.
    """
    meta = {"help": help, "unit": unit, "choices": choices, "minimum": minimum, "exclusive": exclusive,
            "kind": kind or type(default), "cli": cli}
    if isinstance(default, (dict, list)):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def _check_field(f: dataclasses.Field, value: Any, where: str) -> Any:
    """Coerce and check one value against its declaration; returns the value to keep."""
    m = f.metadata
    kind = m["kind"]
    name = f"{where}{f.name}"
    if value is None:
        if f.default is None:      # None means "resolved from the study or the scenario"
            return None
        what = {float: "a number", int: "an integer", bool: "true or false", str: "a string",
                dict: "a mapping", list: "a list"}.get(kind, kind.__name__)
        raise ParameterError(f"{name} = null: expected {what}{_unit(m)} (leave the key out for the default)")
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"{name} = {value!r}: expected a number{_unit(m)}")
        value = float(value)
        if not math.isfinite(value):
            raise ParameterError(f"{name} = {value!r}: expected a finite number{_unit(m)}")
    elif kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{name} = {value!r}: expected an integer")
    elif kind is bool:
        if not isinstance(value, bool):
            raise ParameterError(f"{name} = {value!r}: expected true or false")
    elif kind is str:
        if not isinstance(value, str):
            raise ParameterError(f"{name} = {value!r}: expected a string")
    elif kind is dict:
        if not isinstance(value, dict):
            raise ParameterError(f"{name} = {value!r}: expected a mapping")
    elif kind is list:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{name} = {value!r}: expected a list")
        value = list(value)
    if m["choices"] is not None and value not in m["choices"]:
        hint = difflib.get_close_matches(str(value), [str(c) for c in m["choices"]], n=1)
        raise ParameterError(f"{name} = {value!r}: expected one of {list(m['choices'])}"
                             + (f" (did you mean {hint[0]!r}?)" if hint else ""))
    low = m["minimum"]
    if low is not None and (value < low or (m["exclusive"] and value == low)):
        raise ParameterError(f"{name} = {value!r}: expected a value {'>' if m['exclusive'] else '>='} {low}{_unit(m)}")
    return value


def _unit(meta: dict) -> str:
    return f" [{meta['unit']}]" if meta["unit"] else ""


def _check_section(name: str, values: dict, cls: type) -> None:
    """A nested section (primary_actuator, secondary_actuator, sensors): unknown keys are
    named with the nearest valid key, bad values by the section's own check."""
    known = [f.name for f in dataclasses.fields(cls)]
    for key in values:
        if key not in known:
            hint = difflib.get_close_matches(str(key), known, n=1)
            raise ParameterError(f"{name}: unknown key {key!r}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
                                 + f"; expected some of {known}")
    try:
        cls(**values)
    except TypeError as err:  # e.g. a value the section's arithmetic cannot take
        raise ParameterError(f"{name} = {values!r}: {err}") from None


@dataclass
class RunConfig:
    """One run. Units SI; rates in Hz. Field metadata: see ``run_param``."""

    design: str = run_param("active_primary_semiactive_secondary", "suspension design", choices=DESIGN_NAMES)
    scenario: str = run_param("step", "guideway input", choices=SCENARIO_KINDS, cli=None)
    duration: float | None = run_param(None, "simulated seconds (default: step 3, sine 5, bump 3, roughness 30, "
                                             "crossing: until the train left the last span + 0.5)",
                                       "s", minimum=0.0, exclusive=True, kind=float)
    mode: str = run_param("lockstep", "loop closure", choices=MODES)
    control_rate: float = run_param(1000.0, "control rate", "Hz", minimum=0.0, exclusive=True)
    substeps: int = run_param(10, "plant integration steps per control period", minimum=1)
    amplitude: float = run_param(1.0e-3, "step height / sine amplitude / bump height", "m")
    start_time: float = run_param(0.1, "the input starts at", "s", minimum=0.0)
    frequency: float = run_param(1.0, "sine frequency", "Hz", minimum=0.0, exclusive=True)
    width: float = run_param(0.2, "bump duration", "s", minimum=0.0, exclusive=True)
    roughness: float | None = run_param(None, "roughness amplitude A of Eq. 44 (default: the study's 1e-6)", "m",
                                        minimum=0.0, exclusive=True, kind=float)
    speed: float | None = run_param(None, "vehicle speed v: roughness spectrum and each magnet's input delay "
                                          "(default: the study's 100)", "m/s", minimum=0.0, exclusive=True,
                                    kind=float)
    seed: int = run_param(0, "roughness seed", minimum=0)
    fade_in: float = run_param(2.0, "roughness raised-cosine fade-in", "s", minimum=0.0)
    nominal_air_gap: float = run_param(NOMINAL_AIR_GAP, "air gap at equilibrium", "m", minimum=0.0, exclusive=True)
    min_air_gap: float = run_param(MIN_AIR_GAP, "air-gap safety limit (an event below it)", "m", minimum=0.0)
    vehicle: str = run_param("table2", "vehicle parameter set: table2 (TR06, Sec. 3) or table1 (Sec. 2)",
                             choices=VEHICLE_SETS)
    vehicle_parameters: dict = run_param({}, "override values of the vehicle set: primary_mass, secondary_mass, "
                                              "primary_damping, secondary_damping, primary_stiffness, "
                                              "secondary_stiffness (SI; per car for table2, per magnet of the "
                                              "set's reference N for table1)", kind=dict, cli=None)
    cars: int = run_param(1, "cars M", minimum=1)
    magnets_per_car: int = run_param(1, "magnets per car N", minimum=1)
    car_length: float | None = run_param(None, "car front to next car front (default: the vehicle set's)", "m",
                                         minimum=0.0, exclusive=True, kind=float)
    magnet_positions: list | None = run_param(None, "N positions of the magnets behind the car's front "
                                                    "(default: evenly spread)", "m", kind=list, cli=None)
    intercar_stiffness: float | None = run_param(None, "k_v between neighbouring cars (default: the set's)",
                                                 "N/m", minimum=0.0, kind=float)
    intercar_damping: float | None = run_param(None, "c_v between neighbouring cars (default: the set's)",
                                               "N s/m", minimum=0.0, kind=float)
    guideway: str = run_param("rigid", "guideway: rigid, or flexible Bernoulli-Euler spans (Section 2.3)",
                              choices=GUIDEWAY_KINDS)
    coupling: str = run_param("coupled", "flexible guideway: coupled, or uncoupled (the beams carry the moving "
                                         "weights only)", choices=COUPLINGS)
    spans: int = run_param(4, "flexible guideway: spans K of the line (even for two_span); the front magnet "
                              "reaches the first span at start_time", minimum=1)
    span_length: float | None = run_param(None, "span length L (default: Table 1's)", "m", minimum=0.0,
                                          exclusive=True, kind=float)
    bending_stiffness: float | None = run_param(None, "beam EI (default: Table 1's)", "N m^2", minimum=0.0,
                                                exclusive=True, kind=float)
    mass_per_length: float | None = run_param(None, "beam mass per length m (default: Table 1's)", "kg/m",
                                              minimum=0.0, exclusive=True, kind=float)
    modal_damping: float | None = run_param(None, "beam modal damping zeta_n (default: Table 1's 0.03)", "",
                                            minimum=0.0, kind=float)
    beam_modes: int | None = run_param(None, "modes per beam (default 5, as the study)", minimum=1, kind=int)
    faults: list = run_param([], "fault schedule: a list of faults (maglev_sim.faults: kind, start/end steps "
                                 "or start_time/end_time, target and parameters)", kind=list, cli="--faults")
    touchdown: str = run_param("stop", "air gap below zero: stop the run (exit 6), or continue (no contact "
                                       "model: the negative gap is reported)", choices=("stop", "continue"))
    primary_actuator: dict = run_param({}, "PrimaryActuatorConfig fields", kind=dict, cli="--primary-actuator")
    secondary_actuator: dict = run_param({}, "SecondaryActuatorConfig fields", kind=dict, cli="--secondary-actuator")
    sensors: dict = run_param({}, "SensorConfig fields", kind=dict, cli="--sensor-noise")
    semi_active: bool = run_param(False, "clip the skyhook to what the ER damper can do")
    estimator: str = run_param("gap_guideway", "primary position estimator", choices=PRIMARY_ESTIMATORS)
    discretisation: str = run_param("tustin", "lag-lead discretisation", choices=DISCRETISATIONS)
    integrator: str = run_param("rectangular", "secondary velocity integrator", choices=INTEGRATORS)
    primary_gain: float | None = run_param(None, "override the lag-lead gain K (per car)", "N/m", minimum=0.0,
                                           kind=float)
    skyhook_damping: float | None = run_param(None, "override the skyhook damping c_sky (per car)", "N s/m",
                                              minimum=0.0, kind=float)
    command_timeout: float = run_param(2.0, "lockstep: wall time to wait for a command before fallback", "s",
                                       minimum=0.0, exclusive=True)
    executor: str = run_param("events", "rclpy executor", choices=("events", "single"))
    record: bool = run_param(True, "record the bag", cli=None)
    clock_every: int = run_param(10, "publish /clock on every this many steps (tools only: the lockstep "
                                     "handshake keys on the step index in the messages)", "steps", minimum=1)
    batch_steps: int = run_param(DEFAULT_BATCH_STEPS, "steps of ground truth and loop status per message "
                                 "(/maglev/state_batch, /maglev/loop_status_batch; 1: a message per step)",
                                 "steps", minimum=1)
    realtime_priority: int = run_param(0, "SCHED_FIFO priority (1-99) of the plant and controller processes, "
                                          "via chrt; 0: normal scheduling. Needs root or an RLIMIT_RTPRIO that "
                                          "allows it (docs/benchmarks.md)", minimum=0)
    allow_unstable: bool = run_param(False, "run even if the closed loop at the control rate is unstable "
                                            "(otherwise refused up front with its unstable poles named)")
    foxglove: bool = run_param(False, "serve the run live to Foxglove: a WebSocket bridge on foxglove_host:"
                                      "foxglove_port (docs/viewing-bags.md)")
    foxglove_port: int = run_param(8765, "TCP port of the Foxglove bridge (0: any free port)", minimum=0)
    foxglove_host: str = run_param("127.0.0.1", "address the Foxglove bridge listens on (127.0.0.1: this "
                                                "machine only; 0.0.0.0: every interface)")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            setattr(self, f.name, _check_field(f, getattr(self, f.name), ""))
        if self.scenario == "crossing" and self.guideway == "rigid":
            raise ParameterError("scenario 'crossing' with guideway = 'rigid': expected --guideway single_span or "
                                 "two_span (a rigid guideway has nothing to cross)")
        if self.guideway == "two_span" and self.spans % 2:
            raise ParameterError(f"spans = {self.spans} with guideway = 'two_span': expected an even number "
                                 "(each two-span beam has two spans)")
        self.beam()
        if self.faults:
            from maglev_sim.faults import parse_faults
            c = self.consist()
            parse_faults(self.faults, self.control_period, 0, c.n_magnets, c.n_cars)
        if self.vehicle_parameters:
            from maglev_sim.parameters import VehicleParameters
            known = {f.name for f in dataclasses.fields(VehicleParameters)}
            for key in self.vehicle_parameters:
                if key not in known:
                    hint = difflib.get_close_matches(str(key), sorted(known), n=1)
                    raise ParameterError(f"vehicle_parameters: unknown key {key!r}"
                                         + (f" (did you mean {hint[0]!r}?)" if hint else "")
                                         + f"; expected some of {sorted(known)}")
            self.vehicle_set().vehicle.replace(**self.vehicle_parameters)  # validates the values
        if self.duration is None:
            self.duration = (self.crossing_duration() if self.scenario == "crossing"
                             else DEFAULT_DURATION[self.scenario])
        # validate the nested sections now, with their own messages
        for key, cls in (("primary_actuator", PrimaryActuatorConfig), ("secondary_actuator", SecondaryActuatorConfig),
                         ("sensors", SensorConfig)):
            _check_section(key, getattr(self, key), cls)
        self.consist()
        if self.min_air_gap >= self.nominal_air_gap:
            raise ParameterError(f"min_air_gap = {self.min_air_gap!r} m: expected less than nominal_air_gap = "
                                 f"{self.nominal_air_gap!r} m (the safety limit lies below the air gap at rest)")
        if round(self.duration * self.control_rate) < 1:
            raise ParameterError(f"duration = {self.duration!r} s: expected at least one control period "
                                 f"({self.control_period:g} s at control_rate = {self.control_rate:g} Hz)")
        from .realtime_priority import check_priority
        check_priority(self.realtime_priority)
        if self.foxglove_port > 65535:
            raise ParameterError(f"foxglove_port = {self.foxglove_port!r}: expected a TCP port 0..65535 "
                                 "(0: any free port)")
        if not self.foxglove_host.strip():
            raise ParameterError(f"foxglove_host = {self.foxglove_host!r}: expected an address to listen on, "
                                 "e.g. 127.0.0.1")
        if not self.allow_unstable:
            check_loop_stability(self)

    @property
    def control_period(self) -> float:
        return 1.0 / self.control_rate

    def vehicle_speed(self) -> float:
        return load_study_parameters().roughness.speed if self.speed is None else self.speed

    def beam(self):
        """The span's BeamParameters (Table 1's, with this run's overrides)."""
        b = load_beam_parameters()
        changes = {k: v for k, v in (("span_length", self.span_length), ("bending_stiffness", self.bending_stiffness),
                                     ("mass_per_length", self.mass_per_length),
                                     ("modal_damping", self.modal_damping), ("n_modes", self.beam_modes))
                   if v is not None}
        return b.replace(**changes) if changes else b

    def crossing_duration(self) -> float:
        """[s] until the last magnet left the last span, plus CROSSING_SETTLE."""
        c = self.consist()
        length = self.spans * self.beam().span_length + float(c.magnet_offsets.max())
        return self.start_time + length / self.vehicle_speed() + CROSSING_SETTLE

    def vehicle_set(self):
        return load_study_parameters().vehicle_sets[self.vehicle]

    def consist(self) -> Consist:
        """The run's consist (defaults from the vehicle set)."""
        vs = self.vehicle_set()
        return Consist(n_cars=self.cars, magnets_per_car=self.magnets_per_car,
                       car_length=vs.car_length if self.car_length is None else self.car_length,
                       magnet_positions=tuple(self.magnet_positions or ()),
                       intercar_stiffness=vs.intercar_stiffness if self.intercar_stiffness is None
                       else self.intercar_stiffness,
                       intercar_damping=vs.intercar_damping if self.intercar_damping is None
                       else self.intercar_damping)

    @classmethod
    def fields_declared(cls) -> tuple[dataclasses.Field, ...]:
        return dataclasses.fields(cls)

    @classmethod
    def from_mapping(cls, values: dict[str, Any], where: str = "run config") -> "RunConfig":
        """Build from a mapping; unknown keys are named with the nearest valid key."""
        cls.check_keys(values, where)
        return cls(**values)

    @classmethod
    def check_keys(cls, values: dict[str, Any], where: str = "run config") -> None:
        """ParameterError for a key that is not a run parameter, naming the nearest valid key."""
        known = [f.name for f in dataclasses.fields(cls)]
        for key in values:
            if key not in known:
                hint = difflib.get_close_matches(str(key), known, n=1)
                raise ParameterError(f"{where}: unknown key {key!r}"
                                     + (f" (did you mean {hint[0]!r}?)" if hint else "")
                                     + f"; valid keys: {', '.join(known)}")

    @classmethod
    def load(cls, path: str | Path) -> "RunConfig":
        return cls.from_mapping(read_yaml_mapping(path), where=str(path))

    def replace(self, **changes: Any) -> "RunConfig":
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class _RunYamlLoader(yaml.SafeLoader):
    """SafeLoader for run settings: ``1e-3`` is a number (YAML 1.1 reads it as a string),
    and a key given twice in one mapping is an error (SafeLoader keeps the last silently)."""

    yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen: dict[Any, int] = {}
            for key_node, _ in node.value:
                try:
                    key = self.construct_object(key_node, deep=True)
                    hash(key)
                except (TypeError, yaml.YAMLError):
                    continue  # SafeLoader reports an unhashable key itself
                line = key_node.start_mark.line + 1
                if key in seen:
                    raise _DuplicateKey(f"key {key!r} appears twice (lines {seen[key]} and {line}): "
                                        "expected each setting once")
                seen[key] = line
        return super().construct_mapping(node, deep=deep)


class _DuplicateKey(Exception):
    pass


_RunYamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def read_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """A YAML file of run settings as a mapping. Raises ParameterError naming the file and line."""
    try:
        with open(path, encoding="utf-8") as stream:
            raw = yaml.load(stream, Loader=_RunYamlLoader)  # noqa: S506 - a SafeLoader subclass
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ParameterError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', err)}") from None
    except _DuplicateKey as err:
        raise ParameterError(f"{path}: {err}") from None
    except UnicodeDecodeError as err:
        raise ParameterError(f"{path}: not a text file (byte {err.start} is not UTF-8): expected a YAML "
                             "mapping of run settings") from None
    except OSError as err:
        raise ParameterError(f"{path}: cannot read the run config: {err.strerror}") from None
    if raw is None:
        return {}
    if not isinstance(raw, dict):
        raise ParameterError(f"{path}: expected a YAML mapping of run settings (key: value), got "
                             f"{type(raw).__name__}")
    return raw


def control_laws(cfg: RunConfig) -> tuple[Any, Any, Any]:
    """(vehicle per car, primary law or None, secondary law or None) of the design + overrides."""
    design = get_design(cfg.design)
    primary, secondary = design.primary, design.secondary
    study = load_study_parameters()
    if cfg.primary_gain is not None:
        primary = (primary or study.primary_control).replace(gain=cfg.primary_gain)
    if cfg.skyhook_damping is not None:
        secondary = (secondary or study.secondary_control).replace(skyhook_damping=cfg.skyhook_damping)
    vehicle = design.vehicle if cfg.vehicle == "table2" else cfg.vehicle_set().vehicle
    if cfg.vehicle != "table2" and cfg.design == "passive_adjustment":
        raise ParameterError("design 'passive_adjustment' places the TR06 (table2) poles: expected "
                             "vehicle = table2 with it")
    if cfg.vehicle_parameters:
        vehicle = vehicle.replace(**cfg.vehicle_parameters)
    return vehicle, primary, secondary


UNSTABLE_TOLERANCE = 1e-9   # |z| > 1 + tol (sampled) or Re(s) > tol |s| (continuous) is unstable


@dataclass(frozen=True)
class LoopPoles:
    """The poles the start-up stability check looks at (``loop_poles``).

    ``continuous``: eigenvalues [1/s] of ``maglev_control.designs.closed_loop`` of one car
    (the design's vehicle and laws with this run's overrides, per-car totals).
    ``sampled``: eigenvalues z of that car's sampled-data loop as the run closes it: the
    vehicle held over each control period (exact ZOH), the lag-lead discretised as the
    controller does (``discretisation``), the skyhook on the integrated mean accelerometer
    (``integrator``), the electro-hydraulic actuator's lag if selected, and the loop's
    transport delay (``sensors.delay_steps``, plus one period in real-time mode). Not in
    the model: intercar coupling, a flexible guideway, the complementary estimator, sensor
    noise, force/stroke limits and the ER damper's clipping (nonlinear).
    """

    continuous: np.ndarray
    sampled: np.ndarray
    period: float

    def unstable_continuous(self) -> list[complex]:
        return sorted((complex(p) for p in self.continuous
                       if p.real > UNSTABLE_TOLERANCE * max(1.0, abs(p)) and p.imag >= 0), key=lambda p: -p.real)

    def unstable_sampled(self) -> list[complex]:
        return sorted((complex(z) for z in self.sampled if abs(z) > 1.0 + UNSTABLE_TOLERANCE and z.imag >= 0),
                      key=lambda z: -abs(z))

    @property
    def stable(self) -> bool:
        return not self.unstable_continuous() and not self.unstable_sampled()


def _sampled_loop_poles(vehicle, primary, secondary, period: float, discretisation: str, integrator: str,
                        delay: int, eh_bandwidth_hz: float | None) -> np.ndarray:
    """Eigenvalues z of one car's sampled-data closed loop (see LoopPoles)."""
    from scipy.linalg import expm

    from maglev_control.lag_lead import discrete_coefficients
    from maglev_sim.vehicle import STATE_NAMES, vehicle_matrices

    m = vehicle_matrices(vehicle)
    a, bf = m.a, m.b[:, 1:]                       # inputs f_p, f_s (y_i = 0 for the poles)
    if eh_bandwidth_hz is not None:               # realised f_p' = w (f_p,cmd - f_p)
        w, n0 = 2.0 * math.pi * eh_bandwidth_hz, a.shape[0]
        a2 = np.zeros((n0 + 1, n0 + 1))
        a2[:n0, :n0], a2[:n0, n0], a2[n0, n0] = a, bf[:, 0], -w
        b2 = np.zeros((n0 + 1, 2))
        b2[n0, 0], b2[:n0, 1] = w, bf[:, 1]
        a, bf = a2, b2
    n = a.shape[0]
    blk = np.zeros((n + 2, n + 2))
    blk[:n, :n], blk[:n, n:] = a * period, bf * period
    e = expm(blk)
    ad, bd = e[:n, :n], e[:n, n:]
    sel = np.zeros((2, n))                        # measured: y_p (gap + guideway), v_s (integrated)
    sel[0, STATE_NAMES.index("y_p")] = sel[1, STATE_NAMES.index("v_s")] = 1.0
    # controller: xc' = Ac xc + Bc y, f = Cc xc + Dc y
    ac, bc, cc = [], [], []
    dc = np.zeros((2, 2))
    if primary is not None:                       # u = b0 y + xi, xi' = -a1 xi + (b1 - a1 b0) y, f = -u
        b0, b1, a1 = discrete_coefficients(primary, period, discretisation)
        ac.append(-a1), bc.append([b1 - a1 * b0, 0.0]), cc.append([-1.0, 0.0])
        dc[0, 0] = -b0
    if secondary is not None:
        c = secondary.skyhook_damping
        if integrator == "trapezoidal":           # v_hat_k = (v_k + v_{k-1})/2 (+ a constant)
            ac.append(0.0), bc.append([0.0, 1.0]), cc.append([0.0, -0.5 * c])
            dc[1, 1] = -0.5 * c
        else:                                     # rectangular on the mean accelerometer: v_k
            dc[1, 1] = -c
    nc = len(ac)
    ac_m, bc_m = np.diag(ac) if nc else np.zeros((0, 0)), np.array(bc).reshape(nc, 2)
    cc_m = np.array(cc).T.reshape(2, nc)
    nq = 2 * delay
    big = np.zeros((n + nc + nq, n + nc + nq))
    ix, ic, iq = slice(0, n), slice(n, n + nc), slice(n + nc, n + nc + nq)
    f_x, f_c = dc @ sel, cc_m                     # the force computed from sample k
    big[ic, ix], big[ic, ic] = bc_m @ sel, ac_m
    if delay == 0:
        big[ix, ix], big[ix, ic] = ad + bd @ f_x, bd @ f_c
    else:                                         # q_1 <- f; q_{i+1} <- q_i; applied: q_d
        big[ix, ix] = ad
        big[ix, n + nc + nq - 2: n + nc + nq] = bd
        big[n + nc: n + nc + 2, ix], big[n + nc: n + nc + 2, ic] = f_x, f_c
        for i in range(1, delay):
            r = n + nc + 2 * i
            big[r: r + 2, r - 2: r] = np.eye(2)
    return np.linalg.eigvals(big)


def loop_poles(cfg: RunConfig, primary_gain: float | None = None,
               skyhook_damping: float | None = None) -> LoopPoles:
    """The closed loop's poles of ``cfg`` (optionally with another K or c_sky): LoopPoles."""
    from maglev_control.designs import closed_loop

    vehicle_car, primary, secondary = control_laws(cfg)
    if primary is not None and primary_gain is not None:
        primary = primary.replace(gain=primary_gain)
    if secondary is not None and skyhook_damping is not None:
        secondary = secondary.replace(skyhook_damping=skyhook_damping)
    vehicle = cfg.vehicle_set().per_magnet(1, vehicle_car)      # the whole car (per-car totals)
    continuous = np.linalg.eigvals(closed_loop(vehicle, primary, secondary).A)
    act = PrimaryActuatorConfig(**cfg.primary_actuator)
    sens = SensorConfig(**cfg.sensors)
    delay = int(sens.delay_steps) + (1 if cfg.mode == "realtime" else 0)
    sampled = _sampled_loop_poles(vehicle, primary, secondary, cfg.control_period, cfg.discretisation,
                                  cfg.integrator, delay,
                                  act.bandwidth_hz if act.model == "electrohydraulic" and primary else None)
    return LoopPoles(continuous, sampled, cfg.control_period)


def _largest_stable(cfg: RunConfig, name: str, value: float) -> float | None:
    """The largest stable value of primary_gain / skyhook_damping below ``value`` (bisection),
    None if even zero is unstable."""
    def stable(x: float) -> bool:
        return loop_poles(cfg, **{name: x}).stable
    if not stable(0.0):
        return None
    lo, hi = 0.0, value
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        if hi - lo < 1e-3 * hi:
            break
    return lo


def _z_text(z: complex, period: float) -> str:
    s = np.log(complex(z)) / period
    return (f"z = {z.real:.4g}{z.imag:+.4g}j (|z| = {abs(z):.4g}: grows x{abs(z):.3g} per period; "
            f"s = {s.real:.4g}{abs(s.imag):+.4g}j 1/s, {abs(s.imag) / (2 * math.pi):.4g} Hz)")


def check_loop_stability(cfg: RunConfig) -> None:
    """Refuse a run whose closed loop is unstable (ParameterError naming the inputs, the
    unstable poles and the way out: ``allow_unstable: true`` / ``--allow-unstable``)."""
    poles = loop_poles(cfg)
    if poles.stable:
        return
    vehicle_car, primary, secondary = control_laws(cfg)
    inputs = [f"design = {cfg.design!r}"]
    if primary is not None:
        inputs.append(f"primary_gain = {primary.gain:.4g} N/m" + (" (the design's)" if cfg.primary_gain is None else ""))
    if secondary is not None:
        inputs.append(f"skyhook_damping = {secondary.skyhook_damping:.4g} N s/m"
                      + (" (the design's)" if cfg.skyhook_damping is None else ""))
    inputs.append(f"control_rate = {cfg.control_rate:g} Hz, mode = {cfg.mode!r}")
    if SensorConfig(**cfg.sensors).delay_steps:
        inputs.append(f"sensors.delay_steps = {SensorConfig(**cfg.sensors).delay_steps}")
    if cfg.vehicle_parameters:
        inputs.append(f"vehicle_parameters = {cfg.vehicle_parameters}")
    parts = []
    cont = poles.unstable_continuous()
    if cont:
        parts.append("continuous closed-loop pole(s) " + ", ".join(f"s = {p.real:.4g}{p.imag:+.4g}j 1/s"
                                                                    for p in cont[:4]))
    samp = poles.unstable_sampled()
    if samp:
        parts.append(f"sampled-data pole(s) at {cfg.control_rate:g} Hz " + ", ".join(_z_text(z, poles.period)
                                                                                   for z in samp[:4]))
    hints = []
    for name, law, attr in (("primary_gain", primary, "gain"), ("skyhook_damping", secondary, "skyhook_damping")):
        if law is not None and getattr(law, attr) > 0:
            best = _largest_stable(cfg, name, getattr(law, attr))
            if best is not None and best > 0:
                hints.append(f"{name} below about {best:.3g} is stable here")
    raise ParameterError(
        f"the closed loop is unstable with {', '.join(inputs)}: {'; '.join(parts)}; expected every pole "
        f"inside the unit circle (|z| < 1, Re s < 0)" + (f" ({'; '.join(hints)})" if hints else "")
        + ". Lower the gain, raise control_rate, or set allow_unstable: true (--allow-unstable) to run it anyway")


def node_parameters(cfg: RunConfig, bag_path: str = "", summary_path: str = "",
                    expect_recorder: bool = True, foxglove_stats_path: str = "",
                    requests_path: str = "") -> dict[str, dict[str, Any]]:
    """ROS parameter file content: ``{node_name: {"ros__parameters": {...}}}``."""
    study = load_study_parameters()
    vehicle_car, primary, secondary = control_laws(cfg)
    consist = cfg.consist()
    n_per = consist.magnets_per_car
    vehicle = cfg.vehicle_set().per_magnet(n_per, vehicle_car)
    roughness_a = study.roughness.amplitude if cfg.roughness is None else cfg.roughness
    speed = study.roughness.speed if cfg.speed is None else cfg.speed
    run_config = {
        "format": RUN_CONFIG_FORMAT, "design": cfg.design,
        "primary_control": primary.as_dict() if primary else None,
        "secondary_control": secondary.as_dict() if secondary else None,
        "vehicle_per_car": vehicle_car.as_dict(), "vehicle_set": cfg.vehicle,
        "semi_active": cfg.semi_active, "estimator": cfg.estimator, "discretisation": cfg.discretisation,
        "integrator": cfg.integrator,
        "run": cfg.as_dict(),
    }
    plant = {
        "design": cfg.design, "mode": cfg.mode, "duration": float(cfg.duration),
        "control_period": cfg.control_period, "substeps": int(cfg.substeps),
        "nominal_air_gap": cfg.nominal_air_gap, "min_air_gap": cfg.min_air_gap,
        "command_timeout": cfg.command_timeout,
        "required_sensor_subscribers": 3 if expect_recorder else 2,
        "required_ready_nodes": [NODE_NAMES["primary"], NODE_NAMES["secondary"]]
        + ([NODE_NAMES["recorder"]] if expect_recorder else []),
        "required_subscribers_all_topics": 1 if expect_recorder else 0,
        "summary_path": summary_path, "requests_path": requests_path, "run_config": json.dumps(run_config),
        "executor": cfg.executor,
        "faults": json.dumps(cfg.faults), "touchdown": cfg.touchdown, "clock_every": int(cfg.clock_every),
        "batch_steps": int(cfg.batch_steps),
        "consist": {**consist.as_dict(), "magnet_positions": [float(x) for x in consist.magnet_positions]},
        "vehicle": vehicle.as_dict(),
        "scenario": {"kind": cfg.scenario, "amplitude": cfg.amplitude, "start_time": cfg.start_time,
                     "frequency": cfg.frequency, "width": cfg.width, "roughness_amplitude": roughness_a,
                     "speed": speed, "seed": int(cfg.seed),
                     "fade_in": float(cfg.fade_in)},
        "primary_actuator": PrimaryActuatorConfig(**cfg.primary_actuator).as_dict(),
        "secondary_actuator": SecondaryActuatorConfig(**cfg.secondary_actuator).as_dict(),
        "sensors": SensorConfig(**cfg.sensors).as_dict(),
        "guideway": {"kind": cfg.guideway, "coupling": cfg.coupling, "spans": int(cfg.spans),
                     **cfg.beam().as_dict()},
    }
    law_p = primary or study.primary_control.replace(gain=0.0)
    law_s = secondary or study.secondary_control.replace(skyhook_damping=0.0)
    nodes = {
        NODE_NAMES["plant"]: plant,
        NODE_NAMES["primary"]: {
            "gain": law_p.gain / n_per, "zero": law_p.zero, "pole": law_p.pole,
            "control_period": cfg.control_period, "nominal_air_gap": cfg.nominal_air_gap,
            "estimator": cfg.estimator, "discretisation": cfg.discretisation, "executor": cfg.executor,
            "n_magnets": consist.n_magnets,
            "required_command_subscribers": 2 if expect_recorder else 1},
        NODE_NAMES["secondary"]: {
            "skyhook_damping": law_s.skyhook_damping, "control_period": cfg.control_period,
            "nominal_air_gap": cfg.nominal_air_gap, "semi_active": cfg.semi_active,
            "integrator": cfg.integrator, "executor": cfg.executor,
            "n_cars": consist.n_cars, "n_magnets": consist.n_magnets,
            "required_command_subscribers": 2 if expect_recorder else 1},
    }
    if expect_recorder:
        nodes[NODE_NAMES["recorder"]] = {"bag_path": bag_path, "executor": cfg.executor}
    if cfg.foxglove:   # a viewer only: the plant never waits for it (maglev_analysis.foxglove_bridge_node)
        nodes[NODE_NAMES["foxglove"]] = {"host": cfg.foxglove_host, "port": int(cfg.foxglove_port),
                                         "stats_path": foxglove_stats_path, "executor": cfg.executor}
    return {name: {"ros__parameters": params} for name, params in nodes.items()}


def write_parameter_file(path: Path, params: dict[str, dict[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    return path

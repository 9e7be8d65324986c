"""A run as data: design, scenario, consist, rates, hardware and sensor models, and the
ROS parameter files the nodes get (no rclpy).

``RunConfig`` is made of the run parameters each package declares once
(maglev_sim.run_params.PLANT_PARAMS: the plant side; maglev_control.law_params.LAW_PARAMS:
the laws; ``ORCHESTRATION_PARAMS`` here: how the graph is run). Each declaration carries
its default, unit, help text and check; from them come the YAML ``--config`` keys (the
field names), the CLI flags of run_graph.py and simulate.py (maglev_bringup.cli), the
validation, and, through ``node_parameters(cfg)`` (the only place where run settings
become node settings, by the packages' own mappings), the ``params.yaml`` of a run. The
nodes' own defaults are the default run's (maglev_sim.run_params.plant_node_defaults,
maglev_control.law_params.*_node_defaults): no two defaults can differ.

Per-car and per-magnet values: the control laws (K of the lag-lead, c_sky of the
skyhook) and a vehicle set with ``values_per: car`` (Table 2) describe one car; with N
magnets per car, node_parameters shares the primary law, masses, springs and dampers out
equally over the N magnets/links (docs/conventions.md). M = N = 1 is Section 3 exactly.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from maglev_control.law_params import (LAW_PARAMS, LawRun, primary_node_parameters,
                                       secondary_node_parameters)
from maglev_control.run_stability import check_loop_stability, loop_poles  # noqa: F401 (loop_poles: a run's poles)
from maglev_sim.parameters import ParameterError, did_you_mean, short_repr
from maglev_sim.run_params import PLANT_PARAMS, Param, PlantRun, plant_node_parameters
from maglev_sim.topics import COMMAND_TOPICS, CONTROLLER_PROTOCOL, NODE_NAMES, RUN_CONFIG_FORMAT

from .steady_option import STEADY_HELP, resolve_steady
from .yaml_input import read_yaml_mapping

ORCHESTRATION_PARAMS: tuple[Param, ...] = (
    Param("realtime_priority", 0, "SCHED_FIFO priority (1-99) of the plant and controller processes, via chrt "
                                  "(the recorder one below); 0: normal scheduling. Needs root or an RLIMIT_RTPRIO "
                                  "that allows it (docs/benchmarks.md)", minimum=0),
    Param("allow_unstable", False, "run even if the closed loop at the control rate is unstable (otherwise "
                                   "refused up front with its unstable poles named)"),
    Param("allow_overrun", False, "real time: run even if the plant's cycle (timed over a warm-up before the run) "
                                  "takes more than half the control period (otherwise refused up front with the "
                                  "measured p99)"),
    Param("foxglove", False, "serve the run live to Foxglove: a WebSocket bridge on foxglove_host:foxglove_port "
                             "(docs/viewing-bags.md)"),
    Param("foxglove_port", 8765, "TCP port of the Foxglove bridge (0: any free port)", minimum=0),
    Param("foxglove_host", "127.0.0.1", "address the Foxglove bridge listens on (127.0.0.1: this machine only; "
                                        "0.0.0.0: every interface)"),
    Param("external", [], "controllers the project does not start (primary, secondary; --external primary,secondary "
                          "or repeated): the graph waits for any node speaking docs/controller-protocol.md instead",
          kind=list, cli="--external"),
    Param("steady", "", STEADY_HELP, cli="--steady"),
    Param("external_timeout", 60.0, "how long the plant waits for the external controller(s) to appear (then exit 3, "
                                    "naming the topic)", "s", minimum=0.0, exclusive=True),
)
#: every run parameter, in the order of --help and of a run's as_dict(): the design, the physics,
#: the laws' options, the loop's settings, the orchestration
_LOOP = [p.name for p in PLANT_PARAMS].index("command_timeout")
RUN_PARAMS: tuple[Param, ...] = (LAW_PARAMS[:1] + PLANT_PARAMS[:_LOOP] + LAW_PARAMS[1:] + PLANT_PARAMS[_LOOP:]
                                 + ORCHESTRATION_PARAMS)


class _RunConfigBase(PlantRun, LawRun):
    """The methods of RunConfig (its fields: RUN_PARAMS)."""

    def __post_init__(self) -> None:
        self.check_laws()
        auto_duration = self.duration is None
        self.check_plant()
        resolve_steady(self)   # a lead-in sets spans, exact puts the measured span's entry on a sample
        if auto_duration and self.scenario == "crossing":
            self.duration = self.crossing_duration()
        if isinstance(self.external, str):   # 'primary,secondary' (a YAML string or one flag value)
            self.external = [name.strip() for name in self.external.split(",") if name.strip()]
        for p in ORCHESTRATION_PARAMS:
            setattr(self, p.name, p.check(getattr(self, p.name)))
        self._check_external()
        self.check_plugins()
        from .realtime_priority import check_priority
        check_priority(self.realtime_priority)
        if self.foxglove_port > 65535:
            raise ParameterError(f"foxglove_port = {self.foxglove_port!r}: expected a TCP port 0..65535 "
                                 "(0: any free port)")
        if not self.foxglove_host.strip():
            raise ParameterError(f"foxglove_host = {short_repr(self.foxglove_host)}: expected an address to listen on, "
                                 "e.g. 127.0.0.1")
        if not self.allow_unstable:
            check_loop_stability(self)

    def _check_external(self) -> None:
        """``external``: each a controller channel, once, and not also given a plug-in law."""
        for name in self.external:
            if name not in COMMAND_TOPICS:
                raise ParameterError(f"external = {short_repr(self.external)}: {short_repr(name)} is not a controller"
                                     + did_you_mean(str(name), list(COMMAND_TOPICS))
                                     + f": expected some of {', '.join(COMMAND_TOPICS)}")
            if self.external.count(name) > 1:
                raise ParameterError(f"external = {short_repr(self.external)}: {name} given twice: expected each "
                                     "controller once")
            if getattr(self, f"{name}_law"):
                raise ParameterError(f"external = {short_repr(self.external)} and {name}_law = "
                                     f"{short_repr(getattr(self, f'{name}_law'))}: the {name} controller is either "
                                     f"an external node or the project's node running a plug-in law: expected one "
                                     "of the two")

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
                raise ParameterError(f"{where}: unknown key {short_repr(key)}" + did_you_mean(str(key), known)
                                     + f"; valid keys: {', '.join(known)}")

    @classmethod
    def load(cls, path: str | Path) -> "RunConfig":
        return cls.from_mapping(read_yaml_mapping(path), where=str(path))

    def replace(self, **changes: Any) -> "RunConfig":
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


RunConfig = dataclasses.make_dataclass(
    "RunConfig", [p.dataclass_field() for p in RUN_PARAMS], bases=(_RunConfigBase,),
    namespace={"__module__": __name__, "__doc__": "One run. Units SI; rates in Hz. Fields: RUN_PARAMS (each "
                                                  "field's metadata: its declaration, maglev_sim.run_params.Param)."})


def run_config_document(cfg: Any) -> dict[str, Any]:
    """The orchestrator's part of /maglev/run_config (the plant adds its resolved values:
    maglev_sim.plant_setup.PlantSetup.run_config_document)."""
    vehicle_car, primary, secondary = cfg.project_laws()   # None where a plug-in or an external node runs it
    return {
        "format": RUN_CONFIG_FORMAT, "controller_protocol": CONTROLLER_PROTOCOL, "design": cfg.design,
        "controllers": cfg.controllers_document(),
        "primary_control": primary.as_dict() if primary else None,
        "secondary_control": secondary.as_dict() if secondary else None,
        "vehicle_per_car": vehicle_car.as_dict(), "vehicle_set": cfg.vehicle,
        "resolved": cfg.resolved_physics(vehicle_car),
        "semi_active": cfg.semi_active, "estimator": cfg.estimator, "discretisation": cfg.discretisation,
        "integrator": cfg.integrator,
        "run": cfg.as_dict(),
    }


def write_run_config(path: Path, cfg: Any) -> Path:
    """``run_config.json`` of a run directory: the run's settings as given (RunConfig.as_dict)."""
    path.write_text(json.dumps(cfg.as_dict(), indent=2), encoding="utf-8")
    return path


def node_parameters(cfg: Any, bag_path: str = "", summary_path: str = "",
                    expect_recorder: bool = True, foxglove_stats_path: str = "",
                    requests_path: str = "") -> dict[str, dict[str, Any]]:
    """ROS parameter file content: ``{node_name: {"ros__parameters": {...}}}``: each node's
    run parameters from its package's mapping, and what the orchestrator adds."""
    vehicle_car, _, _ = cfg.control_laws()
    consist = cfg.consist()
    vehicle = cfg.vehicle_set().per_magnet(consist.magnets_per_car, vehicle_car)
    law_p, law_s = cfg.node_laws()
    readers = 2 if expect_recorder else 1    # command readers: the plant (and the recorder)
    plant = plant_node_parameters(cfg, vehicle, json.dumps(run_config_document(cfg)))
    ours = [name for name in COMMAND_TOPICS if name not in cfg.external]   # an external node sends no node_ready
    plant.update({
        "required_sensor_subscribers": 3 if expect_recorder else 2,
        "required_ready_nodes": [NODE_NAMES[name] for name in ours]
        + ([NODE_NAMES["recorder"]] if expect_recorder else []),
        "required_subscribers_all_topics": 1 if expect_recorder else 0,
        "summary_path": summary_path, "requests_path": requests_path})
    if consist.pitch:   # the pitch sensors' readers: our secondary controller (not an external one), the recorder
        plant["required_pitch_subscribers"] = int("secondary" in ours) + int(expect_recorder)
    if cfg.external:
        plant.update({"external_controllers": list(cfg.external), "startup_timeout": float(cfg.external_timeout)})
    nodes = {
        NODE_NAMES["plant"]: plant,
        NODE_NAMES["primary"]: {**primary_node_parameters(cfg, law_p, consist), "required_command_subscribers": readers},
        NODE_NAMES["secondary"]: {**secondary_node_parameters(cfg, law_s, consist),
                                  "required_command_subscribers": readers},
    }
    for name in cfg.external:   # not started: no parameters for it
        del nodes[NODE_NAMES[name]]
    if expect_recorder:
        nodes[NODE_NAMES["recorder"]] = {"bag_path": bag_path, "executor": cfg.executor, "bag_layout": cfg.bag_layout,
                                         "max_bag_size": int(cfg.max_bag_size),
                                         "max_bag_duration": float(cfg.max_bag_duration),
                                         "min_free_disk_mb": float(cfg.min_free_disk_mb)}
        if consist.pitch:
            nodes[NODE_NAMES["recorder"]]["pitch"] = True
    if cfg.foxglove:   # a viewer only: the plant never waits for it (maglev_analysis.foxglove_bridge_node)
        nodes[NODE_NAMES["foxglove"]] = {"host": cfg.foxglove_host, "port": int(cfg.foxglove_port),
                                         "stats_path": foxglove_stats_path, "executor": cfg.executor}
    return {name: {"ros__parameters": params} for name, params in nodes.items()}


def write_parameter_file(path: Path, params: dict[str, dict[str, Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(params, sort_keys=False), encoding="utf-8")
    return path

"""The one command-line parser of a run (run_graph.py and simulate.py), generated from the
declarations of ``maglev_bringup.graph_config.RunConfig``.

Every RunConfig field with ``cli='auto'`` becomes ``--field-name`` (type, choices, unit and
help from its declaration); a few fields have a custom flag (``--primary-actuator MODEL``,
``--secondary-actuator MODEL``, ``--sensor-noise SCALE``, ``--external primary,secondary``
(repeatable), ``--steady exact | lead-in SECONDS``, ``--primary-law-param NAME=VALUE`` / ``--secondary-law-param NAME=VALUE``
(repeatable)); ``--scenario`` takes a comma-separated list (one run per scenario). A YAML ``--config`` holds the same keys as
the fields; flags given on the command line override it.
"""
from __future__ import annotations

import argparse
import dataclasses
import re
from pathlib import Path
from typing import Any, Callable

from maglev_sim.guideway_inputs import SCENARIO_KINDS
from maglev_sim.parameters import ParameterError, did_you_mean, short_repr

from .graph_config import RunConfig
from .yaml_input import read_yaml_list_or_key, read_yaml_mapping


DEFAULT_SCENARIOS = ("step", "roughness")


def scenario_list(text: str) -> list[str]:
    """``--scenario a,b,...``: each a scenario kind, each once, at least one. Raises ParameterError."""
    names = [s.strip() for s in text.split(",")]
    if not any(names):
        raise ParameterError(f"--scenario {text!r}: expected at least one scenario, each one of "
                             f"{', '.join(SCENARIO_KINDS)}, comma-separated")
    for name in names:
        if name not in SCENARIO_KINDS:
            raise ParameterError(f"--scenario {text!r}: {name!r} is not a scenario" + did_you_mean(name, SCENARIO_KINDS)
                                 + f"; expected one of {', '.join(SCENARIO_KINDS)} (a comma-separated list of them)")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ParameterError(f"--scenario {text!r}: {', '.join(repeated)} given twice: expected each scenario once "
                             "(each gets its own run directory)")
    return names


def _out_path(text: str) -> Path:
    """--out: a directory path (an empty one would mean the current directory by accident)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r}: expected a directory path (the root of the run directories)")
    return Path(text)


def _float_list(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated numbers") from None


def _typed(kind: type, unit: str = "") -> Callable[[str], Any]:
    """The argparse type of a flag: a clear 'expected ...' for text that is not of the kind."""
    if kind is list:
        return _float_list
    if kind not in (float, int):
        return kind

    def parse(text: str) -> Any:
        try:
            return kind(text)
        except ValueError:
            what = "a number" if kind is float else "an integer"
            raise argparse.ArgumentTypeError(f"{text!r}: expected {what}{unit}") from None
    return parse


def add_run_arguments(p: argparse.ArgumentParser) -> None:
    """Add the run flags (from RunConfig's declarations) and --config / --scenario."""
    p.add_argument("--config", type=Path, help="YAML file of run settings (keys as the long flags, '_' for '-')")
    p.add_argument("--scenario", help=f"comma-separated list of {', '.join(SCENARIO_KINDS)} "
                                      f"(default {','.join(DEFAULT_SCENARIOS)})")
    for f in RunConfig.fields_declared():
        m = f.metadata
        if m["cli"] != "auto":
            continue
        flag = "--" + f.name.replace("_", "-")
        unit = f" [{m['unit']}]" if m["unit"] else ""
        default = f.default if not isinstance(f.default, dataclasses._MISSING_TYPE) else None
        shown = f" (default {default})" if default is not None else ""
        text = str(m["help"]).replace("%", "%%")    # argparse %-formats help strings: "10 %" must stay text
        if m["kind"] is bool:
            p.add_argument(flag, action="store_true", default=None, help=f"{text}{shown}")
            continue
        kwargs: dict[str, Any] = {"type": _typed(m["kind"], unit), "help": f"{text}{unit}{shown}"}
        if m["choices"] is not None:
            kwargs["choices"] = m["choices"]
        p.add_argument(flag, **kwargs)
    p.add_argument("--primary-actuator", choices=("ideal", "electrohydraulic"), help="primary actuator model")
    p.add_argument("--secondary-actuator", choices=("ideal", "er_damper"), help="secondary actuator model")
    p.add_argument("--sensor-noise", type=_typed(float), help="scale: gap 1e-6 m, accelerometers 1e-2 m/s^2 per unit")
    p.add_argument("--faults", type=Path, help="YAML file with a fault schedule (a list, or a mapping with "
                                               "'faults:'); docs/faults.md")
    p.add_argument("--external", action="append", metavar="primary|secondary",
                   help="do not start that project controller: wait for any node speaking "
                        "docs/controller-protocol.md (comma list or repeated; external_timeout)")
    p.add_argument("--steady", nargs="+", metavar="MODE",
                   help="exact | lead-in SECONDS: a crossing of a line of identical spans: start the last span but "
                        "one (two_span: beam) from the loop's exact repetitive state (simulate.py only), or set --spans so that it starts "
                        "SECONDS after the entry (docs/guideway.md)")
    for channel in ("primary", "secondary"):
        p.add_argument(f"--{channel}-law-param", action="append", metavar="NAME=VALUE", type=_law_param,
                       help=f"a parameter of the {channel} plug-in law (--{channel}-law; repeated)")


def _law_param(text: str) -> tuple[str, Any]:
    """NAME=VALUE of a plug-in's parameter (VALUE read as the run YAML reads it: 1e8 a number, true a bool)."""
    import yaml

    from .yaml_input import RunYamlLoader

    name, eq, value = text.partition("=")
    if not eq or not name.strip().isidentifier():
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE (a parameter of the plug-in law)")
    try:
        parsed = yaml.load(value, Loader=RunYamlLoader) if value.strip() else value
    except yaml.YAMLError:
        parsed = value
    return name.strip(), parsed


def configs_from_args(args: argparse.Namespace) -> list[RunConfig]:
    """One RunConfig per scenario, from the YAML file, then the flags. Raises ParameterError."""
    base: dict[str, Any] = {}
    origin: dict[str, Path] = {}   # the file each setting came from (an error about it names the file)
    explicit: set[str] = set()
    if args.config:
        raw = read_yaml_mapping(args.config)
        explicit = set(raw)
        origin = {key: args.config for key in raw}
        RunConfig.check_keys(raw, where=str(args.config))
        for key in ("primary_actuator", "secondary_actuator", "sensors"):   # flags merge into these
            if key in raw and not isinstance(raw[key], dict):
                raise ParameterError(f"{args.config}: {key} = {short_repr(raw[key])}: expected a mapping")
        base = dict(raw)  # validated below with the flags applied (a flag may fix what the file sets)
    for f in RunConfig.fields_declared():
        if f.metadata["cli"] == "auto":
            value = getattr(args, f.name, None)
            if value is not None:
                base[f.name] = value
    if args.primary_actuator:
        base["primary_actuator"] = {**base.get("primary_actuator", {}), "model": args.primary_actuator}
    if args.secondary_actuator:
        base["secondary_actuator"] = {**base.get("secondary_actuator", {}), "model": args.secondary_actuator}
    if args.sensor_noise is not None:
        s = args.sensor_noise
        base["sensors"] = {**base.get("sensors", {}), "air_gap_noise": 1e-6 * s, "guideway_deflection_noise": 1e-6 * s,
                           "magnet_acceleration_noise": 1e-2 * s, "body_acceleration_noise": 1e-2 * s}
    if getattr(args, "steady", None):
        base["steady"] = " ".join(args.steady)
    if getattr(args, "external", None):
        base["external"] = [name.strip() for value in args.external for name in value.split(",") if name.strip()]
    for channel in ("primary", "secondary"):
        given = getattr(args, f"{channel}_law_param", None)
        if given:
            key = f"{channel}_law_params"
            if key in base and not isinstance(base[key], dict):
                raise ParameterError(f"{args.config}: {key} = {short_repr(base[key])}: expected a mapping")
            base[key] = {**base.get(key, {}), **dict(given)}
    if args.faults is not None:
        raw = read_yaml_list_or_key(args.faults, "faults")
        base["faults"] = raw
        origin["faults"] = args.faults
    if args.scenario is not None:
        scenarios = scenario_list(args.scenario)
    elif "scenario" in explicit:
        scenarios = [base["scenario"]]
    else:
        scenarios = list(DEFAULT_SCENARIOS)
    from_flags = {f.name for f in RunConfig.fields_declared() if getattr(args, f.name, None) is not None}
    configs = []
    for s in scenarios:
        try:
            configs.append(RunConfig.from_mapping({**base, "scenario": s}, where=str(args.config or "run settings")))
        except ParameterError as err:
            text = str(err)
            named = re.match(r"[A-Za-z_]\w*", text)
            key = named.group(0) if named else ""
            if key in origin and (key not in from_flags or key == "faults"):
                raise ParameterError(f"{origin[key]}: {text}") from None   # the bad value is the file's
            raise
    return configs


def add_output_arguments(p: argparse.ArgumentParser, root: Path) -> None:
    """--out, --limit-curve, --no-report (both scripts)."""
    p.add_argument("--out", type=_out_path, default=root / "runs", help="root of the run directories (default runs/)")
    p.add_argument("--limit-curve", type=Path, help="ride-comfort limit curve for the report "
                                                   "(default: the shipped example curve, labelled as such)")
    p.add_argument("--no-report", action="store_true", help="skip the analysis report")

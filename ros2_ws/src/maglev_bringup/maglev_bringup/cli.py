"""The one command-line parser of a run (run_graph.py and simulate.py), generated from the
declarations of ``maglev_bringup.graph_config.RunConfig``.

Every RunConfig field with ``cli='auto'`` becomes ``--field-name`` (type, choices, unit and
help from its declaration); a few fields have a custom flag (``--primary-actuator MODEL``,
``--secondary-actuator MODEL``, ``--sensor-noise SCALE``); ``--scenario`` takes a
comma-separated list (one run per scenario). A YAML ``--config`` holds the same keys as
the fields; flags given on the command line override it.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import re
import shutil
from pathlib import Path
from typing import Any, Callable

from maglev_sim.guideway_inputs import SCENARIO_KINDS
from maglev_sim.exit_codes import STOP_EVENTS, ExitCode
from maglev_sim.parameters import ParameterError

from .graph_config import RunConfig, read_yaml_mapping


def read_yaml_list_or_key(path: Path, key: str) -> list:
    """A YAML file holding a list, or a mapping with that list under ``key``."""
    import yaml

    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise ParameterError(f"{path}: cannot read: {err.strerror}") from None
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise ParameterError(f"{path}: not valid YAML{where}: {getattr(err, 'problem', err)}") from None
    if isinstance(raw, dict) and key in raw:
        raw = raw[key]
    if not isinstance(raw, list):
        raise ParameterError(f"{path}: expected a list of {key} (or a mapping with '{key}:')")
    return raw

DEFAULT_SCENARIOS = ("step", "roughness")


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
        if m["kind"] is bool:
            p.add_argument(flag, action="store_true", default=None, help=f"{m['help']}{shown}")
            continue
        kwargs: dict[str, Any] = {"type": _typed(m["kind"], unit), "help": f"{m['help']}{unit}{shown}"}
        if m["choices"] is not None:
            kwargs["choices"] = m["choices"]
        p.add_argument(flag, **kwargs)
    p.add_argument("--primary-actuator", choices=("ideal", "electrohydraulic"), help="primary actuator model")
    p.add_argument("--secondary-actuator", choices=("ideal", "er_damper"), help="secondary actuator model")
    p.add_argument("--sensor-noise", type=_typed(float), help="scale: gap 1e-6 m, accelerometers 1e-2 m/s^2 per unit")
    p.add_argument("--faults", type=Path, help="YAML file with a fault schedule (a list, or a mapping with "
                                               "'faults:'); docs/faults.md")


def configs_from_args(args: argparse.Namespace) -> list[RunConfig]:
    """One RunConfig per scenario, from the YAML file, then the flags. Raises ParameterError."""
    base: dict[str, Any] = {}
    explicit: set[str] = set()
    if args.config:
        raw = read_yaml_mapping(args.config)
        explicit = set(raw)
        RunConfig.check_keys(raw, where=str(args.config))
        for key in ("primary_actuator", "secondary_actuator", "sensors"):   # flags merge into these
            if key in raw and not isinstance(raw[key], dict):
                raise ParameterError(f"{args.config}: {key} = {raw[key]!r}: expected a mapping")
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
    if args.faults is not None:
        raw = read_yaml_list_or_key(args.faults, "faults")
        base["faults"] = raw
    if args.scenario:
        scenarios = [s.strip() for s in args.scenario.split(",") if s.strip()]
    elif "scenario" in explicit:
        scenarios = [base["scenario"]]
    else:
        scenarios = list(DEFAULT_SCENARIOS)
    if not scenarios:
        raise ParameterError("--scenario: expected at least one scenario")
    from_flags = {f.name for f in RunConfig.fields_declared() if getattr(args, f.name, None) is not None}
    configs = []
    for s in scenarios:
        try:
            configs.append(RunConfig.from_mapping({**base, "scenario": s}, where=str(args.config or "run settings")))
        except ParameterError as err:
            text = str(err)
            named = re.match(r"[\w.]+", text)
            if args.config and named and named.group(0).split(".")[0] in explicit - from_flags:
                raise ParameterError(f"{args.config}: {text}") from None   # the bad value is the file's
            raise
    return configs


#: one run of a scenario into its run directory: (summary.json path, bag path or None);
#: raises RuntimeError when it failed (``exit_code`` set when the loop stopped it)
RunOne = Callable[[RunConfig, Path, argparse.Namespace], "tuple[Path, Path | None]"]


def run_and_report(args: argparse.Namespace, runner: str, run_one: RunOne) -> int:
    """The body of run_graph.py (``runner='graph'``, ``run_one=run_graph_one``) and
    simulate.py (``'simulate'``, maglev_numeric.simulate.run_one): one run directory per
    scenario under OUT/<time>-<design>/, each with its report.

    Exit codes: 0 done, 1 a run failed, 2 bad settings, 4 the loop diverged, 6 touchdown
    (the run directory is complete up to the stop), 130 interrupted.
    """
    import json
    import signal
    import sys
    import time

    def _terminate(signum, frame):   # SIGTERM as Ctrl-C: the runner stops every node it started
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, _terminate)
    try:
        configs = configs_from_args(args)
        check_foxglove(configs, runner)
        if runner == "graph":   # SCHED_FIFO asked for and not allowed: refused before anything starts
            from .realtime_priority import fifo_prefix
            for c in configs:
                fifo_prefix(c.realtime_priority)
    except ParameterError as err:
        print(f"{runner}: invalid run settings: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        root = claim_run_root(args.out, f"{time.strftime('%Y%m%d-%H%M%S')}-{configs[0].design}")
    except OSError as err:
        print(f"{runner}: invalid run settings: --out {args.out}: cannot create a run directory there "
              f"({err.strerror or err}): expected a writable directory with free space", file=sys.stderr)
        return ExitCode.BAD_INPUT
    results = []
    for i, cfg in enumerate(configs, 1):
        run_dir = root / cfg.scenario
        c = cfg.consist()
        how = ("numeric loop, no DDS" if runner == "simulate"
               else "single process" if args.single_process else "one process per node")
        print(f"[{runner}] run {i}/{len(configs)}: {cfg.design}, {cfg.scenario}, {cfg.duration} s at "
              f"{cfg.control_rate:g} Hz, {c.n_cars} car(s) x {c.magnets_per_car} magnet(s), "
              f"{cfg.mode if runner == 'graph' else 'lockstep'}, {how} -> {run_dir}", file=sys.stderr)
        t0 = time.monotonic()
        stopped = None
        try:
            summary_path, bag = run_one(cfg, run_dir, args)
        except KeyboardInterrupt:
            print(f"[{runner}] stopped by the user; the recording so far is in {run_dir / 'bag'}", file=sys.stderr)
            return ExitCode.INTERRUPTED
        except RuntimeError as err:
            code = getattr(err, "exit_code", None)
            if code is None:
                print(f"[{runner}] run failed: {err}", file=sys.stderr)
                return ExitCode.FAILED
            stopped = code   # the loop stopped it (touchdown, divergence): reported from the summary below
            summary_path = run_dir / "summary.json"
            bag = run_dir / "bag" if cfg.record else None
        except OSError as err:  # a full disk, the output directory gone or made read-only mid-run
            print(f"[{runner}] run failed: cannot write {err.filename or run_dir}: {err.strerror or err}; the run "
                  f"stopped, what was recorded before is kept in {run_dir / 'bag'} (analyze_bag.py reads it)",
                  file=sys.stderr)
            return ExitCode.FAILED
        s = json.loads(summary_path.read_text(encoding="utf-8"))
        trip = s["round_trip_s"]["primary"].get("p50")
        trip_text = f", round trip p50 {1e3 * trip:.3f} ms" if trip is not None else ""
        print(f"[{runner}] done in {time.monotonic() - t0:.1f} s: {s['steps']} steps, "
              f"{s['steps_per_second'] or 0:.0f} steps/s{trip_text}", file=sys.stderr)
        if s.get("exit_code"):
            stopped = int(s["exit_code"])
            stops = [e for e in s.get("events", []) if e.get("code") in STOP_EVENTS]
            print(f"[{runner}] the loop stopped the run with exit code {stopped}"
                  + (f": {stops[0]['detail']}" if stops else "") + f" (summary: {summary_path})", file=sys.stderr)
        if not args.no_report and bag is not None:
            from maglev_analysis import analyze_run, summary_lines, write_report
            from maglev_sim.ride_comfort import example_limit_curve_path
            analysis = analyze_run(bag, limit_curve=args.limit_curve or example_limit_curve_path())
            try:
                report = write_report(analysis, run_dir / "analysis")
            except OSError as err:
                print(f"[{runner}] cannot write the report to {err.filename or run_dir / 'analysis'}: "
                      f"{err.strerror or err}; the run itself is complete in {run_dir}", file=sys.stderr)
                return ExitCode.FAILED
            print("\n".join(summary_lines(analysis)))
            print(f"report: {report}")
        results.append({"scenario": cfg.scenario, "run_dir": str(run_dir), "summary": str(summary_path),
                        "exit_code": stopped or 0})
        if stopped:
            break
    (root / "runs.json").write_text(json.dumps(results, indent=2), encoding="utf-8")
    print(f"[{runner}] all runs in {root}", file=sys.stderr)
    return results[-1]["exit_code"] if results else 0


def check_foxglove(configs: list[RunConfig], runner: str) -> None:
    """``foxglove: true`` needs the graph, and an address the bridge can listen on
    (ParameterError naming what is wrong, before anything is written or started)."""
    if not any(c.foxglove for c in configs):
        return
    if runner != "graph":
        raise ParameterError("foxglove = true: the live Foxglove bridge watches the node graph (run_graph.py); "
                             "simulate.py has no DDS graph: expected run_graph.py --foxglove, or replay this "
                             "run's bag with scripts/view_bag.py")
    from maglev_analysis.foxglove_bridge import BridgeError, probe_address
    cfg = next(c for c in configs if c.foxglove)
    try:
        probe_address(cfg.foxglove_host, cfg.foxglove_port)
    except BridgeError as err:
        raise ParameterError(str(err)) from None


def claim_run_root(out: Path, name: str) -> Path:
    """Create and return a new directory ``out/name`` (``name-2``, ``-3``, ... if taken): a run
    never writes into an earlier run's directory, not even one started in the same second by
    another process (the directory is claimed by an exclusive mkdir). Checks that a file can
    be written there. Raises OSError (read-only, not a directory, no space)."""
    out.mkdir(parents=True, exist_ok=True)
    n = 1
    while True:
        root = out / (name if n == 1 else f"{name}-{n}")
        try:
            root.mkdir()
            break
        except FileExistsError:
            n += 1
    try:
        probe = root / ".write_test"
        with open(probe, "wb") as fh:
            fh.write(b"\0" * 4096)
            fh.flush()
            os.fsync(fh.fileno())
        probe.unlink()
    except OSError:
        shutil.rmtree(root, ignore_errors=True)
        raise
    return root


def run_graph_one(cfg: RunConfig, run_dir: Path, args: argparse.Namespace) -> tuple[Path, Path | None]:
    """One run of the node graph (run_graph.py): (summary path, bag path or None). Raises RuntimeError."""
    import sys

    from .graph_runner import run_graph
    if cfg.foxglove:
        host = "localhost" if cfg.foxglove_host in ("127.0.0.1", "::1") else cfg.foxglove_host
        print(f"[graph] foxglove: open Foxglove -> Open connection -> Foxglove WebSocket -> "
              f"ws://{host}:{cfg.foxglove_port or 'PORT (the port the bridge names below)'} "
              f"(layout: viewers/foxglove_layout.json)", file=sys.stderr)
    result = run_graph(cfg, run_dir, single_process=args.single_process, domain_id=args.domain_id)
    fx = result.foxglove
    if fx:
        print(f"[graph] foxglove bridge: {fx['received_total']} message(s) received, {fx['forwarded_total']} "
              f"forwarded to {fx['clients_seen']} client(s), {fx['lost_total']} lost before the bridge "
              f"(best effort), slow-client drop reports {fx['slow_client_reports']} "
              f"({run_dir / 'foxglove_bridge.json'})", file=sys.stderr)
    return result.summary_path, result.bag_path


def add_output_arguments(p: argparse.ArgumentParser, root: Path) -> None:
    """--out, --limit-curve, --no-report (both scripts)."""
    p.add_argument("--out", type=Path, default=root / "runs", help="root of the run directories (default runs/)")
    p.add_argument("--limit-curve", type=Path, help="ride-comfort limit curve for the report "
                                                   "(default: the shipped example curve, labelled as such)")
    p.add_argument("--no-report", action="store_true", help="skip the analysis report")

"""The body of run_graph.py and simulate.py: one run directory per scenario, each with its report (no rclpy).

``run_and_report(args, runner, run_one)`` checks every setting of every scenario before
anything is written (maglev_bringup.run_checks), claims ``OUT/<time>-<design>/``, runs each
scenario into its own directory with ``run_one`` (the graph's ``run_graph_one`` or
``maglev_numeric.simulate.run_one``: orchestration never imports the numeric path), prints
its report, and writes ``runs.json`` (also when interrupted or stopped). Ctrl-C and SIGTERM
stop the run in progress cleanly (every node stopped, the bag closed) and exit 130 / 143.
Exit codes: docs/exit-codes.md.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Callable

from maglev_sim.exit_codes import CLEAN_STOPS, ExitCode
from maglev_sim.parameters import ParameterError

from .cli import configs_from_args
from .graph_config import RunConfig
from .interrupts import Interrupted, exit_code, signal_name, stop_on_signals
from .run_checks import check_runs

#: one run of a scenario into its run directory: (summary.json path, bag path or None);
#: raises RuntimeError when it failed (``exit_code`` set when the loop stopped it)
RunOne = Callable[[RunConfig, Path, argparse.Namespace], "tuple[Path, Path | None]"]


def run_and_report(args: argparse.Namespace, runner: str, run_one: RunOne) -> int:
    """The runs of ``args`` (``runner``: 'graph' or 'simulate'); returns the exit code."""
    with stop_on_signals():
        try:
            configs = configs_from_args(args)
            check_runs(configs, runner, single_process=bool(getattr(args, "single_process", False)),
                       limit_curve=args.limit_curve, out_dir=getattr(args, "out", None))
        except ParameterError as err:
            print(f"{runner}: invalid run settings: {err}", file=sys.stderr)
            return ExitCode.BAD_INPUT
        except Interrupted as err:
            print(f"[{runner}] stopped by {signal_name(err)} before any run started", file=sys.stderr)
            return exit_code(err)
        try:
            root = claim_run_root(args.out, f"{time.strftime('%Y%m%d-%H%M%S')}-{configs[0].design}")
        except OSError as err:
            print(f"{runner}: invalid run settings: --out {args.out}: cannot create a run directory there "
                  f"({err.strerror or err}): expected a writable directory with free space", file=sys.stderr)
            return ExitCode.BAD_INPUT
        results: list[dict[str, Any]] = []
        code = ExitCode.OK
        try:
            for i, cfg in enumerate(configs, 1):
                code, entry = _run_scenario(runner, run_one, cfg, root / cfg.scenario, f"{i}/{len(configs)}", args)
                results.append(entry)
                if code:
                    break
        except Interrupted as err:
            print(f"[{runner}] stopped by the user ({signal_name(err)}): every node stopped, the recording so far is in "
                  f"{root}", file=sys.stderr)
            results.append({"scenario": configs[len(results)].scenario, "run_dir": str(root / configs[len(results)].scenario),
                            "interrupted": signal_name(err), "exit_code": int(exit_code(err))})
            code = exit_code(err)
        finally:
            _write_runs_index(runner, root / "runs.json", results)
        if code == ExitCode.OK or code in CLEAN_STOPS:
            print(f"[{runner}] all runs in {root}", file=sys.stderr)
        return code


def _write_runs_index(runner: str, path: Path, results: list[dict[str, Any]]) -> None:
    """runs.json: every run started and how it ended. A full disk costs the index, never the
    runs (each run directory holds its own summary): said, not raised."""
    try:
        path.write_text(json.dumps(results, indent=2), encoding="utf-8")
    except OSError as err:
        print(f"[{runner}] could not write {path} ({err.strerror or err}); each run's summary.json is in its "
              "own directory", file=sys.stderr)


def _run_scenario(runner: str, run_one: RunOne, cfg: Any, run_dir: Path, which: str,
                  args: argparse.Namespace) -> tuple[ExitCode, dict[str, Any]]:
    """One scenario: run it, print its summary and report. (exit code, its runs.json entry)."""
    c = cfg.consist()
    how = ("numeric loop, no DDS" if runner == "simulate"
           else "single process" if args.single_process else "one process per node")
    print(f"[{runner}] run {which}: {cfg.design}, {cfg.scenario}, {cfg.duration} s at {cfg.control_rate:g} Hz, "
          f"{c.n_cars} car(s) x {c.magnets_per_car} magnet(s), {cfg.mode}, {how} -> {run_dir}", file=sys.stderr)
    entry: dict[str, Any] = {"scenario": cfg.scenario, "run_dir": str(run_dir), "summary": str(run_dir / "summary.json")}
    t0 = time.monotonic()
    stopped = ExitCode.OK
    bag = run_dir / "bag" if cfg.record else None
    try:
        summary_path, bag = run_one(cfg, run_dir, args)
    except RuntimeError as err:
        loop_code = getattr(err, "exit_code", None)
        if loop_code is None:
            print(f"[{runner}] run failed: {err}", file=sys.stderr)
            return ExitCode.FAILED, {**entry, "exit_code": int(ExitCode.FAILED)}
        if loop_code == ExitCode.STARTUP_TIMEOUT:   # the graph never connected (e.g. no external controller came)
            print(f"[{runner}] run not started: {err}", file=sys.stderr)
            return ExitCode.STARTUP_TIMEOUT, {**entry, "exit_code": int(ExitCode.STARTUP_TIMEOUT)}
        stopped = ExitCode(loop_code)   # the loop stopped it (touchdown, divergence): reported from the summary
        summary_path = run_dir / "summary.json"
    except OSError as err:  # a full disk, the output directory gone or made read-only mid-run
        print(f"[{runner}] run failed: cannot write {err.filename or run_dir}: {err.strerror or err}; the run "
              f"stopped, what was recorded before is kept in {run_dir / 'bag'} (analyze_bag.py reads it)",
              file=sys.stderr)
        return ExitCode.FAILED, {**entry, "exit_code": int(ExitCode.FAILED)}
    s = json.loads(summary_path.read_text(encoding="utf-8"))
    trip = s["round_trip_s"]["primary"].get("p50")
    trip_text = f", round trip p50 {1e3 * trip:.3f} ms" if trip is not None else ""
    print(f"[{runner}] done in {time.monotonic() - t0:.1f} s: {s['steps']} steps, "
          f"{s['steps_per_second'] or 0:.0f} steps/s{trip_text}", file=sys.stderr)
    if s.get("exit_code"):
        stopped = ExitCode(int(s["exit_code"]))
        stops = [e for e in s.get("events", []) if e.get("code") in CLEAN_STOPS.get(stopped, ())]
        print(f"[{runner}] the run was stopped early with exit code {int(stopped)}"
              + (f": {stops[0]['detail']}" if stops else "") + f" (summary: {summary_path})", file=sys.stderr)
    if not args.no_report and bag is not None:
        if not _report(runner, bag, run_dir, args):
            return ExitCode.FAILED, {**entry, "exit_code": int(ExitCode.FAILED)}
    return stopped, {**entry, "exit_code": int(stopped)}


def _report(runner: str, bag: Path, run_dir: Path, args: argparse.Namespace) -> bool:
    """Analyse the run's bag into run_dir/analysis and print its summary; False if it could not be written."""
    from maglev_analysis import analyze_run, summary_lines, write_report
    from maglev_sim.ride_comfort import example_limit_curve_path
    analysis = analyze_run(bag, limit_curve=args.limit_curve or example_limit_curve_path())
    try:
        report = write_report(analysis, run_dir / "analysis")
    except OSError as err:
        print(f"[{runner}] cannot write the report to {err.filename or run_dir / 'analysis'}: "
              f"{err.strerror or err}; the run itself is complete in {run_dir}", file=sys.stderr)
        return False
    add_guideway_summary(run_dir / "summary.json", analysis.numbers.get("guideway"))
    print("\n".join(summary_lines(analysis)))
    print(f"report: {report}")
    return True


#: the per-span guideway metrics summary.json gets from the report (maglev_analysis.guideway_analysis)
GUIDEWAY_SPAN_KEYS = ("max_abs_on_span_m", "max_abs_with_free_vibration_m", "peak_xi_on_span",
                      "static_max_abs_m", "amplification_on_span", "amplification_with_free_vibration")
GUIDEWAY_STUDY_KEYS = ("y_g_on_span", "y_g_with_free_vibration", "xi_v_at_max_on_span",
                       "magnet_acceleration_ratio", "body_acceleration_ratio")


def add_guideway_summary(path: Path, gw: dict[str, Any] | None) -> None:
    """A flexible run's guideway metrics into its summary.json (``guideway``): per span the
    maxima on the span and with the free vibration after it, both normalisations (by the
    static P L^3/48EI-type maximum and by the study's y_m), xi_v at the maximum, the
    acceleration ratios by omega_1^2 y_m. Nothing for a rigid guideway or a missing summary."""
    if not gw or not path.exists():
        return
    from maglev_sim.loop import write_summary

    study = gw.get("study_normalisation") or {}
    rows = {r["span"]: r for r in study.get("spans", [])}
    spans = [{"span": e["span"], **{k: e.get(k) for k in GUIDEWAY_SPAN_KEYS},
              **{k: rows.get(e["span"], {}).get(k) for k in GUIDEWAY_STUDY_KEYS}} for e in gw.get("spans", [])]
    s = json.loads(path.read_text(encoding="utf-8"))
    s["guideway"] = {"speed_ratio": gw.get("speed_ratio"), "y_m_m": study.get("y_m_m"),
                     "whole_weight_at_midspan_m": abs((gw.get("static_reference") or {}).get(
                         "whole_weight_at_midspan_m") or 0.0) or None,
                     "acceleration_reference_m_s2": study.get("acceleration_reference_m_s2"), "spans": spans}
    write_summary(path, s)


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


def write_graph_body_points(path: Path, cfg: Any, bag: Path) -> None:
    """A graph run's ``body_points.json`` from its bag (maglev_analysis.body_points: the numeric
    path's numbers for the same run); a bag that cannot give it (cut short) is named on stderr."""
    import sys

    from maglev_analysis import read_bag
    from maglev_analysis.errors import BagError
    from maglev_analysis.body_points import bag_pitch_arrays, write_body_points
    try:
        write_body_points(path, cfg, bag_pitch_arrays(read_bag(bag)))
    except (BagError, ValueError, KeyError) as err:
        print(f"[graph] no body_points.json: {err}", file=sys.stderr)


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
    if cfg.pitch and result.bag_path is not None:   # ride comfort at each car's centre and ends, from the bag
        write_graph_body_points(run_dir / "body_points.json", cfg, result.bag_path)
    fx = result.foxglove
    if fx:
        print(f"[graph] foxglove bridge: {fx['received_total']} message(s) received, {fx['forwarded_total']} "
              f"forwarded to {fx['clients_seen']} client(s), {fx['lost_total']} lost before the bridge "
              f"(best effort), slow-client drop reports {fx['slow_client_reports']} "
              f"({run_dir / 'foxglove_bridge.json'})", file=sys.stderr)
    return result.summary_path, result.bag_path



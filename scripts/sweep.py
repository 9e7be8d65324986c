#!/usr/bin/env python3
"""Parameter sweeps of the numeric loop on Dask: resumable, a tidy table, figures, a summary.

    python scripts/sweep.py --scenario roughness --grid speed=20:200:20 primary_gain=1.3e8,2.7e8,3.7e8
    python scripts/sweep.py --scenario step --grid cars=1,2,3,4 intercar_stiffness=0,2.26e5 --out out/k_v
    python scripts/sweep.py --config base.yaml --points points.csv --scheduler tcp://127.0.0.1:8786
    python scripts/sweep.py --scenario crossing --guideway single_span --coupling uncoupled \\
        --grid speed=25:250:25 --verify 2
    python scripts/sweep.py --scenario crossing --guideway single_span --vehicle section25 \\
        --grid speed=50:125:12.5 --refine guideway_amplification_ym:max --along speed --tol 0.05

A sweep is a base run (the flags and --config YAML of run_graph.py) and axes: --grid
NAME=VALUES with any run parameter as NAME ('-' or '_'), or a key of a mapping parameter
(primary_actuator.model, vehicle_parameters.secondary_damping, sensors.air_gap_noise);
VALUES a comma list and/or inclusive ranges START:STOP:STEP; 'none' is the parameter's
default. Or --points FILE.csv: a header of axis names, one point per row (empty cell: the
base value); with --grid too, every row is combined with the grid. Several --scenario
values become a 'scenario' axis (without --scenario the default runs: step and roughness).

Each point runs the numeric loop (maglev_numeric.simulate, no ROS; maglev_sweeps) on a Dask worker: a
LocalCluster with one single-threaded worker process per core on 127.0.0.1 (--workers N;
0 = in this process, no Dask), or an existing cluster (--scheduler ADDRESS). Every point
is keyed by a hash of its resolved run config; results are appended to OUT/points.jsonl as
they come back, so rerunning the same command after a kill or Ctrl-C runs only the
points that are missing. A point that raises or diverges is recorded as failed.

Writes under --out (default out/sweep): results.parquet and results.csv (one row per
point: every axis, status, error, every metric), fig_<metric>.png, summary.md,
sweep.json, points.jsonl; runs/<key>/ with --keep-bags; verify/ and verify.json with
--verify N. --refine METRIC:max|min --along AXIS [--tol X] [--limits LOW:HIGH] then finds
the metric's extremum on every curve of the other axes (bounded Brent, scipy.optimize, inside
the coarse best's bracket; a best at the grid's edge first followed beyond it in grid steps up
to --limits; at most 20 added points a curve, run on the same Dask cluster as they come
back; refine.json and a summary.md section). Ctrl-C (SIGINT) or SIGTERM stops the sweep: nothing more is submitted, the
points in flight are cancelled, the table, figures and summary.md of the points done so
far are written (marked interrupted; the same command runs the rest), the cluster is shut
down. --foxglove is refused: the points run the numeric loop, there is no live graph to
serve (keep the bags with --keep-bags and view one with view_bag.py). Exit codes: 0 done
(failed points included), 1 --verify found a difference, 2 bad settings, 130 interrupted
(SIGINT), 143 terminated (SIGTERM). docs/sweeps.md has the metrics, the resume design and
multi-machine clusters.
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

from maglev_sim.exit_codes import ExitCode  # noqa: E402

ROOT = _checkout.ROOT
#: the exit code of a sweep stopped by a signal
SIGNAL_EXIT = {signal.SIGINT: ExitCode.INTERRUPTED, signal.SIGTERM: ExitCode.TERMINATED}


class Terminated(KeyboardInterrupt):
    """SIGTERM outside the sweep's own handling (the imports, the --verify graph runs):
    stopped like Ctrl-C, exit 143."""


def _terminate(signum, frame):
    raise Terminated


def build_parser() -> argparse.ArgumentParser:
    from maglev_bringup.cli import add_run_arguments
    from maglev_sweeps import add_execution_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(p)
    g = p.add_argument_group("sweep")
    g.add_argument("--grid", nargs="+", action="extend", default=[], metavar="NAME=VALUES",
                   help="axes: NAME=v1,v2,... or NAME=START:STOP:STEP (inclusive)")
    g.add_argument("--points", type=Path, help="CSV of points: header = axis names")
    add_execution_arguments(g, ROOT / "out" / "sweep", shown="out/sweep")     # --out, --workers, --scheduler, --retry-failed
    g.add_argument("--keep-bags", action="store_true", help="write each point's run directory with its bag")
    g.add_argument("--figures", default="headline",
                   help="metrics to draw: headline (default), all, none, or a comma list of metric names")
    g.add_argument("--limit-curve", help="ride-comfort PSD limit curve (CSV/YAML; default: the shipped example "
                                         "curve, labelled as such; 'none': no limit check)")
    g.add_argument("--verify", type=int, default=0, metavar="N",
                   help="re-run N random points through the ROS 2 graph in lockstep and compare the state arrays")
    g.add_argument("--verify-seed", type=int, default=0, help="which random points --verify takes (default 0)")
    g.add_argument("--verify-single-process", action="store_true", help="--verify with the graph in one process")
    g.add_argument("--verify-domain", type=int, help="first ROS_DOMAIN_ID of the --verify graphs (one per graph)")
    g.add_argument("--refine", metavar="METRIC:max|min",
                   help="after the grid, find METRIC's maximum or minimum along --along on every curve (each "
                        "combination of the other axes): bounded Brent inside the coarse best's bracket, at most "
                        "20 added points a curve (refine.json, summary.md)")
    g.add_argument("--along", metavar="AXIS", help="the --grid axis --refine searches along")
    g.add_argument("--tol", type=float, metavar="X",
                   help="--refine: the extremum's position to X in AXIS's unit (default 1e-3 of the grid's span)")
    g.add_argument("--limits", metavar="LOW:HIGH",
                   help="--refine: an extremum at the grid's edge is first followed beyond it in grid steps up to "
                        "this range of AXIS (either side may be empty: the grid's edge; default: the grid's range "
                        "only, the edge flagged); the extension's points count in the 20")
    g.add_argument("--list", action="store_true", help="print the points and their keys, run nothing")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    return p


def _limit_spec(arg: str | None) -> dict | None:
    if arg is not None and arg.lower() == "none":
        return None
    if arg is None:
        return {"example": True}
    from maglev_sim.ride_comfort import LimitCurve

    try:
        c = LimitCurve.load(arg)
    except (OSError, ValueError) as err:
        raise ValueError(f"--limit-curve {arg}: {err}") from None
    return {"name": c.name, "frequency_hz": c.frequency_hz.tolist(), "limit_g2_per_hz": c.limit_g2_per_hz.tolist(),
            "source": c.source}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import maglev_sweeps as sw
    from maglev_bringup.cli import configs_from_args
    from maglev_bringup.graph_config import read_yaml_mapping
    from maglev_sim.parameters import ParameterError

    try:
        configs = configs_from_args(args)
        if any(c.foxglove for c in configs):
            raise sw.SweepError("--foxglove (foxglove = true): the live Foxglove bridge watches a node graph, and a "
                                "sweep has none: its points run the numeric loop without DDS; expected no --foxglove "
                                "(keep the bags with --keep-bags and view one with scripts/view_bag.py)")
        explicit = args.duration is not None or (args.config is not None and "duration" in read_yaml_mapping(args.config))
        base = sw.base_mapping(configs[0], explicit)
        axes = [sw.parse_axis(spec) for spec in args.grid]
        names = [a.name for a in axes]
        if len(names) != len(set(names)):
            raise sw.SweepError(f"--grid: an axis is given twice ({', '.join(names)})")
        rows = None
        if args.points:
            csv_names, rows = sw.read_points_csv(args.points)
            both = set(csv_names) & set(names)
            if both:
                raise sw.SweepError(f"--points and --grid both set {sorted(both)}")
        if len(configs) > 1 and "scenario" not in names and not (rows and any("scenario" in r for r in rows)):
            axes.insert(0, sw.Axis("scenario", tuple(c.scenario for c in configs)))
        if not axes and not rows:
            raise sw.SweepError("nothing to sweep: give --grid NAME=VALUES or --points FILE.csv")
        refine = None
        if args.refine:
            if rows:
                raise sw.SweepError("--refine with --points: expected --grid axes only (a curve is the --grid "
                                    "values along --along)")
            refine = sw.parse_refine(args.refine, args.along, args.tol, axes, limits=args.limits)
        elif args.along or args.tol is not None or args.limits is not None:
            raise sw.SweepError("--along / --tol / --limits without --refine: expected --refine METRIC:max|min with "
                                "them")
        points = sw.build_points(base, axes, rows)
        if any(p.config and p.config.get("foxglove") for p in points):
            raise sw.SweepError("axis foxglove = true: a sweep has no live graph for the Foxglove bridge to serve (its "
                                "points run the numeric loop without DDS)")
        limit = _limit_spec(args.limit_curve)
        figures = args.figures if args.figures in ("headline", "all", "none") else \
            [m.strip() for m in args.figures.split(",") if m.strip()]
        unknown = [m for m in figures if m not in sw.METRICS] if isinstance(figures, list) else []
        if unknown:
            raise sw.SweepError(f"--figures: unknown metric(s) {unknown}; known: {', '.join(sw.METRICS)}")
    except (ParameterError, sw.SweepError, ValueError) as err:
        print(f"sweep: invalid sweep: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    if args.list:
        for p in points:
            print(f"{p.index:5d}  {p.key}  {p.values}" + (f"  INVALID: {p.error}" if p.error else ""))
        return ExitCode.OK

    try:     # run_sweep handles SIGINT / SIGTERM itself while it runs (maglev_sweeps.execution.StopSignals)
        outcome = sw.run_sweep(points, args.out, workers=args.workers, scheduler=args.scheduler,
                               keep_bags=args.keep_bags, retry_failed=args.retry_failed, limit_curve=limit,
                               progress=not args.quiet, axes=axes, base=base, figures=figures, refine=refine)
    except sw.SweepInterrupted as stopped:
        return SIGNAL_EXIT.get(stopped.signum, ExitCode.INTERRUPTED)
    except KeyboardInterrupt:
        return ExitCode.INTERRUPTED
    except sw.SweepError as err:
        print(f"sweep: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    code = ExitCode.OK
    if args.verify:
        try:
            v = sw.verify_points(outcome, args.verify, seed=args.verify_seed,
                                 single_process=args.verify_single_process, domain_base=args.verify_domain)
        except KeyboardInterrupt as stopped:
            print("[sweep] --verify interrupted; the sweep's table and summary are written", file=sys.stderr)
            return ExitCode.TERMINATED if isinstance(stopped, Terminated) else ExitCode.INTERRUPTED
        sw.write_summary(outcome, sw.axis_names(outcome.points, axes), base,
                         [f for k, f in outcome.files.items() if k.startswith("fig_")], limit)
        print(f"[sweep] verify: {len(v['points'])} point(s) through the graph, largest |difference| of the state "
              f"arrays {v['max_abs_difference']:.3g}: {'PASS' if v['passed'] else 'FAIL'}", file=sys.stderr)
        code = ExitCode.OK if v["passed"] else ExitCode.FAILED
    n_failed = len(outcome.failed)
    print(f"[sweep] {len(outcome.rows)} point(s) in the table ({n_failed} failed) -> {outcome.files['summary']}",
          file=sys.stderr)
    return code


if __name__ == "__main__":
    # a signal before or after the sweep itself (the imports, --verify): exit 130 / 143 without a
    # traceback; while the points run, run_sweep handles both (maglev_sweeps.execution.StopSignals)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        sys.exit(main())
    except Terminated:
        sys.exit(ExitCode.TERMINATED)
    except KeyboardInterrupt:
        sys.exit(ExitCode.INTERRUPTED)

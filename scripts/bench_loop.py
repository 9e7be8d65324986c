#!/usr/bin/env python3
"""Benchmark the closed loop: lockstep steps/s and real-time round-trip latency, beside a
minimal baseline measured in the same run; print a table, save JSON and a PNG figure.

    python scripts/dev.py exec python scripts/bench_loop.py [--quick] [--steps 10000]
        [--rt-seconds 10] [--repeat 3] [--out out/bench/loop.json] [--domain-base 150]
        [--only baseline,lockstep,single,realtime,bag] [--no-micro] [--no-figure]

Measurements (each repeated ``--repeat`` times, interleaved; medians reported):
  baseline          three processes written the obvious way: plant publishes
                    SuspensionSensors, two controllers answer, the plant waits for both with
                    SingleThreadedExecutor.spin_once (maglev_bench.baseline_loop); no physics
  lockstep_mp       the project's graph, one process per node (executor 'events'), without
                    and with the recorder; steps/s from the plant's summary.json
  lockstep_sp       the same with --single-process (graph_host), without and with the recorder
  realtime_500/800/1000 the project's graph in real time at 500 Hz, 800 Hz and 1 kHz, one
                    process per node, with the recorder: round trip (sensor publish -> command arrival)
                    p50/p99/max per controller and the share of missed deadlines
  simulate_2dof     the numeric loop (maglev_numeric.simulate: plant, loop library and
  simulate_4x8      controller classes called directly, no DDS, no bag) for the default
                    design on the 2-DOF and on 4 cars x 8 magnets; steps/s of the loop
  flex_2dof         the numeric loop on the flexible guideway: the 2-DOF crossing single
  flex_4x8          spans (5 modes, coupled), and 4 cars x 8 magnets (Table 1 vehicle)
                    crossing two-span beams coupled
  flex_graph_2dof   the first of these through the graph in lockstep (one process per node,
                    with the recorder)
  lockstep_mp_rec_foxglove[_client]
                    the graph of lockstep_mp_rec with the Foxglove bridge (issue 13, its own
                    process), without a client and with a WebSocket client in this process
                    subscribed to every channel (--only foxglove)
  realtime_{500,1000}_foxglove_client
                    realtime_500/1000 (with the recorder) with the bridge and that client
  micro             in-process costs of the per-step pieces (plant physics, message build,
                    serialisation, publish, controller law): what limits the lockstep rate

  floor_mp/_sp      the floor: a bare callback-driven ping-pong with this project's message
                    types under EventsExecutor, 3 processes and 1 (maglev_bench.floor_loop);
                    the table gives each graph row as a fraction of the floor of its kind
  simulate_2dof_bag_{batched,per_step}
                    the numeric loop as simulate_2dof writing its bag (scripts/simulate.py's), the
                    batches or one state / loop-status message per step (bag_layout), with its
                    CPU steps/s beside (issue 20)
  lockstep_mp_rec_{batched,per_step}
                    lockstep_mp_rec with each bag layout: what the per-step topics cost the
                    recorder's row (issue 20: the default if < 10 %)
  levers            (only with --only ...,levers) the recorder rows again with /clock every
                    step (clock_every 1, as before issue 12), with a state / loop-status
                    message per step (batch_steps 1) and with SCHED_FIFO 50
                    (realtime_priority), and real time at 800 Hz / 1 kHz with SCHED_FIFO

Targets (issue 12): lockstep one process per node with the recorder >= 2x baseline;
--single-process with the recorder >= 5,000 steps/s; real time 1 kHz with the recorder p99
round trip < 1 ms and < 1 % missed deadlines (and the highest rate that holds). Issue 8: the
numeric loop >= 100,000 steps/s for the 2-DOF and >= 10,000 for 4 x 8. Issue 9: flexible
guideway, numeric 2-DOF coupled single spans >= 5,000 steps/s, 4 x 8 coupled two-span >= 500.
Issue 20: the numeric loop with its bag >= 25,000 steps/s where the one-process floor makes
2,723 (scaled by this run's floor), the per-step topics costing the recorder's row < 10 %.
The script says which are met on this machine. Every graph gets its own ROS_DOMAIN_ID (from --domain-base
upwards) and discovery stays on localhost. A row that cannot be measured (and the micro
table, and the figure) says so on stderr and makes the exit code 1. The measuring code is
the package maglev_bench (ros2_ws/src/maglev_bench).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

from maglev_bench.loop_report import make_figure, print_report, write_markdown  # noqa: E402
from maglev_bench.loop_runs import Domains, MeasurementError, loadavg  # noqa: E402
from maglev_bench.micro import micro_costs  # noqa: E402
from maglev_bench.plan import DEFAULT_ONLY, build_plan, run_plan  # noqa: E402
from maglev_bench.results import bench_result, failures, verdicts  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=10_000, help="lockstep steps per measurement (default 10000)")
    ap.add_argument("--rt-seconds", type=float, default=10.0, help="real-time run length [s] (default 10)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of every measurement; medians reported")
    ap.add_argument("--quick", action="store_true", help="short run: 2000 steps, 2 s real time, 1 repeat")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench" / "loop.json"),
                    help="JSON path (the Markdown table and the PNG beside it)")
    ap.add_argument("--domain-base", type=int, default=150, help="first ROS_DOMAIN_ID used (default 150)")
    ap.add_argument("--only", default=DEFAULT_ONLY,
                    help="comma list of: foxglove, baseline, floor, lockstep, single, realtime, simulate, flexible, "
                         "bag, "
                         "levers (bag: the numeric path with its bag and the recorder's row, each bag layout; "
                         "levers: the recorder rows again with /clock every step and with SCHED_FIFO, and "
                         "1 kHz real time with SCHED_FIFO; the micro table runs unless --no-micro, so "
                         "--only micro makes it alone)")
    ap.add_argument("--no-micro", action="store_true", help="skip the in-process per-step cost table")
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the run directories (printed)")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.rt_seconds, args.repeat = 2000, 2.0, 1
    only = {s.strip() for s in args.only.split(",") if s.strip()}
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="bench_loop_"))

    plan = build_plan(only, args.steps, args.rt_seconds, workdir)
    load_start, t_all = loadavg(), time.monotonic()
    runs = run_plan(plan, args.repeat, Domains(args.domain_base, min(232, args.domain_base + 60)))
    res = bench_result(runs, {"steps": args.steps, "rt_seconds": args.rt_seconds, "repeat": args.repeat},
                       load_start, time.monotonic() - t_all)
    if not args.no_micro:
        try:
            res["micro"] = micro_costs(1000 if args.quick else 3000)
        except MeasurementError as err:
            res["micro_error"] = str(err)
    res["verdicts"] = verdicts(res)
    out.write_text(json.dumps(res, indent=2, default=float), encoding="utf-8")
    write_markdown(res, out.with_suffix(".md"))
    print_report(res)
    figure_ok = args.no_figure or _figure(res, out.with_suffix(".png"))
    print(f"results: {out}, {out.with_suffix('.md')}")
    if args.keep:
        print(f"run directories: {workdir}")
    else:
        shutil.rmtree(workdir, ignore_errors=True)
    failed = failures(res)
    for f in failed:
        print(f"[bench_loop] NOT MEASURED: {f}", file=sys.stderr)
    return 1 if failed or not figure_ok else 0


def _figure(res: dict, png: Path) -> bool:
    try:
        make_figure(res, png)
    except Exception as err:  # noqa: BLE001 - said on stderr and in the exit code
        print(f"\nfigure not written: {err!r}", file=sys.stderr)
        return False
    print(f"\nfigure: {png}")
    return True


if __name__ == "__main__":
    raise SystemExit(main())

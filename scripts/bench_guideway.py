#!/usr/bin/env python3
"""Benchmark: the numeric path and the plant's step on the flexible guideway (issue 20).

    python3 scripts/dev.py exec python scripts/bench_guideway.py [--repeat 3] [--plant-steps 2000]
        [--only 2dof_coupled,...] [--no-floor] [--floor-steps 2000] [--realtime | --rt-only]
        [--rt-seconds 5] [--rt-repeat 3] [--rt-consists 2x4,4x8]
        [--domain-id 160] [--out out/bench/guideway.json]

Cases (scenario ``crossing``, 4 spans, 100 m/s, default design, 1 kHz, 10 substeps):
  2dof_coupled / 2dof_uncoupled   the 2-DOF vehicle over single spans
  4x8_coupled / 4x8_uncoupled     4 cars x 8 magnets (Table 1) over two-span beams
  rigid_2dof / rigid_4x8          the same vehicles on a rigid guideway (roughness): what the
                                  loop costs without the beams, for the ratios
For each: steps/s of ``maglev_numeric.simulate`` in memory (the loop only: the summary's
wall-clock rate, and a CPU rate from ``time.process_time`` of two run lengths, which a
loaded machine disturbs less), and the plant's step alone (sense, advance, truth and the
guideway snapshot, what the loop asks of it per step) with zero forces: wall-clock p50 /
p99 / max, and the thread's CPU time per step p50 / p99 and mean (on a shared machine the
wall-clock p99 is mostly preemption; the CPU p99 is the step's own). ``--realtime`` also runs two-span coupled crossings
(``--rt-consists``: 2x4, 4x8, ...) through the graph in real time at 1 kHz (5 processes +
recorder), with SCHED_FIFO 50 when this user may and without, ``--rt-repeat`` times
interleaved, and reports per run the missed deadlines, fallback steps, late commands and the
plant's step inside the node (``plant_step_s``); a run that fails is a row that says why;
``--rt-only`` runs only these. Each repeat also runs the one-process rclpy floor (maglev_bench.floor_loop, the
row the issue's targets scale by; ``--no-floor`` leaves it out) on ROS domain ``--domain-id``.
Repeats are interleaved (every case, then the next repeat); the JSON keeps every repeat,
the medians and the load average.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402

import numpy as np  # noqa: E402

from maglev_bringup.graph_config import RunConfig, node_parameters  # noqa: E402
from maglev_numeric.simulate import plant_values, simulate  # noqa: E402
from maglev_sim.plant_setup import build_loop, make_setup  # noqa: E402

TABLE1 = dict(cars=4, magnets_per_car=8, vehicle="table1")
CROSSING = dict(scenario="crossing", spans=4, speed=100.0, touchdown="continue", record=False)
CASES = {
    "2dof_coupled": dict(CROSSING, guideway="single_span", coupling="coupled"),
    "2dof_uncoupled": dict(CROSSING, guideway="single_span", coupling="uncoupled"),
    "4x8_coupled": dict(CROSSING, guideway="two_span", coupling="coupled", **TABLE1),
    "4x8_uncoupled": dict(CROSSING, guideway="two_span", coupling="uncoupled", **TABLE1),
    "rigid_2dof": dict(scenario="roughness", touchdown="continue", record=False),
    "rigid_4x8": dict(scenario="roughness", touchdown="continue", record=False, **TABLE1),
}
SHORT, LONG = 0.3, 2.0   # [s] simulated: the CPU rate is the difference of the two runs


def numeric_rate(case: dict) -> dict:
    """steps/s of the numeric path: the summary's (wall clock, loop only) of the long run,
    and (steps_long - steps_short) / (CPU_long - CPU_short)."""
    out = {}
    cpu = {}
    for label, duration in (("short", SHORT), ("long", LONG)):
        cfg = RunConfig(**case, duration=duration)
        c0 = time.process_time()
        res = simulate(cfg)
        cpu[label] = (time.process_time() - c0, res.summary["steps"])
        if label == "long":
            out = {"steps": res.summary["steps"], "steps_per_second": res.summary["steps_per_second"],
                   "exit_code": res.summary.get("exit_code")}
    d_cpu, d_steps = cpu["long"][0] - cpu["short"][0], cpu["long"][1] - cpu["short"][1]
    out["cpu_steps_per_second"] = d_steps / d_cpu if d_cpu > 0 else None
    return out


def plant_step_times(case: dict, steps: int) -> dict:
    """The plant's part of a loop step, alone: sense, advance (zero forces), truth, snapshot."""
    cfg = RunConfig(**{**case, "duration": max(LONG, 2 * steps * 1e-3)})
    loop = build_loop(make_setup(plant_values(node_parameters(cfg, expect_recorder=False))), clock=None)
    plant = loop.plant
    zeros = [0.0] * plant.n_magnets if plant.n_magnets == 1 else np.zeros(plant.n_magnets)
    flexible = plant.beam is not None
    for _ in range(50):                                   # first calls (kernel load) outside the timing
        plant.sense(); plant.advance(zeros, zeros); plant.truth()
    wall = np.empty(steps)
    thread = np.empty(steps)
    c0 = time.process_time()
    for k in range(steps):
        t0 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        plant.sense()
        plant.advance(zeros, zeros)
        plant.truth()
        if flexible:
            plant.guideway_snapshot()
        thread[k] = time.thread_time_ns() - c1
        wall[k] = time.perf_counter_ns() - t0
    cpu = (time.process_time() - c0) / steps
    return {"plant": type(plant).__name__, "p50_us": float(np.percentile(wall, 50) / 1e3),
            "p99_us": float(np.percentile(wall, 99) / 1e3), "max_us": float(wall.max() / 1e3),
            "cpu_p50_us": float(np.percentile(thread, 50) / 1e3), "cpu_p99_us": float(np.percentile(thread, 99) / 1e3),
            "cpu_mean_us": cpu * 1e6}


def floor_rate(steps: int, domain: int) -> float:
    """steps/s of the one-process rclpy floor (maglev_bench.floor_loop) measured now."""
    from maglev_bench.loop_runs import run_floor

    with tempfile.TemporaryDirectory(prefix="bench_guideway_floor_") as tmp:
        return float(run_floor(steps, domain, Path(tmp), single=True)["steps_per_second"])


RT_CONSISTS = {"2x4": dict(cars=2, magnets_per_car=4), "4x8": dict(cars=4, magnets_per_car=8),
               "1x4": dict(cars=1, magnets_per_car=4), "2x8": dict(cars=2, magnets_per_car=8),
               "3x8": dict(cars=3, magnets_per_car=8)}


def realtime_run(consist: str, seconds: float, domain: int, priority: int) -> dict:
    """A two-span coupled crossing of the Table 1 vehicle (``consist`` cars x magnets) through
    the graph in real time at 1 kHz, 5 processes + recorder, SCHED_FIFO ``priority`` (0: none)."""
    from maglev_bringup.graph_runner import run_graph

    case = {**CASES["4x8_coupled"], **RT_CONSISTS[consist], "record": True}
    # the guideway long enough for the run: the train's front travels speed x seconds
    spans = max(case["spans"], int(math.ceil(case["speed"] * seconds / 50.0)) + 2)
    cfg = RunConfig(**{**case, "spans": spans}, mode="realtime", control_rate=1000.0, duration=seconds,
                    realtime_priority=priority)
    from maglev_bringup.graph_runner import GraphRunError

    us = lambda d: {k: (d or {}).get(k) and 1e6 * d[k] for k in ("p50", "p99", "max")}  # noqa: E731
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="bench_guideway_") as tmp:
        try:
            s = run_graph(cfg, Path(tmp) / "rt", single_process=False, domain_id=domain, quiet=True).summary
        except GraphRunError as err:   # a failed run is a row that says so, not the end of the benchmark
            log = Path(tmp) / "rt" / "logs" / "recorder.log"
            tail = log.read_text(errors="replace").splitlines()[-3:] if log.exists() else []
            return {"consist": consist, "priority": priority, "error": str(err), "recorder_log_tail": tail,
                    "deadline_miss_fraction": None, "fallback_steps": None, "late_commands": None,
                    "plant_step_us": us(None), "step_wall_time_us": us(None), "load_avg_before": load}
    cmds = s.get("commands", {})
    return {"consist": consist, "priority": priority, "steps": s.get("steps"),
            "deadline_miss_fraction": s.get("deadline_miss_fraction"),
            "late_commands": sum(c.get("late", 0) for c in cmds.values()),
            "fallback_steps": sum(c.get("fallback_steps", 0) for c in cmds.values()),
            "plant_step_us": us(s.get("plant_step_s")), "step_wall_time_us": us(s.get("step_wall_time_s")),
            "exit_code": s.get("exit_code"), "load_avg_before": load}


def realtime_rows(consists: list[str], seconds: float, repeat: int, domain: int) -> list[dict]:
    """Every consist with SCHED_FIFO 50 (when this user may) and without, ``repeat`` times,
    interleaved; printed as they come."""
    from maglev_bringup.realtime_priority import fifo_prefix
    from maglev_sim.parameters import ParameterError

    try:
        fifo_prefix(50)
        priorities = [50, 0]
    except ParameterError as err:
        print(f"[bench_guideway] SCHED_FIFO not allowed ({err}): the real-time rows run without it",
              file=sys.stderr)
        priorities = [0]
    rows = []
    for rep in range(repeat):
        for consist in consists:
            for prio in priorities:
                r = realtime_run(consist, seconds, domain, prio)
                rows.append(r)
                if "error" in r:
                    print(f"[bench_guideway] real time {rep + 1}/{repeat} {consist} FIFO {prio}: FAILED: {r['error']} "
                          f"{r['recorder_log_tail']}", file=sys.stderr, flush=True)
                    continue
                print(f"[bench_guideway] real time {rep + 1}/{repeat} {consist} FIFO {prio}: missed "
                      f"{100 * (r['deadline_miss_fraction'] or 0):.2f} %, fallback steps {r['fallback_steps']}, "
                      f"late {r['late_commands']}, plant step p50 {r['plant_step_us']['p50'] or 0:.0f} / p99 "
                      f"{r['plant_step_us']['p99'] or 0:.0f} us (load {r['load_avg_before']:.1f})",
                      file=sys.stderr, flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--plant-steps", type=int, default=2000)
    ap.add_argument("--only", default=",".join(CASES))
    ap.add_argument("--no-floor", action="store_true", help="leave out the one-process rclpy floor")
    ap.add_argument("--floor-steps", type=int, default=2000)
    ap.add_argument("--realtime", action="store_true", help="also the real-time 1 kHz graph rows (--rt-consists)")
    ap.add_argument("--rt-only", action="store_true", help="only the real-time rows (implies --realtime)")
    ap.add_argument("--rt-seconds", type=float, default=5.0)
    ap.add_argument("--rt-repeat", type=int, default=3)
    ap.add_argument("--rt-consists", default="2x4,4x8", help=f"comma list of {', '.join(RT_CONSISTS)}")
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("MAGLEV_BENCH_DOMAIN", "160")))
    ap.add_argument("--out", default=str(_checkout.ROOT / "out" / "bench" / "guideway.json"))
    args = ap.parse_args(argv)
    names = [] if args.rt_only else [n for n in args.only.split(",") if n]
    args.realtime = args.realtime or args.rt_only
    consists = [c for c in args.rt_consists.split(",") if c]
    if set(consists) - set(RT_CONSISTS):
        ap.error(f"--rt-consists: unknown {sorted(set(consists) - set(RT_CONSISTS))}; expected some of "
                 f"{list(RT_CONSISTS)}")
    unknown = sorted(set(names) - set(CASES))
    if unknown:
        ap.error(f"--only: unknown case(s) {unknown}; expected some of {list(CASES)}")
    for name in names:   # compile / load the kernels and warm the caches outside the timing
        simulate(RunConfig(**{**CASES[name], "duration": 0.02}))
    runs: dict[str, list[dict]] = {n: [] for n in names}
    floors: list[float] = []
    for rep in range(args.repeat):
        if not args.no_floor:
            floors.append(floor_rate(args.floor_steps, args.domain_id))
            print(f"[bench_guideway] {rep + 1}/{args.repeat} floor (one process): {floors[-1]:,.0f} steps/s",
                  file=sys.stderr, flush=True)
        for name in names:
            r = numeric_rate(CASES[name])
            r.update(plant_step_times(CASES[name], args.plant_steps))
            r["load_avg"] = os.getloadavg()[0]
            runs[name].append(r)
            print(f"[bench_guideway] {rep + 1}/{args.repeat} {name}: {r['cpu_steps_per_second']:,.0f} steps/s CPU, "
                  f"{r['steps_per_second']:,.0f} wall; plant p50 {r['p50_us']:.1f} us, p99 {r['p99_us']:.1f} us",
                  file=sys.stderr, flush=True)
    keys = ("steps_per_second", "cpu_steps_per_second", "p50_us", "p99_us", "max_us", "cpu_p50_us", "cpu_p99_us",
            "cpu_mean_us")
    medians = {n: {k: statistics.median(r[k] for r in rs) for k in keys} | {"plant": rs[0]["plant"]}
               for n, rs in runs.items() if rs}
    result = {"cases": {n: CASES[n] for n in names}, "runs": runs, "medians": medians,
              "floor_sp_steps_per_second": floors, "floor_sp_median": statistics.median(floors) if floors else None,
              "load_avg_end": os.getloadavg(), "python": sys.version.split()[0], "cpus": os.cpu_count()}
    if args.realtime:
        result["realtime_1khz"] = realtime_rows(consists, args.rt_seconds, args.rt_repeat, args.domain_id)
    print(f"\n{'case':16} {'plant':20} {'steps/s CPU':>12} {'steps/s wall':>13} {'plant p50 us':>13} "
          f"{'p99 us':>8} {'CPU p50':>8} {'CPU p99':>8} {'CPU mean':>8}")
    for n, m in medians.items():
        print(f"{n:16} {m['plant']:20} {m['cpu_steps_per_second']:12,.0f} {m['steps_per_second']:13,.0f} "
              f"{m['p50_us']:13.1f} {m['p99_us']:8.1f} {m['cpu_p50_us']:8.1f} {m['cpu_p99_us']:8.1f} "
              f"{m['cpu_mean_us']:8.1f}")
    if floors:
        print(f"one-process floor (rclpy): {result['floor_sp_median']:,.0f} steps/s (median of {len(floors)}); "
              f"load average at the end {os.getloadavg()[0]:.2f}")
    if args.realtime:
        print(f"\nreal time 1 kHz, two-span coupled crossings, 5 processes + recorder ({args.rt_repeat} runs each)")
        print(f"{'consist':8} {'FIFO':>5} {'missed %':>28} {'fallback steps':>16} {'plant p50/p99 us':>22} "
              f"{'< 1 % and no fallback':>22}")
        for consist in consists:
            for prio in sorted({r["priority"] for r in result["realtime_1khz"]}, reverse=True):
                rs = [r for r in result["realtime_1khz"] if r["consist"] == consist and r["priority"] == prio]
                ok = sum(1 for r in rs if "error" not in r and r["deadline_miss_fraction"] < 0.01
                         and not r["fallback_steps"])
                missed = ", ".join("failed" if "error" in r else f"{100 * r['deadline_miss_fraction']:.2f}" for r in rs)
                ran = [r for r in rs if "error" not in r] or [{"plant_step_us": {"p50": math.nan, "p99": math.nan}}]
                print(f"{consist:8} {prio:5} {missed:>28} "
                      f"{', '.join('-' if 'error' in r else str(r['fallback_steps']) for r in rs):>16} "
                      f"{statistics.median(r['plant_step_us']['p50'] for r in ran):>10.0f} / "
                      f"{statistics.median(r['plant_step_us']['p99'] for r in ran):<9.0f} {ok:>10} of {len(rs)}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=float), encoding="utf-8")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Benchmark of parameter sweeps on Dask (maglev_sweeps): points per second with 1
and 2 workers, the scaling, the Dask overhead per point, and a 200-point sweep end to end.

    python scripts/bench_sweep.py              # the full benchmark (about 10 min on 2 cores)
    python scripts/bench_sweep.py --quick      # fewer points and a 20-point end-to-end sweep

Measured, with the metrics of every point (maglev_sweeps.worker.run_point, as a sweep runs it):
  1. one 2-DOF roughness point (30 s at 1 kHz) called directly in this process, split into
     resolving the run (node_parameters + plant set-up, which generates the roughness
     inputs), the loop (simulate) and the metrics;
  2. the same points through a LocalCluster of 1 worker and of 2 workers (started and warmed
     up before the clock starts): points/s, the scaling 1 -> 2 workers (target >= 1.7x) and
     the Dask overhead per point against the direct calls (target <= 5 %);
  3. the same for a flexible-guideway crossing point (coupled, 4 single spans, 100 m/s);
  4. a 200-point 2-DOF speed x gain sweep of 30 s roughness points through scripts/sweep.py
     end to end, cluster start included (target <= 20 s).
The load average of the machine is recorded with the results: other work on the two cores
shows in every number. JSON in OUT (default out/bench/bench_sweep.json).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

ROUGH = {"scenario": "roughness", "duration": 30.0}
CROSSING = {"scenario": "crossing", "guideway": "single_span", "coupling": "coupled", "spans": 4, "speed": 100.0}
EXAMPLE = {"example": True}


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def direct(points, split: bool) -> dict:
    """run_point in this process, one after the other (after one warm-up point)."""
    from maglev_bringup.graph_config import RunConfig, node_parameters
    from maglev_numeric.simulate import plant_values, simulate
    from maglev_sweeps.metrics import point_metrics
    from maglev_sweeps.worker import run_point
    from maglev_sim.plant_setup import make_setup
    from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

    run_point(points[0].config, points[0].key, {"limit_curve": EXAMPLE})          # imports, caches
    t0 = time.perf_counter()
    failed = 0
    for p in points:
        failed += run_point(p.config, p.key, {"limit_curve": EXAMPLE})["status"] != "ok"
    total = time.perf_counter() - t0
    out = {"points": len(points), "failed": failed, "seconds": total, "seconds_per_point": total / len(points),
           "points_per_second": len(points) / total}
    if split:
        cfg = RunConfig.from_mapping(points[0].config)
        t0 = time.perf_counter()
        params = node_parameters(cfg, expect_recorder=False)
        setup = make_setup(plant_values(params))
        t1 = time.perf_counter()
        result = simulate(cfg, parameters=params)
        t2 = time.perf_counter()
        point_metrics(cfg, result, limit=LimitCurve.load(example_limit_curve_path()))
        t3 = time.perf_counter()
        out["split_s"] = {"resolve_and_plant_setup": t1 - t0, "simulate_total": t2 - t1,
                          "simulate_loop_only": result.summary["wall_time"], "metrics": t3 - t2,
                          "steps": result.summary["steps"], "loop_steps_per_second": result.summary["steps_per_second"]}
        del setup
    return out


def on_cluster(points, workers: int) -> dict:
    """The points through run_sweep on a LocalCluster started and warmed up beforehand."""
    from distributed import Client

    from maglev_sweeps.execution import local_cluster, run_sweep
    from maglev_sweeps.worker import probe_worker

    t0 = time.perf_counter()
    cluster = local_cluster(workers)
    client = Client(cluster)
    client.wait_for_workers(workers)
    client.run(probe_worker)                      # every worker imports the project once
    start = time.perf_counter() - t0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            out = run_sweep(points, tmp, scheduler=cluster.scheduler_address, progress=False, figures="none",
                            limit_curve=EXAMPLE)
            total = time.perf_counter() - t0
            failed = [r["error"] for r in out.rows if r["status"] != "ok"]
            busy = sum(r["wall_time_s"] or 0.0 for r in out.rows)
    finally:
        client.close()
        cluster.close()
    return {"workers": workers, "points": len(points), "failed": len(failed), "errors": failed[:3],
            "cluster_start_s": start, "seconds": total,
            "points_per_second": len(points) / total, "worker_busy_s": busy,
            "worker_seconds_per_point": busy / len(points)}


def _points(base: dict, n: int):
    """n distinct points near the base run: vehicle speeds 100, 99, 101, 98, ... m/s (seed 0; some
    roughness seeds make the default design touch down, which would end a point early)"""
    from maglev_sweeps.axes import Axis
    from maglev_sweeps.points import build_points

    speeds = [float(base.get("speed") or 100.0) + (-1) ** k * ((k + 1) // 2) for k in range(n)]
    return build_points(base, [Axis("speed", tuple(speeds))])


def compare(name: str, base: dict, n_points: int) -> dict:
    points = _points(base, n_points)
    print(f"[bench_sweep] {name}: {n_points} point(s) directly ...", file=sys.stderr, flush=True)
    d = direct(points, split=True)
    print(f"[bench_sweep] {name}: {d['seconds_per_point']:.2f} s/point directly; on 1 worker ...", file=sys.stderr,
          flush=True)
    one = on_cluster(points, 1)
    pts2 = _points(base, 2 * n_points)
    print(f"[bench_sweep] {name}: {one['points_per_second']:.3f} points/s on 1 worker; on 2 workers ...",
          file=sys.stderr, flush=True)
    two = on_cluster(pts2, 2)
    return {"direct": d, "workers_1": one, "workers_2": two,
            "scaling_1_to_2": two["points_per_second"] / one["points_per_second"],
            "dask_overhead_per_point": one["seconds"] / d["seconds"] - 1.0,
            # the part of the 1-worker sweep's time that is not the worker computing points:
            # submission, scheduling, result transfer, the store (independent of CPU contention)
            "dask_overhead_outside_points": one["seconds"] / one["worker_busy_s"] - 1.0,
            # how much slower a point computes on a worker than directly (CPU contention, caches)
            "worker_compute_vs_direct": one["worker_seconds_per_point"] / d["seconds_per_point"] - 1.0}


def end_to_end(n_speeds: int, n_gains: int, out_dir: Path) -> dict:
    speeds = f"speed=20:{20 + 20 * (n_speeds - 1)}:20"
    gains = f"primary_gain=1.3e8:{1.3e8 + 0.1e8 * (n_gains - 1):.3g}:0.1e8"
    cmd = [sys.executable, str(ROOT / "scripts" / "sweep.py"), "--scenario", "roughness", "--grid", speeds, gains,
           "--out", str(out_dir), "--quiet"]
    import shutil
    shutil.rmtree(out_dir, ignore_errors=True)
    print(f"[bench_sweep] end to end: {n_speeds * n_gains} points: {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True)
    total = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"sweep failed: {proc.stderr[-2000:]}")
    from maglev_sweeps.table import read_table
    rows = read_table(out_dir / "results.parquet")
    busy = sum(r["wall_time_s"] or 0.0 for r in rows)
    return {"points": len(rows), "failed": sum(r["status"] != "ok" for r in rows), "seconds": total,
            "points_per_second": len(rows) / total, "worker_busy_s": busy, "command": " ".join(cmd[1:]),
            "target_s": 20.0 if len(rows) == 200 else None}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="fewer points, a 20-point end-to-end sweep")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench")
    p.add_argument("--skip-end-to-end", action="store_true")
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    n = 2 if args.quick else 4
    res: dict = {"machine": {"cpus": os.cpu_count(), "load_average_start": _load()}, "quick": args.quick}
    res["roughness_2dof_30s"] = compare("2-DOF roughness 30 s", ROUGH, n)
    res["crossing_flexible"] = compare("flexible-guideway crossing", CROSSING, 2 * n)
    if not args.skip_end_to_end:
        res["end_to_end"] = end_to_end(10, 2 if args.quick else 20, args.out / "bench_sweep_e2e")
    res["machine"]["load_average_end"] = _load()
    path = args.out / "bench_sweep.json"
    path.write_text(json.dumps(res, indent=1), encoding="utf-8")
    for key in ("roughness_2dof_30s", "crossing_flexible"):
        r = res[key]
        s = r["direct"].get("split_s", {})
        print(f"{key}: direct {r['direct']['seconds_per_point']:.2f} s/point (resolve+setup "
              f"{s.get('resolve_and_plant_setup', 0):.2f} s, loop {s.get('simulate_loop_only', 0):.2f} s at "
              f"{s.get('loop_steps_per_second', 0):.0f} steps/s, metrics {s.get('metrics', 0):.3f} s); "
              f"1 worker {r['workers_1']['points_per_second']:.3f} points/s, 2 workers "
              f"{r['workers_2']['points_per_second']:.3f} points/s: scaling {r['scaling_1_to_2']:.2f}x "
              f"(target >= 1.7), Dask overhead {100 * r['dask_overhead_per_point']:+.1f} % per point (target <= 5 %; "
              f"{100 * r['dask_overhead_outside_points']:+.1f} % outside the points' compute, which ran "
              f"{100 * r['worker_compute_vs_direct']:+.1f} % slower than directly); "
              f"cluster start {r['workers_2']['cluster_start_s']:.1f} s (2 workers)")
    if "end_to_end" in res:
        e = res["end_to_end"]
        print(f"end to end: {e['points']} points in {e['seconds']:.1f} s ({e['points_per_second']:.2f} points/s, "
              f"{e['failed']} failed), cluster start included" + (" (target <= 20 s)" if e["target_s"] else ""))
    print(f"load average {res['machine']['load_average_start']} -> {res['machine']['load_average_end']}; {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

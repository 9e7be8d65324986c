#!/usr/bin/env python3
"""Benchmark the closed loop: lockstep steps/s and real-time round-trip latency, beside a
minimal baseline measured in the same run; print a table, save JSON and a PNG figure.

    python scripts/dev.py exec python scripts/bench_loop.py [--quick] [--steps 10000]
        [--rt-seconds 10] [--repeat 3] [--out out/bench/loop.json] [--domain-base 150]
        [--only baseline,lockstep,single,realtime] [--no-micro] [--no-figure]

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
  simulate_2dof     the numeric loop (maglev_bringup.simulate: plant, loop library and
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
  levers            (only with --only ...,levers) the recorder rows again with /clock every
                    step (clock_every 1, as before issue 12), with a state / loop-status
                    message per step (batch_steps 1) and with SCHED_FIFO 50
                    (realtime_priority), and real time at 800 Hz / 1 kHz with SCHED_FIFO

Targets (issue 12): lockstep one process per node with the recorder >= 2x baseline;
--single-process with the recorder >= 5,000 steps/s; real time 1 kHz with the recorder p99
round trip < 1 ms and < 1 % missed deadlines (and the highest rate that holds). Issue 8: the
numeric loop >= 100,000 steps/s for the 2-DOF and >= 10,000 for 4 x 8. Issue 9: flexible
guideway, numeric 2-DOF coupled single spans >= 5,000 steps/s, 4 x 8 coupled two-span >= 500. The script says
which are met on this machine. Every graph gets its own ROS_DOMAIN_ID (from --domain-base
upwards) and discovery stays on localhost.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

from maglev_bringup.graph_config import RunConfig  # noqa: E402
from maglev_bringup.graph_runner import GraphRunError, run_graph  # noqa: E402

BASELINE = ROOT / "ros2_ws" / "src" / "maglev_bench" / "maglev_bench" / "baseline_loop.py"
FLOOR = ROOT / "ros2_ws" / "src" / "maglev_bench" / "maglev_bench" / "floor_loop.py"
TARGETS = {"mp_ratio": 2.0, "sp_steps_per_second": 5_000.0, "rt1k_p99_s": 1.0e-3, "rt1k_miss_fraction": 0.01,
           "simulate_2dof_steps_per_second": 100_000.0, "simulate_4x8_steps_per_second": 10_000.0,
           "flex_2dof_steps_per_second": 5_000.0, "flex_4x8_steps_per_second": 500.0}


class Domains:
    """Hands out a fresh ROS_DOMAIN_ID per graph (never reused within one bench run)."""

    def __init__(self, base: int, limit: int) -> None:
        self.next, self.limit = base, limit

    def take(self) -> int:
        if self.next > self.limit:
            self.next = self.limit - 20  # wrap inside our own range
        d = self.next
        self.next += 1
        return d


def loadavg() -> list[float] | None:
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return None


# ---------------------------------------------------------------- the measurements
def _run_loop_script(script: Path, tag: str, steps: int, domain: int, workdir: Path,
                     single: bool = False) -> dict[str, Any]:
    """A benchmark loop script (baseline_loop / floor_loop): two controller processes and the
    plant, or (``single``) its 'all' role in one process; returns the plant's JSON result."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out = workdir / f"{tag}_{domain}.json"
    log = open(workdir / f"{tag}_{domain}.log", "w", encoding="utf-8")
    cmd = [sys.executable, str(script)]
    procs = [] if single else [subprocess.Popen(cmd + ["controller", "--name", n, "--steps", str(steps)], env=env,
                                                stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
                               for n in ("primary", "secondary")]
    try:
        plant = subprocess.run(cmd + ["all" if single else "plant", "--steps", str(steps), "--out", str(out)],
                               env=env, stdout=log, stderr=subprocess.STDOUT, timeout=180 + steps / 50)
        if plant.returncode != 0 or not out.exists():
            raise RuntimeError(f"{tag} plant failed (exit {plant.returncode}); see {log.name}")
        return json.loads(out.read_text(encoding="utf-8"))
    finally:
        for p in procs:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.terminate()
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    p.kill()
        log.close()


def run_baseline(steps: int, domain: int, workdir: Path) -> dict[str, Any]:
    """maglev_bench.baseline_loop: the naive three-process loop."""
    return _run_loop_script(BASELINE, "baseline", steps, domain, workdir)


def run_floor(steps: int, domain: int, workdir: Path, single: bool) -> dict[str, Any]:
    """maglev_bench.floor_loop: the bare ping-pong with this project's messages (the floor)."""
    r = _run_loop_script(FLOOR, "floor_sp" if single else "floor_mp", steps, domain, workdir, single)
    r["round_trip_s"] = {}
    return r


def run_numeric(cfg: RunConfig) -> dict[str, Any]:
    """The numeric loop in this process; steps/s of the loop (set-up excluded)."""
    from maglev_bringup.simulate import simulate

    s = simulate(cfg).summary
    return {"steps_per_second": s["steps_per_second"], "steps": s["steps"], "wall_time_s": s["wall_time"],
            "round_trip_s": {}}


def _channel(s: dict[str, Any], name: str) -> dict[str, Any]:
    return s.get("round_trip_s", {}).get(name, {})


def run_project(cfg: RunConfig, single: bool, domain: int, workdir: Path) -> dict[str, Any]:
    run_dir = workdir / f"{'sp' if single else 'mp'}_{cfg.mode}_{int(cfg.control_rate)}_" \
                        f"{'rec' if cfg.record else 'norec'}_{domain}"
    t0 = time.monotonic()
    res = run_graph(cfg, run_dir, single_process=single, domain_id=domain, quiet=True)
    s = res.summary
    cmds = s.get("commands", {})
    late = sum(c.get("late", 0) for c in cmds.values())      # no valid command within the window
    stale = sum(c.get("stale", 0) for c in cmds.values())    # the same commands arriving afterwards
    out = {
        "steps": s.get("steps"), "wall_time": s.get("wall_time"), "steps_per_second": s.get("steps_per_second"),
        "total_wall_time_incl_startup": time.monotonic() - t0,
        "round_trip_s": {n: {k: _channel(s, n).get(k) for k in ("p50", "p99", "max", "mean")}
                         for n in ("primary", "secondary")},
        "step_wall_time_s": {k: s.get("step_wall_time_s", {}).get(k) for k in ("p50", "p99", "max")},
        "deadline_misses": s.get("deadline_misses"), "deadline_miss_fraction": s.get("deadline_miss_fraction"),
        "late_cycle_starts": s.get("late_cycle_starts"),
        "late_commands": late, "stale_commands": stale,
        "fallback_steps": sum(c.get("fallback_steps", 0) for c in cmds.values()),
        "late_command_fraction": late / (2 * s["steps"]) if s.get("steps") else None,
        "published": s.get("published"),
    }
    # the loop's round trip is set by the later of the two answers
    for k in ("p50", "p99", "max"):
        vals = [out["round_trip_s"][n][k] for n in ("primary", "secondary") if out["round_trip_s"][n][k] is not None]
        out["round_trip_s"][f"worst_{k}"] = max(vals) if vals else None
    return out


# ---------------------------------------------------------------- the Foxglove bridge (issue 13)
def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _foxglove_client(port: int, stop: Any, counts: dict[str, int]) -> None:
    """A WebSocket client that subscribes to every advertised channel and reads until ``stop``."""
    import asyncio
    import json as _json

    import websockets

    async def main() -> None:
        ws = None
        while ws is None and not stop.is_set():
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", max_size=None, open_timeout=2,
                                              subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
            except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
                await asyncio.sleep(0.05)
        if ws is None:
            return
        subscribed: set[int] = set()
        try:
            while not stop.is_set():
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(msg, bytes):
                    counts["frames"] += 1
                    counts["bytes"] += len(msg)
                    continue
                m = _json.loads(msg)
                if m.get("op") == "advertise":
                    new = [c["id"] for c in m["channels"] if c["id"] not in subscribed]
                    subscribed.update(new)
                    await ws.send(_json.dumps({"op": "subscribe",
                                               "subscriptions": [{"id": c, "channelId": c} for c in new]}))
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            await ws.close()
    asyncio.run(main())


def run_foxglove(cfg: RunConfig, domain: int, workdir: Path, client: bool) -> dict[str, Any]:
    """run_project with the bridge on a free port (and a client reading everything)."""
    import threading

    cfg = cfg.replace(foxglove=True, foxglove_port=_free_port())
    stop, counts = threading.Event(), {"frames": 0, "bytes": 0}
    t = threading.Thread(target=_foxglove_client, args=(cfg.foxglove_port, stop, counts), daemon=True)
    if client:
        t.start()
    try:
        out = run_project(cfg, False, domain, workdir)
    finally:
        stop.set()
        if client:
            t.join(timeout=10)
    stats = next(workdir.glob(f"*_{domain}/foxglove_bridge.json"), None)
    fx = json.loads(stats.read_text(encoding="utf-8")) if stats else {}
    out["foxglove"] = {k: fx.get(k) for k in ("received_total", "forwarded_total", "lost_total", "lost",
                                                "clients_seen", "slow_client_reports")}
    out["foxglove"]["client_frames"] = counts["frames"] if client else None
    return out


# ---------------------------------------------------------------- micro benchmark (in this process)
def micro_costs(n: int = 3000) -> dict[str, float]:
    """Per-call cost [us] of the pieces one lockstep step is made of (no DDS traffic)."""
    import numpy as np
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock

    from maglev_control.controllers import (PrimaryController, PrimaryControllerConfig, SecondaryController,
                                            SecondaryControllerConfig)
    from maglev_msgs.msg import ActuatorCommand, LoopStatus, PlantState, SuspensionSensors
    from maglev_sim.guideway_inputs import GuidewayInput, ScenarioConfig
    from maglev_sim.parameters import load_study_parameters
    from maglev_sim.plant import Plant
    from maglev_sim.plant_node import _stamp

    def per_call(f: Callable[[], Any], count: int = n) -> float:
        for _ in range(50):
            f()
        t = time.perf_counter()
        for _ in range(count):
            f()
        return (time.perf_counter() - t) / count * 1e6

    study = load_study_parameters()
    guide = GuidewayInput(ScenarioConfig(kind="step"), 100.0, np.zeros(1))
    zero = np.zeros(1)
    res: dict[str, float] = {}
    for sub in (10, 1):
        plant = Plant(study.vehicle, guide, 1.0e-3, sub)
        res[f"plant_advance_substeps_{sub}"] = per_call(lambda: plant.advance(zero, zero), min(n, 2000))
    plant = Plant(study.vehicle, guide, 1.0e-3, 10)
    res["plant_sense"] = per_call(plant.sense)
    res["plant_truth"] = per_call(plant.truth)

    def build_sensors() -> SuspensionSensors:
        m = SuspensionSensors(step=1)
        m.header.stamp = _stamp(1.234)
        m.air_gap = [0.01]
        m.magnet_acceleration = [0.0]
        m.body_acceleration = [0.0]
        m.guideway_deflection = [0.0]
        return m

    def build_state() -> PlantState:
        m = PlantState(step=1)
        m.header.stamp = _stamp(1.234)
        for f in ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                  "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                  "secondary_force_command", "secondary_force"):
            setattr(m, f, [0.0])
        return m

    sensors, state = build_sensors(), build_state()
    status, clock = LoopStatus(step=1), Clock(clock=_stamp(1.0))
    cmd = ActuatorCommand(step=1, force=[1.0])
    res["build_SuspensionSensors"] = per_call(build_sensors)
    res["build_PlantState"] = per_call(build_state)
    for name, msg in (("SuspensionSensors", sensors), ("PlantState", state), ("LoopStatus", status),
                      ("Clock", clock), ("ActuatorCommand", cmd)):
        raw = serialize_message(msg)
        res[f"serialize_{name}"] = per_call(lambda: serialize_message(msg))
        res[f"deserialize_{name}"] = per_call(lambda: deserialize_message(raw, type(msg)))
    law_p = study.primary_control
    pc = PrimaryController(PrimaryControllerConfig(law=law_p, control_period=1.0e-3, nominal_air_gap=0.010))
    res["primary_law_update"] = per_call(lambda: pc.update(sensors.air_gap, sensors.magnet_acceleration,
                                                            sensors.guideway_deflection))
    try:
        sc = SecondaryController(SecondaryControllerConfig(law=study.secondary_control, control_period=1.0e-3))
        res["secondary_law_update"] = per_call(lambda: sc.update(sensors.body_acceleration, sensors.air_gap,
                                                                  sensors.guideway_deflection))
    except TypeError:  # signature changed: skip rather than fail the benchmark
        pass
    # publish with no subscriber (serialisation + rmw write), in a private domain context
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("BENCH_MICRO_DOMAIN", "169")))
    try:
        node = rclpy.create_node("bench_micro", context=ctx)
        for name, msg in (("SuspensionSensors", sensors), ("PlantState", state), ("Clock", clock)):
            pub = node.create_publisher(type(msg), f"/bench_micro/{name}", 1000)
            res[f"publish_no_subscriber_{name}"] = per_call(lambda: pub.publish(msg))
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return {k: round(v, 2) for k, v in res.items()}


# ---------------------------------------------------------------- report
def median(vals: list[float]) -> float | None:
    vals = [v for v in vals if v is not None]
    return statistics.median(vals) if vals else None


def aggregate(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Median over repeats of the numbers the report uses, plus every repeat."""
    ok = [r for r in runs if "error" not in r]
    agg: dict[str, Any] = {"repeats": len(ok), "failed": len(runs) - len(ok), "runs": runs}
    if not ok:
        return agg
    agg["steps_per_second"] = median([r.get("steps_per_second") for r in ok])
    agg["steps_per_second_all"] = [r.get("steps_per_second") for r in ok]
    if "deadline_miss_fraction" in ok[0]:
        agg["deadline_miss_fraction"] = median([r.get("deadline_miss_fraction") for r in ok])
        agg["late_command_fraction"] = median([r.get("late_command_fraction") for r in ok])
    rt = {}
    for k in ("worst_p50", "worst_p99", "worst_max"):
        rt[k] = median([r["round_trip_s"].get(k) for r in ok])
    if ok[0]["round_trip_s"] and "primary" not in ok[0]["round_trip_s"]:  # baseline
        rt = {f"worst_{k}": median([r["round_trip_s"][k] for r in ok]) for k in ("p50", "p99", "max")}
    agg["round_trip_s"] = rt
    return agg


def fmt(v: float | None, scale: float = 1.0, digits: int = 0) -> str:
    return "-" if v is None else f"{v * scale:,.{digits}f}"


def verdicts(res: dict[str, Any]) -> list[dict[str, Any]]:
    m = res["measurements"]
    out = []
    base = m.get("baseline", {}).get("steps_per_second")
    for key, label in (("lockstep_mp_norec", "without recorder"), ("lockstep_mp_rec", "with recorder")):
        sps = m.get(key, {}).get("steps_per_second")
        if base and sps:
            ratio = sps / base
            out.append({"target": f"lockstep, separate processes ({label}) >= {TARGETS['mp_ratio']:.0f}x baseline",
                        "measured": f"{sps:,.0f} / {base:,.0f} steps/s = {ratio:.2f}x",
                        "value": ratio, "met": ratio >= TARGETS["mp_ratio"]})
    for key, label in (("lockstep_sp_norec", "without recorder"), ("lockstep_sp_rec", "with recorder")):
        sps = m.get(key, {}).get("steps_per_second")
        if sps:
            out.append({"target": f"lockstep --single-process ({label}) >= {TARGETS['sp_steps_per_second']:,.0f} steps/s",
                        "measured": f"{sps:,.0f} steps/s", "value": sps,
                        "met": sps >= TARGETS["sp_steps_per_second"]})
    for key, label in (("simulate_2dof", "2-DOF"), ("simulate_4x8", "4 cars x 8 magnets"),
                       ("flex_2dof", "flexible guideway, 2-DOF coupled on single spans"),
                       ("flex_4x8", "flexible guideway, 4 x 8 coupled on two-span beams")):
        sps = m.get(key, {}).get("steps_per_second")
        goal = TARGETS[f"{key}_steps_per_second"]
        if sps:
            out.append({"target": f"numeric loop, {label} >= {goal:,.0f} steps/s", "measured": f"{sps:,.0f} steps/s",
                        "value": sps, "met": sps >= goal})
    for key in ("realtime_1000", "realtime_1000_fifo"):
        out += _rt_verdicts(m.get(key, {}), "" if key == "realtime_1000" else " (SCHED_FIFO)")
    for tag, label in (("", ""), ("_fifo", ", SCHED_FIFO")):
        tried = [r for r in (500, 800, 1000) if f"realtime_{r}{tag}" in m]
        if not tried:
            continue
        held = [r for r in tried if (m[f"realtime_{r}{tag}"].get("deadline_miss_fraction") or 1.0) < 0.01]
        out.append({"target": f"real time{label}: the highest rate that holds < 1 % missed deadlines (recorder on)",
                    "measured": f"{max(held)} Hz" if held else f"none of {', '.join(map(str, tried))} Hz",
                    "value": max(held or [0]), "met": bool(held) and max(held) >= 1000})
    return out


def _rt_verdicts(rt: dict[str, Any], tag: str) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if rt.get("round_trip_s"):
        p99 = rt["round_trip_s"].get("worst_p99")
        late = rt.get("late_command_fraction")
        # the plant measures round trips of the commands it accepted only: when more than 1 %
        # of the commands never arrived within the window, the true p99 is beyond the window
        censored = late is not None and late >= 0.01
        out.append({"target": f"real-time 1 kHz{tag}: p99 round trip < 1 ms",
                    "measured": f"p99 {fmt(p99, 1e3, 3)} ms of the accepted commands (later of the two "
                                f"controllers)" + (f", but {fmt(late, 100, 1)} % of the commands were late, "
                                                   "so the true p99 exceeds the window" if censored else ""),
                    "value": p99, "met": p99 is not None and p99 < TARGETS["rt1k_p99_s"] and not censored})
        miss = rt.get("deadline_miss_fraction")
        out.append({"target": f"real-time 1 kHz{tag}: < 1 % missed deadlines",
                    "measured": f"overruns {fmt(miss, 100, 2)} % of cycles, late commands {fmt(late, 100, 2)} %",
                    "value": miss, "met": miss is not None and miss < TARGETS["rt1k_miss_fraction"]})
    return out


def print_report(res: dict[str, Any]) -> None:
    m = res["measurements"]
    print(f"\nmachine: {res['machine']['cpu_count']} CPUs, load average {res['machine']['loadavg_start']} -> "
          f"{res['machine']['loadavg_end']}; {res['config']['repeat']} repeat(s), medians")
    print(f"\n{'loop':<40}{'steps/s':>10}{'x base':>8}{'x floor':>9}{'rt p50 ms':>11}{'rt p99 ms':>11}{'rt max ms':>11}"
          f"{'missed %':>10}{'late %':>8}")
    base = m.get("baseline", {}).get("steps_per_second")
    floor_mp = m.get("floor_mp", {}).get("steps_per_second")
    floor_sp = m.get("floor_sp", {}).get("steps_per_second")
    labels = {"baseline": "baseline (3 proc, SingleThreaded spin_once)",
              "floor_mp": "floor: bare ping-pong, 3 processes",
              "floor_sp": "floor: bare ping-pong, 1 process",
              "lockstep_mp_norec": "lockstep, 4 processes, no recorder",
              "lockstep_mp_rec": "lockstep, 5 processes, recorder",
              "lockstep_sp_norec": "lockstep, --single-process, no recorder",
              "lockstep_sp_rec": "lockstep, --single-process, recorder",
              "lockstep_mp_rec_clock1": "  the same, 5 proc, /clock every step",
              "lockstep_sp_rec_clock1": "  the same, 1 proc, /clock every step",
              "lockstep_mp_rec_batch1": "  the same, 5 proc, state/status every step",
              "lockstep_sp_rec_batch1": "  the same, 1 proc, state/status every step",
              "lockstep_mp_rec_fifo": "  the same, 5 proc, SCHED_FIFO 50",
              "realtime_500": "real time 500 Hz, 5 proc + recorder",
              "realtime_800": "real time 800 Hz, 5 proc + recorder",
              "realtime_1000": "real time 1 kHz, 5 proc + recorder",
              "realtime_800_fifo": "real time 800 Hz, SCHED_FIFO 50",
              "realtime_1000_fifo": "real time 1 kHz, SCHED_FIFO 50",
              "simulate_2dof": "numeric loop (no DDS), 2-DOF",
              "simulate_4x8": "numeric loop (no DDS), 4 cars x 8 magnets",
              "flex_2dof": "numeric, flexible: 2-DOF, single spans",
              "flex_4x8": "numeric, flexible: 4x8, two-span beams",
              "flex_graph_2dof": "graph (4 proc + rec), flexible 2-DOF",
              "lockstep_mp_rec_foxglove": "lockstep, 5 proc + rec + foxglove bridge",
              "lockstep_mp_rec_foxglove_client": "  the same, a client reading every topic",
              "realtime_500_foxglove_client": "real time 500 Hz, + rec, bridge, client",
              "realtime_1000_foxglove_client": "real time 1 kHz, + rec, bridge, client"}
    for key, label in labels.items():
        a = m.get(key)
        if not a or "steps_per_second" not in a:
            if a:
                print(f"{label:<40}  FAILED: {a['runs'][0].get('error', '?')[:80]}")
            continue
        sps, rt = a["steps_per_second"], a["round_trip_s"]
        ratio = f"{sps / base:.2f}" if base and sps and key.startswith(("baseline", "lockstep", "flex_graph")) else "-"
        floor = floor_sp if ("_sp" in key) else floor_mp if key.startswith(("baseline", "lockstep", "flex_graph")) else None
        to_floor = f"{sps / floor:.2f}" if floor and sps else "-"
        print(f"{label:<40}{fmt(sps):>10}{ratio:>8}{to_floor:>9}{fmt(rt.get('worst_p50'), 1e3, 3):>11}"
              f"{fmt(rt.get('worst_p99'), 1e3, 3):>11}{fmt(rt.get('worst_max'), 1e3, 2):>11}"
              f"{fmt(a.get('deadline_miss_fraction'), 100, 2):>10}{fmt(a.get('late_command_fraction'), 100, 2):>8}")
    print("(round trip: lockstep/realtime = sensor publish -> command arrival, later of the two controllers; "
          "baseline = publish -> both answers)")
    print("\ntargets:")
    for v in res["verdicts"]:
        print(f"  [{'MET' if v['met'] else 'NOT MET'}] {v['target']}: {v['measured']}")
    if res.get("micro"):
        mc = res["micro"]
        print("\nper-step costs in one process, us per call (what one lockstep step is made of):")
        for k, v in mc.items():
            print(f"  {k:<44}{v:>9.1f}")


def make_figure(res: dict[str, Any], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    m = res["measurements"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    keys = ["baseline", "lockstep_mp_norec", "lockstep_mp_rec", "lockstep_sp_norec", "lockstep_sp_rec"]
    names = ["baseline\n3 proc", "project\n4 proc", "project\n+recorder", "single\nprocess", "single\n+recorder"]
    vals = [m.get(k, {}).get("steps_per_second") or 0 for k in keys]
    ax1.bar(names, vals, color=["0.6", "C0", "C0", "C1", "C1"])
    base = m.get("baseline", {}).get("steps_per_second")
    if base:
        ax1.axhline(2 * base, color="C0", ls="--", lw=1, label="target 4 proc: 2x baseline")
    for key, color, label in (("floor_mp", "C0", "floor, 3 processes (bare ping-pong)"),
                              ("floor_sp", "C1", "floor, 1 process")):
        floor = m.get(key, {}).get("steps_per_second")
        if floor:
            ax1.axhline(floor, color=color, ls=":", lw=1.5, label=f"{label}: {floor:,.0f}/s")
    ax1.axhline(TARGETS["sp_steps_per_second"], color="C1", ls="--", lw=1,
                label=f"target single: {TARGETS['sp_steps_per_second']:,.0f}/s")
    ax1.set_yscale("log")
    ax1.set_ylabel("lockstep steps / s (median)")
    ax1.legend(fontsize=8)
    for i, v in enumerate(vals):
        ax1.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=8)
    rts = [(k, n) for k, n in (("realtime_500", "500 Hz"), ("realtime_800", "800 Hz"), ("realtime_1000", "1 kHz"),
                               ("realtime_1000_fifo", "1 kHz\nFIFO")) if k in m]
    width = 0.25
    for j, stat in enumerate(("worst_p50", "worst_p99", "worst_max")):
        ys = [(m.get(k, {}).get("round_trip_s", {}).get(stat) or 0) * 1e3 for k, _ in rts]
        ax2.bar([i + (j - 1) * width for i in range(len(rts))], ys, width, label=stat.replace("worst_", ""))
    ax2.axhline(1.0, color="r", ls="--", lw=1, label="target p99 < 1 ms (1 kHz)")
    ax2.set_xticks(range(len(rts)))
    ax2.set_xticklabels([f"{n}\nmissed {fmt(m.get(k, {}).get('deadline_miss_fraction'), 100, 2)} %"
                         for k, n in rts])
    ax2.set_yscale("log")
    ax2.set_ylabel("round trip sensor -> command [ms]")
    ax2.legend(fontsize=8)
    fig.suptitle(f"bench_loop: {res['machine']['cpu_count']} CPUs, load {res['machine']['loadavg_start']}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=10_000, help="lockstep steps per measurement (default 10000)")
    ap.add_argument("--rt-seconds", type=float, default=10.0, help="real-time run length [s] (default 10)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of every measurement; medians reported")
    ap.add_argument("--quick", action="store_true", help="short run: 2000 steps, 2 s real time, 1 repeat")
    ap.add_argument("--out", default=str(ROOT / "out" / "bench" / "loop.json"), help="JSON path (PNG beside it)")
    ap.add_argument("--domain-base", type=int, default=150, help="first ROS_DOMAIN_ID used (default 150)")
    ap.add_argument("--only", default="baseline,floor,lockstep,single,realtime,simulate,flexible",
                    help="comma list of: foxglove, baseline, floor, lockstep, single, realtime, simulate, flexible, levers "
                         "(levers: the recorder rows again with /clock every step and with SCHED_FIFO, and "
                         "1 kHz real time with SCHED_FIFO)")
    ap.add_argument("--no-micro", action="store_true", help="skip the in-process per-step cost table")
    ap.add_argument("--no-figure", action="store_true")
    ap.add_argument("--keep", action="store_true", help="keep the run directories (printed)")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.rt_seconds, args.repeat = 2000, 2.0, 1
    only = {s.strip() for s in args.only.split(",") if s.strip()}
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domains = Domains(args.domain_base, min(232, args.domain_base + 60))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    workdir = Path(tempfile.mkdtemp(prefix="bench_loop_"))

    period = 1.0e-3
    plan: list[tuple[str, Callable[[int], dict[str, Any]]]] = []
    if "baseline" in only:
        plan.append(("baseline", lambda d: run_baseline(args.steps, d, workdir)))
    if "floor" in only:
        plan.append(("floor_mp", lambda d: run_floor(args.steps, d, workdir, single=False)))
        plan.append(("floor_sp", lambda d: run_floor(args.steps, d, workdir, single=True)))
    for rec in (False, True):
        tag = "rec" if rec else "norec"
        cfg = RunConfig(duration=args.steps * period, record=rec)
        if "lockstep" in only:
            plan.append((f"lockstep_mp_{tag}", lambda d, c=cfg: run_project(c, False, d, workdir)))
        if "single" in only:
            plan.append((f"lockstep_sp_{tag}", lambda d, c=cfg: run_project(c, True, d, workdir)))
    if "simulate" in only:
        for tag, extra in (("2dof", {}), ("4x8", {"cars": 4, "magnets_per_car": 8})):
            cfg = RunConfig(scenario="roughness", duration=max(args.steps * period, 5.0), record=False, **extra)
            plan.append((f"simulate_{tag}", lambda d, c=cfg: run_numeric(c)))
    if "flexible" in only:
        flex = dict(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="coupled",
                    record=False)
        cfg_2 = RunConfig(**flex, spans=max(2, int(args.steps * period * 100.0 / 25.0)))
        cfg_48 = RunConfig(**{**flex, "guideway": "two_span"}, cars=4, magnets_per_car=8, vehicle="table1",
                           spans=4, duration=min(args.steps * period, 2.0))
        plan.append(("flex_2dof", lambda d, c=cfg_2: run_numeric(c)))
        plan.append(("flex_4x8", lambda d, c=cfg_48: run_numeric(c)))
        plan.append(("flex_graph_2dof", lambda d, c=cfg_2.replace(record=True): run_project(c, False, d, workdir)))
    if "realtime" in only:
        for rate in (500, 800, 1000):
            cfg = RunConfig(mode="realtime", control_rate=float(rate), duration=args.rt_seconds, record=True)
            plan.append((f"realtime_{rate}", lambda d, c=cfg: run_project(c, False, d, workdir)))
    if "levers" in only:   # one lever at a time against the default rows of the same run
        cfg = RunConfig(duration=args.steps * period, record=True)
        plan.append(("lockstep_mp_rec_clock1", lambda d, c=cfg.replace(clock_every=1): run_project(c, False, d, workdir)))
        plan.append(("lockstep_sp_rec_clock1", lambda d, c=cfg.replace(clock_every=1): run_project(c, True, d, workdir)))
        plan.append(("lockstep_mp_rec_batch1", lambda d, c=cfg.replace(batch_steps=1): run_project(c, False, d, workdir)))
        plan.append(("lockstep_sp_rec_batch1", lambda d, c=cfg.replace(batch_steps=1): run_project(c, True, d, workdir)))
        plan.append(("lockstep_mp_rec_fifo",
                     lambda d, c=cfg.replace(realtime_priority=50): run_project(c, False, d, workdir)))
        for rate in (800, 1000):
            rt = RunConfig(mode="realtime", control_rate=float(rate), duration=args.rt_seconds, record=True,
                           realtime_priority=50)
            plan.append((f"realtime_{rate}_fifo", lambda d, c=rt: run_project(c, False, d, workdir)))

    if "foxglove" in only:
        cfg = RunConfig(duration=args.steps * period, record=True)
        plan.append(("lockstep_mp_rec_foxglove", lambda d, c=cfg: run_foxglove(c, d, workdir, False)))
        plan.append(("lockstep_mp_rec_foxglove_client", lambda d, c=cfg: run_foxglove(c, d, workdir, True)))
        for rate in (500, 1000):
            cfg = RunConfig(mode="realtime", control_rate=float(rate), duration=args.rt_seconds, record=True)
            plan.append((f"realtime_{rate}_foxglove_client", lambda d, c=cfg: run_foxglove(c, d, workdir, True)))

    runs: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in plan}
    load_start = loadavg()
    t_all = time.monotonic()
    for rep in range(args.repeat):  # interleaved: load changes hit every loop alike
        for name, fn in plan:
            d = domains.take()
            t0 = time.monotonic()
            print(f"[bench_loop] repeat {rep + 1}/{args.repeat}: {name} (domain {d}) ...", file=sys.stderr,
                  flush=True)
            try:
                r = fn(d)
            except (GraphRunError, RuntimeError, subprocess.TimeoutExpired) as err:
                r = {"error": str(err)[-2000:]}
                print(f"[bench_loop]   failed: {str(err)[:300]}", file=sys.stderr)
            r["domain_id"], r["load_avg"] = d, loadavg()
            runs[name].append(r)
            if "steps_per_second" in r:
                print(f"[bench_loop]   {r['steps_per_second']:,.0f} steps/s ({time.monotonic() - t0:.0f} s)",
                      file=sys.stderr, flush=True)

    res: dict[str, Any] = {
        "format": "maglev_bench_loop/1",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "config": {"steps": args.steps, "rt_seconds": args.rt_seconds, "repeat": args.repeat,
                   "design": RunConfig().design, "scenario": RunConfig().scenario, "substeps": RunConfig().substeps,
                   "executor": RunConfig().executor, "control_rate_lockstep": 1000.0},
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "loadavg_start": load_start, "loadavg_end": loadavg(),
                    "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)")},
        "targets": TARGETS,
        "measurements": {name: aggregate(rs) for name, rs in runs.items()},
        "bench_wall_time_s": time.monotonic() - t_all,
    }
    if not args.no_micro:
        try:
            res["micro"] = micro_costs(1000 if args.quick else 3000)
        except Exception as err:  # the micro table is an aid, never the reason the bench fails
            res["micro_error"] = repr(err)
    res["verdicts"] = verdicts(res)
    out.write_text(json.dumps(res, indent=2, default=float), encoding="utf-8")
    print_report(res)
    if not args.no_figure:
        png = out.with_suffix(".png")
        try:
            make_figure(res, png)
            print(f"\nfigure: {png}")
        except Exception as err:  # noqa: BLE001
            print(f"\nfigure not written: {err!r}", file=sys.stderr)
    print(f"results: {out}")
    if args.keep:
        print(f"run directories: {workdir}")
    else:
        import shutil
        shutil.rmtree(workdir, ignore_errors=True)
    failed = sum(a.get("failed", 0) for a in res["measurements"].values())
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())

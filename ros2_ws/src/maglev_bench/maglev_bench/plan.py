"""Which measurements a benchmark run makes (``--only``) and running them: every repeat runs
the whole plan once, interleaved (baseline, 4 processes, single process, ... then the next
repeat), so a change in the machine's load affects every row alike."""
from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any, Callable

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import GraphRunError
from maglev_sim.topics import BAG_LAYOUTS

from .foxglove_runs import run_foxglove
from .loop_runs import Domains, loadavg, run_baseline, run_floor, run_numeric, run_project

DEFAULT_ONLY = "baseline,floor,lockstep,single,realtime,simulate,flexible,bag"
PERIOD = 1.0e-3          # lockstep control period [s] (1 kHz)

Measurement = Callable[[int], dict[str, Any]]   # domain id -> the numbers of one repeat


def build_plan(only: set[str], steps: int, rt_seconds: float, workdir: Path) -> list[tuple[str, Measurement]]:
    """(row name, measurement) of every row ``only`` selects, in plan order."""
    plan: list[tuple[str, Measurement]] = []
    if "baseline" in only:
        plan.append(("baseline", lambda d: run_baseline(steps, d, workdir)))
    if "floor" in only:
        plan.append(("floor_mp", lambda d: run_floor(steps, d, workdir, single=False)))
        plan.append(("floor_sp", lambda d: run_floor(steps, d, workdir, single=True)))
    for rec in (False, True):
        tag = "rec" if rec else "norec"
        cfg = RunConfig(duration=steps * PERIOD, record=rec)
        if "lockstep" in only:
            plan.append((f"lockstep_mp_{tag}", lambda d, c=cfg: run_project(c, False, d, workdir)))
        if "single" in only:
            plan.append((f"lockstep_sp_{tag}", lambda d, c=cfg: run_project(c, True, d, workdir)))
    if "simulate" in only:
        for tag, extra in (("2dof", {}), ("4x8", {"cars": 4, "magnets_per_car": 8})):
            cfg = RunConfig(scenario="roughness", duration=max(steps * PERIOD, 5.0), record=False, **extra)
            plan.append((f"simulate_{tag}", lambda d, c=cfg: run_numeric(c)))
    if "bag" in only:
        plan += _bag_rows(steps, workdir, floor="floor" not in only)
    if "flexible" in only:
        plan += _flexible_rows(steps, workdir)
    if "realtime" in only:
        for rate in (500, 800, 1000):
            cfg = RunConfig(mode="realtime", control_rate=float(rate), duration=rt_seconds, record=True)
            plan.append((f"realtime_{rate}", lambda d, c=cfg: run_project(c, False, d, workdir)))
    if "levers" in only:
        plan += _lever_rows(steps, rt_seconds, workdir)
    if "foxglove" in only:
        plan += _foxglove_rows(steps, rt_seconds, workdir)
    return plan


def _flexible_rows(steps: int, workdir: Path) -> list[tuple[str, Measurement]]:
    """The numeric loop on the flexible guideway (2-DOF on single spans, 4 x 8 on two-span
    beams, both coupled) and the first through the graph."""
    flex = dict(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="coupled",
                record=False, touchdown="continue")   # the passive TR06 touches a single span down: a speed row rides on
    cfg_2 = RunConfig(**flex, spans=max(2, int(steps * PERIOD * 100.0 / 25.0)))
    cfg_48 = RunConfig(**{**flex, "guideway": "two_span"}, cars=4, magnets_per_car=8, vehicle="table1",
                       spans=4, duration=min(steps * PERIOD, 2.0))
    return [("flex_2dof", lambda d, c=cfg_2: run_numeric(c)),
            ("flex_4x8", lambda d, c=cfg_48: run_numeric(c)),
            ("flex_graph_2dof", lambda d, c=cfg_2.replace(record=True): run_project(c, False, d, workdir))]


def _bag_rows(steps: int, workdir: Path, floor: bool) -> list[tuple[str, Measurement]]:
    """Issue 20: what a bag costs. The numeric path (2-DOF roughness, 20 s or ``steps``) in
    memory, with its bag written message by message as before (LoopOutput, batched), and in
    bulk in each layout; the recorder's lockstep row (5 processes) writing the batches or
    their rows per step; all side by side in every repeat, with the one-process floor unless
    the plan has it already."""
    rows: list[tuple[str, Measurement]] = []
    if floor:
        rows.append(("floor_sp", lambda d: run_floor(steps, d, workdir, single=True)))
    mem = RunConfig(scenario="roughness", duration=max(steps * PERIOD, 20.0), record=False)
    rows.append(("simulate_2dof_nobag", lambda d, c=mem: run_numeric(c)))
    rows.append(("simulate_2dof_bag_per_message", lambda d, c=mem.replace(record=True, bag_layout="batched"):
                 run_numeric(c, workdir, per_message=True)))
    for layout in BAG_LAYOUTS[::-1]:   # batched, per_step
        rows.append((f"simulate_2dof_bag_{layout}",
                     lambda d, c=mem.replace(record=True, bag_layout=layout): run_numeric(c, workdir)))
    graph = RunConfig(duration=steps * PERIOD, record=True)
    for layout in BAG_LAYOUTS[::-1]:
        rows.append((f"lockstep_mp_rec_{layout}",
                     lambda d, c=graph.replace(bag_layout=layout): run_project(c, False, d, workdir)))
    return rows


def _lever_rows(steps: int, rt_seconds: float, workdir: Path) -> list[tuple[str, Measurement]]:
    """One lever at a time against the default rows of the same run: /clock every step, a
    state / loop-status message per step, SCHED_FIFO 50 (lockstep and real time)."""
    cfg = RunConfig(duration=steps * PERIOD, record=True)
    rows: list[tuple[str, Measurement]] = [
        ("lockstep_mp_rec_clock1", lambda d, c=cfg.replace(clock_every=1): run_project(c, False, d, workdir)),
        ("lockstep_sp_rec_clock1", lambda d, c=cfg.replace(clock_every=1): run_project(c, True, d, workdir)),
        ("lockstep_mp_rec_batch1", lambda d, c=cfg.replace(batch_steps=1): run_project(c, False, d, workdir)),
        ("lockstep_sp_rec_batch1", lambda d, c=cfg.replace(batch_steps=1): run_project(c, True, d, workdir)),
        ("lockstep_mp_rec_fifo", lambda d, c=cfg.replace(realtime_priority=50): run_project(c, False, d, workdir))]
    for rate in (800, 1000):
        rt = RunConfig(mode="realtime", control_rate=float(rate), duration=rt_seconds, record=True,
                       realtime_priority=50)
        rows.append((f"realtime_{rate}_fifo", lambda d, c=rt: run_project(c, False, d, workdir)))
    return rows


def _foxglove_rows(steps: int, rt_seconds: float, workdir: Path) -> list[tuple[str, Measurement]]:
    """The recorder's lockstep row with the Foxglove bridge (without and with a client), and
    real time at 500 Hz / 1 kHz with bridge and client."""
    cfg = RunConfig(duration=steps * PERIOD, record=True)
    rows: list[tuple[str, Measurement]] = [
        ("lockstep_mp_rec_foxglove", lambda d, c=cfg: run_foxglove(c, d, workdir, False)),
        ("lockstep_mp_rec_foxglove_client", lambda d, c=cfg: run_foxglove(c, d, workdir, True))]
    for rate in (500, 1000):
        rt = RunConfig(mode="realtime", control_rate=float(rate), duration=rt_seconds, record=True)
        rows.append((f"realtime_{rate}_foxglove_client", lambda d, c=rt: run_foxglove(c, d, workdir, True)))
    return rows


def run_plan(plan: list[tuple[str, Measurement]], repeat: int, domains: Domains) -> dict[str, list[dict[str, Any]]]:
    """Every repeat of every row, interleaved; a row that cannot be measured says so on
    stderr and keeps its error in its repeat (``{"error": ...}``)."""
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name, _ in plan}
    for rep in range(repeat):
        for name, fn in plan:
            d = domains.take()
            t0 = time.monotonic()
            print(f"[bench_loop] repeat {rep + 1}/{repeat}: {name} (domain {d}) ...", file=sys.stderr, flush=True)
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
    return runs

"""One measurement of a loop: the baseline and the floor (their own processes), the
project's graph (``maglev_bringup.graph_runner``) and the numeric path
(``maglev_numeric.simulate``). Each returns the numbers of one repeat or raises
:class:`MeasurementError` (or the graph's ``GraphRunError``) when the row cannot be measured.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_sim.loop import ERROR, EXIT_OK

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "baseline_loop.py"
FLOOR = HERE / "floor_loop.py"


class MeasurementError(RuntimeError):
    """A benchmark row that could not be measured; the message says why."""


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
            raise MeasurementError(f"{tag} plant failed (exit {plant.returncode}); see {log.name}")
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


def run_numeric(cfg: RunConfig, workdir: Path | None = None, per_message: bool = False) -> dict[str, Any]:
    """The numeric loop in this process: steps/s of the loop (set-up excluded, closing the
    bag included) and over the CPU time of the whole call (set-up included); with
    ``cfg.record`` it writes its bag into ``workdir``, in bulk (maglev_numeric.bag_output)
    or, ``per_message``, as before issue 20: the plant's LoopOutput, one message at a time."""
    import maglev_numeric.simulate as numeric

    bag = None
    if cfg.record:
        if workdir is None:
            raise MeasurementError("a numeric row with a bag needs the benchmark's work directory")
        bag = workdir / f"numeric_bag_{cfg.bag_layout}_{time.monotonic_ns()}"
    bulk = numeric.bulk_output
    if per_message:
        numeric.bulk_output = _per_message_output
    try:
        cpu0 = time.process_time()
        s = numeric.simulate(cfg, bag=bag).summary
        cpu = time.process_time() - cpu0
    finally:
        numeric.bulk_output = bulk
    if s.get("exit_code", EXIT_OK) != EXIT_OK:   # the loop stopped the run (touchdown, divergence): part of it
        stops = [e for e in s.get("events", []) if e.get("level") == ERROR and e.get("code") != "run_finished"]
        why = f", {stops[0]['code']} at step {stops[0]['step']}: {stops[0]['detail']}" if stops else ""
        raise MeasurementError(f"the numeric loop stopped the run after {s.get('steps')} of "
                               f"{round(cfg.duration * cfg.control_rate)} steps (exit code {s.get('exit_code')}{why})")
    return {"steps_per_second": s["steps_per_second"], "steps": s["steps"], "wall_time_s": s["wall_time"],
            "cpu_steps_per_second": s["steps"] / cpu if cpu > 0 else None, "round_trip_s": {},
            "bag_bytes": sum(f.stat().st_size for f in bag.iterdir()) if bag is not None else None}


def _per_message_output(setup: Any, writer: Any, messages: Any, source: str, *_: Any) -> Any:
    """The plant node's LoopOutput writing the numeric bag one message at a time (the bag
    writer of the numeric path before issue 20), with the bulk output's ``drain``."""
    from maglev_sim.plant_setup import build_output

    out = build_output(setup, writer.write, messages, source)
    out.drain = lambda: None
    return out


def _channel(s: dict[str, Any], name: str) -> dict[str, Any]:
    return s.get("round_trip_s", {}).get(name, {})


def run_project(cfg: RunConfig, single: bool, domain: int, workdir: Path) -> dict[str, Any]:
    """The project's graph (one process per node, or ``single``): steps/s, round trips,
    missed deadlines and late commands from the plant's summary.json."""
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

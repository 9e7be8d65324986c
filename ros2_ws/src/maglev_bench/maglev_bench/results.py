"""The benchmark's numbers: the median over repeats of each row, the issues' targets and the
verdicts (met / not met), and the JSON document ``scripts/bench_loop.py`` writes."""
from __future__ import annotations

import os
import platform
import statistics
import time
from typing import Any

from maglev_bringup.graph_config import RunConfig

from .loop_runs import loadavg

TARGETS = {"mp_ratio": 2.0, "sp_steps_per_second": 5_000.0, "rt1k_p99_s": 1.0e-3, "rt1k_miss_fraction": 0.01,
           "simulate_2dof_steps_per_second": 100_000.0, "simulate_4x8_steps_per_second": 10_000.0,
           "flex_2dof_steps_per_second": 5_000.0, "flex_4x8_steps_per_second": 500.0,
           # issue 20: simulate.py with its bag, at the machine speed where the one-process floor made 2,723
           "simulate_2dof_bag_steps_per_second": 25_000.0, "floor_sp_reference": 2_723.0,
           # the per-step topics in the recorder's file may cost the 5-process row less than this share
           "per_step_recorder_cost": 0.10}


def bench_result(runs: dict[str, list[dict[str, Any]]], config: dict[str, Any], load_start: list[float] | None,
                 wall_time_s: float) -> dict[str, Any]:
    """The JSON document of a benchmark run (format maglev_bench_loop/1) without the micro
    table and the verdicts."""
    return {
        "format": "maglev_bench_loop/1",
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "config": {**config, "design": RunConfig().design, "scenario": RunConfig().scenario,
                   "substeps": RunConfig().substeps, "executor": RunConfig().executor,
                   "control_rate_lockstep": 1000.0},
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "loadavg_start": load_start, "loadavg_end": loadavg(),
                    "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)")},
        "targets": TARGETS,
        "measurements": {name: aggregate(rs) for name, rs in runs.items()},
        "bench_wall_time_s": wall_time_s,
    }


def failures(res: dict[str, Any]) -> list[str]:
    """What could not be measured: '<row>: <error>' per failed repeat, and the micro table's."""
    out = [f"{name}: {r['error'][:300]}" for name, a in res["measurements"].items() for r in a["runs"]
           if "error" in r]
    if res.get("micro_error"):
        out.append(f"micro: {res['micro_error']}")
    return out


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
    if ok[0].get("cpu_steps_per_second") is not None:
        agg["cpu_steps_per_second"] = median([r.get("cpu_steps_per_second") for r in ok])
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
    out += bag_verdicts(m)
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


def bag_verdicts(m: dict[str, Any]) -> list[dict[str, Any]]:
    """Issue 20: the numeric path with its bag against the target scaled by this run's
    one-process floor, and what the per-step topics cost the recorder's 5-process row."""
    out: list[dict[str, Any]] = []
    floor = m.get("floor_sp", {}).get("steps_per_second")
    for layout in ("per_step", "batched"):
        sps = m.get(f"simulate_2dof_bag_{layout}", {}).get("steps_per_second")
        if sps and floor:
            goal = TARGETS["simulate_2dof_bag_steps_per_second"] * floor / TARGETS["floor_sp_reference"]
            out.append({"target": f"simulate with its bag ({layout}), 2-DOF >= 25,000 steps/s x floor "
                                  f"{floor:,.0f} / 2,723 = {goal:,.0f}",
                        "measured": f"{sps:,.0f} steps/s", "value": sps, "met": sps >= goal})
    batched = m.get("lockstep_mp_rec_batched", {}).get("steps_per_second")
    per_step = m.get("lockstep_mp_rec_per_step", {}).get("steps_per_second")
    if batched and per_step:
        cost = 1.0 - per_step / batched
        out.append({"target": f"per-step topics in the recorder's file cost the 5-process row "
                              f"< {TARGETS['per_step_recorder_cost']:.0%}",
                    "measured": f"{per_step:,.0f} vs {batched:,.0f} steps/s batched: {cost:+.1%}",
                    "value": cost, "met": cost < TARGETS["per_step_recorder_cost"]})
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

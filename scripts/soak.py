#!/usr/bin/env python3
"""Soak the node graph: run it again and again with random faults from the catalogue
(maglev_sim.faults) for a given wall time, and check after every run that nothing was lost
or left behind.

    python3 scripts/dev.py exec python scripts/soak.py --minutes 10 [--out out/soak] [--seed 1]
        [--run-seconds 5.0] [--domain-base 180]

Each run: the default design on a roughness or step input, lockstep, one process per node
with the recorder, 2-6 random faults (sensor, actuator and message faults; a controller
killed and restarted in some runs). After each run it checks:
  - every step is accounted for in the bag: /maglev/state and /maglev/loop_status (read back
    from their batches) have one row per step, and per actuator accepted + fallback_steps =
    steps (summary.json);
  - every process of the run exited (no process whose command line names the run's
    params.yaml is left);
  - no Fast DDS shared-memory file was left behind in /dev/shm by the run (files the run's
    processes created and had open that still exist and that no live process holds);
  - the nodes' memory: the resident set size of every node process, sampled every 0.5 s
    during the run; its growth over the second half of each process's life (after start-up).
Prints a line per run, below a progress bar of the soak's wall time (tqdm; when stderr is not
a terminal, the bar's final state as a single line at the end), and writes soak.json (every
run, the totals) and soak.png (RSS of the nodes over the soak, faults per run) into --out.
Exit code 1 if anything was lost or left behind. Discovery stays on localhost; every run has its own ROS_DOMAIN_ID.

    python3 scripts/dev.py exec python scripts/soak.py --realtime --minutes 60 [--priority 50]

``--realtime``: ONE continuous real-time run at 1 kHz for --minutes (SCHED_FIFO --priority
when the OS allows it, else normal scheduling, said), random faults spread over it (one per
3-6 minutes, each 0.05-5 s long, a drift at most 1 mm: faults the loop rides through), the bag
split per minute (max_bag_duration 60 s). It samples each node's RSS every --sample-seconds
and reads the plant's /diagnostics reports from the bag for the missed deadlines per
minute; afterwards the same checks as a run of the soak above (every step in the split bag,
accepted + fallback = steps, no process or shared-memory file left) and RSS growth per node
(last sample minus the first after the first minute, target under 5 MB over an hour). Writes
soak_realtime.json and soak_realtime.png (RSS per node and misses per minute against time)
into --out.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import random
import sys
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

from maglev_bench.node_memory import RssSampler, run_pids, shm_files  # noqa: E402
from tqdm import tqdm  # noqa: E402

SENSOR_FAULTS = [
    lambda r: {"kind": "sensor_bias", "channel": "air_gap", "value": r.uniform(-2e-4, 2e-4)},
    lambda r: {"kind": "sensor_stuck", "channel": r.choice(["air_gap", "body_acceleration"])},
    lambda r: {"kind": "sensor_drift", "channel": "guideway_deflection", "rate": r.uniform(-1e-3, 1e-3)},
    lambda r: {"kind": "sensor_dropout", "channel": "air_gap", "mode": r.choice(["nan", "no_sample"])},
    lambda r: {"kind": "sensor_noise", "channel": "magnet_acceleration", "std": 0.05, "seed": r.randrange(100)},
    lambda r: {"kind": "sensor_saturation", "channel": "body_acceleration", "low": -0.05, "high": 0.05},
    lambda r: {"kind": "sensor_delay", "channel": "air_gap", "steps": r.randint(1, 5)},
]
ACTUATOR_FAULTS = [
    lambda r: {"kind": "actuator_loss", "actuator": r.choice(["primary", "secondary"])},
    lambda r: {"kind": "actuator_stuck", "actuator": r.choice(["primary", "secondary"])},
    lambda r: {"kind": "actuator_saturation", "actuator": "primary", "limit": r.uniform(2e3, 2e4)},
    lambda r: {"kind": "actuator_lag", "actuator": "primary", "time_constant": r.uniform(2e-3, 2e-2)},
    lambda r: {"kind": "er_field_loss"},
]
MESSAGE_FAULTS = [
    lambda r: {"kind": "command_drop", "controller": r.choice(["primary", "secondary"])},
    lambda r: {"kind": "command_delay", "controller": r.choice(["primary", "secondary"]), "steps": r.randint(1, 3)},
    lambda r: {"kind": "command_duplicate", "controller": r.choice(["primary", "secondary"])},
    lambda r: {"kind": "command_reorder", "controller": r.choice(["primary", "secondary"])},
    lambda r: {"kind": "command_corrupt", "controller": r.choice(["primary", "secondary"]),
               "mode": r.choice(["nan", "length"])},
    lambda r: {"kind": "controller_silent", "controller": r.choice(["primary", "secondary"])},
]


def random_faults(rng: random.Random, n_steps: int, count: tuple[int, int] = (2, 6),
                  window: tuple[int, int] | None = None) -> list[dict]:
    """``count`` (low, high) faults with random windows of ``window`` (low, high) steps (default
    1 .. n_steps / 5); a controller restart in about one run of four. A drift's rate is scaled so
    that it drifts at most 1 mm over its window (a guideway-deflection reading 0.4 m off, which a
    12-minute window of the short runs' rate gives, makes the primary loop unstable and stops the
    run: a soak measures the graph under faults it rides through)."""
    faults = []
    low, high = window if window is not None else (1, max(1, n_steps // 5))
    for _ in range(rng.randint(*count)):
        make = rng.choice(SENSOR_FAULTS + ACTUATOR_FAULTS + MESSAGE_FAULTS)
        start = rng.randrange(10, n_steps - 20)
        entry = make(rng)
        entry.update(start=start, end=min(n_steps, start + rng.randint(low, high)))
        if entry["kind"] == "sensor_drift":   # [m/s] at most 1 mm over the window (1 kHz steps)
            limit = 1e-3 / (max(1, entry["end"] - entry["start"]) / 1000.0)
            entry["rate"] = max(-limit, min(limit, entry["rate"]))
        faults.append(entry)
    if rng.random() < 0.25:
        start = rng.randrange(n_steps // 4, n_steps // 2)
        faults.append({"kind": "controller_restart", "controller": rng.choice(["primary", "secondary"]),
                       "start": start, "end": start + 20})
    return faults


class SoakProgress:
    """The soak's progress over its wall time: a live tqdm bar on a terminal; otherwise the
    bar's final state as a single line at the end. The per-run lines are written above it."""

    def __init__(self, seconds: float) -> None:
        self.tty = sys.stderr.isatty()
        self.t0 = time.monotonic()
        self.bar = tqdm(total=max(1, round(seconds)), desc="[soak]", unit="s", dynamic_ncols=True,
                        file=sys.stderr if self.tty else io.StringIO(),
                        bar_format="{desc} {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} s of wall time "
                                   "[{elapsed}<{remaining}]{postfix}")

    def run_done(self, line: str, runs: int, with_problems: int) -> None:
        """One run's line, and the bar moved on to the wall time spent so far."""
        tqdm.write(line, file=sys.stderr)
        self.bar.set_postfix_str(f"{runs} run(s), {with_problems} with problems", refresh=False)
        self.bar.update(min(self.bar.total, round(time.monotonic() - self.t0)) - self.bar.n)

    def close(self) -> None:
        if not self.tty:
            print(str(self.bar), file=sys.stderr, flush=True)
        self.bar.close()


def check_run(result, cfg, marker: str, shm_held: set[str], shm_before: set[str]) -> list[str]:
    """What was lost or left behind by one run ([] = nothing)."""
    from maglev_analysis import read_bag
    from maglev_sim.topics import LOOP_STATUS, STATE

    problems = []
    s = result.summary
    steps = s.get("steps", 0)
    for name in ("primary", "secondary"):
        c = s["commands"][name]
        # lockstep waits for each command (or falls back); real time also holds the last command
        # for a step whose command came late (counted late, not fallback)
        held = c["late"] if cfg.mode == "realtime" else 0
        if c["accepted"] + held + c["fallback_steps"] != steps:
            problems.append(f"{name}: accepted {c['accepted']} + {'late ' + str(held) + ' + ' if held else ''}"
                            f"fallback {c['fallback_steps']} != {steps} steps")
    bag = read_bag(result.bag_path)
    for topic in (STATE, LOOP_STATUS):
        got = len(bag.topic(topic)) if bag.topic(topic) is not None else 0
        if got != steps:
            problems.append(f"{topic}: {got} row(s) in the bag (batches read back per step) for {steps} steps")
    if not bag.complete:
        problems.append("the bag is not complete (an MCAP file cut short)")
    time.sleep(0.5)
    stray = [pid for pid in run_pids(marker) if pid != os.getpid()]
    if stray:
        problems.append(f"processes left running: {stray}")
    from maglev_bringup.shm_cleanup import _open_shm_files

    in_use = _open_shm_files()   # a port segment is shared with other live participants
    left = sorted(n for n in shm_held - shm_before if (Path("/dev/shm") / n).exists() and n not in in_use
                  and f"{n}_el" not in in_use)
    if left:
        problems.append(f"shared-memory files of the run's processes left in /dev/shm: {left[:5]}")
    return problems


def soak_figure(runs: list[dict], png: Path) -> None:
    """The largest node RSS per run (top) and the faults injected per run, red where a problem
    was found (bottom)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6))
    a1.plot([r["run"] for r in runs], [(r["rss_max_kb"] or 0) / 1024 for r in runs], "o-", ms=3)
    a1.set_ylabel("largest node RSS [MiB]")
    a2.bar([r["run"] for r in runs], [len(r["faults"]) for r in runs],
           color=["C3" if r["problems"] else "C0" for r in runs])
    a2.set_ylabel("faults injected")
    a2.set_xlabel("run (red: a problem was found)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--minutes", type=float, default=10.0, help="wall time of the soak (default 10)")
    ap.add_argument("--run-seconds", type=float, default=5.0, help="simulated seconds per run (default 5)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "soak")
    ap.add_argument("--domain-base", type=int, default=180)
    ap.add_argument("--realtime", action="store_true", help="one continuous real-time run of --minutes instead")
    ap.add_argument("--priority", type=int, default=50,
                    help="--realtime: SCHED_FIFO priority of the plant and controllers when the OS allows it "
                         "(0: normal scheduling; default 50)")
    ap.add_argument("--sample-seconds", type=float, default=10.0,
                    help="--realtime: seconds between two RSS samples of the nodes (default 10)")
    args = ap.parse_args(argv)
    from maglev_bringup.interrupts import Interrupted, exit_code, signal_name, stop_on_signals

    with stop_on_signals():   # Ctrl-C / SIGTERM: run_graph stops every node, the soak writes what it has
        try:
            return soak_realtime(args) if args.realtime else soak(args)
        except Interrupted as err:
            print(f"[soak] stopped by {signal_name(err)}: every node of the run in progress stopped; "
                  f"the runs so far are in {args.out / ('soak_realtime.json' if args.realtime else 'soak.json')}",
                  file=sys.stderr)
            return exit_code(err)


def soak(args: argparse.Namespace) -> int:
    """The soak itself (see the module docstring); writes soak.json also when interrupted."""
    from maglev_bringup.graph_config import RunConfig
    from maglev_bringup.graph_runner import GraphRunError, run_graph

    rng = random.Random(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    runs_dir = args.out / f"runs-{time.strftime('%Y%m%d-%H%M%S')}"   # never into an earlier soak's runs
    deadline = time.monotonic() + 60.0 * args.minutes
    progress = SoakProgress(60.0 * args.minutes)
    runs: list[dict] = []
    interrupted = None
    try:
        _soak_runs(args, rng, runs_dir, deadline, progress, runs, RunConfig, GraphRunError, run_graph)
    except KeyboardInterrupt as err:
        interrupted = err
    progress.close()
    totals = {"runs": len(runs), "faults_injected": sum(len(r["faults"]) for r in runs),
              "steps": sum(r["steps"] for r in runs),
              "runs_with_problems": sum(1 for r in runs if r["problems"]),
              "max_rss_growth_kb_per_run": max((max(r["rss_growth_kb"].values(), default=0) for r in runs), default=0),
              "fault_kinds": sorted({f["kind"] for r in runs for f in r["faults"]}),
              "minutes": args.minutes, "interrupted": getattr(interrupted, "args", [None])[0] if interrupted else None}
    (args.out / "soak.json").write_text(json.dumps({"totals": totals, "runs": runs}, indent=1), encoding="utf-8")
    if interrupted is not None:
        raise interrupted
    try:
        soak_figure(runs, args.out / "soak.png")
    except Exception as err:  # noqa: BLE001 - the figure is an aid
        print(f"[soak] figure not written: {err!r}", file=sys.stderr)
    print(json.dumps(totals, indent=1))
    return 1 if totals["runs_with_problems"] else 0


def _soak_runs(args, rng, runs_dir, deadline, progress, runs, RunConfig, GraphRunError, run_graph) -> None:
    """Runs until the deadline, each appended to ``runs`` (a run in progress when interrupted is not)."""
    k = 0
    period = 1e-3
    n_steps = int(round(args.run_seconds / period))
    while time.monotonic() < deadline:
        k += 1
        faults = random_faults(rng, n_steps)
        scenario = rng.choice(["step", "roughness"])
        cfg = RunConfig(scenario=scenario, duration=args.run_seconds, start_time=0.05, fade_in=0.2,
                        seed=rng.randrange(1000), faults=faults, command_timeout=0.5, touchdown="continue")
        run_dir = runs_dir / f"run_{k:04d}"
        marker = str(run_dir / "params.yaml")
        shm_before = shm_files()
        sampler = RssSampler(marker)
        sampler.start()
        t0 = time.monotonic()
        entry: dict = {"run": k, "scenario": scenario, "faults": faults}
        try:
            result = run_graph(cfg, run_dir, domain_id=args.domain_base + k % 40, quiet=True)
            entry["steps"] = result.summary["steps"]
            sampler.stop()
            entry["problems"] = check_run(result, cfg, marker, sampler.shm_held, shm_before)
            entry["commands"] = result.summary["commands"]
        except GraphRunError as err:
            entry["steps"] = 0
            entry["problems"] = [f"the run failed: {str(err)[:400]}"]
        finally:
            sampler.stop()
        entry["wall_s"] = time.monotonic() - t0
        entry["rss_max_kb"] = max((r for _, _, r in sampler.samples), default=None)
        entry["rss_growth_kb"] = sampler.growth_kb()
        entry["rss_samples"] = [(round(t, 2), pid, r) for t, pid, r in sampler.samples]
        runs.append(entry)
        growth = max(entry["rss_growth_kb"].values(), default=0)
        line = (f"[soak] run {k}: {scenario}, {len(faults)} fault(s) ({', '.join(f['kind'] for f in faults)}), "
                f"{entry['steps']} steps in {entry['wall_s']:.1f} s, RSS max {entry['rss_max_kb']} kB, growth "
                f"{growth:+d} kB: {'OK' if not entry['problems'] else 'PROBLEMS: ' + '; '.join(entry['problems'])}")
        progress.run_done(line, k, sum(1 for r in runs if r["problems"]))
        import shutil
        if not entry["problems"]:
            shutil.rmtree(run_dir, ignore_errors=True)   # keep only the runs that show a problem


def misses_per_minute(bag_path: Path, rate_hz: float = 1000.0) -> list[tuple[float, int]]:
    """(minute of the run, deadlines missed in it) from the plant's /diagnostics reports in
    the bag: each report's ``deadline_misses_total`` at its ``step`` (the run's time is step /
    rate_hz; the bag time a recorder gives a diagnostics message is the latest it had when it
    took it, which lags when the recorder does)."""
    from maglev_analysis.bag_reader import raw_messages
    from maglev_sim.msg_types import maglev_typestore
    from maglev_sim.topics import DIAGNOSTICS, NODE_NAMES

    store = maglev_typestore()
    msgs, _ = raw_messages(bag_path, topics=[DIAGNOSTICS])
    reports: list[tuple[int, int]] = []    # (step, deadline misses so far)
    for m in msgs:
        for st in store.deserialize_cdr(m.data, m.msgtype).status:
            if st.name.startswith(NODE_NAMES["plant"] + ":"):
                values = {kv.key: kv.value for kv in st.values}
                if "step" in values and "deadline_misses_total" in values:
                    reports.append((int(values["step"]), int(values["deadline_misses_total"])))
    totals: dict[int, int] = {}
    for step, misses in sorted(reports):
        minute = int(step // (60 * rate_hz))
        totals[minute] = max(totals.get(minute, 0), misses)
    out, before = [], 0
    for minute in sorted(totals):
        out.append((float(minute), totals[minute] - before))
        before = totals[minute]
    return out


def soak_realtime_figure(rss: dict[str, list[tuple[float, int]]], misses: list[tuple[float, int]], png: Path) -> None:
    """RSS of each node against wall time (top), its growth since the first sample after the
    first minute (middle: the target is under 5 MB; a node's RSS of hundreds of MB would hide
    it), missed deadlines per minute (bottom)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, (a1, a3, a2) = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for node, samples in sorted(rss.items()):
        if not samples:
            continue
        t = [s / 60 for s, _ in samples]
        a1.plot(t, [r / 1024 for _, r in samples], ".-", ms=3, label=node)
        later = [(s, r) for s, r in samples if s >= min(60.0, samples[-1][0] / 2)] or samples
        a3.plot([s / 60 for s, _ in later], [(r - later[0][1]) * 1024 / 1e6 for _, r in later], ".-", ms=3,
                label=node)
    a1.set_ylabel("RSS [MiB]")
    a1.legend(fontsize=8)
    a3.axhline(5.0, color="k", lw=0.8, ls="--")
    a3.set_ylabel("RSS growth [MB]\n(from the first minute; -- 5 MB)")
    a2.bar([m + 0.5 for m, _ in misses], [n for _, n in misses], width=0.8)
    a2.set_ylabel("missed deadlines / minute")
    a2.set_xlabel("time [min] (RSS: wall time since the soak started; misses: the run's time)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def soak_realtime(args: argparse.Namespace) -> int:
    """One continuous real-time run (the module docstring's --realtime); soak_realtime.json/png."""
    from maglev_bringup.graph_config import RunConfig
    from maglev_bringup.graph_runner import GraphRunError, run_graph
    from maglev_bringup.realtime_priority import fifo_prefix
    from maglev_sim.parameters import ParameterError

    rng = random.Random(args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    run_dir = args.out / f"realtime-{time.strftime('%Y%m%d-%H%M%S')}"
    priority = args.priority
    try:
        fifo_prefix(priority)
    except ParameterError as err:
        print(f"[soak] SCHED_FIFO {priority} not allowed ({err}); normal scheduling", file=sys.stderr)
        priority = 0
    seconds = 60.0 * args.minutes
    n_steps = int(round(seconds * 1000))
    # many short faults over the hour (0.05-5 s each, about one every 3-6 minutes), not a few of up
    # to 12 minutes: each fault's handling (events, fallbacks, recovery) is exercised again and again
    faults = random_faults(rng, n_steps, count=(max(2, int(args.minutes // 6)), max(3, int(args.minutes // 3))),
                           window=(50, 5000))
    cfg = RunConfig(scenario="roughness", duration=seconds, mode="realtime", start_time=0.05, fade_in=0.2,
                    seed=rng.randrange(1000), faults=faults, touchdown="continue", allow_overrun=True,
                    realtime_priority=priority, max_bag_duration=60.0)
    marker = str(run_dir / "params.yaml")
    shm_before = shm_files()
    sampler = RssSampler(marker, period=args.sample_seconds)
    sampler.start()
    print(f"[soak] one real-time run of {args.minutes:g} min at 1 kHz ({n_steps} steps), SCHED_FIFO "
          f"{priority or 'off'}, {len(faults)} fault(s) ({', '.join(f['kind'] for f in faults)}) -> {run_dir}",
          file=sys.stderr)
    t0 = time.monotonic()
    entry: dict = {"minutes": args.minutes, "steps_planned": n_steps, "priority": priority, "faults": faults,
                   "run_dir": str(run_dir)}
    failed: list[str] = []
    interrupted: BaseException | None = None
    try:
        run_graph(cfg, run_dir, domain_id=args.domain_base, quiet=True)
    except GraphRunError as err:   # e.g. the recorder lost messages (exit 5): the run directory is still there
        failed = [f"the run failed: {str(err)[:400]}"]
    except KeyboardInterrupt as err:   # Ctrl-C / SIGTERM: run_graph stopped every node; write what there is
        interrupted = err
    finally:
        sampler.stop()
    entry["problems"] = failed
    if interrupted is not None:
        from maglev_bringup.interrupts import signal_name
        entry["interrupted"] = signal_name(interrupted)
    entry["steps"], entry["bag_files"], entry["misses_per_minute"] = 0, [], []
    if (run_dir / "summary.json").exists() and (run_dir / "bag").is_dir():
        import types

        import yaml
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        result = types.SimpleNamespace(summary=summary, bag_path=run_dir / "bag")
        entry["steps"] = summary["steps"]
        if interrupted is None:   # (an interrupted run is short of its planned steps by design)
            entry["problems"] += check_run(result, cfg, marker, sampler.shm_held, shm_before)
        entry["commands"] = summary["commands"]
        entry["deadline_misses"] = summary.get("deadline_misses")
        meta_path = run_dir / "bag" / "metadata.yaml"
        if meta_path.exists():
            meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            entry["bag_files"] = [{"path": f["path"], "messages": f["message_count"]} for f in meta["files"]]
        entry["misses_per_minute"] = misses_per_minute(run_dir / "bag")
    entry["wall_s"] = time.monotonic() - t0
    rss = sampler.per_node()
    entry["rss_kb"] = rss
    entry["rss_growth_kb"] = {}
    for node, samples in rss.items():   # after the first minute (start-up, imports, discovery)
        later = [r for t, r in samples if t >= min(60.0, samples[-1][0] / 2)]
        entry["rss_growth_kb"][node] = (later[-1] - later[0]) if len(later) >= 2 else None
    entry["rss_start_end_kb"] = {node: (s[0][1], s[-1][1]) for node, s in rss.items()}
    (args.out / "soak_realtime.json").write_text(json.dumps(entry, indent=1), encoding="utf-8")
    try:
        soak_realtime_figure(rss, entry["misses_per_minute"], args.out / "soak_realtime.png")
    except Exception as err:  # noqa: BLE001 - the figure is an aid
        print(f"[soak] figure not written: {err!r}", file=sys.stderr)
    summary = {k: entry[k] for k in ("minutes", "steps_planned", "steps", "priority", "wall_s", "bag_files",
                                     "misses_per_minute", "rss_start_end_kb", "rss_growth_kb", "problems")}
    print(json.dumps(summary, indent=1))
    if interrupted is not None:
        raise interrupted
    print(f"[soak] {'OK' if not entry['problems'] else 'PROBLEMS: ' + '; '.join(entry['problems'])}; "
          f"{args.out / 'soak_realtime.json'}, {args.out / 'soak_realtime.png'}", file=sys.stderr)
    return 1 if entry["problems"] else 0


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Benchmark: the memory of each node over a long real-time run (issue 23). Runs the default
design on roughness in real time (1 kHz, SCHED_FIFO when allowed, with the recorder) through
a checkout's own ``scripts/run_graph.py`` and samples every node process's RSS; prints and
saves per node the RSS after start-up, at the end, its growth and its peak (JSON), and RSS
against time (PNG).

    python scripts/bench_node_memory.py [--minutes 10] [--priority 50] [--tree PATH] [--label NAME]
        [--out out/bench/node_memory.json] [--sample-seconds 10] [--domain-id 216] [--keep]

``--tree PATH`` runs another checkout (its own environment, through its scripts/dev.py) so
an older tree can be measured beside this one: the results go into ``--out`` under
``--label`` (default: the tree's short commit), beside the labels already there, and the
figure draws them all; run the trees one after the other, not at once (two real-time graphs
share two cores). Growth is the last sample minus the first taken after the first minute
(imports, DDS discovery and the roughness profile synthesised up front are start-up).
The run's bag is deleted afterwards unless ``--keep``.
"""
from __future__ import annotations

import argparse
import json
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

from maglev_bench.node_memory import NODE_OF_MODULE, RssSampler  # noqa: E402

STARTUP_S = 60.0   # [s] samples before this are start-up


def run_config(minutes: float, priority: int) -> str:
    """The YAML of the measured run (keys every tree since issue 19 reads)."""
    return "\n".join([
        "scenario: roughness", "mode: realtime", f"duration: {60.0 * minutes!r}",
        "start_time: 0.05", "fade_in: 0.2", "touchdown: continue", "allow_overrun: true",
        f"realtime_priority: {priority}", ""])


def node_figures(samples: dict[str, list[tuple[float, int]]]) -> dict[str, dict]:
    """Per node: RSS after start-up, at the end, growth and peak [MB]; samples taken."""
    out = {}
    for node, s in sorted(samples.items()):
        later = [r for t, r in s if t >= min(STARTUP_S, s[-1][0] / 2)]
        out[node] = {"samples": len(s), "rss_after_startup_mb": later[0] / 1024, "rss_end_mb": s[-1][1] / 1024,
                     "growth_mb": (later[-1] - later[0]) / 1024, "peak_mb": max(r for _, r in s) / 1024}
    return out


def measure(tree: Path, minutes: float, priority: int, sample_s: float, domain_id: int, keep: bool) -> dict:
    """One run of ``tree``'s graph; the per-node RSS samples and figures."""
    run_root = Path(tempfile.mkdtemp(prefix="node_memory_"))
    cfg = run_root / "run.yaml"
    cfg.write_text(run_config(minutes, priority), encoding="utf-8")
    cmd = [sys.executable, str(tree / "scripts" / "dev.py"), "exec", "python", str(tree / "scripts" / "run_graph.py"),
           "--config", str(cfg), "--out", str(run_root / "runs"), "--no-report", "--domain-id", str(domain_id)]
    sampler = RssSampler(str(run_root / "runs"), period=sample_s)
    print(f"[bench_node_memory] {tree}: {minutes:g} min real time at 1 kHz, SCHED_FIFO {priority or 'off'} ...",
          file=sys.stderr)
    t0 = time.monotonic()
    sampler.start()
    try:
        proc = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    finally:
        sampler.stop()
    wall = time.monotonic() - t0
    samples = {n: s for n, s in sampler.per_node().items() if n in NODE_OF_MODULE.values()}
    summaries = sorted((run_root / "runs").rglob("summary.json"))
    summary = json.loads(summaries[0].read_text(encoding="utf-8")) if summaries else {}
    if not keep:
        shutil.rmtree(run_root, ignore_errors=True)
    if not samples:
        raise SystemExit(f"[bench_node_memory] no node of the run of {tree} was seen (exit {proc.returncode}); "
                         f"its output ends:\n{(proc.stdout + proc.stderr)[-2000:]}")
    if proc.returncode != 0:   # the memory was measured all the same: say how the run ended
        print(f"[bench_node_memory] the run exited {proc.returncode}; its output ends:\n"
              f"{(proc.stdout + proc.stderr)[-800:]}", file=sys.stderr)
    commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    return {"tree": str(tree), "commit": commit, "exit_code": proc.returncode, "minutes": minutes,
            "priority": priority, "wall_s": wall,
            "steps": summary.get("steps"), "deadline_miss_fraction": summary.get("deadline_miss_fraction"),
            "nodes": node_figures(samples), "rss_kb": samples, "run_dir": str(run_root) if keep else None}


def figure(results: dict[str, dict], png: Path) -> None:
    """RSS of every node against time, one line style per label."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(9, 5))
    styles = ["-", "--", ":", "-."]
    for k, (label, r) in enumerate(sorted(results.items())):
        for node, s in sorted(r["rss_kb"].items()):
            ax.plot([t / 60 for t, _ in s], [v / 1024 for _, v in s], styles[k % 4], label=f"{node} ({label})")
    ax.set_xlabel("time since the run started [min]")
    ax.set_ylabel("RSS [MiB]")
    ax.set_yscale("log")
    ax.legend(fontsize=7, ncol=2)
    ax.set_title("RSS per node, real-time 1 kHz run")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--minutes", type=float, default=10.0, help="real-time run length (default 10)")
    p.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority of the loop (0: normal)")
    p.add_argument("--tree", type=Path, default=ROOT, help="the checkout to run (default: this one)")
    p.add_argument("--label", help="name of this measurement in --out (default: the tree's short commit)")
    p.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "node_memory.json")
    p.add_argument("--sample-seconds", type=float, default=10.0, help="seconds between RSS samples")
    p.add_argument("--domain-id", type=int, default=216)
    p.add_argument("--keep", action="store_true", help="keep the run directory (its bag)")
    args = p.parse_args(argv)
    if args.minutes <= 0 or args.sample_seconds <= 0:
        p.error("--minutes and --sample-seconds must be > 0")
    tree = args.tree.resolve()
    if not (tree / "scripts" / "run_graph.py").exists():
        p.error(f"--tree {tree}: no scripts/run_graph.py there: expected a checkout of this project")
    r = measure(tree, args.minutes, args.priority, args.sample_seconds, args.domain_id, args.keep)
    label = args.label or r["commit"] or tree.name
    r["machine"] = {"cpus": __import__("os").cpu_count(), "python": platform.python_version()}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    results = json.loads(args.out.read_text(encoding="utf-8")) if args.out.exists() else {}
    results[label] = r
    args.out.write_text(json.dumps(results, indent=1), encoding="utf-8")
    figure(results, args.out.with_suffix(".png"))
    print(f"{label}: {r['steps']} steps in {r['wall_s']:.0f} s, missed deadlines {r['deadline_miss_fraction']}")
    print(f"{'node':<10} {'after start-up MB':>18} {'end MB':>8} {'growth MB':>10} {'peak MB':>8}")
    for node, f in r["nodes"].items():
        print(f"{node:<10} {f['rss_after_startup_mb']:>18.1f} {f['rss_end_mb']:>8.1f} {f['growth_mb']:>10.2f} "
              f"{f['peak_mb']:>8.1f}")
    print(f"results: {args.out}, {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

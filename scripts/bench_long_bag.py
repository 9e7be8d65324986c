#!/usr/bin/env python3
"""Benchmark: the analysis of a one-hour bag in bounded memory (issue 23). Writes a synthetic
one-hour run at 1 kHz (3.6 million steps, every per-step topic, split per minute of bag time
like the real-time soak's bag) and times scripts/analyze_bag.py on it, each in its own
process, with that process's peak RSS; prints and saves the numbers as JSON.

    python scripts/bench_long_bag.py [--seconds 3600] [--split 60] [--windows default,3480:3600]
                                     [--reference 120] [--out out/bench/long_bag.json] [--keep DIR]

The bag (maglev_analysis.bag_writer.write_long_run: bulk-encoded, white body acceleration)
is written in a temporary directory (``--keep DIR``: there, and kept; an existing bag there is
reused). Each entry of ``--windows`` is one analysis: ``default`` (no --window: a bag over
600 s is analysed in its first 120 s), ``START:END`` (--window), ``all`` (the whole bag: its
memory grows with the bag; not run by default). ``--reference S`` also writes an S-second
bag and analyses it whole, the memory the default window should match (0: none).
"""
from __future__ import annotations

import argparse
import json
import os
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


def analyse(bag: Path, out: Path, window: str) -> dict:
    """analyze_bag.py on ``bag`` in a child process: wall time [s], peak RSS [MB] (wait4's
    ru_maxrss of that process), exit code, and the window its analysis.json names."""
    cmd = [sys.executable, str(ROOT / "scripts" / "analyze_bag.py"), str(bag), "--out", str(out), "--force"]
    if window != "default":
        cmd += ["--window", window]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    entry = {"window_arg": window, "exit_code": proc.returncode, "wall_s": wall,
             "cpu_s": usage.ru_utime + usage.ru_stime, "peak_rss_mb": usage.ru_maxrss / 1024}
    try:
        numbers = json.loads((out / "analysis.json").read_text(encoding="utf-8"))
        entry["window"] = numbers["bag"].get("window")
        entry["sensor_messages"] = numbers["bag"]["topics"]["/maglev/sensors"]["messages"]
    except (OSError, ValueError, KeyError):
        entry["window"] = None
    if proc.returncode != 0:
        entry["stderr"] = err[-2000:]
    return entry


def write_bag(path: Path, seconds: float, split: float) -> tuple[Path, float]:
    """The synthetic run (reused when ``path`` holds one) and the time its writing took [s]."""
    from maglev_analysis.bag_writer import default_run_config, write_long_run

    if (path / "metadata.yaml").exists():
        return path, 0.0
    config = default_run_config(duration=seconds)
    config["scenario"] = {**config["scenario"], "kind": "roughness", "start_time": 0.0, "fade_in": 0.0}
    t0 = time.perf_counter()
    write_long_run(path, config, seconds, max_bag_duration=split)
    return path, time.perf_counter() - t0


def bag_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in path.glob("*.mcap"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3600.0, help="length of the synthetic run [s] (1 kHz)")
    ap.add_argument("--split", type=float, default=60.0, help="max_bag_duration of its bag [s] (0: one file)")
    ap.add_argument("--windows", default="default,3480:3600",
                    help="comma-separated analyses: default, START:END, all")
    ap.add_argument("--reference", type=float, default=120.0,
                    help="also analyse a bag this long whole [s] (0: none)")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "long_bag.json")
    ap.add_argument("--keep", type=Path, default=None, help="write the bag here and keep it (reused if it exists)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="maglev_long_bag_"))
    try:
        bag, t_write = write_bag(args.keep or tmp / "bag", args.seconds, args.split)
        result: dict = {"seconds": args.seconds, "steps": int(round(args.seconds * 1000)), "split_s": args.split,
                        "files": len(list(bag.glob("*.mcap"))), "bag_bytes": bag_bytes(bag), "write_s": t_write,
                        "analyses": []}
        print(f"{args.seconds:g} s at 1 kHz: {result['files']} file(s), {result['bag_bytes'] / 1e9:.2f} GB "
              + (f"(written in {t_write:.0f} s)" if t_write else "(reused)"))
        for window in [w.strip() for w in args.windows.split(",") if w.strip()]:
            entry = analyse(bag, tmp / f"report_{len(result['analyses'])}", window)
            result["analyses"].append(entry)
            w = entry.get("window") or {}
            span = f"{w.get('start_s')}-{w.get('end_s')} s" if w else "whole bag"
            print(f"  analyze_bag.py {'--window ' + window if window != 'default' else '(default)':22s} "
                  f"exit {entry['exit_code']}, {entry['wall_s']:6.1f} s, peak RSS {entry['peak_rss_mb']:7.1f} MB "
                  f"({span}, {entry.get('sensor_messages')} sensor samples)")
        if args.reference > 0:
            ref, t_ref = write_bag(tmp / "reference", args.reference, args.split)
            entry = analyse(ref, tmp / "report_reference", "all")
            entry.update(seconds=args.reference, bag_bytes=bag_bytes(ref))
            result["reference_whole_bag"] = entry
            print(f"  reference: a {args.reference:g} s bag read whole: {entry['wall_s']:.1f} s, peak RSS "
                  f"{entry['peak_rss_mb']:.1f} MB")
        result.update(python=platform.python_version(), machine=platform.machine(), cpus=os.cpu_count(),
                      load_average=os.getloadavg())
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1), encoding="utf-8")
        print(f"saved {args.out}")
        return 0 if all(e["exit_code"] == 0 for e in result["analyses"]) else 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

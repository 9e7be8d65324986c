"""The disk guard: below ``min_free_disk_mb`` free, the recorder asks the plant to stop the
run; the run ends cleanly with exit 7 (DISK_LOW) and a complete, readable bag.

No disk is filled: the threshold is set above the free space the disk has now.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from maglev_analysis import read_bag
from maglev_sim import topics
from maglev_sim.exit_codes import ExitCode
from maglev_sim.recording import free_disk_mb

ROOT = Path(__file__).resolve().parent.parent


def test_free_disk_mb_is_what_statvfs_gives_an_unprivileged_writer(tmp_path: Path) -> None:
    st = os.statvfs(tmp_path)
    want = st.f_bavail * st.f_frsize / 1e6
    assert abs(free_disk_mb(tmp_path / "not" / "yet" / "bag") - want) < 50.0   # the disk may move meanwhile


def test_a_threshold_above_the_free_space_stops_the_run_cleanly(ros_domain: int, tmp_path: Path) -> None:
    threshold = free_disk_mb(tmp_path) + 1e6      # [MB] a terabyte more than the disk has free
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_graph.py"), "--scenario", "step",
                           "--duration", "60", "--min-free-disk-mb", repr(threshold), "--no-report",
                           "--out", str(tmp_path / "runs"), "--domain-id", str(ros_domain)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == ExitCode.DISK_LOW == 7, proc.stderr[-3000:]
    assert "disk_low" in proc.stderr and "min_free_disk_mb" in proc.stderr, proc.stderr[-3000:]
    (run_dir,) = (tmp_path / "runs").glob("*/step")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["exit_code"] == 7 and 0 < summary["steps"] < summary["steps_planned"] == 60_000
    assert [e["code"] for e in summary["events"]].count("stop_requested") == 1
    # the bag: closed (metadata.yaml), complete, every step up to the stop once
    bag = run_dir / "bag"
    assert (bag / "metadata.yaml").exists()
    b = read_bag(bag)
    assert b.complete and not [w for w in b.warnings if "missing" in w or "metadata" in w], b.warnings
    assert b.topics[topics.STATE]["step"].tolist() == list(range(1, summary["steps"] + 1))
    assert len(b.topics[topics.SENSORS]) >= summary["steps"]
    events = b.topics[topics.EVENTS]
    codes, details = [str(c) for c in events["code"]], [str(d) for d in events["detail"]]
    low = [d for c, d in zip(codes, details) if c == "disk_low"]
    assert len(low) == 1 and f"{threshold:g} MB" in low[0] and "free disk space" in low[0], low
    finished = [json.loads(d) for c, d in zip(codes, details) if c == "run_finished"]
    assert len(finished) == 1 and finished[0]["exit_code"] == 7 and finished[0]["steps"] == summary["steps"]


def test_the_numeric_path_stops_as_the_graph_does(tmp_path: Path) -> None:
    """simulate.py writes its own bag: the same guard, the same event, exit 7, a complete bag."""
    threshold = free_disk_mb(tmp_path) + 1e6
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), "--scenario", "roughness",
                           "--duration", "600", "--min-free-disk-mb", repr(threshold), "--no-report",
                           "--out", str(tmp_path / "runs")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == ExitCode.DISK_LOW, proc.stderr[-3000:]
    (run_dir,) = (tmp_path / "runs").glob("*/roughness")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["exit_code"] == 7 and 0 < summary["steps"] < summary["steps_planned"] == 600_000
    b = read_bag(run_dir / "bag")
    assert b.complete and (run_dir / "bag" / "metadata.yaml").exists()
    assert b.topics[topics.STATE]["step"].tolist() == list(range(1, summary["steps"] + 1))
    events = b.topics[topics.EVENTS]
    codes, details = [str(c) for c in events["code"]], [str(d) for d in events["detail"]]
    low = [d for c, d in zip(codes, details) if c == "disk_low"]
    assert len(low) == 1 and f"{threshold:g} MB" in low[0], low
    finished = [json.loads(d) for c, d in zip(codes, details) if c == "run_finished"]
    assert len(finished) == 1 and finished[0]["exit_code"] == 7

"""Ctrl-C and SIGTERM in the middle of a run, as a user sends them: to the process group of
run_graph.py, simulate.py or soak.py, started directly or through scripts/dev.py (the
README's entry point). Each must end with 130 (SIGINT) or 143 (SIGTERM), no traceback,
every node stopped, the bag closed (metadata.yaml, readable) and the summary written.

The signal is sent once the run is under way (a progress line, a file that appears): a
condition, not a time.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
DEV = [sys.executable, str(ROOT / "scripts" / "dev.py")]


class Child:
    """A script in a process group of its own, its stderr collected line by line."""

    def __init__(self, cmd: list[str]) -> None:
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.lines: list[str] = []
        self._seen = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stderr:
            with self._seen:
                self.lines.append(line)
                self._seen.notify_all()

    @property
    def err(self) -> str:
        return "".join(self.lines)

    def wait_for(self, text: str, timeout: float = 180.0) -> None:
        """Until a stderr line contains ``text`` (a failure guard, not a pacing: fails naming it)."""
        end = time.monotonic() + timeout
        with self._seen:
            while not any(text in line for line in self.lines):
                left = end - time.monotonic()
                assert left > 0 and self.proc.poll() is None, f"never saw {text!r}; stderr:\n{self.err[-3000:]}"
                self._seen.wait(min(left, 1.0))

    def signal(self, sig: int, group: bool = True) -> int:
        if group:
            os.killpg(self.proc.pid, sig)
        else:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout=120)


def _left_running(marker: str) -> list[str]:
    out = []
    for c in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            text = c.read_bytes().decode(errors="replace")
        except OSError:
            continue
        if marker in text:
            out.append(text.replace("\0", " "))
    return out


def _run_dir(out: Path, scenario: str) -> Path:
    (root,) = [p for p in out.iterdir() if p.is_dir()]
    return root / scenario


def _assert_stopped_cleanly(child: Child, code: int, expected: int, run_dir: Path, graph: bool) -> None:
    from maglev_analysis import read_bag

    assert code == expected, child.err[-3000:]
    assert "Traceback" not in child.err, child.err[-3000:]
    assert "stopped by the user" in child.err
    assert not _left_running(str(run_dir)), "a process of the run is still running"
    assert (run_dir / "bag" / "metadata.yaml").exists(), "the bag was not closed"
    bag = read_bag(run_dir / "bag")
    assert bag.complete and len(bag.topic("/maglev/sensors")) > 100
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["exit_code"] == 130 and 0 < summary["steps"] < summary["steps_planned"]
    runs = json.loads((run_dir.parent / "runs.json").read_text())
    assert runs[-1]["interrupted"] == signal.Signals(expected - 128).name
    if graph:
        assert any(e["code"] == "run_finished" for e in summary["events"])


@pytest.mark.parametrize("via_dev, sig", [(False, signal.SIGTERM), (True, signal.SIGINT)])
def test_run_graph_stops_every_node_and_keeps_the_bag(via_dev: bool, sig: int, ros_domain: int,
                                                     tmp_path: Path) -> None:
    out = tmp_path / "runs"
    args = ["--scenario", "step", "--duration", "60", "--out", str(out), "--domain-id", str(ros_domain), "--no-report"]
    child = Child([*DEV, "run", *args] if via_dev else [PY, str(ROOT / "scripts" / "run_graph.py"), *args])
    child.wait_for("progress  10 %")
    code = child.signal(sig)
    _assert_stopped_cleanly(child, code, 128 + sig, _run_dir(out, "step"), graph=True)


@pytest.mark.parametrize("via_dev, sig, group", [(False, signal.SIGINT, True), (True, signal.SIGTERM, False)])
def test_simulate_stops_and_keeps_the_bag_and_the_summary(via_dev: bool, sig: int, group: bool,
                                                          tmp_path: Path) -> None:
    out = tmp_path / "runs"
    args = ["--scenario", "step", "--duration", "300", "--out", str(out), "--no-report"]
    script = [PY, str(ROOT / "scripts" / "simulate.py"), *args]
    child = Child([*DEV, "exec", *script] if via_dev else script)
    child.wait_for("progress  10 %")
    code = child.signal(sig, group=group)   # through dev.py: SIGTERM to dev.py alone, which passes it on
    _assert_stopped_cleanly(child, code, 128 + sig, _run_dir(out, "step"), graph=False)


@pytest.mark.parametrize("via_dev, sig", [(False, signal.SIGINT), (True, signal.SIGTERM)])
def test_soak_stops_the_run_in_progress_and_writes_what_it_has(via_dev: bool, sig: int, tmp_path: Path) -> None:
    out = tmp_path / "soak"
    script = [PY, str(ROOT / "scripts" / "soak.py"), "--minutes", "10", "--run-seconds", "4", "--out", str(out),
              "--domain-base", str(150 + (os.getpid() + sig) % 30)]
    child = Child([*DEV, "exec", *script] if via_dev else script)
    end = time.monotonic() + 180
    while not list(out.glob("runs-*/run_*/logs/plant.log")):   # the first run is under way
        assert time.monotonic() < end and child.proc.poll() is None, child.err[-2000:]
        time.sleep(0.1)
    run_dir = next(out.glob("runs-*/run_*"))
    while "progress" not in (run_dir / "logs" / "plant.log").read_text(errors="replace"):
        assert time.monotonic() < end and child.proc.poll() is None, child.err[-2000:]
        time.sleep(0.1)
    code = child.signal(sig)
    assert code == 128 + sig, child.err[-3000:]
    assert "Traceback" not in child.err, child.err[-3000:]
    assert not _left_running(str(run_dir)), "a process of the soak's run is still running"
    totals = json.loads((out / "soak.json").read_text())["totals"]
    assert totals["interrupted"] == signal.Signals(sig).name
    assert (run_dir / "bag" / "metadata.yaml").exists()


def test_a_real_time_soak_stopped_writes_its_json_with_what_it_has(tmp_path: Path) -> None:
    """soak.py --realtime interrupted: every node stopped, soak_realtime.json written (it was
    not: the interrupt went past the write), marked interrupted, with the steps run and RSS."""
    out = tmp_path / "soak"
    child = Child([PY, str(ROOT / "scripts" / "soak.py"), "--realtime", "--minutes", "1", "--priority", "0",
                   "--sample-seconds", "1", "--out", str(out), "--domain-base", str(150 + os.getpid() % 30)])
    end = time.monotonic() + 180
    while not list(out.glob("realtime-*/logs/plant.log")):
        assert time.monotonic() < end and child.proc.poll() is None, child.err[-2000:]
        time.sleep(0.1)
    run_dir = next(out.glob("realtime-*"))
    while "progress" not in (run_dir / "logs" / "plant.log").read_text(errors="replace"):
        assert time.monotonic() < end and child.proc.poll() is None, child.err[-2000:]
        time.sleep(0.1)
    code = child.signal(signal.SIGINT)
    assert code == 130, child.err[-3000:]
    assert "Traceback" not in child.err, child.err[-3000:]
    assert not _left_running(str(run_dir)), "a process of the soak's run is still running"
    entry = json.loads((out / "soak_realtime.json").read_text())
    assert entry["interrupted"] == "SIGINT"
    assert 0 < entry["steps"] < entry["steps_planned"] == 60_000
    assert set(entry["rss_kb"]) >= {"plant", "recorder"}, entry["rss_kb"].keys()
    assert (run_dir / "bag" / "metadata.yaml").exists()

"""The memory of a running graph, per node process: resident set size sampled from /proc
while a run goes on (scripts/soak.py, scripts/bench_node_memory.py).

A run's processes are found by a marker in their command line (the run directory's path,
which every node's ``--params-file`` names) and told apart by the module they run
(``NODE_OF_MODULE``). Linux only (/proc); RSS in kB as the kernel reports it (VmRSS).
"""
from __future__ import annotations

import os
import threading
import time
from pathlib import Path

NODE_OF_MODULE = {"maglev_sim.plant_node": "plant", "maglev_control.primary_controller_node": "primary",
                  "maglev_control.secondary_controller_node": "secondary", "maglev_sim.recorder_node": "recorder"}


def shm_files() -> set[str]:
    """The Fast DDS shared-memory files in /dev/shm now."""
    try:
        return {p.name for p in Path("/dev/shm").iterdir() if "fastrtps" in p.name or "fastdds" in p.name}
    except OSError:
        return set()


def run_pids(marker: str) -> list[int]:
    """Processes whose command line contains ``marker``."""
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if marker in cmd:
            pids.append(int(proc.name))
    return pids


def rss_kb(pid: int) -> int | None:
    """VmRSS of ``pid`` [kB], None when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def node_of(pid: int) -> str | None:
    """'plant', 'primary', 'secondary' or 'recorder' by the module ``pid`` runs (None: another)."""
    try:
        cmd = (Path(f"/proc/{pid}/cmdline").read_bytes()).decode(errors="replace").split("\0")
    except OSError:
        return None
    return next((node for module, node in NODE_OF_MODULE.items() if module in cmd), None)


class RssSampler(threading.Thread):
    """Samples every ``period`` seconds the RSS of the processes of one run (found by
    ``marker``) and the /dev/shm files they hold open.

    ``samples``: (seconds since start, pid, RSS kB); ``names``: pid -> node (node_of), seen
    while it ran; ``shm_held``: /dev/shm names the run's processes opened."""

    def __init__(self, marker: str, period: float = 0.5) -> None:
        super().__init__(daemon=True)
        self.marker, self.period = marker, period
        self.samples: list[tuple[float, int, int]] = []
        self.shm_held: set[str] = set()
        self.names: dict[int, str | None] = {}
        self._halt = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self._halt.is_set():
            for pid in run_pids(self.marker):
                if pid not in self.names:
                    self.names[pid] = node_of(pid)
                rss = rss_kb(pid)
                if rss:
                    self.samples.append((time.monotonic() - t0, pid, rss))
                try:
                    for fd in Path(f"/proc/{pid}/fd").iterdir():
                        target = os.readlink(fd)
                        if target.startswith("/dev/shm/"):
                            name = target[len("/dev/shm/"):]
                            self.shm_held.update({name, name[:-3] if name.endswith("_el") else name})
                except OSError:
                    pass
            self._halt.wait(self.period)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2.0)

    def growth_kb(self) -> dict[int, int]:
        """Per process: its last RSS sample minus the one at half its life (start-up, the
        imports and DDS discovery, is over by then), kB."""
        by_pid: dict[int, list[int]] = {}
        for _, pid, rss in self.samples:
            by_pid.setdefault(pid, []).append(rss)
        return {pid: v[-1] - v[len(v) // 2] for pid, v in by_pid.items() if len(v) >= 6}

    def per_node(self) -> dict[str, list[tuple[float, int]]]:
        """The samples per node (a process of no node: 'pid N'): [(seconds, RSS kB)]."""
        out: dict[str, list[tuple[float, int]]] = {}
        for t, pid, r in self.samples:
            out.setdefault(self.names.get(pid) or f"pid {pid}", []).append((round(t, 1), r))
        return out

"""/diagnostics: every node of a run reports its health about once a second
(diagnostic_msgs/DiagnosticArray, maglev_sim.diagnostics), live and in the bag."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import psutil
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from maglev_analysis.bag_reader import raw_messages
from maglev_sim import topics
from maglev_sim.diagnostics import ERROR, OK, WARN, LoopHealth
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.ros_common import qos_for
from node_harness import RosSession

ROOT = Path(__file__).resolve().parent.parent
NODES = [topics.NODE_NAMES[n] for n in ("plant", "primary", "secondary", "recorder")]


# ------------------------------------------------------------------ the plant's interval counts
@dataclass
class _Counters:
    late: int = 0
    fallback_steps: int = 0
    deaths: int = 0
    recoveries: int = 0


@dataclass
class _Channel:
    counters: _Counters = field(default_factory=_Counters)
    dead: bool = False


@dataclass
class _Settings:
    n_steps: int = 1000
    mode: str = "realtime"


@dataclass
class _Loop:
    step: int = 0
    finished: bool = False
    exit_code: int | None = None
    settings: _Settings = field(default_factory=_Settings)
    channels: dict = field(default_factory=lambda: {"primary": _Channel(), "secondary": _Channel()})


@dataclass
class _Deadlines:
    misses: int = 0


@dataclass
class _Pacing:
    deadlines: _Deadlines = field(default_factory=_Deadlines)


def test_loop_health_counts_each_interval_and_grades_it() -> None:
    loop, pacing = _Loop(), _Pacing()
    health = LoopHealth(loop, pacing, external=["secondary"])
    assert health.status(started=False).message == "waiting for the graph"
    loop.step, pacing.deadlines.misses = 500, 4
    loop.channels["primary"].counters.late = 7
    loop.channels["primary"].counters.fallback_steps = 2
    s = health.status(started=True)
    assert s.level == WARN
    assert (s.values["deadline_misses_last_interval"], s.values["primary_late_commands_last_interval"],
            s.values["primary_fallback_steps_last_interval"]) == ("4", "7", "2")
    assert "external" in s.values["secondary_controller"] and "primary_controller" not in s.values
    loop.step, pacing.deadlines.misses = 900, 5          # one more miss, nothing else
    s = health.status(started=True)
    assert s.level == WARN and s.values["deadline_misses_last_interval"] == "1"
    assert s.values["primary_late_commands_last_interval"] == "0" and s.values["primary_late_commands_total"] == "7"
    s = health.status(started=True)                      # a quiet interval
    assert s.level == OK and s.values["deadline_misses_total"] == "5" and s.message == "running, step 900 of 1000"
    loop.channels["primary"].dead = True
    loop.channels["primary"].counters.deaths = 1
    s = health.status(started=True)
    assert s.level == ERROR and "primary controller dead" in s.message and s.values["primary_dead"] == "true"
    loop.finished, loop.exit_code = True, 0
    assert health.status(started=True).message == "finished (exit code 0)"


# ------------------------------------------------------------------ a real graph
class _Listener(Node):
    def __init__(self) -> None:
        super().__init__("diagnostics_listener")
        self.statuses: dict[str, list] = {}
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on, qos_for(topics.DIAGNOSTICS))

    def _on(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            node = st.name.split(":")[0]
            self.statuses.setdefault(node, []).append(
                (st.level[0] if isinstance(st.level, bytes) else st.level, st.message,
                 {kv.key: kv.value for kv in st.values}))

    def each_node_twice_under_way(self) -> bool:
        """Two reports of every node, and the plant's last from a run under way (step > 0)."""
        plant = self.statuses.get(topics.NODE_NAMES["plant"], [])
        return all(len(self.statuses.get(n, [])) >= 2 for n in NODES) and int(plant[-1][2]["step"]) > 0


def _process_rss_mb(module: str, params: Path) -> float:
    """RSS [MB] of the node process running ``module`` with this run's parameter file (psutil)."""
    for proc in psutil.process_iter(["cmdline"]):
        cmd = proc.info["cmdline"] or []
        if module in cmd and str(params) in cmd:
            return proc.memory_info().rss / 1e6
    raise AssertionError(f"no process runs {module} with {params}")


def test_every_node_reports_on_diagnostics_live_and_in_the_bag(ros_domain: int, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "run_graph.py"), "--scenario", "roughness",
                             "--duration", "120", "--no-report", "--out", str(out), "--domain-id", str(ros_domain)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with RosSession() as s:
            listener = s.add(_Listener())
            assert s.spin_until(listener.each_node_twice_under_way, timeout=180.0, slice_s=0.05), \
                f"waited 180 s for two /diagnostics reports of each of {NODES}, the plant's from a run under way: " \
                f"got {sorted(listener.statuses)}"
            (run_dir,) = out.glob("*/roughness")
            params = run_dir / "params.yaml"
            plant = listener.statuses[topics.NODE_NAMES["plant"]]
            rec = listener.statuses[topics.NODE_NAMES["recorder"]][-1][2]
            # the recorder's free disk is what statvfs says of the bag's file system
            st = os.statvfs(run_dir)
            assert abs(float(rec["free_disk_mb"]) - st.f_bavail * st.f_frsize / 1e6) < 200.0
            assert float(rec["bag_mb"]) > 0 and int(rec["bag_files"]) == 1
            assert rec["min_free_disk_mb"] == "200"
            # the plant's loop: steps counted forward, no controller dead in a clean run
            steps = [int(v["step"]) for _, _, v in plant]
            assert steps == sorted(steps) and steps[-1] > 0
            assert all(v["primary_dead"] == "false" and v["secondary_dead"] == "false" for _, _, v in plant)
            assert all(level in (OK, WARN) for level, _, _ in plant)
            # each node's RSS is its process's (psutil from outside), within 25 %
            for name, module in (("plant", "maglev_sim.plant_node"), ("recorder", "maglev_sim.recorder_node"),
                                 ("primary", "maglev_control.primary_controller_node")):
                reported = float(listener.statuses[topics.NODE_NAMES[name]][-1][2]["rss_mb"])
                now = _process_rss_mb(module, params)
                assert 0.75 * now < reported < 1.25 * now, (name, reported, now)
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    # recorded like every topic: each node's reports are in the bag
    msgs, _ = raw_messages(run_dir / "bag", topics=[topics.DIAGNOSTICS])
    store = maglev_typestore()
    names = {st.name.split(":")[0] for m in msgs for st in store.deserialize_cdr(m.data, m.msgtype).status}
    assert names >= set(NODES)


def test_the_foxglove_bridge_reports_its_health_too(ros_domain: int, tmp_path: Path) -> None:
    """The live bridge is a node like the others: its clients, what it forwarded and lost, its RSS."""
    from node_harness import NodeProcess

    bridge = topics.NODE_NAMES["foxglove"]
    with NodeProcess("maglev_analysis.foxglove_bridge_node", {"port": 0}, tmp_path) as node, RosSession() as s:
        listener = s.add(_Listener())
        assert s.spin_until(lambda: len(listener.statuses.get(bridge, [])) >= 2, timeout=120.0, slice_s=0.05), \
            (node.poll(), node.stderr()[-2000:], sorted(listener.statuses))
        level, message, values = listener.statuses[bridge][-1]
        assert level == OK and "client(s) seen" in message, message
        assert values["clients_seen"] == "0" and values["lost_total"] == "0" and values["url"].startswith("ws://")
        assert 10.0 < float(values["rss_mb"]) < 5000.0

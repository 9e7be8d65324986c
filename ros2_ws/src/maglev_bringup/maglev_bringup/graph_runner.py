"""Start, watch and stop one run of the node graph (no rclpy in this process).

Each node runs in its own process (the hardware picture) or, with ``single_process``, all
in one (maglev_bringup.graph_host). The plant waits until the graph is connected before
step 0; this module watches the processes, stops the run with a clear error when a node
dies, and always leaves no stray process (SIGINT, then SIGTERM, then SIGKILL). A controller
in ``cfg.external`` is not started: the plant waits up to ``external_timeout`` for any node
speaking docs/controller-protocol.md, else the run stops with exit code 3 naming the topic.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from maglev_sim.parameters import ParameterError
from maglev_sim.exit_codes import CLEAN_STOPS, ExitCode, meaning
from maglev_sim.topics import COMMAND_TOPICS, CONTROLLER_PROTOCOL, SENSORS

from .rotating_log import RotatingLog
from .graph_config import RunConfig, node_parameters, write_parameter_file, write_run_config
from .realtime_priority import fifo_prefix, recorder_priority


NODE_MODULES = {
    "recorder": "maglev_sim.recorder_node",
    "primary": "maglev_control.primary_controller_node",
    "secondary": "maglev_control.secondary_controller_node",
    "plant": "maglev_sim.plant_node",
    "foxglove": "maglev_analysis.foxglove_bridge_node",
}
LOOP_PROCESSES = ("plant", "primary", "secondary")   # realtime_priority applies to these
BRIDGE_NICE = 10   # the Foxglove bridge's niceness: what it cannot keep up with, DDS drops for it (counted)


class GraphRunError(RuntimeError):
    """The run could not complete: a node failed, timed out, or the bag is incomplete.

    ``exit_code``: the plant's exit code when the loop itself stopped the run (4: the loop
    diverged, 6: touchdown; maglev_sim.loop), else None. ``result``: what was written.
    """

    def __init__(self, message: str, exit_code: int | None = None, result: "RunResult | None" = None) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.result = result


@dataclass
class RunResult:
    run_dir: Path
    bag_path: Path | None
    summary_path: Path
    params_path: Path
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    removed_shm: list[str] = field(default_factory=list)   # orphaned Fast DDS files removed after kills
    foxglove: dict[str, Any] = field(default_factory=dict)  # the Foxglove bridge's counts (foxglove_bridge.json)


def graph_env(domain_id: int | None = None) -> dict[str, str]:
    """Environment for the node processes: discovery on this host, optional domain id."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    # the loop's linear algebra is on tiny matrices: OpenBLAS threads only add
    # synchronisation (measured: 1.2-1.3x slower per step with 2 threads on 2 cores)
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    return env


def _pump(stream: IO[bytes], sinks: list[RotatingLog], prefix: str, echo_filter) -> None:
    for raw in iter(stream.readline, b""):
        line = raw.decode(errors="replace")
        for sink in sinks:
            sink.write(line)
            sink.flush()
        if echo_filter(line):
            sys.stderr.write(f"{prefix}{line}")
            sys.stderr.flush()


class _Requests:
    """The plant's process-restart requests (its ``requests_path``: one JSON line each), read as they come."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._offset = 0
        self._partial = ""

    def new(self) -> list[tuple[str, str]]:
        """(action, node) of the requests written since the last call."""
        try:
            with open(self.path, encoding="utf-8") as stream:
                stream.seek(self._offset)
                text = stream.read()
                self._offset = stream.tell()
        except FileNotFoundError:
            return []
        lines = (self._partial + text).split("\n")
        self._partial = lines.pop()   # an unfinished last line waits for the rest
        out = []
        for line in lines:
            if line.strip():
                request = json.loads(line)
                out.append((request["action"], request["node"]))
        return out


class _Process:
    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log_path: Path, echo,
                 append: bool = False) -> None:
        self.name = name
        self.cmd, self.env, self.echo = cmd, env, echo
        self.log_path = log_path
        self.log = RotatingLog(log_path, append=append)   # bounded however long the run
        self.proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.thread = threading.Thread(target=_pump, args=(self.proc.stdout, [self.log], f"[{name}] ", echo),
                                       daemon=True)
        self.thread.start()

    def poll(self) -> int | None:
        return self.proc.poll()

    def tail(self, n: int = 15) -> str:
        if not self.log.closed:
            self.log.flush()
        lines = self.log_path.read_text(encoding="utf-8", errors="replace").splitlines()
        return "\n".join(lines[-n:])

    def stop(self, grace: float = 5.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                continue
        self.thread.join(timeout=2.0)
        self.log.close()
        return self.proc.poll()


def _echo_progress(line: str) -> bool:
    return any(word in line for word in ("progress", "run finished", "ERROR", "WARN", "invalid parameter",
                                          "plant ready", "bag closed", "foxglove bridge"))


def run_graph(cfg: RunConfig, run_dir: Path, single_process: bool = False, domain_id: int | None = None,
              timeout: float | None = None, quiet: bool = False) -> RunResult:
    """Run the graph once into ``run_dir`` (created). Raises GraphRunError on failure.

    Writes ``run_dir/params.yaml`` (resolved node parameters), ``run_config.json``,
    ``run_dir/bag/`` (rosbag2 MCAP), ``run_dir/summary.json`` (plant loop statistics),
    ``restart_requests.jsonl`` (a restart fault's process restarts) and ``run_dir/logs/*.log``.
    Nothing is written when the settings are refused. Ctrl-C / SIGTERM (a KeyboardInterrupt):
    every node is stopped (the plant writes its summary, the recorder closes the bag), then
    the interrupt goes on.
    """
    run_dir = Path(run_dir)
    if run_dir.exists() and any(run_dir.iterdir()):
        raise GraphRunError(f"{run_dir} holds an earlier run already: not overwriting (expected a new or empty "
                            "run directory)")
    try:
        from .run_checks import check_graph_run
        check_graph_run(cfg, single_process)
        fifo = fifo_prefix(cfg.realtime_priority)   # SCHED_FIFO for the loop's processes, if asked and allowed
    except ParameterError as err:
        raise GraphRunError(str(err)) from None
    run = _GraphRun(cfg, run_dir, single_process, graph_env(domain_id), fifo, quiet)
    try:
        run.start()
        run.watch(timeout if timeout is not None
                  else 120.0 + 20.0 * cfg.duration + (cfg.duration / cfg.control_period) / 200.0
                  + (cfg.external_timeout if cfg.external else 0.0))
    except KeyboardInterrupt:
        if not quiet:
            print("\n[run_graph] interrupted: stopping the graph (the bag is closed cleanly)", file=sys.stderr)
        raise
    finally:
        run.stop()
    return run.outcome()


class _GraphRun:
    """The processes of one graph run: start, watch (restart requests, nodes that die), stop."""

    def __init__(self, cfg: RunConfig, run_dir: Path, single_process: bool, env: dict[str, str], fifo: list[str],
                 quiet: bool) -> None:
        self.cfg, self.run_dir, self.single_process, self.env, self.fifo, self.quiet = (
            cfg, run_dir, single_process, env, fifo, quiet)
        (run_dir / "logs").mkdir(parents=True, exist_ok=True)
        bag = run_dir / "bag" if cfg.record else None
        self.foxglove_stats = run_dir / "foxglove_bridge.json"
        requests_path = run_dir / "restart_requests.jsonl"
        params = node_parameters(cfg, bag_path=str(bag) if bag else "", summary_path=str(run_dir / "summary.json"),
                                 expect_recorder=cfg.record,
                                 foxglove_stats_path=str(self.foxglove_stats) if cfg.foxglove else "",
                                 requests_path=str(requests_path))
        params_path = write_parameter_file(run_dir / "params.yaml", params)
        write_run_config(run_dir / "run_config.json", cfg)
        self.ros_args = ["--ros-args", "--params-file", str(params_path)]
        self.result = RunResult(run_dir, bag, run_dir / "summary.json", params_path)
        self.requests = _Requests(requests_path)
        self.echo = (lambda line: False) if quiet else _echo_progress
        self.procs: dict[str, _Process] = {}
        self.main: _Process | None = None
        self.recorder_drained = True

    def _say(self, text: str) -> None:
        if not self.quiet:
            print(f"[run_graph] {text}", file=sys.stderr)

    def start(self) -> None:
        cfg, logs = self.cfg, self.run_dir / "logs"
        for name in cfg.external:
            self._say(f"the {name} controller is external: waiting up to {cfg.external_timeout:g} s for a node that "
                      f"subscribes {SENSORS} and publishes {COMMAND_TOPICS[name]} ({CONTROLLER_PROTOCOL}, "
                      "docs/controller-protocol.md)")
        if self.single_process:
            extra = ([] if cfg.record else ["--no-recorder"]) + (["--foxglove"] if cfg.foxglove else []) \
                + ([f"--external={','.join(cfg.external)}"] if cfg.external else [])
            self.procs["graph"] = _Process("graph", [*self.fifo, sys.executable, "-m", "maglev_bringup.graph_host",
                                                     *extra, *self.ros_args], self.env, logs / "graph.log", self.echo)
            self.main = self.procs["graph"]
            return
        for name in ("foxglove", "recorder", "primary", "secondary", "plant"):
            if (name == "recorder" and not cfg.record) or (name == "foxglove" and not cfg.foxglove) \
                    or name in cfg.external:
                continue
            prefix = self._prefix(name)
            self.procs[name] = _Process(name, [*prefix, sys.executable, "-m", NODE_MODULES[name], *self.ros_args],
                                        self.env, logs / f"{name}.log", self.echo)
        self.main = self.procs["plant"]

    def _prefix(self, name: str) -> list[str]:
        """How a node's process is started: the loop's under SCHED_FIFO (if asked), the recorder one
        priority below them (it must keep up with a 1 kHz loop, never preempt it), the bridge niced
        (a viewer: below the loop when they compete for the CPU)."""
        if name in LOOP_PROCESSES:
            return self.fifo
        if name == "recorder":
            return fifo_prefix(recorder_priority(self.cfg.realtime_priority))
        return ["nice", "-n", str(BRIDGE_NICE)] if name == "foxglove" else []

    def watch(self, timeout: float) -> None:
        """Until the plant (or the one process) exits: act on restart requests, react to nodes that die."""
        main = self.main
        deadline = time.monotonic() + timeout
        self.reported: set[str] = set()
        self.killed: set[str] = set()
        while main.poll() is None:
            for action, name in self.requests.new():   # restart faults: the plant asks at the fault's steps
                self._restart(action, name)
            self._check_nodes()
            if time.monotonic() > deadline:
                raise GraphRunError(f"run did not finish within {timeout:.0f} s; plant log tail:\n{main.tail()}")
            time.sleep(0.05)
        self.result.exit_codes[main.name] = main.poll()
        if "recorder" in self.procs:
            try:  # the recorder exits by itself once it has every message the plant published
                self.procs["recorder"].proc.wait(timeout=40.0)
            except subprocess.TimeoutExpired:
                self.recorder_drained = False

    def _restart(self, action: str, name: str) -> None:
        p = self.procs[name]
        if action == "kill":
            self.killed.add(name)
            os.killpg(p.proc.pid, signal.SIGKILL)
            p.proc.wait(timeout=10.0)
            self._say(f"fault: killed the {name} (SIGKILL)")
            return
        p.stop()
        cmd = p.cmd
        if name == "recorder":   # a second bag beside the first: bag_1/, bag_2/, ...
            n_bag = 1
            while (self.run_dir / f"bag_{n_bag}").exists():
                n_bag += 1
            cmd = [*p.cmd, "-p", f"bag_path:={self.run_dir / f'bag_{n_bag}'}", "-p", "joins_late:=true"]
        self.procs[name] = _Process(name, cmd, p.env, p.log_path, p.echo, append=True)
        self.killed.discard(name)
        self.result.exit_codes.pop(name, None)
        self._say(f"fault: restarted the {name}")

    def _check_nodes(self) -> None:
        """A node other than the plant that exited: a viewer or a controller is the plant's
        business (it goes on); anything else stops the run."""
        for name, p in self.procs.items():
            code = p.poll()
            if p is self.main or code is None or name in self.reported or name in self.killed \
                    or (name == "recorder" and code == 0):
                continue
            if name == "foxglove":   # a viewer: the run goes on without it
                self.reported.add(name)
                self.result.exit_codes[name] = code
                self._say(f"the foxglove bridge exited with code {code} during the run; the run continues "
                          f"without it; last log lines ({p.log_path}):\n{p.tail(5)}")
                continue
            if name in ("primary", "secondary"):
                # a dead controller: the plant falls back to passive for that actuator and carries on
                self.reported.add(name)
                self.result.exit_codes[name] = code
                self._say(f"the {name} controller exited with code {code} during the run: the plant continues "
                          "with that actuator passive")
                continue
            raise GraphRunError(f"node '{name}' exited with code {code} during the run; "
                                f"last log lines ({p.log_path}):\n{p.tail()}")

    def stop(self) -> None:
        """Stop every process (the plant first: it writes its summary), remove orphaned shared memory."""
        for name in ("plant", "graph", "primary", "secondary", "recorder", "foxglove"):
            if name in self.procs:
                code = self.procs[name].stop()
                self.result.exit_codes.setdefault(name, code)
        # a SIGKILLed participant cannot remove its Fast DDS shared-memory files, and a port's
        # segment can outlive its last participant: remove what no live process holds
        from .shm_cleanup import remove_orphans
        self.result.removed_shm = remove_orphans()

    def outcome(self) -> RunResult:
        """The result, or GraphRunError saying why the run did not complete."""
        r, cfg, run_dir = self.result, self.cfg, self.run_dir
        if r.summary_path.exists():
            r.summary = json.loads(r.summary_path.read_text(encoding="utf-8"))
        if cfg.foxglove and self.foxglove_stats.exists():
            r.foxglove = json.loads(self.foxglove_stats.read_text(encoding="utf-8"))
        main_code = r.exit_codes.get("graph", r.exit_codes.get("plant"))
        if main_code == ExitCode.STARTUP_TIMEOUT and r.summary:   # the graph never connected (an external never came)
            events = [e for e in r.summary.get("events", []) if e.get("code") == "startup_timeout"]
            why = events[0]["detail"] if events else meaning(main_code)
            raise GraphRunError(f"{why} (exit code {main_code}; the plant's log: {run_dir / 'logs'})",
                                exit_code=main_code, result=r)
        if main_code in CLEAN_STOPS and r.summary:   # the loop stopped it, or another node asked it to stop
            events = [e for e in r.summary.get("events", []) if e.get("code") in CLEAN_STOPS[main_code]]
            why = events[0]["detail"] if events else meaning(main_code)
            raise GraphRunError(f"the run was stopped at step {r.summary.get('steps')}: {why} "
                                f"(exit code {main_code}; the bag and summary are complete in {run_dir})",
                                exit_code=main_code, result=r)
        if main_code != 0:
            logs = "\n".join(f"--- {n} ({p.log_path}) ---\n{p.tail()}" for n, p in self.procs.items())
            raise GraphRunError(f"the run failed (exit codes {r.exit_codes}; {meaning(main_code)}):\n{logs}")
        if cfg.record and not self.recorder_drained:
            raise GraphRunError(f"the recorder did not confirm the end of the run within 40 s: the bag "
                                f"{r.bag_path} is closed but may lack the last messages; see "
                                f"{run_dir / 'logs' / 'recorder.log'}")
        if cfg.record and r.exit_codes.get("recorder", 0) not in (0, None):
            raise GraphRunError(f"the recorder failed (code {r.exit_codes['recorder']}: "
                                f"{meaning(r.exit_codes['recorder'])}); see {run_dir / 'logs' / 'recorder.log'}")
        return r

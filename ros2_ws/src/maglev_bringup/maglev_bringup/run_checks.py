"""What is checked about a set of runs before anything is written or started (no rclpy).

``check_runs`` refuses, with a ParameterError naming the setting and what was expected:
- flags that would do nothing in this runner (simulate.py has no wall clock and no DDS
  graph: ``mode: realtime``, ``realtime_priority``, ``foxglove``);
- a restart fault with ``--single-process`` (a process cannot be killed inside one);
- SCHED_FIFO that this user may not use; a Foxglove address the bridge cannot listen on;
- a limit-curve file that is missing or unreadable;
- a run that cannot fit in memory (``estimate_memory``: the roughness profile, the numeric
  path's arrays; the graph's statistics are bounded histograms, nothing per step), naming the
  estimate and what is free;
- a real-time run whose plant step does not fit the period: the step is timed over a short
  warm-up (``time_plant_step``, the thread's CPU time: what the step itself costs, not the
  time slices another process takes on a loaded machine, which the run counts as missed
  deadlines) and refused when its p99 exceeds half the period, unless ``allow_overrun``
  (``--allow-overrun``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maglev_sim.parameters import ParameterError

RESTART_KINDS = ("controller_restart", "recorder_restart")
MEMORY_SHARE = 0.8          # refuse what would need more than this share of the available memory
WARMUP_STEPS, TIMED_STEPS = 30, 300
OVERRUN_SHARE = 0.5         # the plant's step p99 may take at most this share of the period


@dataclass(frozen=True)
class MemoryEstimate:
    """What a run must hold in memory [bytes], by part."""

    parts: dict[str, float]

    @property
    def total(self) -> float:
        return float(sum(self.parts.values()))

    def text(self) -> str:
        return ", ".join(f"{name} {_size(b)}" for name, b in self.parts.items() if b >= 1 << 20) or "under 1 MiB"


def _size(n: float) -> str:
    for unit, scale in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1024:.3g} KiB"


def available_memory() -> float:
    """MemAvailable of /proc/meminfo [bytes] (inf where it cannot be read)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024
    except OSError:
        pass
    return math.inf


def values_per_step(cfg: Any) -> int:
    """float64 values a step of ``cfg`` keeps: the state and sensor arrays of the numeric path
    (maglev_numeric.run_arrays), per magnet, per car and per span of a flexible guideway."""
    c = cfg.consist()
    m = c.n_magnets
    return 11 * m + 3 * c.n_cars + 4 + (m + cfg.spans + 1 if cfg.guideway != "rigid" else 0)


def estimate_memory(cfg: Any, runner: str) -> MemoryEstimate:
    """The memory one run of ``cfg`` holds (``runner``: 'graph' or 'simulate')."""
    steps = float(cfg.duration) * float(cfg.control_rate)
    c = cfg.consist()
    parts: dict[str, float] = {}
    if cfg.scenario == "roughness":   # the profile (maglev_sim.roughness): t, y, dy and the FFT's work arrays
        dt = min(1.0e-4, cfg.control_period / 2)
        delays = float(c.magnet_offsets.max()) / cfg.vehicle_speed()
        parts["the roughness profile"] = 72.0 * (cfg.duration + cfg.control_period + delays) / dt
    if runner == "simulate":          # maglev_numeric.run_arrays: the state and sensor arrays per step
        parts["the numeric path's arrays"] = 8.0 * values_per_step(cfg) * steps
    # (the graph keeps no per-step data: its statistics are bounded histograms, maglev_sim.stats)
    return MemoryEstimate(parts)


def check_memory(cfg: Any, runner: str, available: float | None = None) -> None:
    """Refuse a run that cannot fit in the memory this machine has free (its step count is
    checked by the run configuration itself: maglev_sim.run_params.MAX_STEPS)."""
    est = estimate_memory(cfg, runner)
    free = available_memory() if available is None else available
    if est.total > MEMORY_SHARE * free:
        raise ParameterError(
            f"the {cfg.scenario} run of {cfg.duration:g} s at {cfg.control_rate:g} Hz would hold about "
            f"{_size(est.total)} in memory ({est.text()}), but {_size(free)} is available: expected a shorter "
            "duration or a lower control_rate")


def time_plant_step(cfg: Any) -> np.ndarray:
    """CPU time [s] of this thread for the plant's cycle (read, both commands, write) of
    ``cfg`` over TIMED_STEPS steps after WARMUP_STEPS, in this process (no DDS). CPU time,
    not wall time: on a loaded machine a wall clock here measures the other processes (a
    12 ms time slice in one step of 300 sets the p99), while a SCHED_FIFO loop would not be
    preempted at all."""
    from maglev_sim.plant_setup import build_loop, make_setup, parameter_spec
    from maglev_sim.run_params import flatten

    from .graph_config import node_parameters
    from maglev_sim.topics import NODE_NAMES

    params = node_parameters(cfg, expect_recorder=False)
    values = {name: default for name, default, _ in parameter_spec()}
    values.update({k: v for k, v in flatten(params[NODE_NAMES["plant"]]["ros__parameters"]).items() if k in values})
    n = WARMUP_STEPS + TIMED_STEPS
    values["duration"] = (n + 1) * values["control_period"]
    loop = build_loop(make_setup(values), clock=None)
    zero = [0.0] * loop.plant.n_magnets
    times = []
    loop.start()
    for k in range(n):
        t0 = time.thread_time()
        if loop.read() is not None:
            loop.offer("primary", k, zero, math.nan)
            loop.offer("secondary", k, zero, math.nan)
        loop.write()
        times.append(time.thread_time() - t0)
        if loop.finished or loop.stop_code is not None:
            break
    return np.asarray(times[WARMUP_STEPS:]) if len(times) > WARMUP_STEPS else np.asarray(times)


def check_realtime_fits(cfg: Any) -> None:
    """A real-time run's plant cycle must fit half the period (p99 over a warm-up), unless allow_overrun."""
    if cfg.mode != "realtime" or cfg.allow_overrun:
        return
    times = time_plant_step(cfg)
    if times.size == 0:
        return
    p99 = float(np.percentile(times, 99))
    period = cfg.control_period
    if p99 > OVERRUN_SHARE * period:
        raise ParameterError(
            f"mode = 'realtime' at control_rate = {cfg.control_rate:g} Hz: the plant's cycle took p99 "
            f"{p99 * 1e6:.0f} us of CPU (p50 {np.percentile(times, 50) * 1e6:.0f} us over {times.size} steps here), more "
            f"than half the period of {period * 1e6:.0f} us: expected a lower control_rate, or allow_overrun: true "
            "(--allow-overrun) to run it and count the missed deadlines")


#: bytes a recorded step takes on disk, about: the float64 values of the state and sensor
#: messages (the numeric path's array width) and the commands, plus the five messages' CDR
#: headers and MCAP records (tests/test_run_input.py)
RECORD_OVERHEAD_B = 300.0


def estimate_recording(cfg: Any) -> float:
    """Bytes the run's bag takes on disk, about (0 without a recording)."""
    if not getattr(cfg, "record", True):
        return 0.0
    width = values_per_step(cfg) + 2 * cfg.consist().n_magnets    # and the two commands per magnet
    return float(cfg.duration) * float(cfg.control_rate) * (8.0 * width + RECORD_OVERHEAD_B)


def check_disk(cfg: Any, out_dir: Path, free: float | None = None) -> None:
    """Refuse a recorded run whose bag cannot fit the disk of ``out_dir`` (above the disk
    guard's threshold), naming the estimate and what is free; the disk guard would stop it
    part-way (exit 7), so it is refused before it starts. With the guard off
    (``min_free_disk_mb: 0``) nothing is refused: the run records until the disk fills; with the
    disk already below the threshold the guard stops the run at its start (exit 7)."""
    import shutil

    need = estimate_recording(cfg)
    if need <= 0.0 or not getattr(cfg, "min_free_disk_mb", 0.0):   # the guard off: run until the disk fills
        return
    if free is None:
        probe = Path(out_dir).resolve()
        while not probe.exists() and probe != probe.parent:
            probe = probe.parent
        free = float(shutil.disk_usage(probe).free)
    room = free - float(getattr(cfg, "min_free_disk_mb", 0.0)) * 1e6
    if room <= 0.0:   # already below the guard's threshold: the guard stops it at once (exit 7, tests/test_disk_guard.py)
        return
    if need > room:
        raise ParameterError(
            f"the {cfg.scenario} run of {cfg.duration:g} s at {cfg.control_rate:g} Hz would write about "
            f"{_size(need)} to its bag, but {_size(max(room, 0.0))} is free on the disk of {out_dir} (above the "
            f"disk guard's {getattr(cfg, 'min_free_disk_mb', 0.0):g} MB): expected a shorter duration, a lower "
            "control_rate, --max-bag-size with room for it, or record: false")


def check_runs(configs: list[Any], runner: str, single_process: bool = False,
               limit_curve: Path | None = None, out_dir: Path | None = None) -> None:
    """Everything refused before a set of runs writes or starts anything. Raises ParameterError."""
    for cfg in configs:
        if runner == "simulate":
            _refuse_graph_only(cfg)
        else:
            check_graph_run(cfg, single_process)
        check_memory(cfg, runner)
        if runner == "graph" and out_dir is not None:
            check_disk(cfg, out_dir)
    if runner == "graph":
        from .realtime_priority import fifo_prefix
        for cfg in configs:
            fifo_prefix(cfg.realtime_priority)
    if limit_curve is not None:
        check_limit_curve(limit_curve)
    if runner == "graph":
        for cfg in configs:
            check_realtime_fits(cfg)


def check_graph_run(cfg: Any, single_process: bool) -> None:
    """What a graph run cannot do: restart a process inside one process, a recorder it has not, or an
    external controller (a process it did not start), or start a span from a given loop state."""
    if cfg.steady.strip() == "exact":
        raise ParameterError("steady = 'exact' in the graph: the nodes (plant, lag-lead and skyhook controllers in "
                             "their own processes) cannot be set to a loop state in the middle of a run, so the "
                             "measured span cannot start from the repetitive state: expected scripts/simulate.py "
                             "(the numeric path: the same plant and laws in process), or steady 'lead-in SECONDS'")
    for f in cfg.faults:
        if f.get("kind") == "controller_restart" and f.get("controller") in cfg.external:
            raise ParameterError(f"a controller_restart fault of the {f.get('controller')} controller with external = "
                                 f"{cfg.external}: the orchestrator cannot kill and restart a process it did not "
                                 "start: expected the project's controller, or controller_silent for an external one")
    if single_process and any(f.get("kind") in RESTART_KINDS for f in cfg.faults):
        raise ParameterError("a controller_restart or recorder_restart fault kills and restarts a node's "
                             "process: expected one process per node (not --single-process)")
    if any(f.get("kind") == "recorder_restart" for f in cfg.faults) and not cfg.record:
        raise ParameterError("a recorder_restart fault needs the recorder (record: true)")
    if cfg.foxglove:   # an address the bridge cannot listen on is refused before anything starts
        from maglev_analysis.foxglove_bridge import BridgeError, probe_address
        try:
            probe_address(cfg.foxglove_host, cfg.foxglove_port)
        except BridgeError as err:
            raise ParameterError(str(err)) from None


def check_limit_curve(path: Path) -> None:
    """A --limit-curve file must exist and hold a limit curve (maglev_sim.ride_comfort.LimitCurve)."""
    from maglev_sim.ride_comfort import LimitCurve
    try:
        LimitCurve.load(path)
    except OSError as err:
        raise ParameterError(f"--limit-curve {path}: cannot read it ({err.strerror or err}): expected a CSV or YAML "
                             "limit curve (docs/conventions.md)") from None
    except (ValueError, UnicodeDecodeError) as err:
        raise ParameterError(f"--limit-curve {path}: not a limit curve: {err}") from None


def refuse_external(cfg: Any) -> None:
    """The numeric path calls the controllers in process: it has no DDS graph for an external controller."""
    if cfg.external:
        raise ParameterError(f"external = {cfg.external}: the numeric path (simulate.py, sweeps) calls the "
                             "controllers in process and has no DDS graph for an external controller: expected "
                             "run_graph.py --external, or the law as a plug-in (--primary-law / --secondary-law "
                             "module:Class, docs/control-laws.md)")


def _refuse_graph_only(cfg: Any) -> None:
    """simulate.py has no wall clock to pace and no DDS graph: the settings that need one."""
    refuse_external(cfg)
    if cfg.mode == "realtime":
        raise ParameterError("mode = 'realtime': the numeric path (simulate.py) has no wall clock to pace "
                             "against, it always runs lockstep: expected run_graph.py --mode realtime, or mode "
                             "lockstep")
    if cfg.realtime_priority:
        raise ParameterError(f"realtime_priority = {cfg.realtime_priority}: simulate.py starts no processes to "
                             "schedule: expected run_graph.py --realtime-priority, or 0")
    if cfg.foxglove:
        raise ParameterError("foxglove = true: the live Foxglove bridge watches the node graph (run_graph.py); "
                             "simulate.py has no DDS graph: expected run_graph.py --foxglove, or replay this "
                             "run's bag with scripts/view_bag.py")

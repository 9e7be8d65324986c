"""The numeric path: the graph's loop with the controller classes called in process.

``simulate(cfg)`` resolves the run exactly as the graph does (``node_parameters``: the
plant's and each controller's parameters), builds the plant and loop with
maglev_sim.plant_setup and the controllers with maglev_control.controller_setup, and drives
them with the graph's runner (maglev_sim.runner.LoopRunner, lockstep) through an in-process
port (maglev_numeric.in_process). It returns the arrays in memory (the /maglev/state
fields, the sensor channels, the loop status) and the loop summary; with ``bag`` it also
writes a rosbag2/MCAP bag with the graph's topics and layout (maglev_sim.loop_output), so
every tool that reads a graph run reads a simulated one. ``simulate_run(cfg, run_dir)``
writes a whole run directory (``bag/``, ``params.yaml``, ``summary.json``) like
``run_graph``.
"""
from __future__ import annotations

import gc
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from maglev_bringup.interrupts import deferred_signals, raise_if_signalled
from maglev_bringup.graph_config import RunConfig, node_parameters, write_parameter_file, write_run_config
from maglev_control.controller_setup import make_primary, make_secondary
from maglev_sim import topics
from maglev_sim.topics import NODE_NAMES
from maglev_sim.exit_codes import ExitCode
from maglev_sim.body_points import body_point_accelerations
from maglev_sim.loop import write_summary
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.pacing import Lockstep
from maglev_sim.plant_setup import build_loop, make_setup, parameter_spec
from maglev_sim.run_params import flatten
from maglev_sim.recording import DISK_CHECK_PERIOD, RecordingError, SafeBagWriter, free_disk_mb
from maglev_sim.runner import LoopRunner

from .bag_output import bulk_output
from .in_process import InProcessPort
from .run_arrays import SensorArrays, StateArrays


GC_THRESHOLD = 100_000   # allocations between first-generation collections during a run (see fewer_collections)


@dataclass
class SimulationResult:
    """A numeric run: arrays per completed step, the loop summary, the resolved parameters."""

    state: dict[str, np.ndarray]        # /maglev/state fields + 'step', 'time' (after each step); with pitch
                                        # also pitch, pitch_rate, body_acceleration_{centre,front,rear} per car
    sensors: dict[str, np.ndarray]      # sensor channels + 'step', 'time' (each step's sample)
    summary: dict[str, Any]
    parameters: dict[str, dict[str, Any]]
    bag_path: Path | None = None
    exit_code: int = 0


def plant_values(params: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The plant's parameter values as the node declares them: spec defaults + the file."""
    values = {name: default for name, default, _ in parameter_spec()}
    values.update({k: v for k, v in flatten(params[NODE_NAMES["plant"]]["ros__parameters"]).items() if k in values})
    return values


def simulate(cfg: RunConfig, bag: Path | None = None, progress: Callable[[int, int], None] | None = None,
             parameters: dict[str, dict[str, Any]] | None = None) -> SimulationResult:
    """Run ``cfg`` through the numeric loop (lockstep, no DDS).

    Args:
        cfg: the run (``cfg.mode`` is recorded; the numeric loop is always lockstep).
        bag: write a rosbag2/MCAP bag to this directory (must not exist).
        progress: called as progress(step, n_steps) every ~1 % of the run.
        parameters: resolved node parameters (default: ``node_parameters(cfg)``).
    Raises:
        ParameterError: bad settings. RecordingError: the bag cannot be written.
    """
    from threadpoolctl import threadpool_limits

    # the loop's linear algebra is on tiny matrices: BLAS threads only add synchronisation
    # (measured: 1.2x slower on an idle 2-core machine, up to 20x under load)
    with threadpool_limits(limits=1, user_api="blas"), fewer_collections(), deferred_signals():
        return _simulate(cfg, bag, progress, parameters)


@contextmanager
def fewer_collections(threshold: int = GC_THRESHOLD) -> Iterator[None]:
    """Run with the garbage collector's first generation collected every ``threshold``
    allocations instead of 700, then restore it. A step allocates a few acyclic objects
    (reference counting frees them) while about a thousand steps' records wait for their
    chunk (maglev_numeric.run_arrays): each default collection scans them for nothing
    (measured on the 2-DOF in memory: 1.38x the steps/s, docs/benchmarks.md)."""
    before = gc.get_threshold()
    gc.set_threshold(threshold, *before[1:])
    try:
        yield
    finally:
        gc.set_threshold(*before)


class DiskGuard:
    """The numeric path's disk guard (the recorder's in a graph): at most once per
    ``DISK_CHECK_PERIOD`` of wall time, the free space where the bag is written against
    ``min_free_disk_mb`` [MB]; below it the run stops between two steps with a ``disk_low``
    event naming both and exit code 7 (DISK_LOW), the bag complete and readable."""

    def __init__(self, bag: Path, min_free_mb: float) -> None:
        self.bag, self.min_free_mb = bag, min_free_mb
        self._next = 0.0

    def check(self, runner: LoopRunner) -> None:
        if self.min_free_mb <= 0 or time.monotonic() < self._next:
            return
        self._next = time.monotonic() + DISK_CHECK_PERIOD
        free = free_disk_mb(self.bag)
        if free < self.min_free_mb:
            runner.request_stop(ExitCode.DISK_LOW, "disk_low",
                                f"free disk space {free:.1f} MB at {self.bag} is below min_free_disk_mb = "
                                f"{self.min_free_mb:g} MB: the run is stopped before the disk fills "
                                f"(exit {int(ExitCode.DISK_LOW)})")


def _simulate(cfg: RunConfig, bag: Path | None, progress: Callable[[int, int], None] | None,
              parameters: dict[str, dict[str, Any]] | None) -> SimulationResult:
    from maglev_bringup.run_checks import refuse_external

    refuse_external(cfg)   # an external controller needs the DDS graph
    params = parameters or node_parameters(cfg, expect_recorder=False)
    setup = make_setup(plant_values(params))
    loop = build_loop(setup, on_event=None, clock=None)   # no wall clock: round trips and cycle times NaN
    plant = loop.plant
    n = setup.n_steps
    pitch = setup.consist.pitch
    state = StateArrays(plant.n_magnets, plant.n_cars, n, n_spans=plant.beam.n_spans if plant.beam is not None else 0,
                        period=plant.period, pitch=pitch)
    sensors = SensorArrays(n, plant.n_magnets, plant.n_cars, pitch=pitch)
    writer = output = None
    if bag is not None:
        messages = LoopMessages()
        writer = SafeBagWriter(bag, topics.recorded_topic_types(cfg.bag_layout, pitch), messages.typestore,
                               max_bytes=int(cfg.max_bag_size), max_duration=float(cfg.max_bag_duration))
        output = bulk_output(setup, writer, messages, NODE_NAMES["plant"], state, sensors, cfg.bag_layout)
        output.run_config(setup.run_config_document())
        loop.published = output.published   # run_finished names what the plant publishes (as the graph's)
    makers = {"primary": make_primary, "secondary": make_secondary}

    def make_controller(name: str):
        return makers[name](params[NODE_NAMES[name]]["ros__parameters"])
    guard = DiskGuard(bag, float(cfg.min_free_disk_mb)) if bag is not None else None

    def between_steps() -> None:
        raise_if_signalled()   # Ctrl-C stops the run between two steps
        if guard is not None:
            guard.check(runner)
    port = InProcessPort(make_controller, state, sensors, output,
                         {name: NODE_NAMES[name] for name in ("primary", "secondary")},
                         between_steps=between_steps)
    runner = LoopRunner(loop, port, Lockstep(setup.values["command_timeout"], synchronous=True),
                        progress=progress, progress_every=max(1, n // 100))
    port.attach(runner)
    steady = _steady_start(cfg, setup, plant, port)
    wall0 = time.monotonic()

    def result() -> SimulationResult:
        summary = loop.summary()
        summary["wall_time"] = time.monotonic() - wall0
        summary["steps_per_second"] = summary["steps"] / summary["wall_time"] if summary["wall_time"] > 0 else None
        summary["runner"] = "simulate"
        if steady is not None:
            summary["steady"] = steady.report
        arrays = state.trimmed()
        if pitch:   # each car body's acceleration at its centre and ends (maglev_sim.body_points)
            for name, acc in body_point_accelerations(arrays["secondary_velocity"], arrays["pitch_rate"],
                                                      setup.consist.body_length, plant.period).items():
                arrays[f"body_acceleration_{name}"] = acc
        return SimulationResult(arrays, sensors.trimmed(), summary, params,
                                bag_path=bag, exit_code=int(loop.exit_code or 0))
    try:
        runner.begin("numeric path, controllers in process")   # lockstep in process: the whole run
    except KeyboardInterrupt as err:   # Ctrl-C / SIGTERM: run_finished into the bag, the run so far kept
        runner.finish(ExitCode.INTERRUPTED)
        err.result = result()
        raise
    finally:
        if writer is not None:
            try:
                output.drain()   # what the last chunk holds (run_finished among it)
            finally:
                writer.close()
    return result()


def _steady_start(cfg: RunConfig, setup: Any, plant: Any, port: InProcessPort) -> Any:
    """``steady`` (maglev_bringup.steady_option): the measured span's start (maglev_numeric.steady),
    applied when the entry step's sample goes to the controllers (the loop's air-gap watch has
    seen the lead-in's state of that one sample), or None."""
    from maglev_bringup.steady_option import parse_steady

    mode = parse_steady(cfg.steady)
    if not mode.mode or plant.beam is None:
        return None
    from .steady import SteadyStart

    start = SteadyStart(mode, plant, port.controllers, setup.sensors.accelerometer, setup.sensors, setup.faults)
    k, send, sense, accelerometer = start.entry_step, port.send_sample, plant.sense, setup.sensors.accelerometer

    def send_sample(sample: Any) -> None:   # the entry's sample: taken again from the state set there
        if sample.step == k and start.apply():
            sample = sense(accelerometer)     # (ideal sensors: what the loop's read() returns)
        send(sample)
    port.send_sample = send_sample
    return start


def simulate_run(cfg: RunConfig, run_dir: Path, progress: Callable[[int, int], None] | None = None
                 ) -> SimulationResult:
    """A whole run directory like run_graph's: params.yaml, run_config.json, bag/, summary.json."""
    run_dir = Path(run_dir)
    if run_dir.exists() and any(run_dir.iterdir()):
        raise RecordingError(f"{run_dir} holds an earlier run already: not overwriting (expected a new or "
                             "empty run directory)")
    run_dir.mkdir(parents=True, exist_ok=True)
    bag = run_dir / "bag" if cfg.record else None
    summary_path = run_dir / "summary.json"
    params = node_parameters(cfg, bag_path=str(bag) if bag else "", summary_path=str(summary_path),
                             expect_recorder=False)
    write_parameter_file(run_dir / "params.yaml", params)
    write_run_config(run_dir / "run_config.json", cfg)
    try:
        result = simulate(cfg, bag=bag, progress=progress, parameters=params)
    except KeyboardInterrupt as err:   # the steps done so far are in the bag: their summary beside it
        if getattr(err, "result", None) is not None:
            write_summary(summary_path, err.result.summary)
        raise
    write_summary(summary_path, result.summary)
    if cfg.pitch:   # ride comfort at each car body's centre and ends (a graph run's from its bag: the same)
        from maglev_analysis.body_points import write_body_points
        write_body_points(run_dir / "body_points.json", cfg, result.state)
    return result


def run_one(cfg: RunConfig, run_dir: Path, args: Any = None) -> tuple[Path, Path | None]:
    """One numeric run for simulate.py (maglev_bringup.cli.run_and_report): progress every
    10 % on stderr; (summary path, bag path or None)."""
    import sys

    def progress(k: int, n: int) -> None:
        if k % max(1, n // 10) == 0:
            print(f"[simulate] progress {100 * k // n:3d} % (step {k} of {n})", file=sys.stderr)
    result = simulate_run(cfg, run_dir, progress=progress)
    return run_dir / "summary.json", result.bag_path

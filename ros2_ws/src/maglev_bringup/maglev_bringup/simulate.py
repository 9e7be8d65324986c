"""The numeric path: the same loop as the graph, with the controller classes called
directly, no DDS and no rclpy.

``simulate(cfg)`` resolves the run exactly as the graph does (``node_parameters``: the
plant's and each controller's parameters), builds the plant and loop with
maglev_sim.plant_setup and the controllers with maglev_control.controller_setup, and runs
read / update / write in lockstep. It returns the arrays in memory (the /maglev/state
fields, the sensor channels, the loop status) and the loop summary; with ``bag`` it also
writes a rosbag2/MCAP bag with the graph's topics and layout, so every tool that reads a
graph run reads a simulated one. ``simulate_run(cfg, run_dir)`` writes a whole run
directory (``bag/``, ``params.yaml``, ``summary.json``) like ``run_graph``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from maglev_control.controller_setup import make_primary, make_secondary
from maglev_control.controllers import SensorSampleError
from maglev_sim import topics
from maglev_sim.loop import CHANNELS, ERROR, ControlLoop, Recorder, SensorSample, StepRecord, write_summary
from maglev_sim.plant_setup import build_loop, flatten, make_setup, parameter_spec
from maglev_sim.recording import RecordingError
from maglev_sim.step_batch import StepBatcher, as_numpy, stamp_parts

from . import fast_numeric
from .graph_config import NODE_NAMES, RunConfig, node_parameters, write_parameter_file


@dataclass
class SimulationResult:
    """A numeric run: arrays per completed step, the loop summary, the resolved parameters."""

    state: dict[str, np.ndarray]        # /maglev/state fields + 'step', 'time' (after each step)
    sensors: dict[str, np.ndarray]      # sensor channels + 'step', 'time' (each step's sample)
    summary: dict[str, Any]
    parameters: dict[str, dict[str, Any]]
    bag_path: Path | None = None
    exit_code: int = 0


@dataclass
class _SensorLog:
    n_steps: int
    n_magnets: int
    n_cars: int
    arrays: dict[str, np.ndarray] = field(init=False)
    count: int = 0

    def __post_init__(self) -> None:
        n, m, c = self.n_steps, self.n_magnets, self.n_cars
        self.arrays = {"step": np.zeros(n, dtype=np.int64), "time": np.zeros(n),
                       "air_gap": np.zeros((n, m)), "magnet_acceleration": np.zeros((n, m)),
                       "body_acceleration": np.zeros((n, c)), "guideway_deflection": np.zeros((n, m))}

    def add(self, s: SensorSample) -> None:
        i = self.count
        a = self.arrays
        a["step"][i], a["time"][i] = s.step, s.time
        a["air_gap"][i] = s.air_gap
        a["magnet_acceleration"][i] = s.magnet_acceleration
        a["body_acceleration"][i] = s.body_acceleration
        a["guideway_deflection"][i] = s.guideway_deflection
        self.count += 1

    def trimmed(self) -> dict[str, np.ndarray]:
        return {k: v[:self.count] for k, v in self.arrays.items()}


FAST_BACKOFF_STEPS = 64   # steps the general loop runs before the fast path tries again after a hand-over at once


def plant_values(params: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The plant's parameter values as the node declares them: spec defaults + the file."""
    values = {name: default for name, default, _ in parameter_spec()}
    values.update({k: v for k, v in flatten(params[NODE_NAMES["plant"]]["ros__parameters"]).items() if k in values})
    return values


def simulate(cfg: RunConfig, bag: Path | None = None, progress: Callable[[int, int], None] | None = None,
             parameters: dict[str, dict[str, Any]] | None = None, fast: bool = True) -> SimulationResult:
    """Run ``cfg`` through the numeric loop (lockstep, no DDS).

    Args:
        cfg: the run (``cfg.mode`` is recorded; the numeric loop is always lockstep).
        bag: write a rosbag2/MCAP bag to this directory (must not exist).
        progress: called as progress(step, n_steps) every ~1 % of the run.
        parameters: resolved node parameters (default: ``node_parameters(cfg)``).
        fast: let the 2-DOF fast path (maglev_bringup.fast_numeric) run the steps it
            applies to; False runs every step through the general loop (same result,
            bit for bit; tests compare the two).
    Raises:
        ParameterError: bad settings. RecordingError: the bag cannot be written.
    """
    from threadpoolctl import threadpool_limits

    # the loop's linear algebra is on tiny matrices: BLAS threads only add synchronisation
    # (measured: 1.2x slower on an idle 2-core machine, up to 20x under load)
    with threadpool_limits(limits=1, user_api="blas"):
        return _simulate(cfg, bag, progress, parameters, fast)


def _simulate(cfg: RunConfig, bag: Path | None, progress: Callable[[int, int], None] | None,
              parameters: dict[str, dict[str, Any]] | None, fast: bool) -> SimulationResult:
    params = parameters or node_parameters(cfg, expect_recorder=False)
    setup = make_setup(plant_values(params))
    loop = build_loop(setup, on_event=None, clock=_nan_clock)
    writer = None
    if bag is not None:
        c = setup.consist
        batcher = StepBatcher(setup.values["batch_steps"], loop.plant.period, c.n_magnets, c.n_cars,
                              setup.guideway.flexible)
        writer = _BagOut(bag, setup.run_config_fields(), params, setup.values["clock_every"], batcher)
        loop.on_event = writer.event
        loop.published = writer.published   # run_finished names what the bag holds
        loop.before_finish = writer.flush    # the last, partial batch first (as the plant node)
    controllers = {"primary": make_primary(params[NODE_NAMES["primary"]]["ros__parameters"]),
                   "secondary": make_secondary(params[NODE_NAMES["secondary"]]["ros__parameters"])}
    plant = loop.plant
    n = setup.n_steps
    rec = Recorder(plant.n_magnets, plant.n_cars, n, n_spans=plant.beam.n_spans if plant.beam is not None else 0)
    sensors = _SensorLog(n, plant.n_magnets, plant.n_cars)
    every = max(1, n // 100)
    wall0 = time.monotonic()
    try:
        loop.start()
        fast = fast and fast_numeric.eligible(loop, controllers["primary"], controllers["secondary"], writer is not None)
        fast_from = 0   # the fast path takes over again from this step (after the general loop did one)
        while not loop.done:
            if fast and plant.step_index >= fast_from and fast_numeric.resumable(loop):
                k0 = plant.step_index
                k = fast_numeric.run(loop, controllers["primary"], controllers["secondary"], rec, sensors, progress)
                # the step it handed over is the general loop's; if it handed over at once, back off
                fast_from = k + 1 if k > k0 else k + FAST_BACKOFF_STEPS
                if loop.done:
                    break
            for action, name in loop.faults.restarts(plant.step_index) if loop.faults else ():
                if action == "start" and name in controllers:   # a restarted controller starts from scratch
                    controllers[name] = (make_primary if name == "primary" else make_secondary)(
                        params[NODE_NAMES[name]]["ros__parameters"])
            sample = loop.read()
            if loop.finished:
                break
            if sample is not None:
                sensors.add(sample)
                if writer:
                    writer.sample(sample)
                for name in CHANNELS:
                    try:
                        force = controllers[name].answer(sample)
                    except SensorSampleError as err:
                        loop.event(ERROR, "sensor_sample_rejected", f"{name}: sensor sample of step {sample.step} "
                                                                    f"unusable: {err}")
                        loop.hear(name, sample.step)   # as the plant node hears the controller's event
                        continue
                    loop.offer(name, sample.step, force, math.nan)
                    if writer:
                        writer.command(name, sample, force)
            late = not loop.ready()  # a controller could not answer: counted fallback, as in the graph
            why = "the numeric loop's step" if sample is not None else "its step (no sensor sample was sent)"
            step: StepRecord | None = loop.write(timed_out=late, timeout_text=why)
            if step is None:
                break
            rec.add(step, plant.time)
            if writer:
                writer.record(step, plant.period)
            if progress and plant.step_index % every == 0:
                progress(plant.step_index, n)
        loop.finish(loop.exit_code or 0)
    finally:
        if writer:
            writer.close(loop)
    summary = loop.summary()
    summary["wall_time"] = time.monotonic() - wall0
    summary["steps_per_second"] = summary["steps"] / summary["wall_time"] if summary["wall_time"] > 0 else None
    summary["runner"] = "simulate"
    return SimulationResult(rec.trimmed(), sensors.trimmed(), summary, params,
                            bag_path=bag, exit_code=int(loop.exit_code or 0))


def _nan_clock() -> float:
    """The numeric loop has no wall-clock round trips: every cycle time is NaN."""
    return math.nan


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
    (run_dir / "run_config.json").write_text(json.dumps(cfg.as_dict(), indent=2), encoding="utf-8")
    result = simulate(cfg, bag=bag, progress=progress, parameters=params)
    write_summary(summary_path, result.summary)
    return result


class _BagOut:
    """The graph's topics, serialised with rosbags, into a SafeBagWriter (recorder layout)."""

    def __init__(self, path: Path, plant_fields: dict[str, Any], params: dict[str, dict[str, Any]],
                 clock_every: int, batcher: StepBatcher) -> None:
        from maglev_sim.msg_types import maglev_typestore
        from maglev_sim.recording import SafeBagWriter

        self.store = maglev_typestore()
        t = self.store.types
        self._Time, self._Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
        self._Sensors, self._Command = t["maglev_msgs/msg/SuspensionSensors"], t["maglev_msgs/msg/ActuatorCommand"]
        self._State, self._Status = t["maglev_msgs/msg/PlantStateBatch"], t["maglev_msgs/msg/LoopStatusBatch"]
        self._Event, self._Clock = t["maglev_msgs/msg/RunEvent"], t["rosgraph_msgs/msg/Clock"]
        self._String = t["std_msgs/msg/String"]
        self._Guideway = t["maglev_msgs/msg/GuidewayState"]
        self.writer = SafeBagWriter(path, topics.TOPIC_TYPES, self.store)
        self.published = {topics.SENSORS: 0, topics.STATE_BATCH: 0, topics.LOOP_STATUS_BATCH: 0}
        self.guideway = plant_fields["guideway"]
        self.clock_every = clock_every   # /clock on every clock_every-th sample, as the plant node
        self.batcher = batcher           # the plant node's batches of state and loop status
        if self.guideway["kind"] != "rigid":
            self.published[topics.GUIDEWAY] = 0
        cfg = json.loads(params[NODE_NAMES["plant"]]["ros__parameters"]["run_config"])
        cfg.update(plant_fields)
        cfg.setdefault("primary_control", None)
        cfg.setdefault("secondary_control", None)
        self._put(topics.RUN_CONFIG, 0, self._String(data=json.dumps(cfg)))

    def _stamp(self, t: float):
        sec, nanosec = stamp_parts(t)
        return self._Time(sec=sec, nanosec=nanosec)

    @staticmethod
    def _ns(stamp) -> int:
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    def _put(self, topic: str, t_ns: int, msg: Any) -> None:
        self.writer.write(topic, t_ns, self.store.serialize_cdr(msg, topics.TOPIC_TYPES[topic]))

    def event(self, ev) -> None:
        stamp = self._stamp(ev.time)
        self._put(topics.EVENTS, self._ns(stamp), self._Event(
            header=self._Header(stamp=stamp, frame_id=""), step=ev.step, level=ev.level,
            source=NODE_NAMES["plant"], code=ev.code, detail=ev.detail))

    def sample(self, s: SensorSample) -> None:
        stamp = self._stamp(s.time)
        ns = self._ns(stamp)
        self._put(topics.SENSORS, ns, self._Sensors(
            header=self._Header(stamp=stamp, frame_id=""), step=s.step, air_gap=s.air_gap,
            magnet_acceleration=s.magnet_acceleration, body_acceleration=s.body_acceleration,
            guideway_deflection=s.guideway_deflection))
        self.published[topics.SENSORS] += 1
        if s.step % self.clock_every == 0:
            self._put(topics.CLOCK, ns, self._Clock(clock=stamp))

    def command(self, channel: str, s: SensorSample, force: np.ndarray) -> None:
        stamp = self._stamp(s.time)
        topic = topics.PRIMARY_COMMAND if channel == "primary" else topics.SECONDARY_COMMAND
        self._put(topic, self._ns(stamp), self._Command(
            header=self._Header(stamp=stamp, frame_id=NODE_NAMES[channel]), step=s.step,
            force=np.asarray(force, dtype=np.float64)))

    def record(self, r: StepRecord, period: float) -> None:
        if self.batcher.add(r):
            self.flush()
        g = r.guideway
        if g is not None:
            stamp = self._stamp((r.step + 1) * period)
            self._put(topics.GUIDEWAY, self._ns(stamp), self._Guideway(
                header=self._Header(stamp=stamp, frame_id=""), step=r.step + 1, n_spans=g.midspan.size,
                n_modes=g.modal.shape[1], span_length=float(self.guideway["beam"]["span_length"]),
                front_position=g.front_position, loaded_spans=g.spans.astype(np.uint32), midspan_deflection=g.midspan,
                modal_beams=g.beams.astype(np.uint32), modal_amplitude=g.modal.ravel()))
            self.published[topics.GUIDEWAY] += 1

    def flush(self) -> None:
        """Write the waiting rows as one state and one loop-status batch (as the plant node)."""
        if not len(self.batcher):
            return
        state, status = (as_numpy(f) for f in self.batcher.take())
        for topic, cls, fields, extra in ((topics.LOOP_STATUS_BATCH, self._Status, status, {}),
                                          (topics.STATE_BATCH, self._State, state, self.batcher.widths)):
            stamp = self._Time(sec=int(fields["stamp_sec"][-1]), nanosec=int(fields["stamp_nanosec"][-1]))
            if topic == topics.STATE_BATCH:
                empty_f, empty_u = np.zeros(0), np.zeros(0, dtype=np.uint32)
                fields = {"beam_deflection": empty_f, "loaded_span_count": empty_u, "loaded_spans": empty_u,
                          "midspan_deflection": empty_f, **fields}
            self._put(topic, self._ns(stamp), cls(header=self._Header(stamp=stamp, frame_id=""), **extra, **fields))
            self.published[topic] += 1

    def close(self, loop: ControlLoop) -> None:
        self.writer.close()

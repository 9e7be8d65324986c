"""What the study keeps of one numeric-path run (``Run``: arrays per step), from a
``simulate`` result on a worker or from the arrays a point stored, and one crossing run
directly in this process (``run_point``, for the tests and the static check)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate

from .configs import SETTLE_AFTER_EXIT


@dataclass
class Run:
    """What the study keeps of one numeric-path run (arrays per step)."""

    key: str
    cfg: RunConfig
    speed: float
    period: float
    t_state: np.ndarray          # [s] after each step
    front: np.ndarray            # [m] front magnet position after each step
    midspan: np.ndarray          # [m] (steps, spans), up +
    t_acc: np.ndarray            # [s] centre of each accelerometer period
    x_acc: np.ndarray            # [m] front position at t_acc
    body_acc: np.ndarray         # [m/s^2] (steps, cars), mean over each period
    magnet_acc: np.ndarray       # [m/s^2] (steps, magnets)
    offsets: np.ndarray          # [m] magnet offsets behind the front magnet
    wall_time: float
    steps: int
    window: tuple[float, float] | None = None   # [s] steady-state window (table1 steady runs)
    min_air_gap: float = math.nan                # [m] smallest air gap of the run (nominal 10 mm)
    touchdown_steps: int = 0                     # steps with a negative air gap (the study has no gap)

    @property
    def span_length(self) -> float:
        return self.cfg.beam().span_length


def run_point(key: str, cfg: RunConfig, window: tuple[float, float] | None = None) -> Run:
    """One crossing through the numeric path, directly in this process (raises RuntimeError
    if the loop failed). The study itself runs its points through the sweep (study_point)."""
    t0 = time.monotonic()
    res = simulate(cfg)
    wall = time.monotonic() - t0
    if res.exit_code:
        raise RuntimeError(f"{key}: the numeric loop exited with code {res.exit_code}: "
                           f"{[e.get('detail') for e in res.summary.get('events', [])][-3:]}")
    return run_from_result(key, cfg, res, wall, window)


RUN_ARRAYS = ("t_state", "front", "midspan", "t_acc", "x_acc", "body_acc", "magnet_acc")


def run_from_result(key: str, cfg: RunConfig, res, wall: float, window: tuple[float, float] | None = None) -> Run:
    """The study's view of a numeric-path result (``simulate``'s SimulationResult)."""
    s, sens = res.state, res.sensors
    period = cfg.control_period
    speed = cfg.vehicle_speed()
    t_acc = sens["time"] - 0.5 * period
    return Run(key=key, cfg=cfg, speed=speed, period=period, t_state=s["time"], front=s["front_position"],
               midspan=s["midspan_deflection_all"], t_acc=t_acc, x_acc=speed * (t_acc - cfg.start_time),
               body_acc=sens["body_acceleration"], magnet_acc=sens["magnet_acceleration"],
               offsets=cfg.consist().magnet_offsets.copy(), wall_time=wall, steps=int(res.summary["steps"]),
               window=window, min_air_gap=float(res.summary["air_gap"]["min"]),
               touchdown_steps=int(res.summary["air_gap"].get("touchdown_steps", 0)))


def run_from_arrays(key: str, cfg: RunConfig, arrays: dict[str, np.ndarray], rec: dict[str, Any],
                    window: tuple[float, float] | None) -> Run:
    """A Run rebuilt on the client from a point's stored arrays (for the figures)."""
    ex = rec["extra"]
    return Run(key=key, cfg=cfg, speed=cfg.vehicle_speed(), period=cfg.control_period,
               offsets=cfg.consist().magnet_offsets.copy(), wall_time=float(rec.get("wall_time_s") or 0.0),
               steps=int(ex["steps"]), window=window, min_air_gap=float(ex["min_air_gap"]),
               touchdown_steps=int(ex["touchdown_steps"]), **{k: arrays[k] for k in RUN_ARRAYS})


def crossed_spans(run: Run) -> np.ndarray:
    """Spans the last magnet had left (by SETTLE_AFTER_EXIT / 2 s) when the run ended (>= 1 span)."""
    length = run.span_length
    tail = run.front[-1] - run.offsets.max() - 0.5 * SETTLE_AFTER_EXIT * run.speed
    n = int(min(run.midspan.shape[1], max(1, math.floor(tail / length))))
    return np.arange(n)

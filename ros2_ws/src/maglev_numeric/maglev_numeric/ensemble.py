"""Ensembles: many 2-DOF runs of one structure stepped together as lanes of numpy arrays.

A sweep's points often differ only in values (speed, gains, masses, roughness seed) and
share a structure: one car on one magnet, a rigid guideway, ideal actuators and sensors,
the laws on floats (``ScalarPlant``, ``ScalarPrimaryController``,
``ScalarSecondaryController``), the same number of steps and control period. Stepping
``L`` of them one after the other pays the loop's per-step Python cost ``L`` times; here
they run as ``L`` lanes of one loop:

- :class:`LanePlant` holds the ``L`` lane plants' matrices and guideway-input blocks as
  arrays with one column per lane and performs ``affine4`` and the outputs of
  ``ScalarPlant`` element-wise, in the same order of operations, so every lane's
  numbers are bit-identical to its single run;
- :class:`LanePrimary` / :class:`LaneSkyhook` do the same for the two laws;
- the loop is the one loop: ``ControlLoop`` with its command gates, driven by the
  ``LoopRunner`` through the numeric path's ``InProcessPort``. A lane is one "magnet" of
  the ensemble's channel vectors.

The loop's rules act on the ensemble as a whole (one command vector per channel per step),
so an ensemble counts as a set of single runs only while nothing happens that a single
run would handle on its own: an ensemble whose loop reports anything but clean steps
(a rejected, late or fallback command, a rejected sample, a divergence, a touchdown, an
error event) is dropped and its points run one by one (``simulate_ensemble`` does it),
so every result is what ``simulate`` gives for that point. Per lane, the arrays are the
lane's columns and the loop summary is the ensemble's with that lane's air-gap statistics
(its minimum and the steps below the limit, counted from its own samples as the loop
counts them) and ``ensemble`` = {lanes, lane}.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from maglev_bringup.graph_config import RunConfig, node_parameters
from maglev_control.controller_setup import make_primary, make_secondary
from maglev_control.controllers import ScalarPrimaryController, ScalarSecondaryController, SensorSampleError
from maglev_sim.loop import DIVERGED_GAPS, ControlLoop, LoopSettings
from maglev_sim.pacing import Lockstep
from maglev_sim.plant import BLOCK_STEPS, PlantTruth, SensorSample
from maglev_sim.plant_scalar import ScalarPlant
from maglev_sim.plant_setup import build_loop, make_setup
from maglev_sim.runner import LoopRunner
from maglev_sim.sensors import SensorModel
from maglev_sim.topics import NODE_NAMES

from .in_process import InProcessPort
from .run_arrays import SensorArrays, StateArrays
from .simulate import SimulationResult, fewer_collections, plant_values, simulate

#: events of a clean ensemble (anything else: its points run one by one)
CLEAN_EVENTS = frozenset({"run_started", "run_finished", "air_gap_violation"})
_new = tuple.__new__


@dataclass
class Lane:
    """One point of an ensemble as the numeric path builds it."""

    cfg: RunConfig
    params: dict[str, dict[str, Any]]
    loop: ControlLoop                       # its own loop (the ensemble takes its plant and settings)
    primary: Any
    secondary: Any

    @property
    def plant(self) -> Any:
        return self.loop.plant

    def fits(self) -> bool:
        """The lane can be a lane: the 2-DOF on floats, both laws on floats, no faults."""
        return (type(self.plant) is ScalarPlant and type(self.primary) is ScalarPrimaryController
                and type(self.secondary) is ScalarSecondaryController and not self.loop.has_faults
                and self.loop.settings.accelerometer == "mean")

    def structure(self) -> tuple:
        """What every lane of one ensemble shares."""
        s, p = self.loop.settings, self.plant
        return (s.n_steps, p.period, p.nominal_air_gap, s.min_air_gap, s.dead_after, s.touchdown,
                self.primary.config.control_period, self.secondary.config.control_period)


def build_lane(cfg: RunConfig) -> Lane:
    """The point's plant, loop and controllers, as ``simulate`` builds them."""
    params = node_parameters(cfg, expect_recorder=False)
    loop = build_loop(make_setup(plant_values(params)), on_event=None, clock=None)
    return Lane(cfg, params, loop, make_primary(params[NODE_NAMES["primary"]]["ros__parameters"]),
                make_secondary(params[NODE_NAMES["secondary"]]["ros__parameters"]))


class _LaneConsist:
    """The consist facts the loop reads, for an ensemble of ``n`` one-magnet cars."""

    def __init__(self, n: int) -> None:
        self.n_magnets = self.n_cars = n
        self.magnets_per_car = 1

    @staticmethod
    def magnet_label(j: int) -> str:
        return f"lane {j}"


class LanePlant:
    """``L`` ScalarPlants as the columns of arrays (the Plant interface the loop uses)."""

    beam = None
    scalar = False

    def __init__(self, plants: Sequence[ScalarPlant]) -> None:
        self.plants = list(plants)
        p0 = self.plants[0]
        self.period, self.nominal_air_gap = p0.period, p0.nominal_air_gap
        n = len(self.plants)
        self.n_magnets = self.n_cars = n
        self.consist = _LaneConsist(n)
        self._phi = np.array([p._phi4 for p in self.plants]).transpose(1, 2, 0).copy()   # (4, 4, L)
        self._gf = np.array([p._gf4 for p in self.plants]).transpose(1, 2, 0).copy()     # (4, 2, L)
        self.x = np.zeros((4, n))                       # y_p, y_s, v_p, v_s of every lane
        self._vp_prev = self._vs_prev = np.zeros(n)
        self.f_p = self.f_s = self.f_p_cmd = self.f_s_cmd = np.zeros(n)
        self.step_index = 0
        self._start = -2 * BLOCK_STEPS
        self._refresh()

    @property
    def time(self) -> float:
        return self.step_index * self.period

    def _refresh(self) -> None:
        """This step's guideway-input rows (a new block every BLOCK_STEPS steps) and outputs."""
        k = self.step_index
        if not (self._start <= k < self._start + BLOCK_STEPS):
            blocks = [p.input_block(k) for p in self.plants]
            self._start = blocks[0][0]
            assert all(start == self._start for start, _ in blocks)
            self._yi = np.stack([b["y_i"][:, 0] for _, b in blocks], axis=1)          # (B, L)
            self._dyi = np.stack([b["dy_i"][:, 0] for _, b in blocks], axis=1)
            self._out = np.stack([b["out_u"][:, :4] for _, b in blocks], axis=2)      # (B, 4, L)
            self._xu = np.stack([b["x_u"] for _, b in blocks], axis=2)                # (B, 4, L)
        r = self._r = k - self._start
        self._o = self.x + self._out[r]              # y_p, y_s, v_p, v_s (ScalarPlant._refresh's sums)

    def sense(self, accelerometer: str = "mean") -> SensorSample:
        o, y_i, T, k = self._o, self._yi[self._r], self.period, self.step_index
        return _new(SensorSample, (k, k * T, self.nominal_air_gap + o[0] - y_i, (o[2] - self._vp_prev) / T,
                                   (o[3] - self._vs_prev) / T, y_i, None))

    def truth(self) -> PlantTruth:
        o, r = self._o, self._r
        return _new(PlantTruth, (self._yi[r], self._dyi[r], o[0], o[2], o[1], o[3], self.f_p, self.f_s, None, None, None))

    def channel(self, name: str) -> np.ndarray:
        """y_p, y_s, v_p, v_s of every lane now (the loop's divergence report reads y_p)."""
        return self._o[("y_p", "y_s", "v_p", "v_s").index(name)]

    def max_displacement(self) -> float:
        return float(np.abs(self.x[:2]).max())

    def guideway_snapshot(self) -> None:
        return None

    def advance(self, f_p: np.ndarray, f_s: np.ndarray) -> None:
        """One period with these forces per lane [N] (``affine4`` per lane, element-wise)."""
        f_p, f_s = np.asarray(f_p, dtype=float), np.asarray(f_s, dtype=float)
        if not (np.isfinite(f_p).all() and np.isfinite(f_s).all()):
            raise FloatingPointError(f"non-finite force command while advancing to step {self.step_index + 1}")
        phi, g, x = self._phi, self._gf, self.x
        self._vp_prev, self._vs_prev = self._o[2], self._o[3]
        new = phi[:, 0] * x[0]                      # row i: a_i0 x0 + a_i1 x1 + a_i2 x2 + a_i3 x3 + u_i + g f_p + h f_s
        new += phi[:, 1] * x[1]
        new += phi[:, 2] * x[2]
        new += phi[:, 3] * x[3]
        new += self._xu[self._r]
        new += g[:, 0] * f_p
        new += g[:, 1] * f_s
        if not np.isfinite(new).all():
            raise FloatingPointError(f"plant state is not finite at step {self.step_index + 1}")
        self.x = new
        self.f_p = self.f_p_cmd = f_p
        self.f_s = self.f_s_cmd = f_s
        self.step_index += 1
        self._refresh()


class LanePrimary:
    """``ScalarPrimaryController`` per lane (gap/guideway estimate, the lag-lead), element-wise."""

    def __init__(self, laws: Sequence[ScalarPrimaryController]) -> None:
        coeffs = np.array([law.filter.coefficients for law in laws])
        self._b0, self._b1, self._a1 = coeffs[:, 0].copy(), coeffs[:, 1].copy(), coeffs[:, 2].copy()
        self._g0 = np.array([law.config.nominal_air_gap for law in laws])
        self._y_prev = self._u_prev = np.zeros(len(laws))

    def answer(self, sample: Any) -> np.ndarray:
        gap, guide = sample.air_gap, sample.guideway_deflection
        if not (np.isfinite(gap).all() and np.isfinite(sample.magnet_acceleration).all()
                and np.isfinite(guide).all()):
            raise SensorSampleError("a lane's sample contains NaN/Inf")
        y = gap - self._g0 + guide
        u = self._b0 * y + self._b1 * self._y_prev - self._a1 * self._u_prev
        self._y_prev, self._u_prev = y, u
        return -u


class LaneSkyhook:
    """``ScalarSecondaryController`` per lane (rectangular integrator, skyhook, the
    semi-active clip where the lane's law has it), element-wise."""

    def __init__(self, laws: Sequence[ScalarSecondaryController]) -> None:
        n = len(laws)
        self._leak = np.array([law.body_velocity.leak for law in laws])
        self._dt = np.array([law.body_velocity.dt for law in laws])
        self._c = np.array([law.config.law.skyhook_damping for law in laws])
        self._semi = np.array([law.config.semi_active for law in laws])
        self._any_semi = bool(self._semi.any())
        self._g0 = np.array([law.config.nominal_air_gap for law in laws])
        self._period = np.array([law.config.control_period for law in laws])
        self._v = np.zeros(n)
        self._yp_prev: np.ndarray | None = None

    def answer(self, sample: Any) -> np.ndarray:
        acc = sample.body_acceleration
        if not np.isfinite(acc).all():
            raise SensorSampleError("a lane's body acceleration contains NaN/Inf")
        v = self._v = self._leak * self._v + self._dt * acc
        force = -self._c * v
        if self._any_semi:
            gap, guide = sample.air_gap, sample.guideway_deflection
            if not (np.isfinite(gap).all() and np.isfinite(guide).all()):
                raise SensorSampleError("a lane's air gap or guideway deflection contains NaN/Inf")
            y_p = gap - self._g0 + guide
            v_p = np.zeros_like(y_p) if self._yp_prev is None else (y_p - self._yp_prev) / self._period
            self._yp_prev = y_p
            passive = ~(force * (v - v_p) < 0.0)   # the damper cannot push: no force (clip_semi_active)
            force = np.where(self._semi & passive, 0.0, force)
        return force


def group_lanes(lanes: Sequence[Lane]) -> tuple[list[list[int]], list[int]]:
    """(groups of lane indices sharing a structure, indices that run alone)."""
    groups: dict[tuple, list[int]] = {}
    alone: list[int] = []
    for i, lane in enumerate(lanes):
        if lane.fits():
            groups.setdefault(lane.structure(), []).append(i)
        else:
            alone.append(i)
    multi = [g for g in groups.values() if len(g) > 1]
    alone += [g[0] for g in groups.values() if len(g) == 1]
    return multi, sorted(alone)


def run_lanes(lanes: Sequence[Lane]) -> list[SimulationResult] | None:
    """Lanes of one structure through the one loop; None when the ensemble was not clean."""
    return run_lanes_or_culprits(lanes)[0]


def run_lanes_or_culprits(lanes: Sequence[Lane]) -> tuple[list[SimulationResult] | None, list[int]]:
    """(the lanes' results, []) of a clean ensemble; else (None, the lanes whose own numbers
    show why: not finite, beyond the divergence bound or below a zero air gap; may be empty)."""
    from threadpoolctl import threadpool_limits

    l0 = lanes[0]
    n = len(lanes)
    plant = LanePlant([lane.plant for lane in lanes])
    s0 = l0.loop.settings
    settings = LoopSettings(n_steps=s0.n_steps, mode="lockstep", design="ensemble", min_air_gap=s0.min_air_gap,
                            dead_after=s0.dead_after, accelerometer="mean", faults=[], touchdown=s0.touchdown)
    loop = ControlLoop(plant, SensorModel(l0.loop.sensors.config), settings, on_event=None, clock=None)
    laws = {"primary": lambda: LanePrimary([lane.primary for lane in lanes]),
            "secondary": lambda: LaneSkyhook([lane.secondary for lane in lanes])}
    state = StateArrays(n, n, s0.n_steps, period=plant.period)
    sensors = SensorArrays(s0.n_steps, n, n)
    port = InProcessPort(lambda name: laws[name](), state, sensors, None,
                         {name: NODE_NAMES[name] for name in ("primary", "secondary")})
    runner = LoopRunner(loop, port, Lockstep(synchronous=True))
    port.attach(runner)
    wall0 = time.monotonic()
    with threadpool_limits(limits=1, user_api="blas"), fewer_collections(), np.errstate(all="ignore"):
        runner.begin("numeric path, an ensemble of lanes")
    wall = time.monotonic() - wall0
    summary = loop.summary()
    st, se = state.trimmed(), sensors.trimmed()
    if not _clean(summary):
        return None, _culprits(st, se, DIVERGED_GAPS * plant.nominal_air_gap, plant.nominal_air_gap)
    return [_lane_result(lane, i, n, st, se, summary, wall) for i, lane in enumerate(lanes)], []


def _culprits(state: dict[str, np.ndarray], sensors: dict[str, np.ndarray], bound: float,
              nominal_air_gap: float) -> list[int]:
    """Lanes with a non-finite value, a displacement beyond ``bound`` [m] or a negative air
    gap (in a sample, or in the state after a step: the sample of a touchdown is not sent)."""
    y_p, y_i = state["primary_displacement"], state["guideway_displacement"]
    bad = np.zeros(y_p.shape[1], dtype=bool)
    with np.errstate(all="ignore"):
        for a in (y_p, state["secondary_displacement"]):
            bad |= ~np.isfinite(a).all(axis=0) | (np.abs(np.nan_to_num(a)) > bound).any(axis=0)
        for gap in (sensors["air_gap"], nominal_air_gap + y_p - y_i):
            bad |= ~np.isfinite(gap).all(axis=0) | (np.nan_to_num(gap, nan=1.0) < 0.0).any(axis=0)
    return [int(j) for j in np.flatnonzero(bad)]


def _clean(summary: dict[str, Any]) -> bool:
    """Every step of every channel accepted, the run complete, no event a lane would own."""
    if summary["exit_code"] or summary["steps"] != summary["steps_planned"] or summary["no_sample_steps"]:
        return False
    if any(e["code"] not in CLEAN_EVENTS for e in summary["events"]):
        return False
    return all(c["accepted"] == summary["steps"] and not (c["late"] or c["rejected"] or c["stale"] or c["duplicates"]
                                                         or c["fallback_steps"] or c["deaths"])
               for c in summary["commands"].values())


def _columns(arrays: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
    """Lane i's columns (an (n, L) array's column i as (n, 1)); per-step vectors as they are."""
    return {k: (v[:, i:i + 1].copy() if v.ndim == 2 else v.copy()) for k, v in arrays.items()}


def _lane_result(lane: Lane, i: int, n: int, state: dict[str, np.ndarray], sensors: dict[str, np.ndarray],
                 summary: dict[str, Any], wall: float) -> SimulationResult:
    st, se = _columns(state, i), _columns(sensors, i)
    gaps = se["air_gap"][:, 0]
    limit = lane.loop.settings.min_air_gap
    s = dict(summary)
    s.update(design=lane.loop.settings.design, wall_time=wall / n, runner="simulate", ensemble={"lanes": n, "lane": i},
             consist={"n_cars": 1, "n_magnets": 1, "magnets_per_car": 1}, events=[],
             air_gap={**summary["air_gap"], "min": float(gaps.min()) if gaps.size else math.inf,
                      "steps_below_limit": int(np.count_nonzero(gaps < limit)),
                      "touchdown_steps": int(np.count_nonzero(gaps < 0.0))})
    s["steps_per_second"] = s["steps"] / s["wall_time"] if s["wall_time"] > 0 else None
    return SimulationResult(st, se, s, lane.params, exit_code=0)


def simulate_ensemble(cfgs: Sequence[RunConfig], max_lanes: int = 256) -> list[SimulationResult]:
    """``simulate(cfg)`` of every config, the ones of one structure stepped together.

    Results come in the order of ``cfgs``; a config that cannot be a lane, and every point
    of an ensemble that was not clean, is simulated alone.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):   # tiny matrices (see simulate)
        lanes = [build_lane(cfg) for cfg in cfgs]
    results: list[SimulationResult | None] = [None] * len(cfgs)
    groups, alone = group_lanes(lanes)

    def run_group(part: list[int]) -> None:
        """An ensemble of ``part``; not clean: without its culprits, else in halves, else alone."""
        out, culprits = run_lanes_or_culprits([lanes[j] for j in part])
        if out is not None:
            for j, r in zip(part, out):
                results[j] = r
            return
        rest = [j for k, j in enumerate(part) if k not in set(culprits)]
        if culprits and len(rest) > 1:
            alone.extend(part[k] for k in culprits)
            run_group(rest)
        elif len(part) >= 4:
            run_group(part[:len(part) // 2])
            run_group(part[len(part) // 2:])
        else:
            alone.extend(part)

    for group in groups:
        for start in range(0, len(group), max_lanes):
            part = group[start:start + max_lanes]
            if len(part) > 1:
                run_group(part)
            else:
                alone.extend(part)
    for j in alone:
        results[j] = simulate(cfgs[j], parameters=lanes[j].params)
    return results  # type: ignore[return-value]

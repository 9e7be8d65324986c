"""The study's grids (``FULL``, ``QUICK``) and the run configs of its crossings: the
nondimensional 2-DOF vehicle over enough spans for a steady state (Figs. 3-5), Table 1 cars
on Table 1's spans with their steady-state windows (Figs. 6-17). Every run is the numeric
path's ``crossing`` scenario with design ``tr06_passive`` and ``touchdown: continue`` (the
study's models have no air gap)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglev_bringup.graph_config import RunConfig

from .references import two_dof_beam

START_TIME = 0.1          # [s] the front magnet reaches the first span (RunConfig's default)
SETTLE_AFTER_EXIT = 0.3   # [s] simulated after the last magnet left the last span (> 1.5 beam periods)


@dataclass(frozen=True)
class StudyGrid:
    """Points, rates and windows of one study run (``full`` or ``quick``)."""

    name: str
    sweep_rate: float                 # [Hz] control rate of the speed sweeps and table1 runs
    history_rate: float               # [Hz] Figs. 3-4 time histories
    settle_time: float                # [s] crossing before a window counts as steady state
    record_time: float                # [s] steady record of the PSD runs (Figs. 15-17)
    alphas: tuple[float, ...]         # v / v_c of Fig. 5
    history_alphas: tuple[float, ...] = (0.25, 0.5)
    magnets: tuple[int, ...] = (1, 2, 4, 8)
    magnet_check: tuple[int, ...] = (16,)         # extra N at 100 m/s ("more than eight change nothing")
    magnet_speeds: tuple[float, ...] = tuple(float(v) for v in range(20, 201, 20))
    cars: tuple[int, ...] = (1, 2, 3, 4)
    car_speeds: tuple[float, ...] = (25.0, 50.0, 75.0, 100.0, 125.0, 150.0)
    long_train_speeds: tuple[float, ...] = (50.0, 100.0, 150.0)   # 3 and more cars (the costly runs)
    psd_speeds: tuple[float, ...] = (50.0, 75.0, 100.0, 125.0, 150.0)
    intercar: tuple[float, ...] = (0.0, 2.26e4, 2.26e5, 2.26e6, 2.26e7)
    ode_alphas: tuple[float, ...] = (0.25, 0.5)
    ode_spans: int = 4
    rate_check: bool = True
    diagnostics: bool = True          # Fig. 14's k_v = 0 / uncoupled runs
    figures: tuple[int, ...] = ()     # the figures to run (empty: the whole study; else cases only)
    modes: int | None = None          # modes per beam (None: 5 per single span, 10 per two-span beam)
    steady: str = "lead-in"           # Fig. 5: 'lead-in' (settle_time) or 'exact' (also the fixed point)
    refine_points: int = 20           # Figs. 5, 7: points a curve's refinement may add (0: no refinement)
    refine_tol_alpha: float = 0.002   # Fig. 5: the refined maximum's position to this in v/v_c
    refine_tol_speed: float = 0.5     # [m/s] Fig. 7: the same in speed (0.002 of Table 1's v_c, 249 m/s)
    max_speed: float | None = None    # [m/s] Fig. 7: an edge maximum followed up to it (None: Table 1's v_c)

    def wants(self, *figures: int) -> bool:
        """Whether this run makes any of ``figures`` (every figure of a whole study)."""
        return not self.figures or any(f in self.figures for f in figures)

    @property
    def partial(self) -> bool:
        return bool(self.figures)

    @property
    def reference_speed(self) -> float:
        return 100.0


FULL = StudyGrid("full", sweep_rate=250.0, history_rate=1000.0, settle_time=2.5, record_time=4.0,
                 alphas=tuple(round(0.05 * k, 2) for k in range(1, 21)))
#: the smoke test of every figure; its Fig. 5 / 7 curves are refined with a small budget and a
#: coarser tolerance (0.25, 0.3, 0.35 bracket the narrow coupled single-span peak near 0.28;
#: 14 points, not 8: the edge maxima (two-span uncoupled at 0.6, Fig. 7 at 180 m/s) spend 1-4
#: of them on steps beyond the grid before Brent)
QUICK = StudyGrid("quick", sweep_rate=250.0, history_rate=250.0, settle_time=1.0, record_time=1.5,
                  alphas=(0.25, 0.3, 0.35, 0.5, 0.6), magnets=(1, 8), magnet_check=(),
                  magnet_speeds=(60.0, 120.0, 180.0), cars=(1, 2), car_speeds=(100.0, 150.0),
                  long_train_speeds=(100.0,),
                  psd_speeds=(100.0, 150.0), intercar=(2.26e5, 2.26e7), ode_alphas=(0.5,),
                  ode_spans=3, rate_check=False, diagnostics=False, refine_points=14,
                  refine_tol_alpha=0.005, refine_tol_speed=2.0)


def two_dof_spans(layout: str, speed: float, length: float, settle: float) -> int:
    """Spans so that the last span (single) / beam (two-span) starts after ``settle`` seconds."""
    ahead = math.ceil(settle * speed / length)
    if layout == "single_span":
        return max(2, ahead + 1)
    beams = max(1, math.ceil(ahead / 2))
    return 2 * beams + 2


def two_dof_config(layout: str, coupling: str, alpha: float, rate: float, settle: float,
                   vehicle: dict[str, float] | None = None, modes: int | None = None) -> RunConfig:
    """Figs. 3-5: the nondimensional 2-DOF vehicle at v = alpha v_c over enough spans."""
    beam = two_dof_beam(layout, modes)
    speed = alpha * beam.critical_speed
    spans = two_dof_spans(layout, speed, beam.span_length, settle)
    duration = START_TIME + spans * beam.span_length / speed + SETTLE_AFTER_EXIT
    chosen = ({"vehicle": "section25"} if vehicle is None
              else {"vehicle": "table2", "vehicle_parameters": {**vehicle, "values_per": "car"}})
    return RunConfig(design="tr06_passive", scenario="crossing", guideway=layout, coupling=coupling, spans=spans,
                     speed=speed, start_time=START_TIME, duration=duration, **chosen,
                     modal_damping=beam.modal_damping, beam_modes=beam.n_modes,
                     control_rate=rate, record=False, touchdown="continue")


EXACT_SPANS = {"single_span": 2, "two_span": 4}   # the measured span / beam (the last but one) is the first


def two_dof_exact_config(layout: str, coupling: str, alpha: float, rate: float, modes: int | None = None
                         ) -> RunConfig:
    """Fig. 5 in the repetitive state, exactly, in the plant: ``two_dof_config`` with ``steady:
    exact`` (maglev_numeric.steady: the fixed point of the loop's one-span map, set at the
    measured span's entry) on EXACT_SPANS, so the measured span (two_span: beam) is the first
    and no lead-in is run; ``SETTLE_AFTER_EXIT`` after the line (the free vibration after the
    measured span: its whole last span's time more) and one period for the entry's placement."""
    cfg = two_dof_config(layout, coupling, alpha, rate, 0.0, modes=modes)
    spans = EXACT_SPANS[layout]
    duration = START_TIME + spans * cfg.beam().span_length / cfg.vehicle_speed() + SETTLE_AFTER_EXIT + 1.0 / rate
    return cfg.replace(steady="exact", spans=spans, duration=duration)


def table1_config(cars: int, magnets: int, speed: float, rate: float, *, spans: int | None = None,
                  settle: float = 0.0, record: float = 0.0, intercar: float | None = None,
                  coupling: str = "coupled", modes: int | None = None
                  ) -> tuple[RunConfig, tuple[float, float] | None]:
    """Figs. 6-17: Table 1 cars on Table 1's single spans.

    With ``spans``: that many spans, run until the last magnet left them (+ SETTLE_AFTER_EXIT).
    Otherwise a steady-state run: the window [whole train on the line + ``settle``,
    + max(record, 2 L / v, 1 s)] and the spans it needs; the run ends with the window.
    Returns (config, steady window or None)."""
    base = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", vehicle="table1",
                     cars=cars, magnets_per_car=magnets, speed=speed, control_rate=rate,
                     intercar_stiffness=intercar, coupling=coupling, start_time=START_TIME, record=False, spans=1,
                     touchdown="continue", beam_modes=modes)
    length = base.beam().span_length
    train = float(base.consist().magnet_offsets.max())
    if spans is not None:
        duration = START_TIME + (spans * length + train) / speed + SETTLE_AFTER_EXIT
        return base.replace(spans=spans, duration=duration), None
    w0, w1 = steady_window(train, speed, length, settle, record)
    n = math.ceil(speed * (w1 - START_TIME) / length) + 1
    return base.replace(spans=n, duration=w1 + 2.0 / rate), (w0, w1)


def steady_window(train: float, speed: float, length: float, settle: float, record: float) -> tuple[float, float]:
    """[s] the steady-state window of a table1 run (see table1_config)."""
    w0 = START_TIME + train / speed + settle
    return w0, w0 + max(record, 2.0 * length / speed, 1.0)


def alpha_index(grid: StudyGrid, alpha: float) -> int:
    """The index of the grid's v/v_c nearest ``alpha``."""
    return int(np.argmin(np.abs(np.asarray(grid.alphas) - alpha)))

"""The plan of a study run: every crossing it needs (``plan_study``), each a sweep point
with what the worker computes from it, run through ``maglev_sweeps.run_sweep``
(``Study.execute``: resumable, points recorded before are reused) and collected."""
from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from maglev_bringup.graph_config import RunConfig
from maglev_sim.parameters import load_study_parameters
from maglev_sweeps.execution import run_sweep
from maglev_sweeps.points import config_point
from maglev_sweeps.store import load_arrays

from .configs import StudyGrid, table1_config, two_dof_config, two_dof_exact_config
from .references import study_references, table1_static_sag
from .runs import Run, run_from_arrays
from .worker import SPECTRA, STUDY_POINT_FN


@dataclass
class Planned:
    key: str
    cfg: RunConfig
    label: str
    window: tuple[float, float] | None = None
    spec: dict[str, Any] = field(default_factory=dict)    # what study_point computes (plain data)


@dataclass
class Study:
    """The plan of a study run and, after ``execute``, what each point gave."""

    grid: StudyGrid
    points: list[Planned] = field(default_factory=list)
    records: dict[str, dict[str, Any]] = field(default_factory=dict)   # planned key -> sweep record
    runs: dict[str, Run] = field(default_factory=dict)                 # planned key -> Run (arrays points)
    _by_config: dict[str, str] = field(default_factory=dict)
    alias: dict[str, str] = field(default_factory=dict)
    outcome: Any = None                                                # the SweepOutcome
    #: Figs. 5 and 7 refined (maglev_studies.guideway.refine): each curve's result, the
    #: records of the points it added (planned key -> record, as read back) and their time
    refined: list[dict[str, Any]] = field(default_factory=list)
    refine_records: dict[str, dict[str, Any]] = field(default_factory=dict)
    refine_time: float = 0.0
    #: the curves to refine (maglev_studies.guideway.refine.StudyCurve; None: the grid's
    #: Fig. 5 and Fig. 7 curves, ``study_curves``)
    curves: list | None = None

    def add(self, key: str, cfg: RunConfig | tuple, label: str, **spec: Any) -> str:
        """Plan a run (a config, or (config, steady window)) and what its point computes
        (``study_point``'s args); an identical configuration planned before is reused (its
        flags are merged; returns its key)."""
        cfg, window = cfg if isinstance(cfg, tuple) else (cfg, None)
        ident = json.dumps(cfg.as_dict(), sort_keys=True, default=str)
        if ident in self._by_config:
            self.alias[key] = self._by_config[ident]
            first = next(p for p in self.points if p.key == self.alias[key])
            for k, v in spec.items():
                if isinstance(v, bool):
                    first.spec[k] = bool(first.spec.get(k)) or v
                else:
                    first.spec.setdefault(k, v)
            return self.alias[key]
        self._by_config[ident] = key
        spec = dict(spec)
        if window is not None:
            spec["window"] = list(window)
        self.points.append(Planned(key, cfg, label, window, spec))
        return key

    def _key(self, key: str) -> str:
        return self.alias.get(key, key)

    def rec(self, key: str) -> dict[str, Any]:
        """The worker's numbers of a point (study_point), wall times from the sweep record."""
        return self.records[self._key(key)]["extra"]

    def run(self, key: str) -> Run:
        """The Run (arrays) of a point planned with arrays=True."""
        return self.runs[self._key(key)]

    def cfg(self, key: str) -> RunConfig:
        k = self._key(key)
        return next(p.cfg for p in self.points if p.key == k)

    def sweep_points(self) -> list:
        return [config_point(i, p.cfg, {"study_point": p.key}, {"fn": STUDY_POINT_FN, "args": p.spec})
                for i, p in enumerate(self.points)]

    def execute(self, out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
                retry_failed: bool = False, progress: bool = True, stream=None) -> None:
        """Run every point through ``maglev_sweeps.run_sweep`` into ``out`` (Dask
        workers or in process, resumable: points recorded there before are reused), then
        collect the records (raises RuntimeError naming the failed points)."""
        points = self.sweep_points()
        stream = stream or sys.stdout
        extend = None
        if self.curves or self.grid.refine_points > 0:
            from .refine import refine_curves, study_curves

            y_m, a_ref = study_references()
            curves = self.curves if self.curves is not None else study_curves(
                self.grid, {"kind": "2dof", "y_m": y_m, "a_ref": a_ref},
                {"kind": "table1", "static": table1_static_sag()}, sweep_key)
            sweep_keys = {p.key: sp.key for p, sp in zip(self.points, points)}
            sweep_keys.update({k: sweep_keys[v] for k, v in self.alias.items()})

            def extend(run, records, parallel, stopped):
                t0 = time.monotonic()
                say = (lambda line: print(line, file=stream, flush=True)) if progress else None
                added, self.refined, recs = refine_curves(curves, sweep_keys, records, run, parallel, stopped, say)
                self.refine_records = {k: _as_read_back(r) for k, r in recs.items() if r.get("status") == "ok"}
                self.refine_time = time.monotonic() - t0
                return added
        outcome = run_sweep(points, out, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                            progress=bool(progress), stream=stream, figures="none", limit_curve=None,
                            axes=(), base=None, extend=extend)
        self.outcome = outcome
        failed = []
        for planned, point in zip(self.points, points):
            rec = outcome.records.get(point.key)
            if rec is None or rec.get("status") != "ok" or "extra" not in rec:
                why = "not run" if rec is None else rec.get("error") or "no study numbers in the record"
                failed.append(f"{planned.key} ({planned.label}): {why}")
                continue
            rec = _as_read_back(rec)
            self.records[planned.key] = rec
            if planned.spec.get("arrays"):
                arrays = load_arrays(outcome.out, rec)
                if arrays is None:
                    failed.append(f"{planned.key}: its arrays file {rec.get('arrays')} is missing")
                    continue
                self.runs[planned.key] = run_from_arrays(planned.key, planned.cfg, arrays, rec, planned.window)
        if failed:
            raise RuntimeError(f"{len(failed)} of {len(self.points)} study point(s) failed (recorded in "
                               f"{outcome.out / 'points.jsonl'}; fix and rerun with --retry-failed): "
                               + "; ".join(failed[:5]))


def _as_read_back(rec: dict[str, Any]) -> dict[str, Any]:
    """A point's record in the form a resumed study reads back (a JSON round trip), with the
    sweep's wall time in the study numbers and the spectra and histories as arrays."""
    rec = json.loads(json.dumps(rec, default=str))
    ex = rec["extra"]
    if "two_dof" in ex:
        ex["two_dof"]["wall_time"] = rec.get("wall_time_s")
    if "table1" in ex:
        ex["table1"]["wall_time"] = rec.get("wall_time_s")
    for car in (ex.get("psd") or {}).get("cars", []):
        for k in SPECTRA:
            car[k] = np.asarray(car[k], dtype=float)
    for k, v in (ex.get("history") or {}).items():
        ex["history"][k] = np.asarray(v, dtype=float)
    return rec


def history_key(layout: str, coupling: str, alpha: float) -> str:
    return f"2dof/history/{layout}/{coupling}/{alpha:.2f}"


def sweep_key(layout: str, coupling: str, alpha: float) -> str:
    return f"2dof/sweep/{layout}/{coupling}/{alpha:.2f}"


def exact_key(layout: str, coupling: str, alpha: float) -> str:
    """A Fig. 5 point in the plant's exact repetitive state (``steady: exact``)."""
    return f"2dof/exact/{layout}/{coupling}/{alpha:.9g}"


def plan_study(grid: StudyGrid) -> Study:
    """Every run of the study, in the order they will run."""
    st = Study(grid)
    g = grid
    y_m, a_ref = study_references()
    two = {"kind": "2dof", "y_m": y_m, "a_ref": a_ref}
    t1 = {"kind": "table1", "static": table1_static_sag()}
    m = g.modes
    if g.wants(3, 4):
        for alpha in g.history_alphas:
            for coupling in ("uncoupled", "coupled"):
                st.add(history_key("single_span", coupling, alpha),
                       two_dof_config("single_span", coupling, alpha, g.history_rate, g.settle_time, modes=m),
                       f"Figs. 3-4: 2-DOF single span {coupling} v/v_c={alpha:.2f}", history=True, **two)
    if g.wants(5):
        for layout in ("single_span", "two_span"):
            for coupling in ("uncoupled", "coupled"):
                for alpha in g.alphas:
                    st.add(sweep_key(layout, coupling, alpha),
                           two_dof_config(layout, coupling, alpha, g.sweep_rate, g.settle_time, modes=m),
                           f"Fig. 5: 2-DOF {layout} {coupling} v/v_c={alpha:.2f}", history=False, **two)
                    if g.steady == "exact":
                        st.add(exact_key(layout, coupling, alpha),
                               two_dof_exact_config(layout, coupling, alpha, g.sweep_rate, modes=m),
                               f"Fig. 5: 2-DOF {layout} {coupling} v/v_c={alpha:.2f}, exact repetitive state",
                               history=False, **two)
    if g.rate_check and not g.partial:
        st.add("check/rate/2dof", two_dof_config("single_span", "coupled", 0.3, 1000.0, g.settle_time),
               "rate check: 2-DOF single span coupled v/v_c=0.30 at 1 kHz", history=False, **two)
    if g.partial:   # cases: only Figs. 5 and 7 (and 3-4) are planned by case
        if g.wants(7):
            for n in g.magnets:
                for v in g.magnet_speeds:
                    st.add(f"magnets/{n}/sweep/{v:.0f}", table1_config(1, n, v, g.sweep_rate, spans=4, modes=m),
                           f"Fig. 7: 1 car x {n} magnets at {v:.0f} m/s", arrays=False, psd=False, **t1)
        return st
    v0 = g.reference_speed
    # Figs. 6-9: one car, N magnets, 100 m/s (steady runs) and max sag over speed (4 spans)
    for n in g.magnets + g.magnet_check:
        st.add(f"magnets/{n}/steady", table1_config(1, n, v0, g.sweep_rate, settle=g.settle_time, record=g.record_time),
               f"Figs. 6, 8: 1 car x {n} magnets at {v0:.0f} m/s", arrays=True, psd=False, **t1)
    for n in g.magnets:
        for v in g.magnet_speeds:
            st.add(f"magnets/{n}/sweep/{v:.0f}", table1_config(1, n, v, g.sweep_rate, spans=4),
                   f"Fig. 7: 1 car x {n} magnets at {v:.0f} m/s", arrays=False, psd=False, **t1)
    # Figs. 10-17: M cars x 8 magnets; long records where a PSD is wanted
    long = {(c, v0) for c in g.cars} | {(c, v) for c in (1, 2) if c in g.cars for v in g.psd_speeds}
    for c in g.cars:
        speeds = g.car_speeds if c <= 2 else g.long_train_speeds
        for v in sorted(set(speeds) | {v for (cc, v) in long if cc == c}):
            rec = g.record_time if (c, v) in long else 0.0
            st.add(f"cars/{c}/{v:.0f}", table1_config(c, 8, v, g.sweep_rate, settle=g.settle_time, record=rec),
                   f"Figs. 10-17: {c} car(s) x 8 magnets at {v:.0f} m/s", arrays=v == v0, psd=(c, v) in long, **t1)
    default_kv = load_study_parameters().vehicle_sets["table1"].intercar_stiffness
    for kv in g.intercar:
        rec = g.record_time if kv == default_kv else 0.0
        st.add(f"intercar/{kv:g}", table1_config(2, 8, v0, g.sweep_rate, settle=g.settle_time, record=rec,
                                                  intercar=None if kv == default_kv else kv),
               f"Fig. 14: 2 cars, k_v = {kv:.3g} N/m", arrays=True, psd=False, **t1)
    if g.diagnostics:
        st.add("diag/1car/uncoupled", table1_config(1, 8, v0, g.sweep_rate, settle=g.settle_time, coupling="uncoupled"),
               "Fig. 14 diagnosis: 1 car uncoupled", arrays=False, psd=False, **t1)
        st.add("diag/2cars/kv0/uncoupled", table1_config(2, 8, v0, g.sweep_rate, settle=g.settle_time, intercar=0.0,
                                                         coupling="uncoupled"),
               "Fig. 14 diagnosis: 2 cars, k_v = 0, uncoupled", arrays=False, psd=False, **t1)
    if g.rate_check:
        for rate in (g.sweep_rate, 1000.0):
            st.add(f"check/rate/table1/{rate:.0f}", table1_config(1, 8, v0, rate, settle=g.settle_time),
                   f"rate check: 1 car x 8 magnets at 100 m/s at {rate:.0f} Hz", arrays=False, psd=False, **t1)
    return st

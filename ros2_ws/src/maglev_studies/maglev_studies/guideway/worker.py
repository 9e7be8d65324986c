"""A study point on a sweep worker: ``study_point`` is the points' ``extra`` analysis
(``maglev_sweeps``: ``Point.extra = {"fn": STUDY_POINT_FN, "args": ...}``, part of the
point's key), computed on the worker from the run's arrays; only its numbers (and, for the
time-history figures, the run's arrays) come back."""
from __future__ import annotations

from typing import Any

import numpy as np

from maglev_bringup.graph_config import RunConfig

from .metrics import PSD_F_MAX, psd_metrics, table1_metrics, two_dof_exact_metrics, two_dof_history, two_dof_metrics
from .runs import RUN_ARRAYS, run_from_result


STUDY_POINT_FN = "maglev_studies.guideway.worker:study_point"


def _plain(obj: Any) -> Any:
    """JSON-able copy (numpy arrays to lists, numpy scalars to Python; NaN kept)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


SPECTRA = ("f", "psd_g2", "f_whole", "psd_whole_g2")


def study_point(cfg: RunConfig, result, args: dict[str, Any]) -> dict[str, Any]:
    """What the study keeps of one point, computed on the sweep worker from its arrays
    (maglev_sweeps' per-point ``extra``): the 2-DOF maxima (two_dof_metrics), the
    per-span extreme midspan deflection (the ODE check), the Figs. 3-4 histories, and of a
    ``steady: exact`` run the measured span's maxima and the fixed point (two_dof_exact_metrics); the Table 1
    metrics (table1_metrics) and PSDs (psd_metrics, spectra up to PSD_F_MAX as the JSON and
    figures use them); with ``arrays`` the run's arrays for the time-history figures (stored
    by the client as OUT/sweep/arrays/<key>.npz). ``args``: kind ('2dof' / 'table1'), y_m,
    a_ref, history (2dof); static, window, psd (table1); arrays."""
    window = tuple(args["window"]) if args.get("window") else None
    run = run_from_result("point", cfg, result, 0.0, window)
    out: dict[str, Any] = {"steps": run.steps, "min_air_gap": run.min_air_gap, "touchdown_steps": run.touchdown_steps}
    if args["kind"] == "2dof":
        out["two_dof"] = two_dof_metrics(run, args["y_m"], args["a_ref"], cfg.guideway)
        out["span_min_midspan"] = run.midspan.min(axis=0)
        steady = result.summary.get("steady") or {}
        if steady.get("mode") == "exact":
            out["two_dof_exact"] = two_dof_exact_metrics(run, args["y_m"], cfg.guideway, steady)
        if args.get("history"):
            out["history"] = two_dof_history(run, args["y_m"], args["a_ref"])
    else:
        out["table1"] = table1_metrics(run, args["static"])
        if args.get("psd"):
            from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

            psd = psd_metrics(run, LimitCurve.load(example_limit_curve_path()))
            for car in psd["cars"]:
                for f_key, p_key in (("f", "psd_g2"), ("f_whole", "psd_whole_g2")):
                    m = car[f_key] <= PSD_F_MAX
                    car[f_key], car[p_key] = car[f_key][m], car[p_key][m]
            out["psd"] = psd
    out = _plain(out)
    if args.get("arrays"):
        out["_arrays"] = {k: getattr(run, k) for k in RUN_ARRAYS}
    return out

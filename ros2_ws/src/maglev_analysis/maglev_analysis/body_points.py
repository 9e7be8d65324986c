"""Ride comfort and PSD at each car body's centre and ends (issue 24: bodies that pitch).

Fed by the numeric path's arrays (``maglev_numeric.simulate.SimulationResult.state`` with
pitch: ``body_acceleration_centre``, ``_front``, ``_rear`` per car, maglev_sim.body_points), or
by any bag of a run with pitch (:func:`bag_pitch_arrays`: the same arrays from /maglev/state and
/maglev/pitch_state, so a graph run's bag and the numeric run's give the same numbers). PSDs one-sided
[(m/s^2)^2/Hz] by Welch (maglev_analysis.spectra), ride comfort by
maglev_sim.ride_comfort (ISO 2631-1 a_w, Sperling W_z).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from maglev_sim import topics
from maglev_sim.body_points import BODY_POINTS, body_point_accelerations

from .spectra import Psd, welch_psd


def body_point_spectra(state: dict[str, np.ndarray], period: float, start: float = 0.0
                       ) -> dict[tuple[int, str], Psd]:
    """(car, point) -> the Welch PSD of that point's acceleration from ``start`` [s] on."""
    keep = state["time"] > start
    out = {}
    for point in BODY_POINTS:
        acc = state[f"body_acceleration_{point}"][keep]
        for car in range(acc.shape[1]):
            out[(car, point)] = welch_psd(acc[:, car], 1.0 / period)
    return out


def body_point_comfort(state: dict[str, np.ndarray], period: float, start: float = 0.0) -> list[dict[str, Any]]:
    """Per car and body point (centre, front, rear): r.m.s. [m/s^2], ISO 2631-1 a_w [m/s^2]
    and its comfort band, Sperling W_z, from ``start`` [s] on (the stationary part)."""
    from maglev_sim.ride_comfort import evaluate_ride_comfort

    out = []
    for (car, point), psd in body_point_spectra(state, period, start).items():
        pos = psd.f_hz > 0
        rc = evaluate_ride_comfort(psd.f_hz[pos], psd.psd[pos])
        out.append({"car": car, "point": point, "rms_m_s2": rc.a_rms, "a_w_m_s2": rc.a_w,
                    "comfort": rc.comfort, "sperling_wz": rc.sperling_wz, "sperling": rc.sperling})
    return out


def bag_pitch_arrays(bag: Any) -> dict[str, np.ndarray]:
    """A run with pitch's arrays from its bag (a maglev_analysis.Bag), as the numeric path's state:
    ``step``, ``time`` [s] (the state after each step), ``pitch`` [rad], ``pitch_rate`` [rad/s] and
    ``body_acceleration_centre``, ``_front``, ``_rear`` [m/s^2] per car (maglev_sim.body_points, from
    /maglev/state's secondary_velocity and /maglev/pitch_state's pitch rate, the body length and
    period of /maglev/run_config).

    Raises:
        ValueError: the bag has no pitch (no /maglev/pitch_state), or its two topics' steps differ.
    """
    if topics.PITCH_STATE not in bag.topics:
        raise ValueError(f"{bag.path}: no {topics.PITCH_STATE} in the bag: expected a run with pitch: true "
                         "(its topics: " + ", ".join(sorted(bag.topics)) + ")")
    pitch, state = bag.topic(topics.PITCH_STATE), bag.topic(topics.STATE)
    if not np.array_equal(np.asarray(pitch["step"]), np.asarray(state["step"])):
        raise ValueError(f"{bag.path}: {topics.PITCH_STATE} has steps {len(pitch)} and {topics.STATE} "
                         f"{len(state)} that differ: expected one message of each per step")
    cfg = bag.run_config or {}
    consist = cfg.get("consist") or {}
    body_length, period = float(consist.get("body_length", 0.0)), float(cfg["control_period"])
    out = {"step": np.asarray(pitch["step"], dtype=np.int64), "pitch": np.asarray(pitch["pitch"]),
           "pitch_rate": np.asarray(pitch["pitch_rate"])}
    out["time"] = out["step"] * period
    for name, acc in body_point_accelerations(state["secondary_velocity"], out["pitch_rate"], body_length,
                                              period).items():
        out[f"body_acceleration_{name}"] = acc
    return out


def write_body_points(path: Any, cfg: Any, state: dict[str, np.ndarray]) -> None:
    """``body_points.json`` of a run with pitch: per car and body point (centre, front, rear) the
    r.m.s., ISO 2631-1 a_w and Sperling W_z of the acceleration (:func:`body_point_comfort`) from
    the stationary part (a roughness run: after start_time + fade_in); ``state``: the numeric path's
    arrays or a bag's (:func:`bag_pitch_arrays`); ``cfg`` the run's RunConfig. Nothing with fewer
    than 16 steps to analyse."""
    import json
    from pathlib import Path

    start = cfg.start_time + cfg.fade_in if cfg.scenario == "roughness" else 0.0
    if int(np.sum(state["time"] > start)) < 16:
        return
    doc = {"format": "maglev_body_points/1", "from_s": start,
           "points": body_point_comfort(state, 1.0 / cfg.control_rate, start)}
    Path(path).write_text(json.dumps(doc, indent=1), encoding="utf-8")

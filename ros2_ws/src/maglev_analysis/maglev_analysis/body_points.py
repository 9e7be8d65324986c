"""Ride comfort and PSD at each car body's centre and ends (issue 24: bodies that pitch).

Fed by the numeric path's arrays (``maglev_numeric.simulate.SimulationResult.state`` with
pitch: ``body_acceleration_centre``, ``_front``, ``_rear`` per car, maglev_sim.body_points);
the bag carries no pitch yet, so a graph run's analysis has only the centre. PSDs one-sided
[(m/s^2)^2/Hz] by Welch (maglev_analysis.spectra), ride comfort by
maglev_sim.ride_comfort (ISO 2631-1 a_w, Sperling W_z).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from maglev_sim.body_points import BODY_POINTS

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

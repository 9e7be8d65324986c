"""Car bodies that pitch (issue 24): motion at a body's centre and ends, and the vehicle's
frequency response from one guideway profile (no rclpy).

Signs and positions as in maglev_sim.vehicle: theta nose-up positive, a point x ahead of a
body's centre of mass moves with y_s + x theta; the front end is at x = +l_b/2, the rear
end at x = -l_b/2 (l_b = ``Consist.body_length``).
"""
from __future__ import annotations

import numpy as np

from .consist import Consist
from .parameters import ParameterError, VehicleParameters
from .vehicle import dofs, vehicle_matrices

#: the body points reported: name -> the fraction of l_b/2 ahead of the centre
BODY_POINTS = {"centre": 0.0, "front": 1.0, "rear": -1.0}


def body_point_accelerations(v_s: np.ndarray, omega: np.ndarray, body_length: float,
                             period: float) -> dict[str, np.ndarray]:
    """Vertical acceleration [m/s^2] at each car body's centre, front and rear end.

    Args:
        v_s, omega: (steps, M) body heave velocity [m/s] and pitch rate [rad/s] after each step
            (at rest before the first).
        body_length: l_b [m].
        period: T [s] between rows.
    Returns:
        ``BODY_POINTS`` name -> (steps, M) mean acceleration over each period,
        (v_k - v_{k-1}) / T of the point's velocity v_s + x omega: what the plant's default
        (boxcar) accelerometer reports (docs/conventions.md).
    """
    v_s, omega = np.atleast_2d(np.asarray(v_s, float)), np.atleast_2d(np.asarray(omega, float))
    if v_s.shape != omega.shape:
        raise ParameterError(f"body_point_accelerations: v_s {v_s.shape} and omega {omega.shape}: expected one shape")
    out = {}
    for name, share in BODY_POINTS.items():
        v = v_s + share * 0.5 * body_length * omega
        out[name] = np.diff(v, axis=0, prepend=np.zeros((1, v.shape[1]))) / period
    return out


def profile_response(p: VehicleParameters, consist: Consist, f_hz: np.ndarray, delays: np.ndarray | None = None,
                     signs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Passive vehicle's response to one guideway profile y(t) [m]: magnet j sees
    signs[j] * y(t - delays[j]).

    Args:
        f_hz: frequencies [Hz].
        delays: each magnet's delay [s] (default 0: every magnet the same input).
        signs: each magnet's input sign (default +1).
    Returns:
        (H_heave, H_pitch), each (len(f_hz), M): Y_s/Y [m/m] and Theta/Y [rad/m] per car
        (H_pitch zero without pitch).
    """
    n, cars = consist.n_magnets, consist.n_cars
    m = vehicle_matrices(p, consist)
    nd = dofs(consist)
    delays = np.zeros(n) if delays is None else np.asarray(delays, float)
    signs = np.ones(n) if signs is None else np.asarray(signs, float)
    w = 2.0 * np.pi * np.asarray(f_hz, float)
    b_y = m.b[:, :n]
    h_s = np.zeros((w.size, cars), complex)
    h_t = np.zeros((w.size, cars), complex)
    eye = np.eye(m.a.shape[0])
    for k, wk in enumerate(w):
        u = signs * np.exp(-1j * wk * delays)                    # the profile at each magnet
        x = np.linalg.solve(1j * wk * eye - m.a, b_y @ u)       # positions are the first nd states
        h_s[k] = x[n:n + cars]
        if consist.pitch:
            h_t[k] = x[n + cars:nd]
    return h_s, h_t

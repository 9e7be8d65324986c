"""The repetitive ("steady") state of the 2-DOF vehicle on a line of identical single spans,
exactly: the fixed point of the one-span map, not a lead-in.

A magnet entering span k finds it at rest (every span is its own simply supported beam),
so the state the line repeats is the vehicle's at the span entry, z = (y_s, y_p, dy_s/dt,
dy_p/dt) (m, m/s; up +, from the static equilibrium on a rigid support), and one crossing is
the map z_{k+1} = F(z_k). The moving-oscillator equations (``two_dof_span_rhs``: body,
magnet and the span's modes, the load's position v t; coupled or uncoupled) are linear, so
F is affine: F(z) = A z + b, found from 1 + 4 crossings (from rest, and from each unit
state), and the fixed point is one solve, (I - A) z* = b (``steady="exact"``). A nonlinear
law would need shooting (iterating F to a stated residual, ``lead_in_state``); this model
has none, and says so in its result (``method``). The crossing is integrated in continuous
time (scipy DOP853, rtol 1e-10), so the span time needs no whole number of control periods.
The residual |F(z*) - z*| / |z*| is reported; ``lead_in_state(spans)`` iterates F from rest
(what a long lead-in run does) and reports its own residual |z_K - z_{K-1}| / |z_K|.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.guideway import BeamParameters

STATE_NAMES = ("y_s", "y_p", "v_s", "v_p")
SAMPLES = 4001          # points of a crossing the maxima are taken on (dense output)
FREE_TIME = 0.5         # [s] of free vibration after the exit the maximum includes (closed form)


def two_dof_span_rhs(vehicle: dict[str, float], beam: BeamParameters, speed: float, coupled: bool = True
                     ) -> Callable[[float, np.ndarray], np.ndarray]:
    """d/dt of (y_s, y_p, v_s, v_p, q_1..q_n, dq_1..dq_n) while the magnet crosses one simply
    supported span (unit-max sin shapes, M_n = m L / 2, the load at v t), written independently
    of the plant: the primary force c_p (v_p - dy_i/dt) + k_p (y_p - y_i) acts on the beam
    (coupled; uncoupled: the weight alone), the secondary c_s (v_s - v_p) + k_s (y_s - y_p)."""
    length, m = beam.span_length, beam.mass_per_length
    nm = beam.n_modes
    n = np.arange(1, nm + 1)
    wn = n ** 2 * (math.pi / length) ** 2 * math.sqrt(beam.bending_stiffness / m)
    zeta = beam.modal_damping
    mass_n = m * length / 2.0
    mp, ms = vehicle["primary_mass"], vehicle["secondary_mass"]
    kp, ks, cp, cs = (vehicle["primary_stiffness"], vehicle["secondary_stiffness"],
                      vehicle["primary_damping"], vehicle["secondary_damping"])
    weight = (mp + ms) * G0

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        vs, vp = z[2], z[3]
        ys, yp = z[0], z[1]
        q, qd = z[4:4 + nm], z[4 + nm:]
        arg = n * math.pi * speed * t / length
        phi, dphi = np.sin(arg), n * math.pi / length * np.cos(arg)
        yi, dyi = phi @ q, phi @ qd + speed * (dphi @ q)
        f_primary = cp * (vp - dyi) + kp * (yp - yi)       # on the beam, up +
        f_secondary = cs * (vs - vp) + ks * (ys - yp)
        force = -weight + (f_primary if coupled else 0.0)
        qdd = phi * force / mass_n - 2.0 * zeta * wn * qd - wn ** 2 * q
        return np.concatenate([[vs, vp, -f_secondary / ms, (f_secondary - f_primary) / mp], qd, qdd])
    return rhs


def cross_span(vehicle: dict[str, float], beam: BeamParameters, speed: float, entry: np.ndarray,
               coupled: bool = True) -> dict[str, Any]:
    """One crossing from the vehicle state ``entry`` (the span at rest): the exit state and the
    span's maxima: midspan sag [m, > 0] on the span and with the free vibration after it (closed
    form, FREE_TIME s), xi_v = v t / L at the maximum on the span."""
    from scipy.integrate import solve_ivp

    nm = beam.n_modes
    n = np.arange(1, nm + 1)
    wn = n ** 2 * (math.pi / beam.span_length) ** 2 * math.sqrt(beam.bending_stiffness / beam.mass_per_length)
    zeta = beam.modal_damping
    crossing = beam.span_length / speed
    sol = solve_ivp(two_dof_span_rhs(vehicle, beam, speed, coupled), (0.0, crossing),
                    np.concatenate([np.asarray(entry, dtype=float), np.zeros(2 * nm)]), method="DOP853",
                    rtol=1e-10, atol=1e-13, dense_output=True)
    tt = np.linspace(0.0, crossing, SAMPLES)
    zz = sol.sol(tt)
    mid_phi = np.sin(n * math.pi / 2)
    sag = -(mid_phi @ zz[4:4 + nm])
    k = int(np.argmax(sag))
    q0, qd0 = zz[4:4 + nm, -1], zz[4 + nm:, -1]
    wd = wn * math.sqrt(max(1.0 - zeta ** 2, 1e-12))
    tf = np.linspace(0.0, FREE_TIME, 2501)[:, None]
    qf = np.exp(-zeta * wn * tf) * (q0 * np.cos(wd * tf) + (qd0 + zeta * wn * q0) / wd * np.sin(wd * tf))
    free = float(-(qf @ mid_phi).min())
    return {"exit": zz[:4, -1].copy(), "max_sag_on_span_m": float(sag[k]),
            "max_sag_with_free_vibration_m": float(max(sag[k], free)), "xi_v_at_max": float(tt[k] / crossing)}


def _relative(a: np.ndarray, b: np.ndarray) -> float:
    scale = float(np.linalg.norm(b)) or 1.0
    return float(np.linalg.norm(a - b) / scale)


def exact_state(vehicle: dict[str, float], beam: BeamParameters, speed: float, coupled: bool = True
                ) -> dict[str, Any]:
    """The repetitive state by one linear solve: F(z) = A z + b from 5 crossings, (I - A) z* = b;
    the crossing from z* and the residual |F(z*) - z*| / |z*|; ``spectral_radius`` of A (how
    fast a lead-in converges: its error shrinks by about that per span)."""
    b = cross_span(vehicle, beam, speed, np.zeros(4), coupled)["exit"]
    scale = np.array([1e-3, 1e-3, 1e-2, 1e-2])     # [m, m, m/s, m/s]: the map is affine, any size works
    cols = [(cross_span(vehicle, beam, speed, scale[i] * np.eye(4)[i], coupled)["exit"] - b) / scale[i]
            for i in range(4)]
    a = np.column_stack(cols)
    z = np.linalg.solve(np.eye(4) - a, b)
    span = cross_span(vehicle, beam, speed, z, coupled)
    return {"method": "exact: linear one-span map, one solve (the model is linear: no shooting needed)",
            "state": dict(zip(STATE_NAMES, z.tolist())), "residual": _relative(span["exit"], z),
            "spectral_radius": float(np.max(np.abs(np.linalg.eigvals(a)))), "crossings": 6,
            **{k: v for k, v in span.items() if k != "exit"}}


def lead_in_state(vehicle: dict[str, float], beam: BeamParameters, speed: float, spans: int,
                  coupled: bool = True) -> dict[str, Any]:
    """The state after a lead-in of ``spans`` crossings from rest (shooting by iteration): the
    last crossing's maxima and the residual |z_K - z_{K-1}| / |z_K|."""
    z = np.zeros(4)
    span: dict[str, Any] = {}
    previous = z
    for _ in range(spans):
        previous = z
        span = cross_span(vehicle, beam, speed, z, coupled)
        z = span["exit"]
    return {"method": f"lead-in: {spans} crossings from rest", "state": dict(zip(STATE_NAMES, previous.tolist())),
            "residual": _relative(z, previous), "crossings": spans,
            **{k: v for k, v in span.items() if k != "exit"}}

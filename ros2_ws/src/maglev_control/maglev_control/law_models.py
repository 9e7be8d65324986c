"""Linear models of control laws and the 2-DOF closed loop with any of them (no rclpy).

A plug-in law (maglev_control.plugins) may supply a linear model of itself: a
continuous-time state space from some of the signals ``MODEL_INPUTS`` of one magnet and
its car to the force of that magnet (primary) or of that secondary link::

    xc' = A xc + B s,   f = C xc + D s,   s = the signals named by ``inputs``

``model_document`` checks such a model and turns it into plain data (the run config carries
it, so the report needs neither the plug-in nor its code); ``closed_loop_with`` closes the
2-DOF car of maglev_sim.vehicle with such laws, with the project's own laws as the same
kind of model (``lag_lead_law``, ``skyhook_law``). Its inputs and outputs are those of
``maglev_control.designs.closed_loop`` (y_i in; y_p, y_s, v_p, v_s, a_p, a_s, f_p, f_s
out), and with the project's two laws it is that closed loop (tests/test_plugin_laws.py).
A law's force per magnet / link acts ``scale`` times on the car (its N magnets / links).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from maglev_sim.parameters import ParameterError, PrimaryControlParameters, SecondaryControlParameters, VehicleParameters
from maglev_sim.vehicle import STATE_NAMES, vehicle_matrices

#: the signals a law's linear model may read, of one magnet and its car [m, m/s]
MODEL_INPUTS = {
    "gap": "air-gap deviation from nominal, y_p - y_i (= air_gap - nominal_air_gap) [m]",
    "y_i": "guideway displacement under the magnet (= guideway_deflection) [m]",
    "y_p": "magnet (primary mass) displacement [m]",
    "v_p": "magnet velocity (the integrated magnet accelerometer) [m/s]",
    "y_s": "car-body displacement [m]",
    "v_s": "car-body velocity (the integrated body accelerometer) [m/s]",
}


@dataclass(frozen=True)
class LinearLaw:
    """xc' = a xc + b s, f = scale (c xc + d s) with s the ``inputs`` (MODEL_INPUTS names)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    inputs: tuple[str, ...]
    scale: float = 1.0


def _matrix(name: str, value: Any, shape: tuple[int, int], where: str) -> np.ndarray:
    try:
        m = np.asarray(value, dtype=float).reshape(shape)
    except (TypeError, ValueError):
        raise ParameterError(f"{where}: {name} = {str(value)[:80]}: expected a {shape[0]} x {shape[1]} matrix of "
                             "numbers") from None
    if not np.all(np.isfinite(m)):
        raise ParameterError(f"{where}: {name} has NaN/Inf: expected finite numbers")
    return m


def model_document(model: Any, where: str) -> dict[str, Any]:
    """A law's linear model (a python-control StateSpace whose input labels are MODEL_INPUTS
    names, or (A, B, C, D, inputs)) as plain data {A, B, C, D, inputs}. Raises ParameterError."""
    if hasattr(model, "A") and hasattr(model, "input_labels"):
        if getattr(model, "dt", 0) not in (0, None):
            raise ParameterError(f"{where}: a discrete-time model (dt = {model.dt}): expected continuous time")
        a, b, c, d, inputs = model.A, model.B, model.C, model.D, list(model.input_labels)
    elif isinstance(model, (tuple, list)) and len(model) == 5:
        a, b, c, d, inputs = model
    else:
        raise ParameterError(f"{where}: {type(model).__name__}: expected a python-control StateSpace or "
                             "(A, B, C, D, inputs)")
    if isinstance(inputs, str) or not all(isinstance(i, str) for i in inputs):
        raise ParameterError(f"{where}: inputs = {inputs!r}: expected a list of names from {list(MODEL_INPUTS)}")
    inputs = list(inputs)
    unknown = [i for i in inputs if i not in MODEL_INPUTS]
    if unknown or not inputs or len(set(inputs)) != len(inputs):
        raise ParameterError(f"{where}: inputs {inputs}: expected distinct names from {list(MODEL_INPUTS)}")
    nx = int(np.asarray(a, dtype=float).size ** 0.5) if np.asarray(a).size else 0
    ni = len(inputs)
    doc = {"A": _matrix("A", a, (nx, nx), where).tolist(), "B": _matrix("B", b, (nx, ni), where).tolist(),
           "C": _matrix("C", c, (1, nx), where).tolist(), "D": _matrix("D", d, (1, ni), where).tolist(),
           "inputs": inputs}
    return doc


def from_document(doc: Mapping[str, Any], scale: float = 1.0) -> LinearLaw:
    """The LinearLaw of a ``model_document``."""
    inputs = tuple(doc["inputs"])
    nx = len(doc["A"])
    return LinearLaw(np.asarray(doc["A"], dtype=float).reshape(nx, nx),
                     np.asarray(doc["B"], dtype=float).reshape(nx, len(inputs)),
                     np.asarray(doc["C"], dtype=float).reshape(1, nx),
                     np.asarray(doc["D"], dtype=float).reshape(1, len(inputs)), inputs, float(scale))


def lag_lead_law(p: PrimaryControlParameters) -> LinearLaw:
    """The study's lag-lead f_p = -K (s + a)/(s + b) y_p as a LinearLaw (z' = -b z + y_p)."""
    K = p.gain
    return LinearLaw(np.array([[-p.pole]]), np.array([[1.0]]), np.array([[-K * (p.zero - p.pole)]]),
                     np.array([[-K]]), ("y_p",))


def skyhook_law(p: SecondaryControlParameters) -> LinearLaw:
    """The ideal skyhook f_s = -c_sky v_s as a LinearLaw (no state)."""
    return LinearLaw(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[-p.skyhook_damping]]),
                     ("v_s",))


def _signals(m: Any, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(S_x, S_u): the signals ``names`` = S_x x + S_u y_i of the vehicle's state x and input y_i."""
    iy = {n: STATE_NAMES.index(n) for n in ("y_p", "y_s")}
    rows_x, rows_u = [], []
    for name in names:
        sx, su = np.zeros(len(STATE_NAMES)), 0.0
        if name in ("y_p", "y_s"):
            sx[iy[name]] = 1.0
        elif name == "gap":
            sx[iy["y_p"]], su = 1.0, -1.0
        elif name == "y_i":
            su = 1.0
        else:   # v_p, v_s: the vehicle's velocity outputs (v_p = w_p + (c_p / m_p) y_i)
            row = 2 + ("v_p", "v_s").index(name)
            sx, su = m.c[row].copy(), float(m.d[row, 0])
        rows_x.append(sx)
        rows_u.append([su])
    return np.array(rows_x).reshape(len(names), -1), np.array(rows_u).reshape(len(names), 1)


def closed_loop_with(vehicle: VehicleParameters, primary: LinearLaw | None, secondary: LinearLaw | None):
    """The 2-DOF car closed with these laws (None: none): a python-control StateSpace from
    y_i to CLOSED_LOOP_OUTPUTS (maglev_control.designs), states the vehicle's then the laws'."""
    import control

    from .designs import CLOSED_LOOP_OUTPUTS

    m = vehicle_matrices(vehicle)
    n = m.a.shape[0]
    laws = [(0, primary), (1, secondary)]
    sizes = [law.a.shape[0] if law is not None else 0 for _, law in laws]
    nx = n + sum(sizes)
    a = np.zeros((nx, nx))
    b = np.zeros((nx, 1))
    a[:n, :n], b[:n, 0] = m.a, m.b[:, 0]
    F = np.zeros((2, nx))      # [f_p; f_s] = F X + G y_i
    G = np.zeros((2, 1))
    start = n
    for (k, law), size in zip(laws, sizes):
        if law is None:
            continue
        sx, su = _signals(m, law.inputs)
        sl = slice(start, start + size)
        a[sl, :n], a[sl, sl], b[sl] = law.b @ sx, law.a, law.b @ su
        F[k, :n] = law.scale * (law.d @ sx)[0]
        F[k, sl] = law.scale * law.c[0]
        G[k, 0] = law.scale * float((law.d @ su)[0, 0])
        start += size
    bf = m.b[:, 1:]
    a[:n] += bf @ F
    b[:n] += bf @ G
    c_v = np.hstack([m.c, np.zeros((m.c.shape[0], nx - n))]) + m.d[:, 1:] @ F
    d_v = m.d[:, :1] + m.d[:, 1:] @ G
    c, d = np.vstack([c_v, F]), np.vstack([d_v, G])
    states = list(STATE_NAMES) + [f"x_{name}_{i}" for name, size in zip(("primary", "secondary"), sizes)
                                  for i in range(size)]
    return control.ss(a, b, c, d, states=states, inputs=["y_i"], outputs=list(CLOSED_LOOP_OUTPUTS),
                      name="closed_loop")

"""Linear heave model of the vehicle: M cars x N magnets (Section 2.2, Eqs. 1-12), of
which M = N = 1 is the two-degree-of-freedom vehicle of Fig. 18 (Eqs. 27-33).

Coordinates (SI, the project's one sign convention, see docs/conventions.md), all
measured from static equilibrium (gravity and the static magnet force cancel, so the
study's -m g terms of Eqs. 1-4 drop out), up positive:
    y_i[j]  guideway displacement under magnet j [m]
    y_p[j]  primary mass (magnet + bogie) j [m]
    y_s[i]  car body i [m]
Magnet j belongs to car ``consist.magnet_car[j]`` (indexing: maglev_sim.consist).

Forces [N], up positive:
    f_p[j]  primary actuator force on magnet j (reaction on the guideway), in parallel
            with k_p, c_p (Fig. 30)
    f_s[j]  secondary actuator / damper force of link j: +f_s on car body i, -f_s on magnet j

Equations of motion (per-magnet / per-link parameter values, see ``VehicleParameters``):
    m_p y_p[j]'' = -c_p (y_p[j]' - y_i[j]') - k_p (y_p[j] - y_i[j])
                   + c_s (y_s[i]' - y_p[j]') + k_s (y_s[i] - y_p[j]) + f_p[j] - f_s[j]
    m_s y_s[i]'' = sum_{j of car i} [-c_s (y_s[i]' - y_p[j]') - k_s (y_s[i] - y_p[j]) + f_s[j]]
                   - c_v [(y_s[i]' - y_s[i-1]') + (y_s[i]' - y_s[i+1]')] - k_v [...]   (neighbours only)
i.e. M y'' + C y' + K y = C_g y_i' + K_g y_i + B_f f (Eq. 11 with forces), assembled by
``mck_matrices``. The study writes Eq. 4 with +y_g (its guideway deflection is down
positive); here y_i is up positive, the same sign as y_p.

The guideway enters through c_p y_i', so a step in y_i is an impulse on m_p. The state
therefore uses the velocity offset w = y' - M^-1 C_g y_i (w_p = v_p - (c_p/m_p) y_i for a
magnet, w_s = v_s for a car body), whose derivative contains no y_i', which makes steps
and measured profiles exact inputs:

    x = [y_p (MN), y_s (M), w_p (MN), w_s (M)],   u = [y_i (MN), f_p (MN), f_s (MN)]
    outputs [y_p (MN), y_s (M), v_p (MN), v_s (M), a_p (MN), a_s (M)]

For M = N = 1: x = [y_p, y_s, w_p, v_s], u = [y_i, f_p, f_s], outputs as OUTPUT_NAMES.

Pitch (``consist.pitch``, issue 24): each car body i also rotates by theta[i] [rad] about
its centre of mass, nose-up positive (its front rises). Link j of car i sits x_j ahead of
the centre (``Consist.link_levers``, forward positive) and moves with y_s[i] + x_j theta[i]
(small angles); the body's ends at +-l_b/2 (``Consist.body_length``). Then
    J theta[i]'' = sum_{j of car i} x_j [-c_s (y_s[i]' + x_j theta[i]' - y_p[j]') - k_s (...) + f_s[j]]
                   + intercar moments,
with J = ``pitch_inertia`` (the consist's value, or a uniform body's m_s l_b^2 / 12), the
link terms of m_p y_p'' and m_s y_s'' on y_s + x_j theta in place of y_s, and the intercar
k_v, c_v acting between car i's rear end (y_s[i] - theta[i] l_b/2) and car i+1's front end
(y_s[i+1] + theta[i+1] l_b/2). DOFs y = [y_p (MN), y_s (M), theta (M)]; the state, input
and output blocks as above with theta and its rate omega = theta' after y_s and v_s:
    x = [y_p, y_s, theta, w_p, v_s, omega],  outputs [y_p, y_s, theta, v_p, v_s, omega, a_p, a_s, alpha]
Without pitch the matrices are the heave-only ones above, computed as before (bit-identical).
"""
from __future__ import annotations

from dataclasses import dataclass

from typing import TYPE_CHECKING
import numpy as np

if TYPE_CHECKING:  # python-control is imported where it is used: it costs seconds at start-up
    import control

from .consist import Consist
from .parameters import VehicleParameters

STATE_NAMES = ("y_p", "y_s", "w_p", "v_s")     # M = N = 1
INPUT_NAMES = ("y_i", "f_p", "f_s")
OUTPUT_NAMES = ("y_p", "y_s", "v_p", "v_s", "a_p", "a_s")
SINGLE = Consist()  # the 2-DOF vehicle: one car on one magnet


@dataclass(frozen=True)
class VehicleMatrices:
    """Continuous-time A, B, C, D with ``x``, ``u``, outputs as in the module doc."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    n_magnets: int = 1
    n_cars: int = 1


@dataclass(frozen=True)
class MCKMatrices:
    """Second-order form M y'' + C y' + K y = C_g y_i' + K_g y_i + B_f [f_p; f_s].

    DOF order y = [y_p (MN), y_s (M)]; C_g, K_g are (MN+M) x MN; B_f is (MN+M) x 2MN.
    """

    m: np.ndarray
    c: np.ndarray
    k: np.ndarray
    c_g: np.ndarray
    k_g: np.ndarray
    b_f: np.ndarray


def _spring(mat: np.ndarray, a: int, b: int | None, value: float) -> None:
    """Add an element of stiffness/damping ``value`` between DOFs a and b (None: ground)."""
    mat[a, a] += value
    if b is not None:
        mat[b, b] += value
        mat[a, b] -= value
        mat[b, a] -= value


def _element(mat: np.ndarray, e: np.ndarray, value: float) -> None:
    """Add an element of stiffness/damping ``value`` whose elongation is e . y."""
    mat += value * np.outer(e, e)


def pitch_inertia(p: VehicleParameters, consist: Consist) -> float:
    """J [kg m^2] of one car body about its centre of mass: ``consist.pitch_inertia``, or
    (0 there) a uniform body's m_s l_b^2 / 12, l_b = ``consist.body_length`` (an assumption:
    the study gives no pitch inertia, docs/conventions.md)."""
    if consist.pitch_inertia > 0:
        return consist.pitch_inertia
    return p.secondary_mass * consist.body_length ** 2 / 12.0


def _mck_pitch(p: VehicleParameters, consist: Consist) -> MCKMatrices:
    """``mck_matrices`` with a pitch DOF per car: y = [y_p (MN), y_s (M), theta (M)]."""
    n, cars = consist.n_magnets, consist.n_cars
    nd = n + 2 * cars
    inertia = pitch_inertia(p, consist)
    mass = np.diag(np.concatenate([np.full(n, p.primary_mass), np.full(cars, p.secondary_mass),
                                   np.full(cars, inertia)]))
    damp, stiff = np.zeros((nd, nd)), np.zeros((nd, nd))
    lever = consist.link_levers
    b_f = np.zeros((nd, 2 * n))
    b_f[:n, :n] = np.eye(n)
    for j, i in enumerate(consist.magnet_car):
        _spring(damp, j, None, p.primary_damping)
        _spring(stiff, j, None, p.primary_stiffness)
        e = np.zeros(nd)                     # link j's stroke: y_s + x_j theta - y_p
        e[j], e[n + int(i)], e[n + cars + int(i)] = -1.0, 1.0, lever[j]
        _element(damp, e, p.secondary_damping)
        _element(stiff, e, p.secondary_stiffness)
        b_f[:, n + j] = e                    # +f_s at the body point (force and moment), -f_s on the magnet
    half = 0.5 * consist.body_length
    for i in range(cars - 1):
        e = np.zeros(nd)                     # car i's rear end minus car i+1's front end
        e[n + i], e[n + cars + i], e[n + i + 1], e[n + cars + i + 1] = 1.0, -half, -1.0, -half
        _element(damp, e, consist.intercar_damping)
        _element(stiff, e, consist.intercar_stiffness)
    c_g, k_g = np.zeros((nd, n)), np.zeros((nd, n))
    c_g[:n, :n] = np.eye(n) * p.primary_damping
    k_g[:n, :n] = np.eye(n) * p.primary_stiffness
    return MCKMatrices(mass, damp, stiff, c_g, k_g, b_f)


def dofs(consist: Consist) -> int:
    """Degrees of freedom of the vehicle: M*N + M, and M more with pitch."""
    return consist.n_magnets + consist.n_cars * (2 if consist.pitch else 1)


def mck_matrices(p: VehicleParameters, consist: Consist = SINGLE) -> MCKMatrices:
    """Mass, damping, stiffness and input matrices of the M x N vehicle (``p`` per magnet/link)."""
    if consist.pitch:
        return _mck_pitch(p, consist)
    n, cars = consist.n_magnets, consist.n_cars
    nd = n + cars
    mass = np.diag(np.concatenate([np.full(n, p.primary_mass), np.full(cars, p.secondary_mass)]))
    damp, stiff = np.zeros((nd, nd)), np.zeros((nd, nd))
    for j, i in enumerate(consist.magnet_car):
        _spring(damp, j, None, p.primary_damping)
        _spring(stiff, j, None, p.primary_stiffness)
        _spring(damp, j, n + int(i), p.secondary_damping)
        _spring(stiff, j, n + int(i), p.secondary_stiffness)
    for i in range(cars - 1):
        _spring(damp, n + i, n + i + 1, consist.intercar_damping)
        _spring(stiff, n + i, n + i + 1, consist.intercar_stiffness)
    c_g, k_g = np.zeros((nd, n)), np.zeros((nd, n))
    c_g[:n, :n] = np.eye(n) * p.primary_damping
    k_g[:n, :n] = np.eye(n) * p.primary_stiffness
    b_f = np.zeros((nd, 2 * n))
    b_f[:n, :n] = np.eye(n)
    for j, i in enumerate(consist.magnet_car):
        b_f[j, n + j] = -1.0
        b_f[n + int(i), n + j] = 1.0
    return MCKMatrices(mass, damp, stiff, c_g, k_g, b_f)


def first_order(m: np.ndarray, c: np.ndarray, k: np.ndarray, c_r: np.ndarray, k_r: np.ndarray,
                b_u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """First-order form of M y'' + C y' + K y = C_r r' + K_r r + B_u u with r' eliminated.

    State x = [y, z], z = y' - G r with G = M^-1 C_r (so that a step in r is exact: the
    impulse C_r r' becomes the jump y' = z + G r). Returns (A, B, G) with
    x' = A x + B [r; u] and y' = z + G r.
    """
    nd = m.shape[0]
    diag = np.diag(m)
    minv = np.diag(1.0 / diag) if np.array_equal(m, np.diag(diag)) else np.linalg.inv(m)
    g = minv @ c_r
    nr, nu = c_r.shape[1], b_u.shape[1]
    a = np.zeros((2 * nd, 2 * nd))
    b = np.zeros((2 * nd, nr + nu))
    a[:nd, nd:] = np.eye(nd)
    b[:nd, :nr] = g
    a[nd:, :nd] = -minv @ k
    a[nd:, nd:] = -minv @ c
    b[nd:, :nr] = minv @ (k_r - c @ g)
    b[nd:, nr:] = minv @ b_u
    return a, b, g


def vehicle_matrices(p: VehicleParameters, consist: Consist = SINGLE) -> VehicleMatrices:
    """State-space matrices of the M x N vehicle (layout in the module doc).

    a_p, a_s are the regular parts of the accelerations: a guideway velocity y_i' adds
    (c_p/m_p) y_i' to a_p (an impulse for a step), which the caller adds (see Plant).
    """
    mck = mck_matrices(p, consist)
    n = consist.n_magnets
    nd = dofs(consist)
    a, b, g = first_order(mck.m, mck.c, mck.k, mck.c_g, mck.k_g, mck.b_f)
    nu = 3 * n
    c = np.vstack([np.eye(2 * nd), a[nd:]])
    d = np.vstack([np.zeros((nd, nu)),
                   np.hstack([g, np.zeros((nd, 2 * n))]),
                   b[nd:]])
    return VehicleMatrices(a, b, c, d, n, consist.n_cars)


def vehicle_state_space(p: VehicleParameters) -> control.StateSpace:
    """The vehicle as a named python-control ``StateSpace`` (inputs y_i, f_p, f_s)."""
    import control

    m = vehicle_matrices(p)
    return control.ss(m.a, m.b, m.c, m.d, states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                      outputs=list(OUTPUT_NAMES), name="vehicle")


def passive_transfer_functions(p: VehicleParameters) -> tuple[control.TransferFunction, control.TransferFunction]:
    """G_p = Y_p/Y_i and G_s = Y_s/Y_i of Eqs. 32-33, written out as in the study."""
    import control

    mp, ms = p.primary_mass, p.secondary_mass
    cp, cs = p.primary_damping, p.secondary_damping
    kp, ks = p.primary_stiffness, p.secondary_stiffness
    den = [mp * ms, mp * cs + ms * (cp + cs), mp * ks + ms * (kp + ks) + cp * cs,
           cp * ks + cs * kp, kp * ks]
    gp = control.tf([ms * cp, ms * kp + cp * cs, cp * ks + cs * kp, kp * ks], den)
    gs = control.tf([cp * cs, cp * ks + cs * kp, kp * ks], den)
    return gp, gs


def state_from_motion(p: VehicleParameters, y_p: float, v_p: float, y_s: float, v_s: float,
                      y_i: float) -> np.ndarray:
    """2-DOF state vector x = [y_p, y_s, w_p, v_s] from positions [m] and velocities [m/s]."""
    return np.array([y_p, y_s, v_p - p.primary_damping / p.primary_mass * y_i, v_s])

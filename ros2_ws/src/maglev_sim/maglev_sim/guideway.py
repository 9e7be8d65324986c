"""Flexible guideway: Bernoulli-Euler beams under moving loads, by modal superposition
(Cai, Chen & Rote, ANL-92/43, 1992, Section 2.3, Eqs. 13-26; Table 1).

Pure numpy/scipy (no rclpy). Everything SI: m, s, kg, N, N m^2, rad/s.

Sign convention (the project's, docs/conventions.md): the beam displacement w(x, t) is
**up positive**, measured from the unloaded, straight beam; a force on the beam is **up
positive**, so a vehicle's weight W is the force F = -W and deflects the beam to w < 0.
Eq. 13 of the study, EI w'''' + C w_t + m w_tt = F, is linear and therefore holds
unchanged when w and F are both counted up. The study counts its guideway deflection
down in Eq. 4 (the spring term k_p (y_p + y_g) with the magnet y_p up) but up in Eq. 15
(k_p (y_p - y_k)), and Eq. 15's f is the force on the beam counted *down*. Mapped onto
up-positive coordinates about static equilibrium (y_i = w(x_j, t) under magnet j, the
convention of ``maglev_sim.vehicle``), the force that magnet j puts on the beam is

    F_j = -W_j + c_p (y_p' - y_i') + k_p (y_p - y_i) - f_p,

with W_j the static weight it carries and f_p the primary actuator force on the magnet
(its reaction acts on the guideway). This module takes the F_j as given (it is not yet
coupled to the plant).

Model (docs/guideway.md has the derivations and the measured accuracy):

    w(x, t) = sum_n phi_n(x) q_n(t)                                           (Eq. 20)
    q_n'' + 2 zeta omega_n q_n' + omega_n^2 q_n = (1/M_n) sum_k F_k phi_n(x_k(t))   (Eq. 25)
    M_n = integral over the beam of m phi_n^2 dx,   omega_n = (lambda_n/L)^2 sqrt(EI/m) (Eq. 26)

Two span layouts (``layout``):

* ``"single_span"``: every span of length L simply supported on its own;
  phi_n = sin(n pi x / L), lambda_n = n pi (Eq. 21 without the study's sqrt(2)).
* ``"two_span"``: beams of two equal spans (length 2L), simply supported at 0, L, 2L and
  continuous in slope and moment over the middle support. Two mode families, both used,
  sorted by frequency: antisymmetric about x = L, phi = sin(j pi x / L), lambda = j pi;
  symmetric, each half a pinned-clamped span, phi = sin(beta u) - (sin lambda / sinh
  lambda) sinh(beta u) with u = min(x, 2L - x), beta = lambda / L, tan lambda = tanh
  lambda (Eq. 24). The full characteristic equation is
  sin(lambda) [sin(lambda) cosh(lambda) - cos(lambda) sinh(lambda)] = 0.

Time stepping: each modal oscillator is advanced exactly (matrix exponential of the
damped oscillator with the input polynomial) for a modal force held over the step:
``"foh"`` (default; linear between the forces at the start and end positions),
``"midpoint"`` (held at the mid-step positions) or ``"zoh"`` (held at the start; first
order, for comparison). FOH and midpoint converge as h^2 (measured in docs/guideway.md).
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Mapping

import numpy as np
import scipy.linalg
import scipy.optimize
import yaml

from .parameters import ParameterError, _Validated, study_file, short_repr

Layout = Literal["single_span", "two_span"]
Normalisation = Literal["unit_max", "study", "mass"]
Hold = Literal["foh", "midpoint", "zoh"]

LAYOUTS: tuple[str, ...] = ("single_span", "two_span")
NORMALISATIONS: tuple[str, ...] = ("unit_max", "study", "mass")
HOLDS: tuple[str, ...] = ("foh", "midpoint", "zoh")
_PROPAGATOR_CACHE_SIZE = 16


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class BeamParameters(_Validated):
    """Guideway span of Table 1 (Bernoulli-Euler beam, uniform, SI units)."""

    span_length: float        # L [m], one span (a two-span beam is 2 L long)
    bending_stiffness: float  # EI [N m^2]
    mass_per_length: float    # m [kg/m]
    modal_damping: float      # zeta_n [-], fraction of critical, the same for every mode
    n_modes: int = 5          # modes kept per beam (>= 1)
    _non_negative = ("modal_damping",)

    def __post_init__(self) -> None:
        super().__post_init__()
        owner = type(self).__name__
        if self.modal_damping >= 1.0:
            raise ParameterError(f"{owner}.modal_damping = {short_repr(self.modal_damping)}: expected a "
                                 "fraction of critical damping in [0, 1) (3 % is 0.03)")
        n = self.n_modes
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"{owner}.n_modes = {short_repr(n)}: expected an integer >= 1")
        object.__setattr__(self, "n_modes", int(n))

    @property
    def wave_speed(self) -> float:
        """sqrt(EI/m) [m^2/s]: omega_n = (lambda_n / L)^2 sqrt(EI/m)."""
        return math.sqrt(self.bending_stiffness / self.mass_per_length)

    @property
    def fundamental_frequency(self) -> float:
        """f_1 = omega_1 / 2 pi [Hz] of a simply supported span (also of the two-span beam)."""
        return (math.pi / self.span_length) ** 2 * self.wave_speed / (2.0 * math.pi)

    @property
    def critical_speed(self) -> float:
        """v_c = 2 f_1 L [m/s] (Section 2.5): the speed ratio is alpha = v / v_c."""
        return 2.0 * self.fundamental_frequency * self.span_length


def load_beam_parameters(path: str | Path | None = None) -> BeamParameters:
    """The ``guideway:`` section of a study file (default: the TR06 study file).

    Raises:
        ParameterError: the section or a key is missing or unknown, or a value is out of range.
        FileNotFoundError: ``path`` does not exist.
    """
    path = Path(path) if path is not None else study_file()
    return _load_beam_parameters(path, path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _load_beam_parameters(path: Path, mtime_ns: int) -> BeamParameters:
    """Parse once per file version (a sweep builds thousands of runs; BeamParameters is frozen)."""
    with open(path, encoding="utf-8") as stream:
        raw = yaml.safe_load(stream)
    if not isinstance(raw, dict) or not isinstance(raw.get("guideway"), dict):
        raise ParameterError(f"{path}: section 'guideway' missing or not a mapping")
    section: Mapping[str, Any] = raw["guideway"]
    required = ("span_length", "bending_stiffness", "mass_per_length", "modal_damping", "n_modes")
    missing = [key for key in required if key not in section]
    if missing:
        raise ParameterError(f"{path}:guideway: missing key(s) {missing}; expected all of {list(required)}")
    return BeamParameters.from_mapping(section, where=f"{path}:guideway")


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise ParameterError(f"{name} = {short_repr(value)}: expected one of {list(choices)}")
    return value


def _check_positive_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ParameterError(f"{name} = {short_repr(value)}: expected an integer >= 1")
    return int(value)


def _check_positive_float(name: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} = {short_repr(value)}: expected a number") from None
    if not math.isfinite(number) or number <= 0.0:
        raise ParameterError(f"{name} = {short_repr(value)}: expected a finite value > 0")
    return number


def _as_vector(name: str, value: Any, length: int | None = None) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = array.reshape(1)
    if array.ndim != 1:
        raise ParameterError(f"{name}: expected a 1-D array, got shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise ParameterError(f"{name}: expected {length} values (one per load), got {array.shape[0]}")
    if not math.isfinite(float(array.sum())) and not np.isfinite(array).all():  # sum: fast path
        raise ParameterError(f"{name}: expected finite values, got {short_repr(array)}")
    return array


# --------------------------------------------------------------------------- eigenvalues

def two_span_characteristic(lam: Any) -> np.ndarray:
    """sin(l) [sin(l) - cos(l) tanh(l)]: the two-span characteristic function divided by
    cosh(l) (no overflow); its positive roots l = beta L are the two-span eigenvalues.

    The unscaled form sin(l) [sin(l) cosh(l) - cos(l) sinh(l)] = 0 is the determinant of
    the eight boundary and continuity conditions (docs/guideway.md): sin(l) = 0 gives the
    antisymmetric modes, tan(l) = tanh(l) (Eq. 24) the symmetric ones.
    """
    lam = np.asarray(lam, dtype=float)
    return np.sin(lam) * (np.sin(lam) - np.cos(lam) * np.tanh(lam))


def symmetric_two_span_roots(count: int) -> np.ndarray:
    """The first ``count`` positive roots of tan(l) = tanh(l) (Eq. 24): 3.9266, 7.0686, ...

    Root k lies in (k pi, k pi + pi/2), where g(l) = sin(l) - cos(l) tanh(l) changes sign.
    """
    count = _check_positive_int("count", count)
    roots = np.empty(count)
    for k in range(1, count + 1):
        g = lambda lam: math.sin(lam) - math.cos(lam) * math.tanh(lam)  # noqa: E731
        roots[k - 1] = scipy.optimize.brentq(g, k * math.pi, k * math.pi + 0.5 * math.pi,
                                             xtol=1e-15, rtol=4 * np.finfo(float).eps)
    return roots


def two_span_eigenvalues(count: int) -> tuple[np.ndarray, np.ndarray]:
    """The first ``count`` eigenvalues lambda_n = beta_n L of the two-span beam, ascending,
    and a mask that is True for the symmetric ones. They alternate: pi (antisymmetric),
    3.9266 (symmetric), 2 pi, 7.0686, 3 pi, 10.2102, ...
    """
    count = _check_positive_int("count", count)
    n_anti = (count + 1) // 2
    n_sym = count // 2
    lam = np.concatenate([np.pi * np.arange(1, n_anti + 1),
                          symmetric_two_span_roots(n_sym) if n_sym else np.empty(0)])
    symmetric = np.concatenate([np.zeros(n_anti, bool), np.ones(n_sym, bool)])
    order = np.argsort(lam, kind="stable")
    return lam[order], symmetric[order]


# --------------------------------------------------------------------------- mode shapes

class BeamModes:
    """Mode shapes, natural frequencies and modal masses of one beam.

    A beam is one span (``single_span``, length L) or two continuous spans (``two_span``,
    length 2L). Positions are local to the beam, x in [0, beam_length] [m]; shapes are zero
    outside. ``normalisation`` scales the shapes: ``"unit_max"`` (max |phi_n| = 1, so a
    single span has phi_n = sin(n pi x/L)), ``"study"`` ((1/length) int phi_n^2 dx = 1, the
    sqrt(2) sin of Eq. 21, so M_n = m * length) or ``"mass"`` (M_n = 1 kg; phi in kg^-1/2).
    The physics (deflections) does not depend on the choice.

    Attributes (arrays of length n_modes, ascending frequency):
        eigenvalues   lambda_n = beta_n L [-] (L the span length)
        wavenumbers   beta_n [1/m]
        omegas        omega_n [rad/s];  frequencies  omega_n / 2 pi [Hz]
        damping       zeta_n [-]
        modal_masses  M_n = int m phi_n^2 dx over the beam [kg] (closed form)
        families      "simply_supported", "antisymmetric" or "symmetric" per mode
    """

    def __init__(self, params: BeamParameters, layout: Layout = "single_span",
                 normalisation: Normalisation = "unit_max") -> None:
        if not isinstance(params, BeamParameters):
            raise ParameterError(f"params = {short_repr(params)}: expected a BeamParameters")
        self.params = params
        self.layout = _check_choice("layout", layout, LAYOUTS)
        self.normalisation = _check_choice("normalisation", normalisation, NORMALISATIONS)
        L = params.span_length
        n = params.n_modes
        if layout == "single_span":
            self.beam_length = L
            lam = np.pi * np.arange(1, n + 1, dtype=float)
            symmetric = np.zeros(n, bool)
            families = ("simply_supported",) * n
        else:
            self.beam_length = 2.0 * L
            lam, symmetric = two_span_eigenvalues(n)
            families = tuple("symmetric" if s else "antisymmetric" for s in symmetric)
        self.n_modes = n
        self.eigenvalues = lam
        self.symmetric = symmetric
        self.families = families
        self.wavenumbers = lam / L
        self.omegas = self.wavenumbers ** 2 * params.wave_speed
        self.frequencies = self.omegas / (2.0 * np.pi)
        self.damping = np.full(n, params.modal_damping)
        # r = sin(lambda)/sinh(lambda) for the symmetric modes (0 for the others)
        self._r = np.where(symmetric, np.sin(lam) / np.sinh(np.where(symmetric, lam, 1.0)), 0.0)
        # sin(lambda) / (1 - exp(-2 lambda)) of the symmetric modes, 0 for the others
        self._sinh_coeff = np.where(symmetric, np.sin(lam) / (1.0 - np.exp(-2.0 * lam)), 0.0)
        # integral of the raw shape squared over the beam [m]
        if layout == "single_span":
            raw_integral = np.full(n, L / 2.0)
        else:
            # antisymmetric: int_0^{2L} sin^2 = L; symmetric: 2 (L/2)(1 - r^2) (docs/guideway.md)
            raw_integral = np.where(symmetric, L * (1.0 - self._r ** 2), L)
        if normalisation == "unit_max":
            self._scale = 1.0 / self._raw_max_abs()
        elif normalisation == "study":
            self._scale = np.sqrt(self.beam_length / raw_integral)
        else:
            self._scale = 1.0 / np.sqrt(params.mass_per_length * raw_integral)
        self.modal_masses = params.mass_per_length * raw_integral * self._scale ** 2

    # raw (unscaled) shapes ------------------------------------------------------------
    def _raw(self, x: np.ndarray, derivative: int) -> np.ndarray:
        """Raw shapes (derivative 0), slopes (1) or curvatures (2) at local positions x
        (...) -> (..., n).

        Two-span beam, with u = min(x, 2L - x) and sgn = +1 left of the middle support,
        -1 right of it: antisymmetric modes sin(beta x) = sgn sin(beta u); symmetric modes
        sin(beta u) - sin(lambda) sinh(beta u) / sinh(lambda), the ratio of sinh written
        as exp(beta u - lambda) (1 - exp(-2 beta u)) / (1 - exp(-2 lambda)) (no overflow).
        """
        beta = self.wavenumbers
        inside = (x >= 0.0) & (x <= self.beam_length)
        if self.layout == "single_span":
            bx = x[..., None] * beta
            out = (np.sin(bx), beta * np.cos(bx), -beta ** 2 * np.sin(bx))[derivative]
            return out * inside[..., None]
        L = self.params.span_length
        right = x > L
        sgn = np.where(right, -1.0, 1.0)[..., None]
        u = np.where(right, 2.0 * L - x, x)
        bu = u[..., None] * beta
        family = np.where(self.symmetric, 1.0, sgn)          # sgn for antisymmetric modes
        decay = np.exp(bu - self.eigenvalues) * self._sinh_coeff
        e2 = np.exp(-2.0 * bu)
        if derivative == 0:
            out = family * np.sin(bu) - decay * (1.0 - e2)
        elif derivative == 1:
            out = sgn * beta * (family * np.cos(bu) - decay * (1.0 + e2))
        else:   # d2/dx2 of f(u(x)) is f''(u): (du/dx)^2 = 1
            out = -beta ** 2 * (family * np.sin(bu) + decay * (1.0 - e2))
        return out * inside[..., None]

    def _raw_max_abs(self) -> np.ndarray:
        if self.layout == "single_span":
            return np.ones(self.n_modes)
        grid = np.linspace(0.0, self.params.span_length, 4001)
        values = np.abs(self._raw(grid, 0))
        peaks = values.max(axis=0)
        dx = grid[1] - grid[0]
        for i in np.flatnonzero(self.symmetric):
            j = int(np.argmax(values[:, i]))
            lo, hi = grid[max(j - 1, 0)], grid[min(j + 1, grid.size - 1)]
            res = scipy.optimize.minimize_scalar(
                lambda xx: -abs(float(self._raw(np.array([xx]), 0)[0, i])),
                bounds=(lo, hi), method="bounded", options={"xatol": 1e-9 * dx})
            peaks[i] = max(peaks[i], -res.fun)
        return peaks

    # public evaluation -----------------------------------------------------------------
    def shapes(self, x: Any) -> np.ndarray:
        """phi_n(x) at local positions x [m] (any shape) -> array x.shape + (n_modes,);
        zero outside [0, beam_length]."""
        return self._raw(np.asarray(x, dtype=float), 0) * self._scale

    def slopes(self, x: Any) -> np.ndarray:
        """dphi_n/dx(x) [1/m] at local positions x -> x.shape + (n_modes,); zero outside."""
        return self._raw(np.asarray(x, dtype=float), 1) * self._scale

    def curvatures(self, x: Any) -> np.ndarray:
        """d2phi_n/dx2(x) [1/m^2] at local positions x -> x.shape + (n_modes,); zero outside."""
        return self._raw(np.asarray(x, dtype=float), 2) * self._scale

    def table(self, max_step: float | None = None) -> tuple[np.ndarray, float]:
        """(tab, dx): phi, phi', phi'' on a uniform grid over the beam, tab (n_pts, n_modes, 3),
        for cubic Hermite interpolation (maglev_sim.guideway_kernel). The grid has a node on
        every support (a whole number of steps per span: the third derivative jumps over the
        middle support of a two-span beam) and at most ``max_step`` [m] between nodes
        (default: beta_max dx = 0.02, at least 400 steps per span), so interpolated shapes
        and slopes are within about (beta dx)^4 / 384 = 4e-10 of their scale."""
        span = self.params.span_length
        if max_step is None:
            max_step = 0.02 / float(self.wavenumbers.max())
        per_span = max(400, int(math.ceil(span / max_step)))
        spans = int(round(self.beam_length / span))
        x = np.linspace(0.0, self.beam_length, spans * per_span + 1)
        tab = np.stack([self._raw(x, d) * self._scale for d in (0, 1, 2)], axis=-1)
        return np.ascontiguousarray(tab), float(x[1] - x[0])

    def static_deflection(self, x: Any, load_position: float, force: float) -> np.ndarray:
        """Static w(x) [m] of the truncated modal series under a force [N, up +] at
        ``load_position`` (local): sum_n phi_n(x) phi_n(a) F / (M_n omega_n^2)."""
        phi_a = self.shapes(np.array([float(load_position)]))[0]
        return self.shapes(x) @ (phi_a * float(force) / (self.modal_masses * self.omegas ** 2))


# --------------------------------------------------------------------------- propagators

@dataclass(frozen=True)
class ModalPropagator:
    """Exact one-step map of q'' + 2 zeta omega q' + omega^2 q = u(s), s = tau/h in [0, 1],
    for u(s) = c0 + c1 s (per mode, arrays of length n; u in m/s^2 per unit shape):

        q1 = a11 q0 + a12 v0 + g0q c0 + g1q c1
        v1 = a21 q0 + a22 v0 + g0v c0 + g1v c1          (v = q')

    ``foh_matrix`` (4n, 2n) maps the row [q0, v0, u(0), u(1)] to [q1, v1] (c0 = u(0),
    c1 = u(1) - u(0)); ``hold_matrix`` (3n, 2n) maps [q0, v0, u] to [q1, v1] for a held u.
    """

    step: float
    a11: np.ndarray
    a12: np.ndarray
    a21: np.ndarray
    a22: np.ndarray
    g0q: np.ndarray
    g0v: np.ndarray
    g1q: np.ndarray
    g1v: np.ndarray
    foh_matrix: np.ndarray
    hold_matrix: np.ndarray

    @classmethod
    def build(cls, omegas: np.ndarray, damping: np.ndarray, h: float) -> "ModalPropagator":
        """Matrix exponential of the augmented system [q, v, u, du/ds] over one step h [s]."""
        h = _check_positive_float("step", h)
        n = len(omegas)
        c = np.empty((8, n))
        for i, (w, z) in enumerate(zip(omegas, damping)):
            aug = np.zeros((4, 4))
            aug[0, 1] = h
            aug[1, 0] = -w * w * h
            aug[1, 1] = -2.0 * z * w * h
            aug[1, 2] = h
            aug[2, 3] = 1.0
            e = scipy.linalg.expm(aug)
            c[:, i] = (e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2], e[0, 3], e[1, 3])
        a11, a12, a21, a22, g0q, g0v, g1q, g1v = c
        blocks = lambda top, bottom: np.hstack([np.diag(top), np.diag(bottom)])  # noqa: E731
        foh = np.vstack([blocks(a11, a21), blocks(a12, a22), blocks(g0q - g1q, g0v - g1v),
                         blocks(g1q, g1v)])
        hold = np.vstack([blocks(a11, a21), blocks(a12, a22), blocks(g0q, g0v)])
        return cls(h, a11, a12, a21, a22, g0q, g0v, g1q, g1v, foh, hold)


# --------------------------------------------------------------------------- beam line

@dataclass(frozen=True)
class LoadPointKinematics:
    """Guideway under each load: deflection w [m], slope dw/dx [-], dw/dt [m/s] at the
    fixed point and the rate seen by a load moving at the given speed, dw/dt + v dw/dx
    [m/s] (what c_p (y_p' - y_i') needs). All up positive, arrays of length K."""

    deflection: np.ndarray
    slope: np.ndarray
    velocity: np.ndarray
    rate: np.ndarray


class BeamModalState:
    """Modal coordinates of a line of ``n_spans`` spans (global x from 0 to n_spans L):
    n_spans independent simply supported spans, or n_spans/2 two-span beams.

    ``q``, ``qdot``: views (n_beams, n_modes) [m per unit shape, m/s per unit shape].
    Positions are global [m]; loads outside [0, n_spans L] (e.g. on the rigid approach)
    act on nothing and see w = 0.
    """

    def __init__(self, modes: BeamModes, n_spans: int) -> None:
        if not isinstance(modes, BeamModes):
            raise ParameterError(f"modes = {short_repr(modes)}: expected a BeamModes")
        n_spans = _check_positive_int("n_spans", n_spans)
        if modes.layout == "two_span" and n_spans % 2:
            raise ParameterError(f"n_spans = {n_spans}: expected an even number of spans for "
                                 "layout 'two_span' (each beam has two spans)")
        self.modes = modes
        self.n_spans = n_spans
        self.span_length = modes.params.span_length
        self.beam_length = modes.beam_length
        self.n_beams = n_spans if modes.layout == "single_span" else n_spans // 2
        self.line_length = n_spans * self.span_length
        n = modes.n_modes
        # rows: beams, plus one always-zero row for points off the line; columns [q | q']
        self._z = np.zeros((self.n_beams + 1, 2 * n))
        self.time = 0.0
        self._propagators: dict[float, ModalPropagator] = {}
        self._inv_mass = 1.0 / modes.modal_masses
        self._cols = np.arange(n)
        self._cache: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._mid = (np.arange(n_spans) + 0.5) * self.span_length
        self._mid_beam, mid_local = self.locate(self._mid)
        self._mid_phi = modes.shapes(mid_local)

    @property
    def q(self) -> np.ndarray:
        """Modal displacements (n_beams, n_modes) [m per unit shape] (a view)."""
        return self._z[: self.n_beams, : self.modes.n_modes]

    @property
    def qdot(self) -> np.ndarray:
        """Modal velocities (n_beams, n_modes) [m/s per unit shape] (a view)."""
        return self._z[: self.n_beams, self.modes.n_modes:]

    def reset(self) -> None:
        """Beam at rest, undeflected, time 0."""
        self._z[:] = 0.0
        self.time = 0.0

    def propagator(self, h: float) -> ModalPropagator:
        """The exact step map for step h [s], built once per step size and cached."""
        prop = self._propagators.get(h)
        if prop is None:
            prop = ModalPropagator.build(self.modes.omegas, self.modes.damping, h)
            if len(self._propagators) >= _PROPAGATOR_CACHE_SIZE:
                self._propagators.pop(next(iter(self._propagators)))
            self._propagators[h] = prop
        return prop

    # geometry ---------------------------------------------------------------------------
    def locate(self, positions: Any) -> tuple[np.ndarray, np.ndarray]:
        """Beam index (n_beams where the point is off the line) and local position [m]
        (-1 off the line) of global positions."""
        x = np.asarray(positions, dtype=float)
        on_line = (x >= 0.0) & (x <= self.line_length)
        beam = np.minimum(np.floor(x * (1.0 / self.beam_length)), self.n_beams - 1)
        local = np.where(on_line, x - beam * self.beam_length, -1.0)
        beam = np.where(on_line, beam, self.n_beams).astype(np.intp)
        return beam, local

    def _shapes_at(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(beam index, local position, phi (..., n)) at global x; the last two position
        arrays are cached (a step's end positions are the next step's start)."""
        for cx, beam, local, phi in self._cache:
            if cx.shape == x.shape and (cx == x).all():
                return beam, local, phi
        beam, local = self.locate(x)
        phi = self.modes.shapes(local)
        self._cache = [(x.copy(), beam, local, phi)] + self._cache[:1]
        return beam, local, phi

    def modal_accelerations(self, positions: Any, forces: Any) -> np.ndarray:
        """(1/M_n) sum_k F_k phi_n(x_k) per beam and mode [m/s^2 per unit shape],
        array (n_beams, n_modes). positions [m] global, forces [N] up positive."""
        x = _as_vector("positions", positions)
        f = _as_vector("forces", forces, x.shape[0])
        return self._accelerations(x, f)[: self.n_beams]

    def _accelerations(self, x: np.ndarray, f: np.ndarray) -> np.ndarray:
        """(n_beams + 1, n) with the off-line row (always 0: shapes vanish there)."""
        beam, _, phi = self._shapes_at(x)
        n = self.modes.n_modes
        idx = (beam[:, None] * n + self._cols).ravel()
        acc = np.bincount(idx, weights=(phi * (f[:, None] * self._inv_mass)).ravel(),
                          minlength=(self.n_beams + 1) * n)
        return acc.reshape(self.n_beams + 1, n)

    # stepping ---------------------------------------------------------------------------
    def advance(self, h: float, positions: Any, forces: Any, positions_end: Any = None,
                forces_end: Any = None, hold: Hold = "foh") -> None:
        """Advance the modal coordinates by one step h [s] (exact for the held input).

        Args:
            h: step [s] (> 0). Propagators are cached per distinct h.
            positions: global load positions at the start of the step [m], shape (K,).
            forces: forces on the beam at the start of the step [N, up +], shape (K,).
            positions_end: positions at the end of the step (default: unchanged).
            forces_end: forces at the end of the step (default: ``forces``, i.e. a force
                held over the step while its load moves).
            hold: "foh" (modal force linear between its start and end values), "midpoint"
                (held at the mid-step positions and forces) or "zoh" (held at the start).
        """
        x0 = _as_vector("positions", positions)
        f0 = _as_vector("forces", forces, x0.shape[0])
        x1 = x0 if positions_end is None else _as_vector("positions_end", positions_end, x0.shape[0])
        f1 = f0 if forces_end is None else _as_vector("forces_end", forces_end, x0.shape[0])
        if hold not in HOLDS:
            _check_choice("hold", hold, HOLDS)
        prop = self.propagator(h)
        if hold == "foh":
            # one bincount for [u(0) | u(1)]: columns 0..n-1 start, n..2n-1 end of the step
            n = self.modes.n_modes
            beam0, _, phi0 = self._shapes_at(x0)
            beam1, _, phi1 = self._shapes_at(x1)
            g0 = f0[:, None] * self._inv_mass
            g1 = g0 if f1 is f0 else f1[:, None] * self._inv_mass
            idx = np.concatenate([beam0[:, None] * (2 * n) + self._cols,
                                  beam1[:, None] * (2 * n) + (self._cols + n)]).ravel()
            acc = np.bincount(idx, weights=np.concatenate([phi0 * g0, phi1 * g1]).ravel(),
                              minlength=(self.n_beams + 1) * 2 * n)
            rows = np.concatenate([self._z, acc.reshape(self.n_beams + 1, 2 * n)], axis=1)
            self._z = rows @ prop.foh_matrix
        else:
            if hold == "midpoint":
                x0, f0 = 0.5 * (x0 + x1), 0.5 * (f0 + f1)
            rows = np.concatenate([self._z, self._accelerations(x0, f0)], axis=1)
            self._z = rows @ prop.hold_matrix
        self.time += prop.step

    # outputs ----------------------------------------------------------------------------
    def _field(self, positions: Any, derivative: int, velocity: bool) -> np.ndarray:
        x = np.asarray(positions, dtype=float)
        beam, local, phi = self._shapes_at(x)
        if derivative:
            phi = self.modes.slopes(local)
        n = self.modes.n_modes
        coords = self._z[:, n:] if velocity else self._z[:, :n]
        return (phi * coords[beam]).sum(axis=-1)

    def deflection(self, positions: Any) -> np.ndarray:
        """w(x) [m, up +] at global positions (any shape); 0 off the line."""
        return self._field(positions, 0, False)

    def slope(self, positions: Any) -> np.ndarray:
        """dw/dx(x) [-] at global positions; 0 off the line."""
        return self._field(positions, 1, False)

    def velocity(self, positions: Any) -> np.ndarray:
        """dw/dt(x) [m/s] at fixed global positions; 0 off the line."""
        return self._field(positions, 0, True)

    def under_loads(self, positions: Any, speeds: Any = 0.0) -> LoadPointKinematics:
        """Deflection, slope, dw/dt and dw/dt + v dw/dx under loads at ``positions`` [m]
        moving at ``speeds`` [m/s] (scalar or one per load)."""
        x = _as_vector("positions", positions)
        v = np.broadcast_to(np.asarray(speeds, dtype=float), x.shape)
        beam, local, phi = self._shapes_at(x)
        n = self.modes.n_modes
        rows = self._z[beam]
        w = (phi * rows[:, :n]).sum(axis=1)
        wt = (phi * rows[:, n:]).sum(axis=1)
        slope = (self.modes.slopes(local) * rows[:, :n]).sum(axis=1)
        return LoadPointKinematics(w, slope, wt, wt + v * slope)

    def midspan_deflections(self) -> np.ndarray:
        """w at x = (i + 1/2) L of every span i [m], array (n_spans,)."""
        return (self._mid_phi * self._z[self._mid_beam, : self.modes.n_modes]).sum(axis=1)

    @property
    def midspan_positions(self) -> np.ndarray:
        """Global midspan positions (i + 1/2) L [m]."""
        return self._mid.copy()


# --------------------------------------------------------------------------- static helpers

def static_midspan_deflection(params: BeamParameters, force: float,
                              layout: Layout = "single_span") -> float:
    """Exact static deflection [m, up +] at the midspan of a span under a concentrated
    force [N, up +] at that midspan: F L^3 / (48 EI) for a simply supported span;
    23 F L^3 / (1536 EI) for a span of the two-span continuous beam (the other span
    unloaded). A weight W (force -W) gives a negative deflection. Use it as the static
    reference of dynamic amplification factors."""
    _check_choice("layout", layout, LAYOUTS)
    coeff = 1.0 / 48.0 if layout == "single_span" else 23.0 / 1536.0
    return coeff * float(force) * params.span_length ** 3 / params.bending_stiffness


def study_reference_deflection(params: BeamParameters, force: float) -> float:
    """The study's y_m (Section 2.5) [m, up +]: the fundamental mode's static midspan
    deflection under a midspan force, 2 F / (m L omega_1^2) = 2 F L^3 / (pi^4 EI)
    (= 96/pi^4 = 0.9855 of F L^3 / 48 EI)."""
    return 2.0 * float(force) * params.span_length ** 3 / (math.pi ** 4 * params.bending_stiffness)


# --------------------------------------------------------------------------- moving forces

@dataclass(frozen=True)
class MovingForceResponse:
    """Time history of the uncoupled moving-force problem.

    time (T,) [s]; positions (T, K) [m] global; midspan (T, n_spans) [m] deflection at each
    span's midspan; under_load (T, K) [m] deflection under each load (0 on the approach);
    modes: the BeamModes used; state: the BeamModalState at the end.
    """

    time: np.ndarray
    positions: np.ndarray
    midspan: np.ndarray
    under_load: np.ndarray
    modes: BeamModes
    state: BeamModalState


def moving_force_response(params: BeamParameters, forces: Any, speed: float, *,
                          n_spans: int = 1, layout: Layout = "single_span",
                          start_positions: Any = None, time_step: float | None = None,
                          duration: float | None = None, hold: Hold = "foh",
                          normalisation: Normalisation = "unit_max") -> MovingForceResponse:
    """Constant forces crossing a line of spans at constant speed (uncoupled problem).

    The loads come from a rigid approach (x < 0) onto a beam at rest at t = 0 and move in
    +x at ``speed``.

    Args:
        params: beam (span length, EI, m, zeta, number of modes per beam).
        forces: constant forces [N, up +; a weight is negative], shape (K,).
        speed: v [m/s] (> 0).
        n_spans: spans in the line (even for ``two_span``).
        layout: "single_span" or "two_span".
        start_positions: global positions at t = 0 [m], each <= 0 (default: all 0).
        time_step: h [s] (default: min(T_N / 40, L / (400 v)) with T_N the highest
            modal period).
        duration: simulated time [s] (default: until the last load leaves the line).
        hold: modal-force hold over a step ("foh", "midpoint", "zoh").
        normalisation: mode-shape scaling (results do not depend on it).
    """
    f = _as_vector("forces", forces)
    speed = _check_positive_float("speed", speed)
    x0 = np.zeros_like(f) if start_positions is None else _as_vector("start_positions", start_positions, f.shape[0])
    if np.any(x0 > 0.0):
        raise ParameterError(f"start_positions = {short_repr(x0)}: expected every load on the approach (x <= 0)")
    modes = BeamModes(params, layout, normalisation)
    state = BeamModalState(modes, n_spans)
    if time_step is None:
        h = min(2.0 * np.pi / modes.omegas.max() / 40.0, params.span_length / (400.0 * speed))
    else:
        h = _check_positive_float("time_step", time_step)
    if duration is None:
        duration = (state.line_length - float(x0.min())) / speed
    duration = _check_positive_float("duration", duration)
    n_steps = int(math.ceil(duration / h - 1e-9))
    time = np.arange(n_steps + 1) * h
    positions = x0[None, :] + speed * time[:, None]
    midspan = np.empty((n_steps + 1, n_spans))
    under = np.empty((n_steps + 1, f.shape[0]))
    midspan[0] = state.midspan_deflections()
    under[0] = state.deflection(positions[0])
    for k in range(n_steps):
        state.advance(h, positions[k], f, positions[k + 1], hold=hold)
        midspan[k + 1] = state.midspan_deflections()
        under[k + 1] = state.deflection(positions[k + 1])
    return MovingForceResponse(time, positions, midspan, under, modes, state)

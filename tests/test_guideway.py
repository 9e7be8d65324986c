"""Flexible guideway (maglev_sim.guideway) against independent references: Fryba's closed
form of a force moving over a simply supported span (undamped and damped, derived here),
static beam formulas, a Hermite-cubic finite-element beam assembled here, and scipy's
solve_ivp. Never the module against itself."""
from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
import yaml

from maglev_sim.guideway import (BeamModalState, BeamModes, BeamParameters, load_beam_parameters,
                                 moving_force_response, static_midspan_deflection,
                                 study_reference_deflection)
from maglev_sim.parameters import ParameterError

# Table 1 of the study, written out here (not read through the module)
L, EI, MASS = 25.0, 7.16e9, 1.82e3
P = -4.67e5  # a weight of about (m_p + m_s) g of Table 1 [N], downward = negative
OMEGA1 = (math.pi / L) ** 2 * math.sqrt(EI / MASS)  # [rad/s]
V_CRIT = 2.0 * OMEGA1 / (2.0 * math.pi) * L          # v_c = 2 f_1 L [m/s]
STATIC_MID = P * L ** 3 / (48.0 * EI)                 # P L^3 / (48 EI) [m]


def beam(n_modes: int = 5, zeta: float = 0.03) -> BeamParameters:
    return BeamParameters(span_length=L, bending_stiffness=EI, mass_per_length=MASS,
                          modal_damping=zeta, n_modes=n_modes)


# ---------------------------------------------------------------- independent references

def fryba_modal(t: np.ndarray, n: int, v: float, zeta: float, force: float = P,
                t_on: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form q_n(t), q_n'(t) of a simply supported span (phi_n = sin(n pi x/L),
    M_n = m L/2) for a constant force entering at t_on and leaving at t_on + L/v, free
    vibration afterwards. Undamped: Fryba (1972), Ch. 1, case with no damping; damped
    (derived here, checked against solve_ivp below): particular solution
    A [(w^2 - W^2) sin Wt - 2 z w W cos Wt] / D plus the homogeneous part fitted to
    q(0) = q'(0) = 0, D = (w^2 - W^2)^2 + (2 z w W)^2."""
    wn = (n * math.pi / L) ** 2 * math.sqrt(EI / MASS)
    W = n * math.pi * v / L
    A = 2.0 * force / (MASS * L)
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    t_exit = L / v

    def forced(tt):
        tt = np.asarray(tt, float)
        if zeta == 0.0 and abs(wn - W) < 1e-9 * wn:  # resonance, Fryba's limit
            return (A / (2 * wn ** 2) * (np.sin(wn * tt) - wn * tt * np.cos(wn * tt)),
                    A / 2.0 * tt * np.sin(wn * tt))
        D = (wn ** 2 - W ** 2) ** 2 + (2 * zeta * wn * W) ** 2
        qp = A * ((wn ** 2 - W ** 2) * np.sin(W * tt) - 2 * zeta * wn * W * np.cos(W * tt)) / D
        vp = A * W * ((wn ** 2 - W ** 2) * np.cos(W * tt) + 2 * zeta * wn * W * np.sin(W * tt)) / D
        c = 2 * zeta * wn * W * A / D
        s = (zeta * wn * c - A * (wn ** 2 - W ** 2) * W / D) / wd
        e = np.exp(-zeta * wn * tt)
        qh = e * (c * np.cos(wd * tt) + s * np.sin(wd * tt))
        vh = e * ((-zeta * wn * c + wd * s) * np.cos(wd * tt) + (-zeta * wn * s - wd * c) * np.sin(wd * tt))
        return qp + qh, vp + vh

    tau = np.asarray(t, float) - t_on
    q = np.zeros_like(tau)
    qd = np.zeros_like(tau)
    on = (tau >= 0) & (tau <= t_exit)
    q[on], qd[on] = forced(tau[on])
    after = tau > t_exit
    if after.any():
        q0, v0 = (float(a) for a in forced(np.array(t_exit)))
        s = tau[after] - t_exit
        e = np.exp(-zeta * wn * s)
        q[after] = e * (q0 * np.cos(wd * s) + (v0 + zeta * wn * q0) / wd * np.sin(wd * s))
        qd[after] = e * (v0 * np.cos(wd * s) - (wn * q0 + zeta * v0) / math.sqrt(1 - zeta ** 2) * np.sin(wd * s))
    return q, qd


def fryba_deflection(t, x, v, n_modes, zeta, force=P, t_on=0.0, span_start=0.0):
    """w(x, t) = sum_n q_n(t) sin(n pi (x - span_start)/L) on one span."""
    t = np.asarray(t, float)
    x = np.broadcast_to(np.asarray(x, float), t.shape) - span_start
    inside = (x >= 0) & (x <= L)
    w = np.zeros_like(t)
    for n in range(1, n_modes + 1):
        q, _ = fryba_modal(t, n, v, zeta, force, t_on)
        w += q * np.sin(n * math.pi * x / L)
    return np.where(inside, w, 0.0)


def hermite(xi: np.ndarray, le: float) -> np.ndarray:
    return np.stack([1 - 3 * xi ** 2 + 2 * xi ** 3, le * (xi - 2 * xi ** 2 + xi ** 3),
                     3 * xi ** 2 - 2 * xi ** 3, le * (-xi ** 2 + xi ** 3)], axis=-1)


class FEBeam:
    """Euler-Bernoulli beam of n_spans continuous spans, Hermite cubic elements, pinned
    (w = 0) at every support node, rotations free."""

    def __init__(self, n_spans: int, per_span: int = 40):
        self.per_span = per_span
        self.le = le = L / per_span
        n_el = n_spans * per_span
        ndof = 2 * (n_el + 1)
        k = EI / le ** 3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le ** 2, -6 * le, 2 * le ** 2],
                                     [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le ** 2, -6 * le, 4 * le ** 2]])
        m = MASS * le / 420 * np.array([[156, 22 * le, 54, -13 * le], [22 * le, 4 * le ** 2, 13 * le, -3 * le ** 2],
                                        [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le ** 2, -22 * le, 4 * le ** 2]])
        K = np.zeros((ndof, ndof))
        M = np.zeros((ndof, ndof))
        for e in range(n_el):
            d = slice(2 * e, 2 * e + 4)
            K[d, d] += k
            M[d, d] += m
        fixed = [2 * per_span * s for s in range(n_spans + 1)]
        self.free = np.setdiff1d(np.arange(ndof), fixed)
        self.ndof, self.n_el = ndof, n_el
        self.K, self.M = K[np.ix_(self.free, self.free)], M[np.ix_(self.free, self.free)]
        w2, vecs = scipy.linalg.eigh(self.K, self.M)
        self.omegas = np.sqrt(w2)
        full = np.zeros((ndof, vecs.shape[1]))
        full[self.free] = vecs                  # mass-normalised: Phi^T M Phi = I
        self.modes = full

    def interpolate(self, dofs: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Displacement field at positions x of nodal dof vector(s) dofs (ndof, ...)."""
        x = np.atleast_1d(np.asarray(x, float))
        e = np.clip((x // self.le).astype(int), 0, self.n_el - 1)
        xi = (x - e * self.le) / self.le
        N = hermite(xi, self.le)
        idx = 2 * e[:, None] + np.arange(4)
        return np.einsum("pk,pk...->p...", N, dofs[idx])

    def static(self, x_load: float, force: float) -> np.ndarray:
        if not hasattr(self, "_flexibility"):
            self._flexibility = np.linalg.inv(self.K)
        e = min(int(x_load // self.le), self.n_el - 1)
        f = np.zeros(self.ndof)
        f[2 * e:2 * e + 4] = force * hermite(np.array((x_load - e * self.le) / self.le), self.le)
        u = np.zeros(self.ndof)
        u[self.free] = self._flexibility @ f[self.free]
        return u


# ---------------------------------------------------------------- parameters

def test_table_1_from_study_file():
    p = load_beam_parameters()
    assert (p.span_length, p.bending_stiffness, p.mass_per_length) == (25.0, 7.16e9, 1.82e3)
    assert p.modal_damping == 0.03 and p.n_modes == 5
    assert p.fundamental_frequency == pytest.approx(OMEGA1 / (2 * math.pi), rel=1e-12)
    assert p.critical_speed == pytest.approx(V_CRIT, rel=1e-12)
    assert 4.98 < p.fundamental_frequency < 4.99  # (pi/25)^2 sqrt(7.16e9/1820) / 2 pi


@pytest.mark.parametrize("field,value", [
    ("span_length", 0.0), ("span_length", -25.0), ("bending_stiffness", math.nan),
    ("mass_per_length", "heavy"), ("modal_damping", -0.01), ("modal_damping", 1.5),
    ("n_modes", 0), ("n_modes", 2.5), ("n_modes", True),
])
def test_bad_beam_value_names_the_field(field, value):
    good = dict(span_length=L, bending_stiffness=EI, mass_per_length=MASS, modal_damping=0.03, n_modes=5)
    good[field] = value
    with pytest.raises(ParameterError, match=field):
        BeamParameters(**good)


def test_study_file_section_errors(tmp_path):
    section = dict(span_length=L, bending_stiffness=EI, mass_per_length=MASS, modal_damping=0.03, n_modes=5)
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump({"vehicle": {}}))
    with pytest.raises(ParameterError, match="guideway"):
        load_beam_parameters(path)
    path.write_text(yaml.safe_dump({"guideway": {k: v for k, v in section.items() if k != "n_modes"}}))
    with pytest.raises(ParameterError, match="n_modes"):
        load_beam_parameters(path)
    path.write_text(yaml.safe_dump({"guideway": dict(section, span_lenght=25.0)}))
    with pytest.raises(ParameterError, match="span_lenght"):
        load_beam_parameters(path)
    path.write_text(yaml.safe_dump({"guideway": dict(section, modal_damping=3.0)}))
    with pytest.raises(ParameterError, match="modal_damping"):
        load_beam_parameters(path)


def test_bad_layout_and_step_arguments():
    with pytest.raises(ParameterError, match="layout"):
        BeamModes(beam(), "three_span")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="n_spans"):
        BeamModalState(BeamModes(beam(), "two_span"), 3)
    state = BeamModalState(BeamModes(beam()), 2)
    with pytest.raises(ParameterError, match="forces"):
        state.advance(1e-3, [1.0, 2.0], [P])
    with pytest.raises(ParameterError, match="positions_end"):
        state.advance(1e-3, [1.0], [P], positions_end=[math.nan])
    with pytest.raises(ParameterError, match="step"):
        state.advance(-1e-3, [1.0], [P])
    with pytest.raises(ParameterError, match="hold"):
        state.advance(1e-3, [1.0], [P], hold="cubic")  # type: ignore[arg-type]
    with pytest.raises(ParameterError, match="start_positions"):
        moving_force_response(beam(), [P], 50.0, start_positions=[1.0])


# ---------------------------------------------------------------- modes

@pytest.mark.parametrize("layout,n_spans", [("single_span", 1), ("two_span", 2)])
def test_frequencies_and_shapes_match_finite_elements(layout, n_spans):
    modes = BeamModes(beam(n_modes=6), layout)
    fe = FEBeam(n_spans)
    rel = np.abs(modes.omegas / fe.omegas[:6] - 1.0)
    assert rel.max() < 1e-4, rel  # the brief asks 0.5 %; measured <= 3e-6 with 40 elements/span
    # mode shapes: FE eigenvectors interpolated vs the module's shapes (MAC)
    x = np.linspace(0.0, n_spans * L, 401)
    ours = modes.shapes(x)
    theirs = fe.interpolate(fe.modes[:, :6], x)
    mac = (ours * theirs).sum(0) ** 2 / ((ours ** 2).sum(0) * (theirs ** 2).sum(0))
    assert mac.min() > 0.9999, mac


def test_two_span_eigenvalues_solve_the_characteristic_equations():
    lam = BeamModes(beam(n_modes=10), "two_span").eigenvalues
    anti, sym = lam[0::2], lam[1::2]
    np.testing.assert_allclose(anti, np.pi * np.arange(1, 6), rtol=1e-14)
    np.testing.assert_allclose(np.tan(sym), np.tanh(sym), atol=1e-10)
    # the symmetric roots tend to (k + 1/4) pi; the study's "3.39" is not a root (it is 3.93)
    np.testing.assert_allclose(sym, (np.arange(1, 6) + 0.25) * np.pi, atol=3e-3)
    assert abs(math.tan(3.39) - math.tanh(3.39)) > 0.7
    assert sym[0] == pytest.approx(3.9266, abs=1e-4)


@pytest.mark.parametrize("layout", ["single_span", "two_span"])
@pytest.mark.parametrize("normalisation", ["unit_max", "study", "mass"])
def test_mass_orthogonality_by_quadrature(layout, normalisation):
    modes = BeamModes(beam(n_modes=8), layout, normalisation)
    nodes, weights = np.polynomial.legendre.leggauss(80)
    x, w = [], []
    for s in range(2 if layout == "two_span" else 1):
        x.append(s * L + (nodes + 1) * L / 2)
        w.append(weights * L / 2)
    x, w = np.concatenate(x), np.concatenate(w)
    phi = modes.shapes(x)
    gram = MASS * (phi * w[:, None]).T @ phi
    diag = np.diag(gram)
    np.testing.assert_allclose(diag, modes.modal_masses, rtol=1e-10)
    off = gram / np.sqrt(np.outer(diag, diag)) - np.eye(len(diag))
    assert np.abs(off).max() < 1e-10
    length = L * (2 if layout == "two_span" else 1)
    if normalisation == "study":
        np.testing.assert_allclose(diag / (MASS * length), 1.0, rtol=1e-10)
    elif normalisation == "mass":
        np.testing.assert_allclose(diag, 1.0, rtol=1e-10)
    else:
        fine = np.linspace(0, length, 200001)
        np.testing.assert_allclose(np.abs(modes.shapes(fine)).max(0), 1.0, atol=1e-8)
        if layout == "single_span":
            np.testing.assert_allclose(phi, np.sin(np.outer(x, np.arange(1, 9)) * math.pi / L), atol=1e-14)


def test_two_span_support_conditions_by_finite_differences():
    modes = BeamModes(beam(n_modes=8), "two_span")
    np.testing.assert_allclose(modes.shapes(np.array([0.0, L, 2 * L])), 0.0, atol=1e-12)
    d = 1e-3
    left = modes.shapes(np.array([L - 2 * d, L - d, L]))
    right = modes.shapes(np.array([L, L + d, L + 2 * d]))
    slope_l = (3 * left[2] - 4 * left[1] + left[0]) / (2 * d)
    slope_r = (-3 * right[0] + 4 * right[1] - right[2]) / (2 * d)
    scale = modes.wavenumbers
    np.testing.assert_allclose(slope_l / scale, slope_r / scale, atol=1e-4)
    curv_l = (left[2] - 2 * left[1] + left[0]) / d ** 2
    curv_r = (right[0] - 2 * right[1] + right[2]) / d ** 2
    np.testing.assert_allclose(curv_l / scale ** 2, curv_r / scale ** 2, atol=5e-3)
    # simple supports at the ends: zero moment
    ends = modes.shapes(np.array([0.0, d, 2 * d, 2 * L - 2 * d, 2 * L - d, 2 * L]))
    np.testing.assert_allclose((ends[0] - 2 * ends[1] + ends[2]) / d ** 2 / scale ** 2, 0, atol=5e-3)
    np.testing.assert_allclose((ends[3] - 2 * ends[4] + ends[5]) / d ** 2 / scale ** 2, 0, atol=5e-3)
    # slopes against central differences of the shapes, zero off the beam
    x = np.array([0.3, 7.7, 19.0, 26.5, 41.0, 49.2])
    fd = (modes.shapes(x + 1e-5) - modes.shapes(x - 1e-5)) / 2e-5
    np.testing.assert_allclose(modes.slopes(x), fd, atol=1e-7)
    assert not modes.shapes(np.array([-0.1, 50.1])).any()


# ---------------------------------------------------------------- moving force vs closed form

@pytest.mark.parametrize("alpha", [0.1, 0.25, 0.5, 1.0])
@pytest.mark.parametrize("n_modes", [1, 5])
def test_moving_force_undamped_matches_fryba(alpha, n_modes):
    v = alpha * V_CRIT
    h = min(L / v / 2000, 2 * math.pi / (n_modes ** 2 * OMEGA1) / 60)
    res = moving_force_response(beam(n_modes, 0.0), [P], v, time_step=h, duration=L / v + 0.5)
    ref_mid = fryba_deflection(res.time, L / 2, v, n_modes, 0.0)
    ref_load = fryba_deflection(res.time, res.positions[:, 0], v, n_modes, 0.0)
    peak = np.abs(ref_mid).max()
    assert np.abs(res.midspan[:, 0] - ref_mid).max() < 2e-6 * peak
    assert np.abs(res.under_load[:, 0] - ref_load).max() < 2e-6 * peak


def test_damped_closed_form_agrees_with_solve_ivp():
    """The test's own damped reference, checked against a direct ODE solution."""
    v, n, zeta = 0.5 * V_CRIT, 3, 0.03
    wn = (n * math.pi / L) ** 2 * math.sqrt(EI / MASS)
    t = np.linspace(0, L / v + 0.3, 500)

    def rhs(tt, y):
        force = P * math.sin(n * math.pi * v * tt / L) / (MASS * L / 2) if tt <= L / v else 0.0
        return [y[1], force - 2 * zeta * wn * y[1] - wn ** 2 * y[0]]

    sol = scipy.integrate.solve_ivp(rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-14,
                                    method="DOP853", max_step=1e-3)
    q, qd = fryba_modal(t, n, v, zeta)
    np.testing.assert_allclose(q, sol.y[0], atol=1e-7 * np.abs(q).max())
    np.testing.assert_allclose(qd, sol.y[1], atol=1e-7 * np.abs(qd).max())


@pytest.mark.parametrize("alpha", [0.25, 0.5, 1.0])
def test_moving_force_damped_matches_closed_form(alpha):
    v = alpha * V_CRIT
    res = moving_force_response(beam(5, 0.03), [P], v, duration=L / v + 0.5)
    ref = fryba_deflection(res.time, L / 2, v, 5, 0.03)
    assert np.abs(res.midspan[:, 0] - ref).max() < 2e-5 * np.abs(ref).max()


def test_several_loads_on_a_line_of_spans_superpose():
    """Four loads 6.25 m apart over three independent spans: the sum of time-shifted
    closed forms of every load on every span."""
    v = 0.3 * V_CRIT
    starts = np.array([0.0, -6.25, -12.5, -18.75])
    forces = P / 4 * np.array([1.0, 0.8, 1.2, 1.0])
    res = moving_force_response(beam(5, 0.03), forces, v, n_spans=3, start_positions=starts)
    ref_mid = np.zeros_like(res.midspan)
    for f, x0 in zip(forces, starts):
        for s in range(3):
            t_on = (s * L - x0) / v
            ref_mid[:, s] += fryba_deflection(res.time, (s + 0.5) * L, v, 5, 0.03, f, t_on, s * L)
    ref_load = np.zeros_like(res.under_load)
    for k in range(4):
        xk = res.positions[:, k]
        for f, x0 in zip(forces, starts):
            for s in range(3):
                ref_load[:, k] += fryba_deflection(res.time, xk, v, 5, 0.03, f, (s * L - x0) / v, s * L)
    peak = np.abs(ref_mid).max()
    assert np.abs(res.midspan - ref_mid).max() < 1e-5 * peak
    assert np.abs(res.under_load - ref_load).max() < 1e-5 * peak


def test_largest_dynamic_amplification_fryba():
    """The value quoted for Fryba (1972, Ch. 1): the undamped single-mode midspan dynamic
    coefficient max_t |w(L/2, t)| / (P L^3 / 48 EI) peaks at about 1.74 near alpha 0.6
    (our closed form: 1.743 at alpha 0.617)."""
    def daf(alpha):
        v = alpha * V_CRIT
        t = np.linspace(0, L / v + 2 * math.pi / OMEGA1, 6001)
        return np.abs(fryba_deflection(t, L / 2, v, 1, 0.0)).max() / abs(STATIC_MID)

    alphas = np.linspace(0.4, 0.9, 51)
    values = np.array([daf(a) for a in alphas])
    best = int(np.argmax(values))
    assert 1.735 < values[best] < 1.75
    assert 0.59 < alphas[best] < 0.65
    # the module at the peak speed, single mode and the five modes of Table 1 (undamped)
    for n_modes, expected in [(1, values[best]), (5, None)]:
        v = alphas[best] * V_CRIT
        res = moving_force_response(beam(n_modes, 0.0), [P], v, duration=L / v + 2 * math.pi / OMEGA1)
        ours = np.abs(res.midspan).max() / abs(static_midspan_deflection(res.modes.params, P))
        if expected is None:
            t = res.time
            expected = np.abs(fryba_deflection(t, L / 2, v, 5, 0.0)).max() / abs(STATIC_MID)
        assert ours == pytest.approx(expected, rel=1e-3)


@pytest.mark.long
def test_static_limit_single_span():
    """alpha = 0.01: the midspan influence line and the deflection under the load.

    Entering the span excites free vibration of relative amplitude about alpha (Fryba's
    (n omega / omega_n) sin(omega_n t) term); with zeta = 3 % it has decayed to < 0.1 %
    of the static value once the load is 0.3 L onto the span (exp(-zeta omega_1 t))."""
    v = 0.01 * V_CRIT
    res = moving_force_response(beam(10, 0.03), [P], v, time_step=2e-3)
    xi = res.positions[:, 0]
    on = (xi > 0.3 * L) & (xi < 0.99 * L)
    a = L / 2
    b = np.minimum(xi, L - xi)
    mid_ref = P * a * b * (L ** 2 - a ** 2 - b ** 2) / (6 * EI * L)
    load_ref = P * xi * (L - xi) * (L ** 2 - xi ** 2 - (L - xi) ** 2) / (6 * EI * L)
    assert np.abs(res.midspan[on, 0] - mid_ref[on]).max() < 2e-3 * abs(STATIC_MID)
    assert np.abs(res.under_load[on, 0] - load_ref[on]).max() < 2e-3 * abs(STATIC_MID)
    assert static_midspan_deflection(res.modes.params, P) == pytest.approx(STATIC_MID, rel=1e-14)
    assert study_reference_deflection(res.modes.params, P) == pytest.approx(
        2 * P / (MASS * L * OMEGA1 ** 2), rel=1e-12)


@pytest.mark.long
def test_static_limit_two_span_against_fe():
    v = 0.01 * V_CRIT
    res = moving_force_response(beam(10, 0.03), [P], v, n_spans=2, layout="two_span", time_step=4e-3)
    fe = FEBeam(2)
    xi = res.positions[:, 0]
    pick = np.flatnonzero((xi > 1.0) & (xi < 2 * L - 1.0))[::25]
    mids = np.array([L / 2, 1.5 * L])
    ref_mid = np.array([fe.interpolate(fe.static(x, P), mids) for x in xi[pick]])
    ref_load = np.array([fe.interpolate(fe.static(x, P), np.array([x]))[0] for x in xi[pick]])
    tol = 2e-3 * abs(STATIC_MID)
    assert np.abs(res.midspan[pick] - ref_mid).max() < tol
    assert np.abs(res.under_load[pick, 0] - ref_load).max() < tol
    # load at the first midspan: 23 P L^3 / (1536 EI), textbook value
    at_mid = np.argmin(np.abs(xi - L / 2))
    textbook = 23 * P * L ** 3 / (1536 * EI)
    assert res.midspan[at_mid, 0] == pytest.approx(textbook, rel=3e-3)
    assert static_midspan_deflection(res.modes.params, P, "two_span") == pytest.approx(
        fe.interpolate(fe.static(L / 2, P), np.array([L / 2]))[0], rel=1e-6)


def test_two_span_moving_force_against_fe_modes_and_solve_ivp():
    """Two-span beam, damped, alpha 0.5: FE modes (lowest 5) integrated by solve_ivp."""
    zeta, n_modes, v = 0.03, 5, 0.5 * V_CRIT
    res = moving_force_response(beam(n_modes, zeta), [P], v, n_spans=2, layout="two_span",
                                duration=2 * L / v + 0.2)
    fe = FEBeam(2)
    phi = fe.modes[:, :n_modes]
    w = fe.omegas[:n_modes]

    def rhs(t, y):
        x = v * t
        f = P * fe.interpolate(phi, np.array([x]))[0] if x <= 2 * L else np.zeros(n_modes)
        q, qd = y[:n_modes], y[n_modes:]
        return np.concatenate([qd, f - 2 * zeta * w * qd - w ** 2 * q])

    sol = scipy.integrate.solve_ivp(rhs, (0, res.time[-1]), np.zeros(2 * n_modes), t_eval=res.time[::10],
                                    rtol=1e-10, atol=1e-14, method="DOP853", max_step=2e-3)
    ref = fe.interpolate(phi, np.array([L / 2, 1.5 * L])) @ sol.y[:n_modes]
    peak = np.abs(ref).max()
    assert np.abs(res.midspan[::10].T - ref).max() < 5e-5 * peak


def test_pulsating_force_first_order_hold_against_solve_ivp():
    """A fixed load F(t) = F0 sin(W t) at x = 0.3 L: passing ``forces_end`` makes the hold
    linear in time (error O(h^2), about (W h)^2 / 12); holding the start value is O(h)."""
    F0, W, a, n_modes, zeta, t_end = 1e5, 60.0, 0.3 * L, 3, 0.03, 0.5
    n = np.arange(1, n_modes + 1)
    wn = (n * math.pi / L) ** 2 * math.sqrt(EI / MASS)
    shape = np.sin(n * math.pi * a / L)

    def rhs(t, y):
        q, qd = y[:n_modes], y[n_modes:]
        return np.concatenate([qd, F0 * math.sin(W * t) * shape / (MASS * L / 2)
                               - 2 * zeta * wn * qd - wn ** 2 * q])

    t = np.linspace(0.0, t_end, 501)
    sol = scipy.integrate.solve_ivp(rhs, (0, t_end), np.zeros(2 * n_modes), t_eval=t, rtol=1e-11,
                                    atol=1e-15, method="DOP853")
    ref = np.sin(n * math.pi * 0.5) @ sol.y[:n_modes]
    errors = {}
    for linear in (True, False):
        for steps in (500, 1000):
            h = t_end / steps
            state = BeamModalState(BeamModes(beam(n_modes, zeta)), 1)
            mid = [0.0]
            for k in range(steps):
                state.advance(h, [a], [F0 * math.sin(W * k * h)],
                              forces_end=[F0 * math.sin(W * (k + 1) * h)] if linear else None)
                mid.append(state.midspan_deflections()[0])
            mid = np.array(mid)[:: steps // 500]
            errors[linear, steps] = np.abs(mid - ref).max() / np.abs(ref).max()
    assert errors[True, 500] < 2 * (W * t_end / 500) ** 2 / 12
    assert math.log2(errors[True, 500] / errors[True, 1000]) == pytest.approx(2.0, abs=0.15)
    assert math.log2(errors[False, 500] / errors[False, 1000]) == pytest.approx(1.0, abs=0.15)


def test_loads_off_the_line_do_nothing():
    state = BeamModalState(BeamModes(beam()), 2)
    for k in range(50):
        state.advance(1e-3, [-5.0 + 0.01 * k, 50.01 + 0.01 * k], [P, P],
                      positions_end=[-5.0 + 0.01 * (k + 1), 50.01 + 0.01 * (k + 1)])
    assert not state.q.any() and not state.qdot.any()
    state.advance(1e-3, [10.0], [P])
    assert state.q[0].any() and not state.q[1].any()
    assert state.deflection(np.array([-1.0, 51.0])).tolist() == [0.0, 0.0]


def test_rate_under_a_moving_load_is_the_time_derivative_of_its_deflection():
    v = 0.4 * V_CRIT
    res = moving_force_response(beam(5, 0.03), [P], v, duration=0.6 * L / v)
    h = res.time[1] - res.time[0]
    fd = np.gradient(res.under_load[:, 0], h)
    # replay the same steps to read the rate at a few instants
    state = BeamModalState(res.modes, 1)
    checks = {len(res.time) // 4, len(res.time) // 2, 3 * len(res.time) // 4}
    for k in range(len(res.time) - 1):
        state.advance(h, res.positions[k], [P], res.positions[k + 1])
        if k + 1 in checks:
            kin = state.under_loads(res.positions[k + 1], v)
            assert kin.deflection[0] == pytest.approx(res.under_load[k + 1, 0], rel=1e-12)
            assert kin.rate[0] == pytest.approx(fd[k + 1], rel=2e-3, abs=1e-3 * np.abs(fd).max())


# ---------------------------------------------------------------- convergence
# (the long set, --long: 35 crossings at up to 4 kHz; the default suite checks the module's
# accuracy at its default step against the closed forms above)

def _step_error(h: float, hold: str, n_spans: int = 1, alpha: float = 0.5) -> float:
    v = alpha * V_CRIT
    duration = n_spans * L / v + 0.2
    res = moving_force_response(beam(5, 0.03), [P], v, n_spans=n_spans, time_step=h,
                                duration=duration, hold=hold)  # type: ignore[arg-type]
    ref = np.stack([fryba_deflection(res.time, (s + 0.5) * L, v, 5, 0.03, P, s * L / v, s * L)
                    for s in range(n_spans)], axis=1)
    return float(np.abs(res.midspan - ref).max() / np.abs(ref).max())


@pytest.mark.long
@pytest.mark.parametrize("hold,order", [("foh", 2.0), ("midpoint", 2.0), ("zoh", 1.0)])
def test_step_size_convergence_rate(hold, order):
    """Steps that divide the span crossing time: entry, support crossing and exit fall on
    step boundaries, and the error falls as h^order (alpha 0.5, two spans, 5 modes)."""
    crossing = L / (0.5 * V_CRIT)
    steps = [crossing / n for n in (50, 100, 200, 400)]
    errors = [_step_error(h, hold, n_spans=2) for h in steps]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    print(f"\n{hold}: " + ", ".join(f"h={h * 1e3:.3f} ms: {e:.3e}" for h, e in zip(steps, errors))
          + f"; observed orders {np.round(rates, 3)}")
    assert np.all(np.abs(rates - order) < 0.1), rates


@pytest.mark.long
@pytest.mark.parametrize("hold", ["foh", "midpoint"])
def test_step_size_convergence_off_grid(hold):
    """Round steps (the plant's 1 kHz among them): a load's entry, support crossing and
    exit fall inside a step, where the modal force has a kink; the error stays O(h^2)
    (error / h^2 within a factor 2 over a 16x range of h) and is < 1e-4 at 1 kHz."""
    steps = [4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4]
    errors = np.array([_step_error(h, hold, n_spans=2) for h in steps])
    scaled = errors / np.array(steps) ** 2
    print(f"\n{hold}: " + ", ".join(f"h={h * 1e3:g} ms: {e:.3e}" for h, e in zip(steps, errors))
          + f"; error/h^2 {np.round(scaled)}")
    assert scaled.max() / scaled.min() < 2.0, scaled
    assert errors[2] < 1e-4


# ---------------------------------------------------------------- the plant's shape table

@pytest.mark.parametrize("layout, n_modes", [("single_span", 5), ("two_span", 10)])
def test_shape_table_interpolates_the_closed_form(layout: str, n_modes: int) -> None:
    """The plant's kernel reads shapes and slopes from BeamModes.table by cubic Hermite
    interpolation (maglev_sim.guideway_kernel): within 1e-8 of the closed form (per unit
    shape and per unit slope scale beta) anywhere on the beam, nodes on every support, and
    the curvatures it interpolates with agree with central differences of the slopes."""
    from maglev_sim import guideway_kernel as kernel

    modes = BeamModes(beam(n_modes), layout)
    tab, dx = modes.table()
    assert tab.shape[1:] == (n_modes, 3)
    span_nodes = modes.params.span_length / dx
    assert abs(span_nodes - round(span_nodes)) < 1e-9
    x = np.random.default_rng(3).uniform(0.0, modes.beam_length, 4000)
    phi, slope = np.empty(n_modes), np.empty(n_modes)
    want_phi, want_slope = modes.shapes(x), modes.slopes(x)
    worst_phi = worst_slope = 0.0
    for k, xi in enumerate(x):
        kernel._shape(tab, dx, xi, phi, slope)
        worst_phi = max(worst_phi, float(np.abs(phi - want_phi[k]).max()))
        worst_slope = max(worst_slope, float((np.abs(slope - want_slope[k]) / modes.wavenumbers).max()))
    assert worst_phi < 1e-8 and worst_slope < 1e-8, (worst_phi, worst_slope)
    xs = np.linspace(0.3, modes.beam_length - 0.3, 200)
    fd = (modes.slopes(xs + 1e-4) - modes.slopes(xs - 1e-4)) / 2e-4
    np.testing.assert_allclose(modes.curvatures(xs), fd, atol=1e-6 * float(modes.wavenumbers.max()) ** 2)

"""The four suspension designs of the study's Section 3 and their closed loops.

Designs (``DESIGN_NAMES``):
    tr06_passive                         Table 2 vehicle, no control (Sec. 3.3)
    passive_adjustment                   c_p, c_s, k_p, k_s placed on Table 3's poles (Sec. 3.4)
    active_primary                       + lag-lead f_p = -K (s+a)/(s+b) y_p (Sec. 3.5, Fig. 32)
    active_primary_semiactive_secondary  + skyhook f_s = -c_sky v_s (Sec. 3.6)

Signals the feedback acts on (worked out from Tables 3-5, see docs/study-notes.md): the
lag-lead acts on the magnet's ABSOLUTE displacement y_p (not the gap y_p - y_i), in
parallel with k_p, c_p; the skyhook force acts on the body's absolute velocity v_s and is
applied between bogie and body (+f_s on m_s, -f_s on m_p). Signs and states follow
:mod:`maglev_sim.vehicle`.

Two kinds of eigenvalues are reported and must not be confused:
    design_model_eigenvalues  the low-order models the study designed each suspension on
                              (what Table 3 prints)
    closed_loop_eigenvalues   the full coupled 2-DOF closed loop (what the simulation does)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import control
import numpy as np

from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, RoughnessParameters,
                                   SecondaryControlParameters, StudyParameters, VehicleParameters,
                                   load_study_parameters)
from maglev_sim.roughness import G0, acceleration_psd
from maglev_sim.step_metrics import StepMetrics, step_response_metrics
from maglev_sim.vehicle import STATE_NAMES, vehicle_matrices

DESIGN_NAMES = ("tr06_passive", "passive_adjustment", "active_primary",
                "active_primary_semiactive_secondary")

DESIGN_TITLES = {
    "tr06_passive": "TR06 passive",
    "passive_adjustment": "Passive adjustment",
    "active_primary": "Active primary (lag-lead)",
    "active_primary_semiactive_secondary": "Active primary + semi-active secondary (skyhook)",
}

CLOSED_LOOP_OUTPUTS = ("y_p", "y_s", "v_p", "v_s", "a_p", "a_s", "f_p", "f_s")

PRIMARY_SWEEP_GAINS = (1.3e8, 2.0e8, 2.7e8, 3.7e8)        # K [N/m], Figs. 48-50
SKYHOOK_SWEEP_DAMPINGS = (3.0e4, 6.0e4, 8.8e4, 1.5e5)     # c_sky [N s/m], Figs. 51-53


@dataclass(frozen=True)
class Design:
    """A named vehicle + control configuration (control parts None when absent)."""

    name: str
    title: str
    vehicle: VehicleParameters
    primary: PrimaryControlParameters | None
    secondary: SecondaryControlParameters | None


# ----------------------------------------------------------------------------- designs
def get_design(name: str, study: StudyParameters | None = None) -> Design:
    """The named design built from ``study`` (default: the TR06 study file).

    Raises:
        ValueError: unknown ``name`` (the message lists the valid names).
    """
    if name not in DESIGN_NAMES:
        raise ValueError(f"unknown design {name!r}; valid names: {', '.join(DESIGN_NAMES)}")
    study = study if study is not None else load_study_parameters()
    title = DESIGN_TITLES[name]
    if name == "tr06_passive":
        return Design(name, title, study.vehicle, None, None)
    if name == "passive_adjustment":
        if not study.passive_adjustment_poles:
            raise ParameterError("study: passive_adjustment_poles is empty; needed for 'passive_adjustment'")
        return Design(name, title, solve_passive_adjustment(study.vehicle, study.passive_adjustment_poles),
                      None, None)
    if name == "active_primary":
        return Design(name, title, study.vehicle, study.primary_control, None)
    return Design(name, title, study.vehicle, study.primary_control, study.secondary_control)


def all_designs(study: StudyParameters | None = None) -> list[Design]:
    """The four designs in ``DESIGN_NAMES`` order."""
    study = study if study is not None else load_study_parameters()
    return [get_design(n, study) for n in DESIGN_NAMES]


# -------------------------------------------------------------- passive pole placement
def _target_coefficients(poles: Sequence[complex]) -> np.ndarray:
    """Monic s^4 + a1 s^3 + a2 s^2 + a3 s + a4 with the given poles (conjugates added)."""
    roots: list[complex] = []
    for p in poles:
        p = complex(p)
        roots.append(p)
        if abs(p.imag) > 0.0:
            roots.append(p.conjugate())
    if len(roots) != 4:
        raise ParameterError(f"passive adjustment: poles {list(poles)} give {len(roots)} roots, need 4 "
                             "(two complex pairs, given once each with imag > 0)")
    if any(r.real >= 0.0 for r in roots):
        raise ParameterError(f"passive adjustment: poles {list(poles)} must all have negative real part")
    return np.real(np.poly(roots))


def passive_adjustment_candidates(vehicle: VehicleParameters,
                                  poles: Sequence[complex]) -> list[VehicleParameters]:
    """Every positive (c_p, c_s, k_p, k_s) whose 2-DOF char. polynomial has ``poles``.

    The masses stay. With a1..a4 the monic target coefficients and P_i = m_p m_s a_i,
    Eqs. 32-33's denominator gives
        (m_p + m_s) c_s + m_s c_p = P1,     m_p k_s + m_s (k_p + k_s) + c_p c_s = P2,
        c_p k_s + c_s k_p = P3,             k_p k_s = P4.
    Eliminating c_p (linear) and k_p = P4/k_s leaves two quadratics in k_s whose
    coefficients are polynomials in c_s; their resultant is a degree-6 polynomial in c_s,
    solved with numpy. Each real root gives the common k_s in closed form.
    """
    mp, ms = vehicle.primary_mass, vehicle.secondary_mass
    a = _target_coefficients(poles)
    p1, p2, p3, p4 = (mp * ms * a[i] for i in range(1, 5))
    P = np.polynomial.Polynomial
    cs = P([0.0, 1.0])
    cp = P([p1 / ms, -(mp + ms) / ms])
    # quadratic 1 (from a2): al1 ks^2 + be1 ks + ga1 ;  quadratic 2 (from a3): al2 ks^2 + be2 ks + ga2
    al1, be1, ga1 = P([mp + ms]), cp * cs - p2, P([ms * p4])
    al2, be2, ga2 = cp, P([-p3]), cs * p4
    res = (al1 * ga2 - al2 * ga1) ** 2 - (al1 * be2 - al2 * be1) * (be1 * ga2 - be2 * ga1)
    out: list[VehicleParameters] = []
    for root in res.roots():
        if abs(root.imag) > 1e-6 * max(1.0, abs(root.real)):
            continue
        c_s = float(root.real)
        c_p = float(cp(c_s))
        num = float((al1 * ga2 - al2 * ga1)(c_s))
        den = float((al2 * be1 - al1 * be2)(c_s))
        if c_s <= 0.0 or c_p <= 0.0 or den == 0.0:
            continue
        k_s = num / den
        if k_s <= 0.0:
            continue
        k_p = p4 / k_s
        cand = vehicle.replace(primary_damping=c_p, secondary_damping=c_s,
                               primary_stiffness=k_p, secondary_stiffness=k_s)
        got = np.sort_complex(np.linalg.eigvals(vehicle_matrices(cand).a))
        want = np.sort_complex(np.roots(a))
        if np.max(np.abs(got - want) / np.abs(want)) < 1e-6:
            out.append(cand)
    return out


def _log_distance(p: VehicleParameters, ref: VehicleParameters) -> float:
    names = ("primary_damping", "secondary_damping", "primary_stiffness", "secondary_stiffness")
    return float(sum(math.log(getattr(p, n) / max(getattr(ref, n), 1e-300)) ** 2 for n in names))


def solve_passive_adjustment(vehicle: VehicleParameters, poles: Sequence[complex]) -> VehicleParameters:
    """Passive c_p, c_s, k_p, k_s (masses kept) placing the 2-DOF poles at ``poles``.

    Of the positive solutions the one closest to ``vehicle`` (sum of squared log ratios)
    is returned: an *adjustment* of the existing suspension, in which the high-frequency
    pair stays the magnet (primary) mode. For the study's poles the other positive root
    has k_p = 1.5e6 N/m, a primary 40x softer than TR06's that swaps the modes (the body
    would ride on the stiff spring): not a maglev primary suspension.

    Raises:
        ParameterError: no positive solution exists for these poles.
    """
    cands = passive_adjustment_candidates(vehicle, poles)
    if not cands:
        raise ParameterError(f"passive adjustment: no positive (c_p, c_s, k_p, k_s) places poles {list(poles)} "
                             f"with m_p = {vehicle.primary_mass}, m_s = {vehicle.secondary_mass}")
    return min(cands, key=lambda c: _log_distance(c, vehicle))


# ------------------------------------------------------------------------ closed loop
def closed_loop(vehicle: VehicleParameters, primary: PrimaryControlParameters | None = None,
                secondary: SecondaryControlParameters | None = None) -> control.StateSpace:
    """Closed loop from y_i [m] to y_p, y_s [m], v_p, v_s [m/s], a_p, a_s [m/s^2], f_p, f_s [N].

    States: the vehicle's [y_p, q_p, y_s, v_s] plus, with a primary law, the lag-lead
    state z (z' = -b z + y_p, so that K (s+a)/(s+b) y_p = K y_p + K (a-b) z). a_p is the
    vehicle's regular part (without the c_p y_i'/m_p impulse), see maglev_sim.vehicle.
    """
    m = vehicle_matrices(vehicle)
    n = m.a.shape[0]
    nz = 1 if primary is not None else 0
    nx = n + nz
    e_yp = np.zeros(nx)
    e_yp[STATE_NAMES.index("y_p")] = 1.0
    e_vs = np.zeros(nx)
    e_vs[STATE_NAMES.index("v_s")] = 1.0
    # force gains: [f_p; f_s] = F xc
    F = np.zeros((2, nx))
    if primary is not None:
        K, za, pb = primary.gain, primary.zero, primary.pole
        F[0] = -K * e_yp
        F[0, n] = -K * (za - pb)
    if secondary is not None:
        F[1] = -secondary.skyhook_damping * e_vs
    a = np.zeros((nx, nx))
    a[:n, :n] = m.a
    if primary is not None:
        a[n] = e_yp
        a[n, n] = -primary.pole
    a += np.vstack([m.b[:, 1:], np.zeros((nz, 2))]) @ F
    b = np.vstack([m.b[:, :1], np.zeros((nz, 1))])
    c_v = np.hstack([m.c, np.zeros((m.c.shape[0], nz))]) + m.d[:, 1:] @ F
    c = np.vstack([c_v, F])
    d = np.vstack([m.d[:, :1], np.zeros((2, 1))])
    states = list(STATE_NAMES) + (["z_lag_lead"] if primary is not None else [])
    return control.ss(a, b, c, d, states=states, inputs=["y_i"], outputs=list(CLOSED_LOOP_OUTPUTS),
                      name="closed_loop")


def design_closed_loop(design: Design) -> control.StateSpace:
    """``closed_loop`` of a named design."""
    return closed_loop(design.vehicle, design.primary, design.secondary)


def _siso(sys: control.StateSpace, output: str) -> control.StateSpace:
    return sys[CLOSED_LOOP_OUTPUTS.index(output), 0]


def transfer_functions(design: Design) -> tuple[control.TransferFunction, control.TransferFunction]:
    """G_p = Y_p/Y_i and G_s = Y_s/Y_i of the design's closed loop."""
    cl = design_closed_loop(design)
    return control.ss2tf(_siso(cl, "y_p")), control.ss2tf(_siso(cl, "y_s"))


def step_metrics_of(design: Design) -> dict[str, StepMetrics]:
    """Unit-step metrics (Tables 4, 5) of y_p and y_s, relative to their final values."""
    cl = design_closed_loop(design)
    return {out: step_response_metrics(_siso(cl, out)) for out in ("y_p", "y_s")}


# ------------------------------------------------------------------------ eigenvalues
def eigen_entry(lam: complex, **extra) -> dict:
    """{real, imag, frequency_hz, damping_ratio} of one eigenvalue (+ extra keys).

    frequency_hz is the undamped natural frequency |lambda|/(2 pi) (what Table 3 prints),
    damping_ratio = -Re/|lambda| (1 for a real negative pole; the study prints "**").
    """
    lam = complex(lam)
    mag = abs(lam)
    entry = {"real": lam.real, "imag": abs(lam.imag), "frequency_hz": mag / (2.0 * math.pi),
             "damping_ratio": (-lam.real / mag) if mag > 0 else 1.0,
             "pair": bool(abs(lam.imag) > 1e-9 * max(mag, 1.0))}
    entry.update(extra)
    return entry


def _upper(roots: Iterable[complex]) -> list[complex]:
    """One of each conjugate pair (imag >= 0) and the real roots, sorted by |lambda|."""
    rs = [complex(r) for r in roots if complex(r).imag >= -1e-9 * max(abs(r), 1.0)]
    return sorted(rs, key=abs)


def design_model_eigenvalues(design: Design) -> list[dict]:
    """Eigenvalues of the design models the study used, per suspension (Table 3).

    primary:   without control the 2-DOF passive model's high-frequency pair; with the
               lag-lead the SDOF magnet on the fixed guideway (Fig. 30):
               (m_p s^2 + c_p s + k_p)(s + b) + K (s + a) = 0.
    secondary: without skyhook the 2-DOF passive model's low-frequency pair; with the
               skyhook the SDOF body on a fixed base: m_s s^2 + (c_s + c_sky) s + k_s = 0.
    Each entry also carries "suspension" and "model".
    """
    v = design.vehicle
    passive = _upper(np.linalg.eigvals(vehicle_matrices(v).a))  # 2 pairs, low first
    out: list[dict] = []
    if design.secondary is None:
        out.append(eigen_entry(passive[0], suspension="secondary", model="2-DOF passive (Eqs. 32-33)"))
    else:
        c = v.secondary_damping + design.secondary.skyhook_damping
        for r in _upper(np.roots([v.secondary_mass, c, v.secondary_stiffness])):
            out.append(eigen_entry(r, suspension="secondary", model="SDOF body + skyhook, fixed base"))
    if design.primary is None:
        out.append(eigen_entry(passive[1], suspension="primary", model="2-DOF passive (Eqs. 32-33)"))
    else:
        p = design.primary
        poly = np.polyadd(np.polymul([v.primary_mass, v.primary_damping, v.primary_stiffness], [1.0, p.pole]),
                          [p.gain, p.gain * p.zero])
        for r in _upper(np.roots(poly)):
            out.append(eigen_entry(r, suspension="primary", model="SDOF magnet + lag-lead, fixed guideway"))
    return out


def closed_loop_eigenvalues(design: Design) -> list[dict]:
    """Eigenvalues of the full coupled closed loop, labelled by the mass that dominates the
    mode's eigenvector (|y_s| > |y_p|: secondary), sorted by |lambda|."""
    cl = design_closed_loop(design)
    lam, vec = np.linalg.eig(cl.A)
    i_yp, i_ys = STATE_NAMES.index("y_p"), STATE_NAMES.index("y_s")
    out = []
    for k in np.argsort(np.abs(lam)):
        if lam[k].imag < -1e-9 * max(abs(lam[k]), 1.0):
            continue
        susp = "secondary" if abs(vec[i_ys, k]) > abs(vec[i_yp, k]) else "primary"
        out.append(eigen_entry(lam[k], suspension=susp, model="coupled closed loop"))
    return out


# -------------------------------------------------------------------------------- PSD
def body_acceleration_psd(design_or_closed_loop: Design | control.LTI, f_hz: np.ndarray,
                          roughness: RoughnessParameters, unit: str = "g2") -> np.ndarray:
    """Car-body acceleration PSD under roughness S = A v / w^2 (Eqs. 44-45), one-sided.

    Args:
        design_or_closed_loop: a Design, a closed loop of ``closed_loop`` (output y_s is
            used) or a SISO G_s.
        f_hz: frequencies > 0 [Hz].
        unit: "g2" -> g^2/Hz (g0 = 9.80665 m/s^2), "si" -> (m/s^2)^2/Hz.
    """
    if unit not in ("g2", "si"):
        raise ValueError(f"body_acceleration_psd: unit = {unit!r}: expected 'g2' or 'si'")
    sys = design_closed_loop(design_or_closed_loop) if isinstance(design_or_closed_loop, Design) \
        else design_or_closed_loop
    output = CLOSED_LOOP_OUTPUTS.index("y_s") if sys.noutputs > 1 else 0
    psd = acceleration_psd(sys, f_hz, roughness, output=output)
    return psd / G0**2 if unit == "g2" else psd


# ------------------------------------------------------------------ root loci, sweeps
@dataclass(frozen=True)
class RootLocus:
    """Roots [1/s] (one row per gain) of a loop as one gain varies; gains in the law's unit."""

    parameter: str
    model: str
    gains: np.ndarray
    roots: np.ndarray
    design_gain: float
    design_roots: np.ndarray

    def as_dict(self) -> dict:
        return {"parameter": self.parameter, "model": self.model, "gains": self.gains.tolist(),
                "roots_real": self.roots.real.tolist(), "roots_imag": self.roots.imag.tolist(),
                "design_gain": self.design_gain,
                "design_roots": [[r.real, r.imag] for r in self.design_roots]}


def _default_gains(design_gain: float, n: int) -> np.ndarray:
    return np.concatenate([[0.0], np.geomspace(design_gain * 1e-3, design_gain * 1e2, n - 1)])


def primary_root_locus(design: Design, gains: np.ndarray | None = None, model: str = "design",
                       n: int = 300) -> RootLocus:
    """Root locus over the lag-lead gain K [N/m] (Fig. 33).

    model "design": the SDOF magnet model (3 roots); "coupled": the full closed loop of
    ``design`` with K replaced (5 roots).
    """
    if design.primary is None:
        raise ValueError(f"primary_root_locus: design {design.name!r} has no primary control")
    p, v = design.primary, design.vehicle
    gains = _default_gains(p.gain, n) if gains is None else np.asarray(gains, dtype=float)

    def roots_at(k: float) -> np.ndarray:
        if model == "design":
            poly = np.polyadd(np.polymul([v.primary_mass, v.primary_damping, v.primary_stiffness],
                                         [1.0, p.pole]), [k, k * p.zero])
            return np.sort_complex(np.roots(poly))
        if model == "coupled":
            return np.sort_complex(np.linalg.eigvals(closed_loop(v, p.replace(gain=k), design.secondary).A))
        raise ValueError(f"primary_root_locus: model = {model!r}: expected 'design' or 'coupled'")

    roots = np.array([roots_at(k) for k in gains])
    return RootLocus("primary gain K [N/m]", model, gains, roots, p.gain, roots_at(p.gain))


def skyhook_root_locus(design: Design, gains: np.ndarray | None = None, model: str = "design",
                       n: int = 300) -> RootLocus:
    """Root locus over the skyhook damping c_sky [N s/m] (Fig. 42).

    model "design": SDOF body on a fixed base (2 roots); "coupled": full closed loop.
    """
    if design.secondary is None:
        raise ValueError(f"skyhook_root_locus: design {design.name!r} has no secondary control")
    s, v = design.secondary, design.vehicle
    gains = _default_gains(s.skyhook_damping, n) if gains is None else np.asarray(gains, dtype=float)

    def roots_at(c: float) -> np.ndarray:
        if model == "design":
            return np.sort_complex(np.roots([v.secondary_mass, v.secondary_damping + c, v.secondary_stiffness]))
        if model == "coupled":
            return np.sort_complex(np.linalg.eigvals(
                closed_loop(v, design.primary, s.replace(skyhook_damping=c)).A))
        raise ValueError(f"skyhook_root_locus: model = {model!r}: expected 'design' or 'coupled'")

    roots = np.array([roots_at(c) for c in gains])
    return RootLocus("skyhook damping c_sky [N s/m]", model, gains, roots, s.skyhook_damping,
                     roots_at(s.skyhook_damping))


def gain_sweep(parameter: str, values: Sequence[float] | None = None,
               study: StudyParameters | None = None) -> list[Design]:
    """Variants of design 4 (both controls) with one gain changed (Figs. 48-53).

    parameter "primary_gain": K in ``values`` (default 1.3e8, 2.0e8, 2.7e8, 3.7e8 N/m);
    "skyhook_damping": c_sky in ``values`` (default 3e4, 6e4, 8.8e4, 1.5e5 N s/m).
    """
    base = get_design("active_primary_semiactive_secondary", study)
    if parameter == "primary_gain":
        values = PRIMARY_SWEEP_GAINS if values is None else values
        return [Design(f"{base.name}[K={k:.3g}]", f"K = {k:.3g} N/m", base.vehicle,
                       base.primary.replace(gain=k), base.secondary) for k in values]
    if parameter == "skyhook_damping":
        values = SKYHOOK_SWEEP_DAMPINGS if values is None else values
        return [Design(f"{base.name}[c_sky={c:.3g}]", f"c_sky = {c:.3g} N s/m", base.vehicle,
                       base.primary, base.secondary.replace(skyhook_damping=c)) for c in values]
    raise ValueError(f"gain_sweep: parameter = {parameter!r}: expected 'primary_gain' or 'skyhook_damping'")

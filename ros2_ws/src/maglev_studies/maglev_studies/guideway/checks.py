"""Independent checks of the plant on the study's runs, written here apart from it: an ODE
solution (scipy DOP853) of the coupled 2-DOF moving oscillator on single spans, the
uncoupled moving-force library, the frozen-position eigenvalues of vehicle + span, the body
modes of a train on a rigid guideway, and a slow crossing against the static deflection."""
from __future__ import annotations

import math

import numpy as np

from maglev_bringup.graph_config import RunConfig
from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.guideway import BeamParameters, moving_force_response, static_midspan_deflection

from .configs import SETTLE_AFTER_EXIT
from .references import nondimensional_vehicle, omega_1, two_dof_beam
from .runs import run_point


def ode_two_dof_single_span(vehicle: dict[str, float], beam: BeamParameters, speed: float, spans: int,
                            coupled: bool = True) -> list[float]:
    """Per-span max midspan sag [m] of the 2-DOF vehicle crossing ``spans`` simply supported
    spans, by scipy's DOP853 (rtol 1e-10) on the moving-oscillator equations written
    independently of the plant (``steady.two_dof_span_rhs``: body, magnet, and each span's
    modes, unit-max sin shapes, M_n = m L / 2), span by span (each starts at rest), free
    vibration after the exit in closed form. Up positive; returns sags (> 0)."""
    from .steady import cross_span

    veh = np.zeros(4)
    out = []
    for _ in range(spans):
        span = cross_span(vehicle, beam, speed, veh, coupled)
        out.append(span["max_sag_with_free_vibration_m"])
        veh = span["exit"]
    return out


def library_moving_force(beam: BeamParameters, layout: str, weight: float, speed: float) -> dict[str, float]:
    """Uncoupled check: maglev_sim.guideway.moving_force_response of one constant weight over
    one span (single) / one two-span beam, h = 1 ms: max sag of each midspan [m]."""
    spans = 1 if layout == "single_span" else 2
    duration = spans * beam.span_length / speed + SETTLE_AFTER_EXIT
    r = moving_force_response(beam, [-weight], speed, n_spans=spans, layout=layout, time_step=1e-3,
                              duration=duration)
    return {f"xi{0.5 + j:.1f}": float(-r.midspan[:, j].min()) for j in range(spans)}


def frozen_eigen(vehicle: dict[str, float], beam: BeamParameters, xi: float) -> list[dict[str, float]]:
    """Lowest modes of the 2-DOF vehicle coupled to a simply supported span, the load frozen at
    xi L (Eq. 15's coupling, written here): frequency [Hz], damping ratio, alpha = v/v_c at
    which the span-passing frequency v/L equals it."""
    nm = beam.n_modes
    n = np.arange(1, nm + 1)
    wn = n ** 2 * omega_1(beam)
    mass_n = beam.mass_per_length * beam.span_length / 2.0
    phi = np.sin(n * math.pi * xi)
    mp, ms = vehicle["primary_mass"], vehicle["secondary_mass"]
    kp, ks, cp, cs = (vehicle["primary_stiffness"], vehicle["secondary_stiffness"],
                      vehicle["primary_damping"], vehicle["secondary_damping"])
    size = 2 + nm
    mm = np.diag([ms, mp] + [mass_n] * nm)
    kk, cc = np.zeros((size, size)), np.zeros((size, size))
    for mat, a, b, modal in ((kk, ks, kp, mass_n * wn ** 2), (cc, cs, cp, 2 * beam.modal_damping * wn * mass_n)):
        mat[0, 0], mat[0, 1], mat[1, 0], mat[1, 1] = a, -a, -a, a + b
        mat[1, 2:], mat[2:, 1] = -b * phi, -b * phi
        mat[2:, 2:] = np.diag(modal) + b * np.outer(phi, phi)
    a_mat = np.block([[np.zeros((size, size)), np.eye(size)],
                      [-np.linalg.solve(mm, kk), -np.linalg.solve(mm, cc)]])
    ev = np.linalg.eigvals(a_mat)
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))][:3]
    f1 = beam.fundamental_frequency
    return [{"frequency_hz": float(abs(e) / (2 * math.pi)), "damping": float(-e.real / abs(e)),
             "alpha_span_passing": float(abs(e) / (2 * math.pi) / (2 * f1))} for e in ev]


def vehicle_body_modes(cfg: RunConfig) -> list[dict[str, float]]:
    """Body modes of a Table 1 train on a rigid guideway (the plant's own matrices)."""
    from maglev_sim.vehicle import vehicle_matrices

    consist = cfg.consist()
    vehicle = cfg.vehicle_set().per_magnet(consist.magnets_per_car)
    ev = np.linalg.eigvals(vehicle_matrices(vehicle, consist).a)
    ev = ev[ev.imag > 0]
    ev = ev[np.argsort(np.abs(ev))][:consist.n_cars]
    return [{"frequency_hz": float(abs(e) / (2 * math.pi)), "damping": float(-e.real / abs(e))} for e in ev]


def static_limit_check(vehicle: dict[str, float] | None = None, alpha: float = 0.01,
                       rate: float = 250.0, modal_damping: float | None = None) -> dict[str, float]:
    """One slow uncoupled 2-DOF crossing of one span: its max midspan sag against
    static_midspan_deflection (F L^3 / 48 EI) and the 5-mode static sum. A larger
    ``modal_damping`` kills the entry vibration (relative size ~ alpha) sooner."""
    vehicle = vehicle or nondimensional_vehicle()
    beam = two_dof_beam("single_span")
    if modal_damping is not None:
        beam = beam.replace(modal_damping=modal_damping)
    speed = alpha * beam.critical_speed
    cfg = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                    spans=1, speed=speed, vehicle="table2", vehicle_parameters=dict(vehicle),
                    modal_damping=beam.modal_damping, control_rate=rate, record=False, touchdown="continue")
    run = run_point("static_limit", cfg)
    weight = (vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0
    n = np.arange(1, beam.n_modes + 1)
    modal = float((2.0 * weight * beam.span_length ** 3 / (math.pi ** 4 * beam.bending_stiffness)
                   * (np.sin(n * math.pi / 2) ** 2 / n ** 4)).sum())
    return {"plant_max_sag": float(-run.midspan[:, 0].min()),
            "static": -static_midspan_deflection(beam, -weight), "static_5_modes": modal,
            "speed": speed, "wall_time": run.wall_time}

"""The study's reference values (Section 2.5), written from the formulas: Table 1's span,
the nondimensional 2-DOF vehicle, the study's y_m, a Table 1 car's weight, and the
quasi-static midspan sag by influence lines (the v -> 0 limit of Figs. 7 and 11).

Units and signs: SI; up positive (a sag is negative). The study's ratios are reported with
the sag positive: Y_g = w / y_m with y_m = study_reference_deflection(beam, -(m_p + m_s) g)
(< 0), so Y_g > 0 under the weight.
"""
from __future__ import annotations

import math

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.guideway import (BeamParameters, load_beam_parameters, static_midspan_deflection,
                                 study_reference_deflection)
from maglev_sim.parameters import load_study_parameters

TWO_DOF_MODAL_DAMPING = load_study_parameters().vehicle_sets["section25"].from_beam.modal_damping  # Sec. 2.5's zeta_n
TWO_SPAN_MODES = 10       # modes per two-span beam (docs/guideway.md: 5 are only 2.5 per span)


def table1_beam() -> BeamParameters:
    """Table 1's span (the study YAML)."""
    return load_beam_parameters()


def omega_1(beam: BeamParameters) -> float:
    """Fundamental circular frequency of a simply supported span [rad/s]."""
    return 2.0 * math.pi * beam.fundamental_frequency


def section25_ratios():
    """Section 2.5's nondimensional 2-DOF vehicle (the study file's ``vehicle_sets.section25``,
    maglev_sim.parameters.BeamRatioVehicle)."""
    return load_study_parameters().vehicle_sets["section25"].from_beam


def nondimensional_vehicle(beam: BeamParameters | None = None, **ratios: float) -> dict[str, float]:
    """Per-car ``vehicle_parameters`` (2-DOF, M = N = 1) of Section 2.5's nondimensional set
    on ``beam`` (default Table 1's): the study file's section25 ratios ((m_p + m_s)/(m L),
    m_p/m_s, omega_1/omega_p, omega_s/omega_p, zeta_p, zeta_s; ``ratios`` overrides some, by
    their BeamRatioVehicle names) with Eq. 5's definitions for N = 1."""
    beam = beam or table1_beam()
    r = section25_ratios()
    r = r.replace(**ratios) if ratios else r
    return r.vehicle(beam.span_length, beam.bending_stiffness, beam.mass_per_length).as_dict()


def two_dof_beam(layout: str, modes: int | None = None) -> BeamParameters:
    """Table 1's span with Sec. 2.5's zeta_n = 2 % (and 10 modes per two-span beam; ``modes``
    instead, if given)."""
    return table1_beam().replace(modal_damping=TWO_DOF_MODAL_DAMPING,
                                 n_modes=modes or (TWO_SPAN_MODES if layout == "two_span" else 5))


def reference_deflection(beam: BeamParameters, vehicle: dict[str, float]) -> float:
    """The study's y_m [m, up +, so < 0]: 2 (m_p + m_s) g / (m L omega_1^2) under the weight."""
    return study_reference_deflection(beam, -(vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0)


def table1_car_weight() -> float:
    """[N] weight of one Table 1 car (8 magnets m_p and the body m_s; any N keeps it)."""
    v = load_study_parameters().vehicle_sets["table1"].vehicle
    return (8.0 * v.primary_mass + v.secondary_mass) * G0


def midspan_influence(beam: BeamParameters, x: np.ndarray) -> np.ndarray:
    """Static midspan deflection of a simply supported span per unit downward force at x
    [m/N, positive = sag]: a (3 L^2 - 4 a^2) / (48 EI), a = min(x, L - x); 0 off the span."""
    length = beam.span_length
    x = np.asarray(x, dtype=float)
    a = np.minimum(x, length - x)
    out = a * (3.0 * length ** 2 - 4.0 * a ** 2) / (48.0 * beam.bending_stiffness)
    return np.where((x >= 0.0) & (x <= length), out, 0.0)


def quasi_static_max_midspan(beam: BeamParameters, offsets: np.ndarray, forces: np.ndarray,
                             points: int = 20001) -> float:
    """The largest static midspan sag [m, > 0] of a span as loads (``forces`` [N, downward
    > 0] at ``offsets`` [m] behind the front) roll over it: the v -> 0 limit of Figs. 7 and 11."""
    offsets = np.asarray(offsets, dtype=float)
    front = np.linspace(0.0, beam.span_length + offsets.max(), points)
    x = front[:, None] - offsets[None, :]
    return float((midspan_influence(beam, x) * np.asarray(forces, dtype=float)[None, :]).sum(axis=1).max())


def study_references() -> tuple[float, float]:
    """(y_m [m, < 0], the acceleration reference omega_1^2 |y_m| [m/s^2]) of the 2-DOF runs."""
    beam1 = two_dof_beam("single_span")
    y_m = reference_deflection(beam1, nondimensional_vehicle())
    return y_m, omega_1(beam1) ** 2 * abs(y_m)


def table1_static_sag() -> float:
    """[m, > 0] W L^3 / 48 EI of one Table 1 car's weight at midspan (the Table 1 ratios' reference)."""
    return -static_midspan_deflection(table1_beam(), -table1_car_weight())

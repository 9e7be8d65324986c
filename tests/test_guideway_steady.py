"""The exact repetitive state (maglev_studies.guideway.steady): the fixed point of the
one-span map by one linear solve equals a long lead-in to 1e-6 of the peak.

Section 2.5's 2-DOF vehicle on Table 1's span (zeta_n 2 %, 5 modes), coupled, at the
coupled resonance (v/v_c 0.2875, where a 2.5 s lead-in leaves the most) and at 0.5. The
lead-in is iterated from rest until the spectral radius of the map says its error is below
1e-9 (rho^K): a different computation (K crossings, no solve) that must land on the same
state. The fixed point's own residual |F(z*) - z*| / |z*| is the integrator's (rtol 1e-10).
The study's 2.5 s lead-in (the script's) is measured against it and must be off by more than
the 1e-6 (else the exact state would not be needed), by less than 1 %; it is the long
lead-in's beginning, so one loop of crossings gives both (cheaper than two lead-ins).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_studies import guideway as gs
from maglev_studies.guideway.steady import cross_span, exact_state, lead_in_state

BEAM = gs.two_dof_beam("single_span")
VEHICLE = gs.nondimensional_vehicle()


@pytest.mark.long   # 170-200 s each here; tests/test_steady_plant.py holds the plant's exact state to a long lead-in in the default set
@pytest.mark.parametrize("alpha", [0.2875, 0.5])
def test_exact_repetitive_state_equals_a_long_lead_in(alpha: float) -> None:
    speed = alpha * BEAM.critical_speed
    exact = exact_state(VEHICLE, BEAM, speed)
    assert exact["residual"] < 1e-8
    assert 0.0 < exact["spectral_radius"] < 0.95
    spans = math.ceil(math.log(1e-9) / math.log(exact["spectral_radius"]))
    study_spans = gs.two_dof_spans("single_span", speed, BEAM.span_length, 2.5)
    assert study_spans < spans
    # one lead-in from rest (crossings iterated, no solve), its crossing number study_spans kept:
    # the study's 2.5 s lead-in is the long one's beginning (lead_in_state's own loop, once)
    z, crossings = np.zeros(4), []
    for _ in range(spans):
        crossings.append(cross_span(VEHICLE, BEAM, speed, z))
        z_prev, z = z, crossings[-1]["exit"]
    long = crossings[-1]
    peak = exact["max_sag_with_free_vibration_m"]
    for key in ("max_sag_on_span_m", "max_sag_with_free_vibration_m"):
        assert abs(exact[key] - long[key]) <= 1e-6 * peak, key
    assert np.linalg.norm(z - z_prev) / np.linalg.norm(z) < 1e-6     # lead_in_state's residual
    # the study's 2.5 s lead-in (the spans guideway_study.py runs) is off by more than that
    study = crossings[study_spans - 1]
    off = abs(study["max_sag_with_free_vibration_m"] - peak) / peak
    assert 1e-6 < off < 1e-2, off
    # and lead_in_state is that loop
    assert lead_in_state(VEHICLE, BEAM, speed, 2)["max_sag_on_span_m"] == crossings[1]["max_sag_on_span_m"]

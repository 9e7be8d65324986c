"""The study's refinement (maglev_studies.guideway.refine) through the study's own machinery.

The known answer is the one tests/test_sweep_refine.py uses: a constant force crossing a
simply supported span, one mode, undamped, peaks at 1.7429 P L^3/48EI at v/v_c 0.617
(Fryba; the closed form maximised on a fine grid there, independently of any module). Here
it is the study's own 2-DOF point (``two_dof_config``: the section25 vehicle, uncoupled so
the beam carries its weight as a moving force, one mode, zeta_n = 0, one span, 4 kHz) and
the curve's value is the worker's steady max Y_g, turned into P L^3/48EI with P = (m_p +
m_s) g from the beam's EI and L (not from the study's y_m convention). A coarse grid of four
v/v_c (0.5 ... 0.8) misses the peak by more than 5e-4; refined, it must be found to 1e-4 in the value and
1e-3 in v/v_c (searched to 5e-4), in at most 20 added points; a second curve on the same points with an
unreachable tolerance stops at its budget of 3; a rerun runs nothing.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_studies.guideway import QUICK, Study, nondimensional_vehicle, study_references, two_dof_beam
from maglev_studies.guideway.configs import START_TIME, two_dof_config
from maglev_studies.guideway.refine import StudyCurve, refinement_section
from maglev_sweeps.refine import MAX_ADDED
from fryba import fryba, fryba_peak   # tests/helpers/fryba.py: the closed-form reference

COARSE = (0.5, 0.6, 0.7, 0.8)
RATE = 4000.0


def moving_force(alpha: float):
    """The study's single-span 2-DOF point, uncoupled, one mode, undamped, on one span, ended
    50 ms after the load left it (the maximum near v/v_c 0.6 is on the span: the free
    vibration after it is smaller, 1.65 against 1.77 of the one-mode static at 0.617)."""
    cfg = two_dof_config("single_span", "uncoupled", alpha, RATE, 0.0, modes=1)
    return cfg.replace(modal_damping=0.0, spans=1,
                       duration=START_TIME + cfg.beam().span_length / cfg.vehicle_speed() + 0.05)


def amplification_of(y_m: float):
    beam = two_dof_beam("single_span", 1)
    veh = nondimensional_vehicle()
    weight = (veh["primary_mass"] + veh["secondary_mass"]) * G0
    static = weight * beam.span_length ** 3 / (48.0 * beam.bending_stiffness)

    def value(extra: dict) -> float | None:
        yg = (extra.get("two_dof") or {}).get("steady", {}).get("max_yg")
        return None if yg is None else yg * abs(y_m) / static
    return value


def plan(tmp_path):
    y_m, a_ref = study_references()
    two = {"kind": "2dof", "y_m": y_m, "a_ref": a_ref, "history": False}
    st = Study(QUICK)
    for a in COARSE:
        st.add(f"fryba/{a:g}", moving_force(a), f"moving force v/v_c={a:g}", **two)

    def at(a: float):
        return f"fryba/refine/{a:.9g}", moving_force(a), two
    coarse = [(a, f"fryba/{a:g}") for a in COARSE]
    value = amplification_of(y_m)
    st.curves = [StudyCurve(5, "fryba", "alpha", coarse, at, value, 5e-4, 20),
                 StudyCurve(5, "budget", "alpha", coarse, at, value, 1e-12, 3)]
    st.execute(tmp_path / "sweep", workers=0, progress=False)
    return st, value


def test_refinement_finds_frybas_maximum_through_the_study(tmp_path) -> None:
    st, value = plan(tmp_path)
    alpha, peak = fryba_peak()
    coarse = max(value(st.rec(f"fryba/{a:g}")) for a in COARSE)
    assert peak - coarse > 5e-4                                # the grid alone misses it
    fr, budget = st.refined
    assert fr["status"] == "refined" and fr["tolerance_met"] and 0 < fr["points_added"] <= 20
    assert fr["value"] == pytest.approx(peak, abs=1e-4)
    assert fr["position"] == pytest.approx(alpha, abs=1e-3)
    lo, hi = fr["bracket"]
    assert (lo, hi) == (0.5, 0.7)                              # the coarse best's neighbours
    # the budget: an unreachable tolerance stops at 3 added points, not converged, best so far kept
    assert budget["points_added"] == 3 and not budget["tolerance_met"]
    assert "not converged" in budget["status"]
    # the added points are study points recorded like the grid's (the budget curve's 3 were
    # the first curve's first 3: same bracket, same search, reused)
    assert len(st.refine_records) == fr["points_added"]
    assert st.outcome.ran == len(COARSE) + fr["points_added"]
    assert len(st.outcome.points) == len(COARSE) + fr["points_added"]
    section = refinement_section(st)
    assert section["fig5"]["curves"]["fryba"]["position"] == fr["position"]
    # a rerun asks for the same points and runs none of them
    again, _ = plan(tmp_path)
    assert again.outcome.ran == 0 and again.outcome.skipped == len(COARSE)
    assert again.refined[0]["position"] == fr["position"] and again.refined[0]["value"] == fr["value"]
    assert again.refined[0]["points_added"] == fr["points_added"]


def test_the_study_curves_plan_the_grid_points_at_the_grid_values() -> None:
    """Fig. 5's and Fig. 7's curves (FULL, by case with --modes): a refined point at a grid
    value is the grid's own point (the same config and worker-side analysis, so the same
    sweep key: it would be reused, never run twice); the curves are the figure's
    (4 layout x coupling, one per magnet count), each with the grid's tolerance and budget."""
    import dataclasses

    from maglev_studies.guideway import FULL, plan_study
    from maglev_studies.guideway.plan import sweep_key
    from maglev_studies.guideway.refine import study_curves, study_point_of

    from maglev_studies.guideway.references import table1_static_sag

    y_m, a_ref = study_references()
    two = {"kind": "2dof", "y_m": y_m, "a_ref": a_ref}
    t1 = {"kind": "table1", "static": table1_static_sag()}
    for grid in (FULL, dataclasses.replace(FULL, figures=(5, 7), modes=3, alphas=(0.25, 0.3))):
        st = plan_study(grid)
        by_key = {p.key: sp.key for p, sp in zip(st.points, st.sweep_points())}
        by_key.update({k: by_key[v] for k, v in st.alias.items()})
        curves = study_curves(grid, two, t1, sweep_key)
        assert [c.name for c in curves] == ["single_span/uncoupled", "single_span/coupled", "two_span/uncoupled",
                                            "two_span/coupled"] + [str(n) for n in grid.magnets]
        f1 = (math.pi / 25.0) ** 2 * math.sqrt(7.16e9 / 1.82e3) / (2 * math.pi)     # Table 1's span
        for c in curves:
            assert (c.tol, c.max_points) == ((grid.refine_tol_alpha if c.figure == 5 else grid.refine_tol_speed),
                                             MAX_ADDED)
            # an edge maximum is followed to: Fig. 5 the full grid's v/v_c 0.05 ... 1, Fig. 7 20 m/s
            # ... the critical speed v_c = 2 f_1 L (249.2 m/s)
            assert c.limits == ((0.05, 1.0) if c.figure == 5 else pytest.approx((20.0, 2 * f1 * 25.0), rel=1e-12))
            for x, planned in (c.coarse_keys[0], c.coarse_keys[-1]):
                assert study_point_of(*c.plan(x)).key == by_key[planned], (grid.name, c.name, x)


def test_max_speed_sets_fig7s_limit() -> None:
    import dataclasses

    from maglev_studies.guideway import FULL
    from maglev_studies.guideway.refine import fig7_limits

    assert fig7_limits(dataclasses.replace(FULL, max_speed=300.0)) == (20.0, 300.0)


def test_quick_refines_the_coupled_single_span_peak(tmp_path) -> None:
    """--quick refines too, with its small budget: its Fig. 5 coupled single-span curve (the
    quick grid's points 0.25, 0.3, 0.35, 0.5, 0.6, its 1 s lead-in) has its maximum found to
    the quick tolerance near the independent model's exact peak, v/v_c 0.2813
    (maglev_studies.guideway.steady, bounded Brent over v/v_c: docs/guideway.md), within the
    quick budget; the refined value is above every grid point's."""
    from maglev_studies.guideway.plan import sweep_key
    from maglev_studies.guideway.refine import study_curves

    g = QUICK
    assert g.refine_points > 0
    y_m, a_ref = study_references()
    two = {"kind": "2dof", "y_m": y_m, "a_ref": a_ref}
    st = Study(g)
    for a in g.alphas:
        st.add(sweep_key("single_span", "coupled", a),
               two_dof_config("single_span", "coupled", a, g.sweep_rate, g.settle_time, modes=g.modes),
               f"coupled v/v_c={a:g}", history=False, **two)
    st.curves = [c for c in study_curves(g, two, {"kind": "table1"}, sweep_key) if c.name == "single_span/coupled"]
    st.execute(tmp_path / "sweep", workers=0, progress=False)
    (r,) = st.refined
    assert r["status"] == "refined" and r["tolerance_met"] and 0 < r["points_added"] <= g.refine_points
    assert r["bracket"] == [0.25, 0.35]
    assert abs(r["position"] - 0.2813) < 2 * g.refine_tol_alpha
    assert r["value"] > max(y for _, y in [(a, st.rec(sweep_key("single_span", "coupled", a))["two_dof"]["steady"]
                                             ["max_yg"]) for a in g.alphas])

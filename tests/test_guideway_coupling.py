"""The vehicle on the flexible guideway (maglev_sim.guideway_coupling through the plant and
the numeric loop), against independent computations: the moving-force library stepped its
own way, the rigid guideway, the static deflection, and the graph."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate
from maglev_sim.constants import STANDARD_GRAVITY
from maglev_sim.guideway import load_beam_parameters, moving_force_response, static_midspan_deflection
from maglev_sim.guideway_convergence import Case, errors, ode_reference, plant_history
from maglev_sim import plant_flexible
from maglev_sim.parameters import ParameterError, load_study_parameters
from state_compare import assert_state_identical

V = load_study_parameters().vehicle
BEAM = load_beam_parameters()
WEIGHT = (V.primary_mass + V.secondary_mass) * STANDARD_GRAVITY


@pytest.mark.parametrize("layout, spans", [("single_span", 2), ("two_span", 2)])
def test_uncoupled_beam_is_the_moving_force_problem(layout: str, spans: int) -> None:
    """Uncoupled, the beams carry the vehicle's constant weight: the plant's midspan history
    equals the moving-force library's (exact modal steps with a first-order hold at a finer
    step, a different scheme), and the vehicle rides on that deflection. The library's step is
    0.04 ms, 2.5 times finer than the plant's substep and off its grid (at the plant's own
    0.1 ms the two agree to 1e-12: the same scheme). Measured: the plant differs from the
    library at 0.02 ms by 0.9e-7 of the peak (the h^2 error of its 0.1 ms substep), so the
    library's own error at 0.04 ms is about 1.5e-8 of it; the bound is 2e-3."""
    speed = 80.0
    cfg = RunConfig(design="tr06_passive", scenario="crossing", guideway=layout, coupling="uncoupled",
                    spans=spans, speed=speed, start_time=0.05, record=False)
    res = simulate(cfg)
    t = res.state["time"] - 0.05
    ref = moving_force_response(BEAM, [-WEIGHT], speed, n_spans=spans, layout=layout, time_step=4.0e-5,
                                duration=float(t[-1]) + 1e-3)
    for span in range(spans):
        want = np.interp(t, ref.time, ref.midspan[:, span])
        got = res.state["midspan_deflection_all"][:, span]
        scale = np.max(np.abs(want))
        assert scale > 0.01                      # centimetres: the comparison is not trivial
        assert np.max(np.abs(got - want)) < 2e-3 * scale, (span, np.max(np.abs(got - want)) / scale)
    # the magnet's guideway input is that deflection (no irregularity in a crossing)
    np.testing.assert_allclose(res.state["guideway_displacement"], res.state["beam_deflection"], atol=0)
    under = np.interp(t, ref.time, ref.under_load[:, 0])
    assert np.max(np.abs(res.state["beam_deflection"][:, 0] - under)) < 2e-3 * np.max(np.abs(under))


def test_slow_crossing_is_static() -> None:
    """At v/v_c = 0.004 the midspan deflection peaks at the static value P L^3 / (48 EI) under
    the whole weight (5 modes: the truncated series is within 0.3 % of the closed form)."""
    cfg = RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                    spans=1, speed=1.0, start_time=0.0, control_rate=200.0, substeps=4, record=False)
    res = simulate(cfg)
    static = static_midspan_deflection(BEAM, -WEIGHT)
    peak = res.state["midspan_deflection_all"][:, 0].min()
    assert peak == pytest.approx(static, rel=5e-3)


def test_stiff_heavy_beam_coupled_is_the_rigid_guideway() -> None:
    """Coupled with a beam 1e6 times stiffer (and heavier, so its modes stay far above the
    vehicle's), the vehicle's response to a bump is the rigid guideway's."""
    base = dict(design="active_primary_semiactive_secondary", scenario="bump", amplitude=1.0e-3, width=0.1,
                start_time=0.05, duration=0.8, record=False)
    rigid = simulate(RunConfig(**base))
    flex = simulate(RunConfig(**base, guideway="single_span", coupling="coupled", spans=8,
                              bending_stiffness=BEAM.bending_stiffness * 1e6,
                              mass_per_length=BEAM.mass_per_length * 1e2))
    assert np.max(np.abs(flex.state["beam_deflection"])) < 1e-7
    for name in ("primary_displacement", "secondary_displacement"):
        diff = np.max(np.abs(flex.state[name] - rigid.state[name]))
        assert diff < 2e-3 * np.max(np.abs(rigid.state[name])), (name, diff)
    # and with the real beam the response differs (the comparison can fail)
    soft = simulate(RunConfig(**base, guideway="single_span", coupling="coupled", spans=8))
    assert np.max(np.abs(soft.state["secondary_displacement"] - rigid.state["secondary_displacement"])) > 1e-3


@pytest.mark.long
def test_coupled_step_converges_at_second_order_to_the_ode() -> None:
    """The coupled 2-DOF crossing of two single spans (150 m/s, v/v_c 0.6: the support
    crossing falls inside a substep) against an independent DOP853 solution of the same
    equations (maglev_sim.guideway_convergence): with 4 substeps per period the error falls
    by 4 from 500 Hz to 1 kHz (order 2 +- 0.3); at 1 kHz with the default 10 substeps it is
    below 2e-7 m (the step it replaced, a matrix exponential of the whole system per
    period: 6.1e-6 m midspan, 3.1e-6 m y_p). The numeric path's passive run is that step."""
    case = Case(duration=0.5)
    ref = ode_reference(case, rtol=1e-10)
    err = {rate: errors(case, plant_history(case, rate, 4)[0], ref) for rate in (500.0, 1000.0)}
    for key in ("midspan", "y_p", "y_s"):
        order = np.log2(err[500.0][key] / err[1000.0][key])
        assert 1.7 < order < 2.3, (key, order, err)
    hist, _ = plant_history(case, 1000.0, 10)
    e10 = errors(case, hist, ref)
    assert e10["midspan"] < 2e-7 and e10["y_p"] < 2e-7 and e10["y_s"] < 5e-8, e10
    res = simulate(RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", spans=2,
                             speed=150.0, start_time=0.02, duration=0.5, touchdown="continue", record=False))
    np.testing.assert_allclose(res.state["primary_displacement"][1::2, 0], hist[:, 0], rtol=0, atol=1e-12)


def test_coupling_changes_the_deflection() -> None:
    """Coupled and uncoupled differ (the suspension's dynamic force on the beam)."""
    def peak(coupling: str) -> float:
        r = simulate(RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", spans=2,
                               speed=150.0, coupling=coupling, start_time=0.02, duration=0.5, touchdown="continue",
                               record=False))
        return float(r.state["midspan_deflection_all"][:, 1].min())
    assert abs(peak("uncoupled") - peak("coupled")) > 1e-3 * abs(peak("uncoupled"))


_BUMP = dict(design="active_primary_semiactive_secondary", scenario="bump", amplitude=1.0e-3, width=0.1,
             start_time=0.05, duration=0.6, guideway="two_span", spans=2, record=False)


@pytest.mark.parametrize("coupling", ["coupled", "uncoupled"])
def test_the_2dof_on_floats_is_the_array_plant(monkeypatch, coupling: str) -> None:
    """The 2-DOF on the beams steps on floats (maglev_sim.plant_flexible) through the same
    kernel as Plant: the same numbers bit for bit, with the bump's irregularity on top of the
    deflection."""
    fast = simulate(RunConfig(**_BUMP, coupling=coupling))
    monkeypatch.setattr(plant_flexible, "applies", lambda *a, **k: False)
    slow = simulate(RunConfig(**_BUMP, coupling=coupling))
    assert set(fast.state) == set(slow.state)
    for name, values in fast.state.items():
        np.testing.assert_array_equal(values, slow.state[name], err_msg=name)
    assert np.max(np.abs(fast.state["beam_deflection"])) > 1e-3
    assert np.max(np.abs(fast.state["guideway_displacement"] - fast.state["beam_deflection"])) > 0.9e-3


def test_actuator_models_on_the_beams() -> None:
    """Forces re-evaluated every substep (an actuator model) go through the beams' step one
    substep at a time: a servo that realises its command at once gives the ideal run to
    round-off, the 100 Hz servo a visibly different one."""
    ideal = simulate(RunConfig(**_BUMP))
    instant = simulate(RunConfig(**_BUMP, primary_actuator={"model": "electrohydraulic", "bandwidth_hz": 1e9,
                                                            "force_limit": 1e12, "stroke_limit": 1.0}))
    servo = simulate(RunConfig(**_BUMP, primary_actuator={"model": "electrohydraulic"}))
    for name in ("primary_displacement", "secondary_displacement", "midspan_deflection_all", "beam_deflection"):
        np.testing.assert_allclose(instant.state[name], ideal.state[name], rtol=0, atol=1e-15, err_msg=name)
    assert np.max(np.abs(servo.state["primary_displacement"] - ideal.state["primary_displacement"])) > 1e-5


@pytest.mark.parametrize("changes, match", [
    ({"scenario": "crossing"}, "crossing"),
    ({"guideway": "two_span", "spans": 3}, "even"),
    ({"guideway": "beam"}, "guideway"),
    ({"guideway": "single_span", "modal_damping": -0.1}, "modal_damping"),
    ({"guideway": "single_span", "bending_stiffness": 0.0}, "bending_stiffness"),
])
def test_bad_guideway_settings_are_named(changes, match) -> None:
    with pytest.raises(ParameterError, match=match):
        RunConfig(**changes)


@pytest.mark.parametrize("consist", [{}, {"cars": 2, "magnets_per_car": 2, "vehicle": "table1"}],
                         ids=["2dof_on_floats", "2x2_several_magnets_per_beam"])
def test_graph_crossing_matches_the_numeric_path(ros_domain: int, tmp_path, consist: dict) -> None:
    """The graph (plant node, lockstep) and the numeric path record the same crossing bit for
    bit: the 2-DOF (FlexibleScalarPlant in both) and a 2 x 2 consist (Plant, several magnets
    on a beam: the kick's full solve instead of Sherman-Morrison)."""
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="crossing", guideway="two_span",
                    spans=2, speed=120.0, start_time=0.05, **consist)
    graph = run_graph(cfg, tmp_path / "g", single_process=True, domain_id=ros_domain, quiet=True)
    numeric = simulate(cfg)
    assert_state_identical(graph.bag_path, numeric)
    from maglev_analysis import read_bag
    bag = read_bag(graph.bag_path)
    gw = bag.topic("/maglev/guideway")
    assert len(gw) == numeric.summary["steps"]
    np.testing.assert_array_equal(gw["midspan_deflection"], numeric.state["midspan_deflection_all"])
    state = bag.topic("/maglev/state")
    np.testing.assert_array_equal(state["beam_deflection"], numeric.state["beam_deflection"])

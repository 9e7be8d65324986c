"""The exact repetitive state (``steady: exact``, maglev_numeric.steady) beyond the 2-DOF loop on
floats: actuator models on the 2-DOF (the general maglev_sim.plant.Plant: shooting), and M x N
consists on lines of identical spans, whose repeating state holds the modal states of the spans
behind the front magnet's that the train still loads, shifted one span back per span time.

Checks against computations that do not solve for the state:
* a long lead-in (the same run crossing many spans from rest; its length from the map's
  contraction, or twice the crossings shooting took) lands on the fixed point: the span's peak
  under the train (the largest midspan sag of the front magnet's span and of the spans behind
  it over one span time after the entry, which in the repeating line is one span's whole
  passage) agrees to 1e-6 of it, and its loop state at the entry (the lead-in's report) to
  1e-8 in the states' scales; a short lead-in misses the peak by more than 1e-5 (else the test
  could not fail);
* a passive run with actuator models whose forces are all zero (no law forces, no zero-field
  damping) is the ideal loop: the general Plant's path (the substep-by-substep kernel calls,
  its own advance_partial, shooting) must give the 2-DOF plant on floats' exact state (its
  linear solve) with a partial last period.
256 Hz, 64 m/s and 8 plant substeps: 100 periods per span and every magnet position at every
kick exact in binary (substep 1/32 m; the consists' offsets are multiples of 1/8 m). With 10
substeps (0.025 m, not exact) the 2 x 4 train's fifth magnet, 25 m behind the front one, sits
on a support at each span entry and the rounding of its position, which depends on how far
along the line the train is, decides which beam the kick there counts it on: the lead-in then
missed the exact state by 2.1e-6 of the peak with actuator models (the magnet-on-a-support
effect of docs/guideway.md, not a state the map leaves out: with 8 substeps 7e-14).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate
from maglev_numeric.steady import SHOOTING_TOLERANCE
from maglev_sim.parameters import ParameterError

RATE, SPEED, START, SUBSTEPS = 256.0, 64.0, 0.125, 8   # every kick's position exact in binary (docstring)
SPAN_TIME = 25.0 / SPEED
HERE = Path(__file__).resolve().parent

ACTIVE = {"design": "active_primary_semiactive_secondary", "vehicle": "table2"}
EH = {"primary_actuator": {"model": "electrohydraulic"}}
ER = {"secondary_actuator": {"model": "er_damper"}}


def _run(**settings):
    cfg = RunConfig(**{"scenario": "crossing", "guideway": "single_span", "coupling": "coupled",
                       "touchdown": "continue", "control_rate": RATE, "speed": SPEED, "start_time": START,
                       "substeps": SUBSTEPS, "record": False, **settings})
    return cfg, simulate(cfg)


def _peak_under_train(result, unit: int, behind: int, per_unit: int = 1, start: float = START,
                      span_time: float = SPAN_TIME) -> float:
    """Largest midspan sag [m] of unit ``unit``'s spans and of the ``behind`` units behind it
    over one unit time after the front magnet enters it (the repeating line: one span's whole
    passage)."""
    t = result.state["time"]
    entry = start + unit * per_unit * span_time
    window = (t > entry + 1e-9) & (t <= entry + per_unit * span_time + 1e-9)
    spans = slice((unit - behind) * per_unit, (unit + 1) * per_unit)
    return float(-result.state["midspan_deflection_all"][window, spans].min())


def _lead_in_spans(s: dict, behind: int) -> int:
    """Spans of a lead-in whose own error at the measured entry is below 1e-10: the train fills the
    line in ``behind`` spans, then shrinks its error by the contraction per span (linear), or
    twice the crossings shooting took from the same rest state."""
    if s["method"] == "linear solve":
        return math.ceil(math.log(1e-10) / math.log(s["contraction"])) + 2 + behind
    return 2 * s["iterations"] + 2 + behind


CASES = {   # name: (settings, method, beams behind)
    "2dof_electrohydraulic": ({**ACTIVE, **EH}, "shooting", 0),
    "2dof_er_damper_semi_active": ({**ACTIVE, **ER, "semi_active": True}, "shooting", 0),
    "2x4_lag_lead_skyhook": ({**ACTIVE, "cars": 2, "magnets_per_car": 4}, "linear solve", 2),
    "2x4_actuators": ({**ACTIVE, **EH, **ER, "cars": 2, "magnets_per_car": 4}, "shooting", 2),
    "table1_1x8_passive": ({"design": "tr06_passive", "vehicle": "table1", "magnets_per_car": 8},
                           "linear solve", None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_exact_state_is_where_a_long_lead_in_goes(case: str) -> None:
    settings, method, behind = CASES[case]
    probe = RunConfig(**{"scenario": "crossing", "guideway": "single_span", "speed": SPEED, "record": False,
                         **settings})
    behind_expected = math.ceil(probe.consist().magnet_offsets.max() / 25.0 - 1e-9)
    assert behind is None or behind == behind_expected
    behind = behind_expected
    spans = behind + 2                      # the least line: the measured span with the train's spans behind it
    _, exact = _run(spans=spans, steady="exact", **settings)
    s = exact.summary["steady"]
    assert s["method"] == method and s["beams_behind"] == behind and s["measured_unit"] == behind
    assert s["span_steps"] == 100 and s["partial_period_s"] == 0.0
    if method == "linear solve":
        assert s["residual"] < 1e-11 and s["iterations"] == 1 and s["law"] == "linear"
        assert 0.05 < s["contraction"] < 0.9
    else:
        assert s["residual"] < SHOOTING_TOLERANCE and s["iterations"] > 5 and s["law"].startswith("nonlinear")
    # the state holds the beams behind: per beam its modes' q and q'
    n_modes = sum(1 for name in s["state_names"] if name.startswith("plant.beam_back1_q["))
    assert sum(1 for name in s["state_names"] if ".beam_back" in name) == 2 * behind * n_modes
    peak = _peak_under_train(exact, behind, behind)
    long_spans = _lead_in_spans(s, behind)
    cfg, long = _run(steady=f"lead-in {(long_spans - 2) * SPAN_TIME - 1e-6}", **settings)
    assert cfg.spans == long_spans
    unit = long_spans - 2
    assert abs(_peak_under_train(long, unit, behind) - peak) <= 1e-6 * peak, (case, long_spans)
    lead = long.summary["steady"]
    assert lead["state_names"] == s["state_names"]
    scales = np.asarray(s["scales"])
    gap = (np.asarray(lead["lead_in_state"]) - np.asarray(s["state"])) / scales
    assert np.linalg.norm(gap) <= 1e-8 * np.linalg.norm(np.asarray(s["state"]) / scales), case
    _, short = _run(spans=behind + 4, **settings)   # two spans of lead-in once the train is on the line
    assert abs(_peak_under_train(short, behind + 2, behind) - peak) > 1e-5 * peak, case


def test_two_span_beams_with_a_train_shift_beam_by_beam() -> None:
    """two_span: the unit is the beam (2 L); a 2 x 4 train (43.75 m) loads one beam behind its front's."""
    settings = {**ACTIVE, "cars": 2, "magnets_per_car": 4, "guideway": "two_span"}
    _, exact = _run(spans=6, steady="exact", **settings)
    s = exact.summary["steady"]
    assert s["unit"] == "beam" and s["beams_behind"] == 1 and s["measured_unit"] == 1 and s["span_steps"] == 200
    assert s["method"] == "linear solve" and s["residual"] < 1e-11
    peak = _peak_under_train(exact, 1, 1, per_unit=2)
    beams = math.ceil(math.log(1e-10) / math.log(s["contraction"])) + 3
    _, long = _run(spans=2 * beams, **settings)
    assert abs(_peak_under_train(long, beams - 2, 1, per_unit=2) - peak) <= 1e-6 * peak


def test_zero_force_actuators_give_the_ideal_loop_with_a_partial_period() -> None:
    """Passive design, actuator models with nothing to realise: the general Plant (shooting,
    its advance_partial over the last 0.32 of a period: 89.32 periods per span at 71.65 m/s)
    against the 2-DOF plant on floats (linear solve): the same loop, so the same fixed point,
    to what shooting's residual allows (|z - z*| <= residual |z| / (1 - contraction), the float
    plant's contraction; a factor 10 to spare)."""
    common = {"design": "tr06_passive", "vehicle": "section25", "speed": 71.65, "spans": 2, "steady": "exact"}
    cfg, ideal = _run(**common)
    _, models = _run(**common, **EH, secondary_actuator={"model": "er_damper", "zero_field_damping": 0.0})
    a, b = ideal.summary["steady"], models.summary["steady"]
    assert a["method"] == "linear solve" and b["method"] == "shooting" and b["law"].startswith("nonlinear")
    assert b["span_steps"] == a["span_steps"] == 89 and b["partial_period_s"] == a["partial_period_s"] > 1e-3
    za, zb = dict(zip(a["state_names"], a["state"])), dict(zip(b["state_names"], b["state"]))
    names = [f"plant.{name}" for name in ("y_p", "y_s", "v_p", "v_s", "v_p_previous", "v_s_previous")]
    scales = np.array([1e-3, 1e-3, 1e-2, 1e-2, 1e-2, 1e-2])
    ours, theirs = (np.array([z[n] for n in names]) / scales for z in (zb, za))
    bound = 10.0 * b["residual"] / (1.0 - a["contraction"])
    assert np.linalg.norm(ours - theirs) <= bound * np.linalg.norm(theirs), (ours - theirs, bound)
    # the actuator models' states stay at zero force (nothing commanded, no zero-field damping)
    assert all(abs(zb[n]) < 1e-9 for n in zb if "actuator_force" in n or "field_force" in n)
    pa, pb = (_peak_under_train(r, 0, 0, start=cfg.start_time, span_time=25.0 / 71.65) for r in (ideal, models))
    assert abs(pa - pb) <= bound * pa


def test_a_plug_in_law_with_the_loop_state_protocol_takes_part() -> None:
    """The skyhook as a plug-in (tests/helpers/skyhook_law.py, with LOOP_STATE ... linear) gives
    the built-in skyhook's exact state; the same law without the protocol is refused by name."""
    settings = {**ACTIVE, "cars": 2, "magnets_per_car": 2, "spans": 4, "steady": "exact"}
    _, built_in = _run(**settings)
    from maglev_bringup.graph_config import node_parameters
    cfg = RunConfig(**{"scenario": "crossing", "guideway": "single_span", "speed": SPEED, "record": False,
                       **settings})
    damping = node_parameters(cfg, expect_recorder=False)["maglev_secondary_controller"]["ros__parameters"][
        "skyhook_damping"]
    law = f"{HERE / 'helpers' / 'skyhook_law.py'}:SkyhookLaw"
    _, plug = _run(**settings, secondary_law=law, secondary_law_params={"c_sky": float(damping)})
    a, b = built_in.summary["steady"], plug.summary["steady"]
    assert b["method"] == "linear solve" and b["residual"] < 1e-11
    assert b["state_names"][-2:] == ["secondary.body_velocity[0]", "secondary.body_velocity[1]"]
    assert np.allclose(b["state"], a["state"], rtol=0, atol=1e-12)
    with pytest.raises(ParameterError, match="SkyhookLawWithoutState.*loop-state protocol"):
        _run(**settings, secondary_law=f"{HERE / 'helpers' / 'skyhook_law.py'}:SkyhookLawWithoutState",
             secondary_law_params={"c_sky": float(damping)})


@pytest.mark.parametrize("settings, words", [
    ({"sensors": {"air_gap_noise": 1e-5}}, ["air_gap_noise", "differs from span to span"]),
    ({"sensors": {"air_gap_bias": 1e-5}}, ["bias and delay line", "not built"]),
    ({"primary_law": "examples.pd_law:PDLaw"}, ["PDLaw", "loop-state protocol", "docs/control-laws.md"]),
])
def test_what_has_no_repeating_state_is_refused_with_the_reason(settings: dict, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        _run(spans=2, steady="exact", design="tr06_passive", **settings)
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def test_a_line_too_short_for_the_train_is_refused_before_the_run() -> None:
    with pytest.raises(ParameterError, match=r"loads 2 span\(s\) behind.*spans >= 4"):
        RunConfig(scenario="crossing", guideway="single_span", cars=2, magnets_per_car=4, vehicle="table2",
                  spans=3, steady="exact", speed=SPEED, record=False)

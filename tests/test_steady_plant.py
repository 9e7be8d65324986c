"""The exact repetitive state in the plant's own loop (maglev_numeric.steady: ``steady:
exact`` of simulate.py / maglev_numeric.simulate) against computations that do not solve for it.

* A long lead-in (the same plant crossing many spans from rest) must land on the fixed point:
  the map's contraction (its largest eigenvalue modulus but the conserved 1, reported) says
  how many spans make the lead-in's own error below 1e-10, and the measured span's peak must
  then agree to 1e-6 of it; a short lead-in must not (else the test could not fail). Linear
  laws (passive; lag-lead + skyhook: one solve) and the clipped semi-active skyhook
  (shooting). 256 Hz and 64 m/s: every sample's magnet position is exact in binary, so the
  lead-in is span-periodic to round-off (at 250 Hz the rounding of a position that falls on a
  support moves the per-span maxima by about 1e-6: docs/guideway.md).
* The independent moving-oscillator model of maglev_studies.guideway.steady (DOP853,
  continuous time) where the cases coincide: Section 2.5's 2-DOF, single spans, coupled,
  the passive design (no law forces: sampling plays no part), at a speed whose span time is
  not a whole number of periods (the partial last period stepped exactly).
* Refusals: what has no one-span map here, and the graph.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate
from maglev_numeric.steady import SHOOTING_TOLERANCE
from maglev_sim.parameters import ParameterError

ROOT = Path(__file__).resolve().parents[1]
RATE, SPEED, START = 256.0, 64.0, 0.125      # span time 25 m / 64 m/s = 100 periods, all exact in binary

CASES = {   # name: (run settings, method)
    "passive": ({"design": "tr06_passive", "vehicle": "section25"}, "linear solve"),
    "lag_lead_skyhook": ({"design": "active_primary_semiactive_secondary", "vehicle": "table2"}, "linear solve"),
    "semi_active": ({"design": "active_primary_semiactive_secondary", "vehicle": "table2", "semi_active": True},
                    "shooting"),
}


def _run(**settings):
    cfg = RunConfig(**{"scenario": "crossing", "guideway": "single_span", "coupling": "coupled",
                       "touchdown": "continue", "control_rate": RATE, "speed": SPEED, "start_time": START,
                       "record": False, **settings})
    return cfg, simulate(cfg)


def _peak(result, unit: int) -> float:
    """Largest sag [m] of span ``unit``'s midspan over the run (on it and after it)."""
    return float(-result.state["midspan_deflection_all"][:, unit].min())


@pytest.mark.parametrize("case", list(CASES))
def test_exact_state_is_where_a_long_lead_in_goes(case: str) -> None:
    settings, method = CASES[case]
    _, exact = _run(spans=2, steady="exact", **settings)
    s = exact.summary["steady"]
    assert s["method"] == method and s["measured_unit"] == 0
    assert s["span_steps"] == 100 and s["partial_period_s"] == 0.0
    peak = _peak(exact, 0)
    if method == "linear solve":
        assert s["residual"] < 1e-11 and s["iterations"] == 1
        assert 0.05 < s["contraction"] < 0.9
        spans = math.ceil(math.log(1e-10) / math.log(s["contraction"])) + 2
    else:
        assert s["residual"] < SHOOTING_TOLERANCE and s["iterations"] > 5
        spans = 2 * s["iterations"] + 2   # twice the crossings shooting took from the same rest state
    _, long = _run(spans=spans, **settings)
    assert abs(_peak(long, spans - 2) - peak) <= 1e-6 * peak, (case, spans)
    _, short = _run(spans=4, **settings)   # two spans of lead-in: not there yet
    assert abs(_peak(short, 2) - peak) > 1e-5 * peak, case


def test_two_span_beams_repeat_beam_by_beam() -> None:
    """two_span: the unit is the beam (2 L, 200 periods); the last beam but one is measured."""
    _, exact = _run(guideway="two_span", spans=4, steady="exact", design="tr06_passive", vehicle="section25")
    s = exact.summary["steady"]
    assert s["unit"] == "beam" and s["measured_unit"] == 0 and s["span_steps"] == 200
    assert s["method"] == "linear solve" and s["residual"] < 1e-11
    peak = max(_peak(exact, 0), _peak(exact, 1))
    spans = 2 * (math.ceil(math.log(1e-10) / math.log(s["contraction"])) + 2)
    _, long = _run(guideway="two_span", spans=spans, design="tr06_passive", vehicle="section25")
    assert abs(max(_peak(long, spans - 4), _peak(long, spans - 3)) - peak) <= 1e-6 * peak


def test_exact_state_matches_the_independent_model_with_a_partial_period() -> None:
    from maglev_studies import guideway as gs
    from maglev_studies.guideway.steady import STATE_NAMES, exact_state

    beam, vehicle = gs.two_dof_beam("single_span"), gs.nondimensional_vehicle()
    speed = 0.2875 * beam.critical_speed            # 71.6 m/s: the coupled resonance, 348.9 periods per span
    model = exact_state(vehicle, beam, speed)
    cfg, plant = _run(spans=2, steady="exact", design="tr06_passive", vehicle="section25", speed=speed,
                      control_rate=1000.0, start_time=0.1)
    s = plant.summary["steady"]
    assert s["partial_period_s"] > 0.5e-3 and s["span_steps"] == 348
    assert s["method"] == "linear solve" and s["residual"] < 1e-11
    assert cfg.start_time == 0.1    # the measured span (the first) enters at the start: already on a sample
    ours = dict(zip(s["state_names"], s["state"]))
    theirs = model["state"]
    for name in STATE_NAMES:   # y_s, y_p [m], v_s, v_p [m/s]; the model's signs and origin are the plant's
        scale = 1e-3 if name.startswith("y") else 1e-2
        assert abs(ours[f"plant.{name}"] - theirs[name]) <= 1e-3 * scale, (name, ours[f"plant.{name}"], theirs[name])
    on_span = -plant.state["midspan_deflection_all"][:, 0]
    t = plant.state["time"]
    entry = s["entry_time_s"]
    during = (t >= entry) & (t <= entry + beam.span_length / speed)
    # measured: 2.3e-5 (1 kHz; 1.4e-4 at 250 Hz, order 2); the plant's peak is sampled once a period
    assert abs(on_span[during].max() - model["max_sag_on_span_m"]) <= 1e-4 * model["max_sag_on_span_m"]


def test_lead_in_sets_the_spans_and_reports_the_residual() -> None:
    cfg, result = _run(steady="lead-in 1.0", design="tr06_passive", vehicle="section25")
    entry = START + (cfg.spans - 2) * 25.0 / SPEED     # the measured span: the last but one
    assert entry >= START + 1.0 > entry - 25.0 / SPEED
    s = result.summary["steady"]
    assert s["method"] == "lead-in" and s["measured_unit"] == cfg.spans - 2
    assert s["entry_time_s"] == pytest.approx(entry, abs=1e-12)
    # three spans of lead-in (contraction about 0.52 per span): far from round-off, well below 1
    assert 1e-3 < s["residual"] < 0.5 and 0.0 < s["vehicle_residual"] < 0.5


@pytest.mark.parametrize("settings, words", [
    ({"steady": "exakt"}, ["steady", "'exact'", "lead-in SECONDS"]),
    ({"steady": "lead-in -2"}, ["lead-in", "> 0 s"]),
    ({"steady": "exact", "spans": 1}, ["last but one", "spans >= 2"]),
    ({"steady": "exact", "guideway": "rigid", "scenario": "bump"}, ["crossing", "single_span or two_span"]),
])
def test_bad_steady_settings_are_named(settings: dict, words: list[str]) -> None:
    base = {"scenario": "crossing", "guideway": "single_span", "record": False}
    with pytest.raises(ParameterError) as err:
        RunConfig(**{**base, **settings})
    for word in words:
        assert word in str(err.value), (word, str(err.value))


def test_exact_is_refused_where_the_loop_has_no_one_span_map() -> None:
    """Faults happen at their own times: nothing repeats span after span (the other refusals:
    tests/test_steady_consist.py)."""
    fault = {"kind": "sensor_dropout", "channel": "air_gap", "mode": "nan", "start": 100, "end": 110}
    with pytest.raises(ParameterError, match="faults.*no state that repeats.*expected ideal sensors and no faults"):
        _run(spans=2, steady="exact", design="tr06_passive", faults=[fault])


def test_run_graph_refuses_exact_naming_simulate(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "run_graph.py"), "--scenario", "crossing",
                           "--guideway", "single_span", "--steady", "exact", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "simulate.py" in proc.stderr and "steady" in proc.stderr
    assert not any(tmp_path.iterdir())


def test_the_flag_takes_both_forms() -> None:
    """--steady exact | lead-in SECONDS (two words) reach the run config; the lead-in sets spans so
    that the measured span starts at least SECONDS after the entry and one span less would not."""
    import argparse

    from maglev_bringup.cli import add_run_arguments, configs_from_args

    p = argparse.ArgumentParser()
    add_run_arguments(p)
    common = ["--scenario", "crossing", "--guideway", "single_span", "--speed", "100"]
    (lead,) = configs_from_args(p.parse_args(common + ["--steady", "lead-in", "2.5"]))
    assert lead.steady == "lead-in 2.5"
    entry = lambda spans: lead.start_time + (spans - 2) * 25.0 / 100.0   # noqa: E731 (the last span but one)
    assert entry(lead.spans) >= lead.start_time + 2.5 > entry(lead.spans - 1)
    assert lead.duration == pytest.approx(lead.start_time + lead.spans * 0.25 + 0.5)   # follows the spans
    (exact,) = configs_from_args(p.parse_args(common + ["--steady", "exact", "--control-rate", "300",
                                                        "--spans", "3"]))
    # entry of span 1 at 0.1 + 0.25 s = 105 periods of 1/300 s: on a sample, start_time kept;
    # at 70 m/s it is 0.1 + 25/70 s = 137.14 periods: moved to the next sample
    assert exact.steady == "exact" and exact.start_time == 0.1
    (moved,) = configs_from_args(p.parse_args(common[:-1] + ["70", "--steady", "exact", "--control-rate", "300",
                                                             "--spans", "3"]))
    k = (moved.start_time + 25.0 / 70.0) * 300.0
    assert abs(k - round(k)) < 1e-9 and 0.1 < moved.start_time < 0.1 + 1 / 300

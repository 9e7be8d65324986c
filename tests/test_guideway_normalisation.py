"""Section 2.5's normalisation in the run report (maglev_analysis.guideway_analysis,
``study_normalisation``): Y_g = max |w| / y_m on the span and with the free vibration after
it, xi_v at the maximum, the acceleration ratios by omega_1^2 y_m.

A slow, heavily damped uncoupled crossing (one 2 t magnet, v = 2 m/s, alpha = 0.008,
zeta_n = 0.5: the entry vibration has died out by exp(-zeta omega_1 t) ~ 1e-20 when the load
reaches midspan; a mode's quasi-static response to a slow force f(t) is f/omega^2 +
(4 zeta^2 - 1) f''/omega^4 + ... at the peak (f' = 0), whose second-order term zeta = 0.5
cancels: measured with zeta 0.3 it was the 4e-5 that (1 - 4 zeta^2)(pi v / L omega_1)^2 says)
is the static deflection of the run's five-mode series: max |w| = P L^3/48EI times
(96/pi^4) (1 + 3^-4 + 5^-4) (the even modes are zero at midspan), 7.2e-4 below P L^3/48EI,
and Y_g = w / y_m with y_m = 2 P L^3 / (pi^4 EI) is the sum 1 + 3^-4 + 5^-4 itself. Written
out here from the beam's numbers, not the module's helpers.
"""
from __future__ import annotations

import math

import pytest

from maglev_analysis import analyze_run
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate_run
from maglev_sim.constants import STANDARD_GRAVITY

L, EI, MASS = 25.0, 7.16e9, 1.82e3                       # Table 1's span (the study YAML)
W1 = (math.pi / L) ** 2 * math.sqrt(EI / MASS)           # 31.32 rad/s
LIGHT = {"primary_mass": 500.0, "secondary_mass": 1500.0, "secondary_stiffness": 1.0e4, "secondary_damping": 1.0e3}
P = 2000.0 * STANDARD_GRAVITY
FIVE_MODES = 1.0 + 3.0 ** -4 + 5.0 ** -4                 # the odd modes' static sum at midspan, / (2 P L^3/pi^4 EI)


@pytest.fixture(scope="module")
def slow(tmp_path_factory) -> dict:
    run = tmp_path_factory.mktemp("normalisation") / "slow"
    speed = 2.0
    simulate_run(RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                           spans=1, speed=speed, control_rate=100.0, modal_damping=0.5, vehicle_parameters=LIGHT,
                           duration=0.1 + L / speed + 0.5), run)
    return analyze_run(run / "bag").numbers["guideway"]


def test_y_m_and_the_acceleration_reference(slow) -> None:
    st = slow["study_normalisation"]
    y_m = 2.0 * P * L ** 3 / (math.pi ** 4 * EI)
    assert st["y_m_m"] == pytest.approx(y_m, rel=1e-9)
    assert st["acceleration_reference_m_s2"] == pytest.approx(W1 ** 2 * y_m, rel=1e-9)


def test_slow_crossing_is_pl3_48ei_within_the_five_mode_truncation(slow) -> None:
    (span,) = slow["spans"]
    (row,) = slow["study_normalisation"]["spans"]
    static = P * L ** 3 / (48.0 * EI)
    truncation = 96.0 / math.pi ** 4 * FIVE_MODES          # 0.99928
    assert 1.0 - truncation == pytest.approx(7.2e-4, abs=0.1e-4)
    assert span["max_abs_on_span_m"] / static == pytest.approx(truncation, abs=3e-5)
    assert span["amplification_on_span"] == pytest.approx(truncation, abs=3e-5)
    assert row["y_g_on_span"] == pytest.approx(FIVE_MODES, abs=3e-5)
    # the free vibration after the load left is nothing here: both maxima are the one on the span
    assert row["y_g_with_free_vibration"] == pytest.approx(row["y_g_on_span"], rel=1e-12)
    assert span["max_abs_with_free_vibration_m"] >= span["max_abs_on_span_m"]
    assert row["xi_v_at_max_on_span"] == pytest.approx(0.5, abs=0.01)
    # the magnet rides the static sag: |d2w/dt2| ~ (pi v / L)^2 w, i.e. (pi v / (L omega_1))^2 Y_g = 6.5e-5
    # (the sag's curvature under a moving load is not a sine's: a factor 4 allowed); the 0.4 Hz body
    # swings from the entry kink, still far below the magnet's share of the beam's 981 s^-2
    bound = 4.0 * (math.pi * 2.0 / (L * W1)) ** 2 * FIVE_MODES
    assert 0.0 < row["magnet_acceleration_ratio"] < bound
    assert 0.0 < row["body_acceleration_ratio"] < 1e-3


def test_free_vibration_counts_only_in_the_named_maximum(tmp_path) -> None:
    """At v/v_c = 2 a light load leaves a span swinging: the maximum with the free vibration
    exceeds the one on the span (one mode, undamped: the forced maximum is 2/3 of the static
    value, the free vibration's amplitude 0.943, sqrt(2) times it), and each Y_g is its
    maximum / y_m."""
    run = tmp_path / "fast"
    v = 2.0 * 2.0 * (W1 / (2 * math.pi)) * L
    simulate_run(RunConfig(design="tr06_passive", scenario="crossing", guideway="single_span", coupling="uncoupled",
                           spans=1, speed=v, control_rate=1000.0, vehicle_parameters=LIGHT), run)
    g = analyze_run(run / "bag").numbers["guideway"]
    (span,), (row,) = g["spans"], g["study_normalisation"]["spans"]
    assert span["max_abs_with_free_vibration_m"] > 1.2 * span["max_abs_on_span_m"]
    y_m = g["study_normalisation"]["y_m_m"]
    assert row["y_g_on_span"] == pytest.approx(span["max_abs_on_span_m"] / y_m, rel=1e-12)
    assert row["y_g_with_free_vibration"] == pytest.approx(span["max_abs_with_free_vibration_m"] / y_m, rel=1e-12)


def test_simulate_writes_the_metrics_into_summary_json(tmp_path) -> None:
    """simulate.py: the run's summary.json gets the report's guideway metrics (``guideway``);
    Section 2.5's vehicle (--vehicle section25) on the same slow, damped, uncoupled crossing
    (the beam carries the constant weight, so the vehicle's dynamics do not matter) gives
    P L^3/48EI times the five-mode truncation, and Y_g the odd modes' sum."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    spec = importlib.util.spec_from_file_location("simulate_cli", root / "scripts" / "simulate.py")
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    argv = ["--scenario", "crossing", "--guideway", "single_span", "--coupling", "uncoupled", "--vehicle", "section25",
            "--design", "tr06_passive", "--touchdown", "continue", "--spans", "1", "--speed", "2",
            "--modal-damping", "0.5", "--control-rate", "100", "--duration", str(0.1 + L / 2.0 + 0.5),
            "--out", str(tmp_path)]
    assert cli.main(argv) == 0
    (path,) = tmp_path.glob("*/crossing/summary.json")
    s = json.loads(path.read_text())
    (span,) = s["guideway"]["spans"]
    weight = 0.5 * MASS * L * STANDARD_GRAVITY                  # (m_p + m_s) g, (m_p + m_s) = m L / 2
    assert s["guideway"]["whole_weight_at_midspan_m"] == pytest.approx(weight * L ** 3 / (48 * EI), rel=1e-9)
    assert span["amplification_on_span"] == pytest.approx(96.0 / math.pi ** 4 * FIVE_MODES, abs=3e-5)
    assert span["y_g_on_span"] == pytest.approx(FIVE_MODES, abs=3e-5)
    assert s["physics"]["beam"]["modal_damping"] == 0.5 and s["physics"]["vehicle_set"] == "section25"

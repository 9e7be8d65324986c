"""scripts/guideway_study.py and maglev_studies.guideway (Section 2.5, Figs. 3-17).

The nondimensional 2-DOF vehicle has the stated ratios (recomputed here from Table 1's beam,
not with the module's helpers), slow uncoupled crossings give the static deflections
(F L^3 / 48 EI, and the influence-line sums of a car with N magnets), the helpers' arithmetic,
the study by case writes the full study's JSON sections. In the long set (``--long``: 2-4 min,
the whole --quick study through the sweep on a LocalCluster, then again in process reusing
every recorded point): the --quick run writes every file with numbers that pass the study's
own cross-checks.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from maglev_bringup.graph_config import NODE_NAMES, node_parameters
from maglev_studies import guideway as gs

ROOT = Path(__file__).resolve().parent.parent
G0 = 9.80665
# Table 1's beam, written out here (the study YAML holds the same numbers)
L, EI, MASS = 25.0, 7.16e9, 1.82e3


def test_table1_beam_is_the_one_written_here():
    b = gs.table1_beam()
    assert (b.span_length, b.bending_stiffness, b.mass_per_length) == (L, EI, MASS)


def test_nondimensional_vehicle_has_the_stated_ratios():
    v = gs.nondimensional_vehicle()
    w1 = (math.pi / L) ** 2 * math.sqrt(EI / MASS)          # 31.32 rad/s
    mp, ms = v["primary_mass"], v["secondary_mass"]
    wp = math.sqrt(v["primary_stiffness"] / mp)
    ws = math.sqrt(v["secondary_stiffness"] / ms)
    assert (mp + ms) / (MASS * L) == pytest.approx(0.5, rel=1e-12)
    assert mp / ms == pytest.approx(0.1, rel=1e-12)
    assert w1 / wp == pytest.approx(0.3, rel=1e-12)
    assert ws / wp == pytest.approx(0.25, rel=1e-12)
    assert v["primary_damping"] / (2 * math.sqrt(v["primary_stiffness"] * mp)) == pytest.approx(0.10, rel=1e-12)
    assert v["secondary_damping"] / (2 * math.sqrt(v["secondary_stiffness"] * ms)) == pytest.approx(0.25, rel=1e-12)
    # y_m = 2 (m_p + m_s) g / (m L w1^2); with the mass ratio 0.5, w1^2 y_m = g
    y_m = gs.reference_deflection(gs.two_dof_beam("single_span"), v)
    assert y_m == pytest.approx(-2 * (mp + ms) * G0 / (MASS * L * w1 ** 2), rel=1e-12)
    assert w1 ** 2 * abs(y_m) == pytest.approx(G0, rel=1e-12)


def test_the_plant_gets_the_nondimensional_vehicle_and_beam():
    v = gs.nondimensional_vehicle()
    cfg = gs.two_dof_config("single_span", "coupled", 0.5, 250.0, 1.0, v)
    plant = node_parameters(cfg, expect_recorder=False)[NODE_NAMES["plant"]]["ros__parameters"]
    for k, x in v.items():           # M = N = 1: the per-car values are the per-magnet ones
        assert plant["vehicle"][k] == pytest.approx(x, rel=1e-12)
    assert plant["guideway"]["modal_damping"] == 0.02
    assert plant["guideway"]["n_modes"] == 5
    assert plant["scenario"]["speed"] == pytest.approx(0.5 * 2 * L * w1_hz())
    assert plant["consist"]["n_cars"] == 1 and plant["consist"]["magnets_per_car"] == 1
    two = gs.two_dof_config("two_span", "uncoupled", 0.5, 250.0, 1.0, v)
    assert two.spans % 2 == 0 and two.beam().n_modes == gs.TWO_SPAN_MODES


def w1_hz() -> float:
    return (math.pi / L) ** 2 * math.sqrt(EI / MASS) / (2 * math.pi)


@pytest.mark.parametrize("layout,speed,settle", [("single_span", 62.3, 2.5), ("single_span", 12.4, 2.5),
                                                 ("two_span", 124.6, 2.5), ("two_span", 12.4, 1.5)])
def test_two_dof_spans_put_the_last_span_after_the_settling_time(layout, speed, settle):
    k = gs.two_dof_spans(layout, speed, L, settle)
    last = (k - (1 if layout == "single_span" else 2)) * L / speed
    assert last >= settle - 1e-12
    assert k >= (2 if layout == "single_span" else 4)
    assert layout == "single_span" or k % 2 == 0


def test_midspan_influence_and_quasi_static_sums():
    b = gs.table1_beam()
    assert gs.midspan_influence(b, np.array([L / 2]))[0] == pytest.approx(L ** 3 / (48 * EI), rel=1e-12)
    x = np.linspace(-1, L + 1, 101)
    assert np.allclose(gs.midspan_influence(b, x), gs.midspan_influence(b, L - x))
    assert gs.midspan_influence(b, np.array([-0.1, L + 0.1])).tolist() == [0.0, 0.0]
    point = L ** 3 / (48 * EI)
    # one car (25 m) with N evenly spread magnets, total force 1 N: the largest midspan sag is with
    # the car centred on the span: N = 2 -> 11/16, N = 4 -> 41/64, N = 8 -> 161/256 of the point load
    for n, frac in ((1, 1.0), (2, 11 / 16), (4, 41 / 64), (8, 161 / 256)):
        offsets = (np.arange(n) + 0.5) * L / n
        assert gs.quasi_static_max_midspan(b, offsets - offsets[0], np.full(n, 1.0 / n)) / point == \
            pytest.approx(frac, rel=2e-4)


def test_harmonic_lines_recover_known_amplitudes():
    t = np.arange(0, 3.0, 1 / 250)
    x = 0.3 + 2.0 * np.sin(2 * np.pi * 4 * t + 0.4) + 0.5 * np.cos(2 * np.pi * 12 * t)
    lines = gs.harmonic_lines(t, x, 4.0, n=4)
    assert lines == pytest.approx([2 / math.sqrt(2), 0.0, 0.5 / math.sqrt(2), 0.0], abs=1e-9)


def test_steady_window_and_table1_runs_cover_it():
    cfg, (w0, w1) = gs.table1_config(2, 8, 100.0, 250.0, settle=2.5, record=3.0)
    train = float(cfg.consist().magnet_offsets.max())
    assert w0 == pytest.approx(gs.START_TIME + train / 100.0 + 2.5)
    assert w1 - w0 == pytest.approx(3.0)
    assert cfg.duration >= w1
    assert cfg.spans * L >= 100.0 * (w1 - gs.START_TIME)  # the front magnet is still on the line
    short, (s0, s1) = gs.table1_config(1, 8, 25.0, 250.0, settle=1.0)
    assert s1 - s0 == pytest.approx(2 * L / 25.0)       # at least two span periods


def test_slow_uncoupled_crossing_gives_the_static_deflection():
    # v/v_c = 0.02 with 20 % beam damping: the entry vibration (relative size ~ v/v_c) is gone
    # when the load reaches midspan; the quasi-static error is O((v/v_c)^2)
    r = gs.static_limit_check(alpha=0.02, modal_damping=0.2)
    # F L^3 / 48 EI (exact) and the 5-mode modal sum it converges to (0.07 % apart)
    assert r["plant_max_sag"] == pytest.approx(r["static"], rel=2e-3)
    assert r["plant_max_sag"] == pytest.approx(r["static_5_modes"], rel=1e-3)
    weight = sum(gs.nondimensional_vehicle()[k] for k in ("primary_mass", "secondary_mass")) * G0
    assert r["static"] == pytest.approx(weight * L ** 3 / (48 * EI), rel=1e-12)


def test_slow_two_magnet_car_gives_the_influence_line_sum():
    """One Table 1 car on two magnets, uncoupled, 5 m/s over one span: 11/16 of W L^3 / 48 EI.

    zeta_n = 20 % here: with Table 1's 3 % the free vibration the rear magnet starts on entry
    (relative size ~ v/v_c = 2 %) is still 0.3 % of the sag when the car is centred."""
    cfg, _ = gs.table1_config(1, 2, 5.0, 250.0, spans=1, coupling="uncoupled")
    run = gs.run_point("slow", cfg.replace(modal_damping=0.2))
    weight = gs.table1_car_weight()
    assert weight == pytest.approx((8 * 1016.0 + 45700.0) * G0)
    assert -run.midspan[:, 0].min() == pytest.approx(11 / 16 * weight * L ** 3 / (48 * EI), rel=1.5e-3)


@pytest.mark.long
def test_quick_script_writes_its_files(tmp_path):
    out = tmp_path / "study"
    proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "guideway_study.py"), "--quick", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=1200)   # a guard only: a loaded CI machine took 238 s
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "points" in proc.stdout and "elapsed" in proc.stdout     # progress: points done / total
    names = ["guideway_study.json", "summary.md", "fig03_04_time_histories.png", "fig05_max_ratios.png",
             "fig06_08_magnets_100ms.png", "fig07_max_midspan_magnets.png", "fig09_car_and_magnets.png",
             "fig10_12_cars_100ms.png", "fig11_13_cars_speed.png", "fig14_intercar_stiffness.png",
             "fig15_psd_cars.png", "fig16_psd_one_car_speeds.png", "fig17_psd_two_cars_speeds.png"]
    for name in names:
        assert (out / name).stat().st_size > 1000, name
    data = json.loads((out / "guideway_study.json").read_text())
    two = data["two_dof"]
    assert two["ratios"] == pytest.approx({"mass_ratio": 0.5, "primary_secondary": 0.1, "beam_primary": 0.3,
                                           "secondary_primary": 0.25}, rel=1e-9)
    # the uncoupled plant is the moving-force problem; the coupled plant the independent ODE
    assert two["check_library_uncoupled"]["single_span"]["max_abs_deviation"] < 1e-2
    assert all(c["max_abs_deviation"] < 1e-2 for c in two["check_ode_coupled"])
    # the study's uncoupled single-span peak (about 1.7 at v/v_c about 0.6)
    rows = two["sweeps"]["single_span/uncoupled"]
    peak = max(r["steady"]["max_yg"] for r in rows)
    assert 1.65 < peak < 1.75
    assert data["meta"]["points"] == len(data["meta"]["per_point"]) > 10
    summary = (out / "summary.md").read_text()
    assert "| figure statement (study) | ours | verdict | why |" in summary
    assert len(data["statements"]) >= 15 and "UTACV" in summary
    # --quick refines too (a small budget): the coupled single-span peak near v/v_c 0.28 (the
    # independent model's exact peak 0.2813, docs/guideway.md) to the quick tolerance
    ref = data["refinement"]
    assert ref["enabled"] and ref["max_points_per_curve"] == gs.QUICK.refine_points
    coupled = ref["fig5"]["curves"]["single_span/coupled"]
    assert coupled["tolerance_met"] and abs(coupled["position"] - 0.2813) < 2 * gs.QUICK.refine_tol_alpha
    assert all(0 < r["points_added"] <= gs.QUICK.refine_points for f in ("fig5", "fig7")
               for r in ref[f]["curves"].values())
    # Fig. 7's sags still grow at the quick grid's last speed, 180 m/s, for N = 8: the axis is
    # extended beyond it (240 m/s, then the critical speed 2 f_1 L = 249.2 m/s of Table 1's
    # span, computed here) until the maximum is bracketed or the limit says so
    f1 = (math.pi / L) ** 2 * math.sqrt(EI / MASS) / (2 * math.pi)
    assert ref["fig7"]["limits"] == pytest.approx([20.0, 2 * f1 * L], rel=1e-12)
    for r in ref["fig7"]["curves"].values():
        assert r["extension"]["stopped"] in ("bracketed", "limit reached"), r
        assert r["bracket_at_grid_edge"] == (r["extension"]["stopped"] == "limit reached")
        assert r["value"] >= r["coarse_best"] and r["bracket"][1] <= 2 * f1 * L + 1e-9
    assert ref["fig7"]["curves"]["8"]["extension"]["extended"][0] == 240.0
    # the points went through the sweep (a LocalCluster by default): one record per distinct point,
    # the grid's and the refinement's
    added = data["meta"]["refine_points"]
    assert data["meta"]["backend"].startswith("LocalCluster") and data["meta"]["ran"] == data["meta"]["points"] + added
    records = [ln for ln in (out / "sweep" / "points.jsonl").read_text().splitlines() if ln.strip()]
    assert len(records) == data["meta"]["points"] + added
    # the time-history figures' runs: magnets/1, magnets/8 = cars/1 at 100 m/s, cars/2 = intercar 2.26e5, intercar 2.26e7
    assert len(list((out / "sweep" / "arrays").glob("*.npz"))) == 4
    # the same study again (in process, no Dask): every point is reused, the numbers are the same
    import importlib.util
    spec = importlib.util.spec_from_file_location("guideway_study_cli", ROOT / "scripts" / "guideway_study.py")
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    first = (out / "fig05_max_ratios.png").read_bytes()
    assert cli.main(["--quick", "--out", str(out), "--workers", "0", "--quiet"]) == 0
    again = json.loads((out / "guideway_study.json").read_text())
    assert again["meta"]["ran"] == 0 and again["meta"]["reused"] == data["meta"]["points"]
    for key in ("two_dof", "magnets", "cars", "intercar", "psd", "statements"):
        assert _no_timing(again[key]) == _no_timing(data[key]), key
    assert (out / "fig05_max_ratios.png").read_bytes() == first


def _no_timing(obj):
    if isinstance(obj, dict):
        return {k: _no_timing(v) for k, v in obj.items() if k != "wall_time"}
    if isinstance(obj, list):
        return [_no_timing(v) for v in obj]
    return obj


def _cli():
    import importlib.util
    spec = importlib.util.spec_from_file_location("guideway_study_cli", ROOT / "scripts" / "guideway_study.py")
    cli = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli)
    return cli


def test_study_by_case_writes_the_same_json_sections(tmp_path):
    """--figures 5,7 with --alphas, --rate, --modes, --steady exact: only those runs (2 layouts x
    2 couplings x 1 alpha, each with its lead-in and its exact run, + the quick grid's 2 magnet
    counts x 3 speeds = 14), the full study's JSON sections for them, and the plant's exact
    repetitive state (steady: exact) beside its lead-in and the independent model's."""
    out = tmp_path / "cases"
    assert _cli().main(["--quick", "--figures", "5,7", "--alphas", "0.28", "--rate", "250", "--modes", "5",
                        "--steady", "exact", "--no-refine", "--out", str(out), "--workers", "0", "--quiet"]) == 0
    data = json.loads((out / "guideway_study.json").read_text())
    assert data["meta"]["points"] == 14
    assert data["cases"] == {"figures": [5, 7], "alphas": [0.28], "rate_hz": 250.0, "modes": 5, "steady": "exact",
                             "lead_in_s": 1.0}
    sw = data["two_dof"]["sweeps"]
    assert sw["alphas"] == [0.28] and all(len(sw[k]) == 1 for k in sw if k != "alphas")
    rows = data["two_dof"]["steady_exact"]["rows"]
    assert sorted(rows) == ["single_span/coupled", "single_span/uncoupled", "two_span/coupled", "two_span/uncoupled"]
    for case, (row,) in rows.items():
        plant = row["plant"]
        assert plant["steady"]["method"] == "linear solve" and row["residual"] < 1e-10, case
        assert plant["steady"]["measured_unit"] == 0, case          # the first span / beam: no lead-in run
        # the quick lead-in (1 s: 4 spans) is not the repetitive state, but near it
        assert abs(row["lead_in_relative_difference"]) < 0.1, case
        if case.startswith("two_span"):
            assert "model" not in row and plant["max_yg"] == max(plant["max_yg_xi0.5"], plant["max_yg_xi1.5"])
            continue
        # the plant's exact state against the independent moving-oscillator model (DOP853, continuous
        # time): the 250 Hz plant's discretisation (order 2) and its peak sampled once a period
        # (measured: -1.3e-4 uncoupled, -2.1e-4 coupled)
        assert abs(row["plant_minus_model"]["max_yg"]) < 1e-3, case
        assert abs(row["plant_minus_model"]["max_yg_on_span"]) < 1e-3, case
        assert abs(row["plant_minus_model"]["xi_v_at_max"]) < 0.01, case
    # uncoupled the beam carries the weight only: lead-in and exact differ by the peak's sampling phase
    assert abs(rows["single_span/uncoupled"][0]["lead_in_relative_difference"]) < 1e-3
    # coupled, near the resonance: the exact state is about 2.02 (the refined peak, docs/guideway.md)
    assert 1.9 < rows["single_span/coupled"][0]["max_yg_exact"] < 2.1
    mag = data["magnets"]
    assert sorted(mag["sweep"]) == ["1", "8"] and mag["speeds"] == [60.0, 120.0, 180.0]
    for n, rows in mag["sweep"].items():      # above the quasi-static sag of the same car, below twice it
        assert all(mag["quasi_static"][n] < r["max_sag_m"] < 2 * mag["quasi_static"][n] for r in rows), n
    assert "Exact repetitive state" in (out / "summary.md").read_text()
    assert not list(out.glob("*.png"))


@pytest.mark.parametrize("argv, words", [
    (["--alphas", "0.3"], "--alphas without --figures"),
    (["--figures", "6"], "--figures '6': [6] cannot be run by case"),
    (["--figures", "5", "--steady", "lead-in", "x"], "--steady lead-in 'x': expected SECONDS >= 0"),
    (["--figures", "5", "--steady", "exactly"], "expected 'exact' or 'lead-in SECONDS'"),
    (["--figures", "5", "--alphas", "0.3,-1"], "expected a comma list of v/v_c values > 0"),
    (["--figures", "7", "--max-speed", "-5"], "--max-speed -5.0: expected a speed > 0 m/s"),
    (["--figures", "7", "--max-speed", "150"], "--max-speed 150: below the grid's last Fig. 7 speed 200 m/s"),
])
def test_bad_case_flags_exit_2(argv, words, tmp_path, capsys):
    assert _cli().main([*argv, "--out", str(tmp_path / "x"), "--workers", "0", "--quiet"]) == 2
    assert words in capsys.readouterr().err

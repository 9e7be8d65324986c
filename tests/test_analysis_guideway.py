"""The guideway analysis, its report section and the viewer layouts (maglev_analysis.guideway_analysis).

Closed forms first (no simulation): the static influence lines of a simply supported span
and of a two-span continuous beam against the modal series with 200 modes, P L^3/(48 EI),
23 P L^3/(1536 EI), the weights (m_p + m_s/N) g0 of a consist.

Then numeric-path crossings (maglev_bringup.simulate, the graph's loop and bag layout) with
known answers. LIGHT is a 2 t vehicle (m_p 500 kg, m_s 1500 kg; the Table 1 span weighs
45.5 t) on a soft secondary suspension (0.4 Hz), so even the coupled beam carries nearly
its constant weight:

- quasi-static (v = 5 m/s, v/v_c = 0.020), uncoupled and coupled: the largest midspan
  deflection is the static P L^3/(48 EI) of the test's own P = (m_p + m_s) g0 within 1 %
  and the amplification is 1 within 1 % (measured 1.0008 uncoupled, 1.0006 coupled: the
  entry transient, about alpha in size, has decayed by exp(-zeta omega_1 L / 2v) = 0.095 when
  the load reaches the midspan, and five modes miss 7e-4 of the static value);
- v/v_c = 0.6, one light load: the amplification lies between 1.60 and 1.743. 1.743 (at
  alpha 0.617) is Fryba's undamped single-mode maximum over every speed, which damping and
  more modes only lower; with five modes and 3 % damping the closed form's maximum is 1.658
  at alpha 0.601 (docs/guideway.md), so 1.60 leaves 3.5 % for the damping bias. Uncoupled
  the run must give that 1.658 within 0.005 (measured 1.6582). Coupled, the 2 t mass
  (4 % of the span's) is allowed 1.55 ... 1.75 (measured 1.663);
- four single spans, uncoupled, v = 100 m/s: one entry per span, all the same (each span
  starts at rest and L/v is a whole number of periods), the static peak at xi = 0.5, and
  the recording equal to the moving-force reference of maglev_sim.guideway (measured
  3.1e-5 relative);
- a quasi-static two-span crossing (10 modes per beam): amplification 1 within 1 % on both
  spans (measured 1.0008, 0.9996) against the maximum of the closed-form continuous-beam
  influence line, which is 1.0025 x 23 P L^3/(1536 EI) (load at 0.480 L, not at midspan);
- the report: a Guideway section with a row per span and its figures, a summary line, the
  run's PlotJuggler layout with the guideway tab; a rigid run has none of it.
"""
from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from maglev_analysis import analyze_run, read_bag, summary_lines, write_report
from maglev_analysis.guideway_analysis import (simply_supported_influence, static_line_deflection,
                                               static_weights, two_span_influence)
from maglev_analysis.viewer_layouts import (foxglove_layout, foxglove_paths, foxglove_x_paths, plotjuggler_layout,
                                            plotjuggler_series)
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate_run
from maglev_sim.constants import STANDARD_GRAVITY
from maglev_sim.guideway import BeamModes, load_beam_parameters

ROOT = Path(__file__).resolve().parent.parent
BEAM = load_beam_parameters()                     # Table 1: L 25 m, EI 7.16e9 N m^2, m 1820 kg/m, zeta 3 %
L, EI = BEAM.span_length, BEAM.bending_stiffness
V_C = 2.0 * BEAM.fundamental_frequency * L        # 249.2 m/s
LIGHT = {"primary_mass": 500.0, "secondary_mass": 1500.0, "secondary_stiffness": 1.0e4, "secondary_damping": 1.0e3}
P_LIGHT = (500.0 + 1500.0) * STANDARD_GRAVITY     # its whole weight on its one magnet [N]


def _run(tmp: Path, name: str, **kw) -> Path:
    run = tmp / name
    simulate_run(RunConfig(design="tr06_passive", scenario="crossing", vehicle_parameters=LIGHT, **kw), run)
    return run


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("guideway")
    slow = dict(speed=5.0, control_rate=200.0, duration=5.2)   # 5 s on the span, 1040 steps
    return {
        "static_uncoupled": _run(tmp, "static_uncoupled", guideway="single_span", coupling="uncoupled", spans=1,
                                 **slow),
        "static_coupled": _run(tmp, "static_coupled", guideway="single_span", coupling="coupled", spans=1, **slow),
        "alpha06_uncoupled": _run(tmp, "alpha06_uncoupled", guideway="single_span", coupling="uncoupled", spans=1,
                                  speed=0.6 * V_C),
        "alpha06_coupled": _run(tmp, "alpha06_coupled", guideway="single_span", coupling="coupled", spans=1,
                                speed=0.6 * V_C),
        "four_spans": _run(tmp, "four_spans", guideway="single_span", coupling="uncoupled", spans=4, speed=100.0),
        "two_span_static": _run(tmp, "two_span_static", guideway="two_span", coupling="uncoupled", spans=2,
                                speed=5.0, control_rate=200.0, duration=10.2, beam_modes=10),
    }


# ------------------------------------------------------------------------------ closed forms
def test_influence_lines_against_the_modal_series() -> None:
    """Closed-form static influence lines = the modal series with 200 modes (which converges
    as 1/n^4), at midspan and elsewhere, for both layouts; symmetric (Maxwell); zero at the
    supports; the textbook midspan values."""
    assert simply_supported_influence(L / 2, L / 2, L, EI) == pytest.approx(L**3 / (48 * EI), rel=1e-12)
    assert two_span_influence(L / 2, L / 2, L, EI) == pytest.approx(23 * L**3 / (1536 * EI), rel=1e-12)
    assert two_span_influence(1.5 * L, 1.5 * L, L, EI) == pytest.approx(23 * L**3 / (1536 * EI), rel=1e-12)
    rng = np.random.default_rng(3)
    for layout, fn, length in (("single_span", simply_supported_influence, L), ("two_span", two_span_influence, 2 * L)):
        modes = BeamModes(BEAM.replace(n_modes=200), layout)
        x = np.concatenate([[0.5 * L, 0.5 * length], rng.uniform(0, length, 6)])
        for a in np.concatenate([[0.5 * L, 0.3 * L], rng.uniform(0, length, 4)]):
            exact = fn(x, a, L, EI)
            series = modes.static_deflection(x, a, 1.0)
            assert np.max(np.abs(series - exact)) < 1e-5 * np.max(np.abs(exact)) + 1e-18, (layout, a)
            assert np.allclose(fn(a, x, L, EI), exact, rtol=1e-12, atol=1e-20)
        supports = [0.0, L] if layout == "single_span" else [0.0, L, 2 * L]
        assert np.allclose(fn(np.array(supports), 0.37 * L, L, EI), 0.0, atol=1e-20)
    # a load on the other span of a two-span beam lifts this span's midspan
    assert two_span_influence(0.5 * L, 1.5 * L, L, EI) < 0


def test_train_superposition_and_weights() -> None:
    """A 2 x 4 consist: W_j = (m_p + m_s/N) g0 per magnet (m_p per magnet, m_s per car), and
    the line's static deflection is the sum of the loads on the same beam only."""
    config = {"vehicle": {"primary_mass": 8000.0, "secondary_mass": 29200.0}}
    w = static_weights(config, n_magnets=8, magnets_per_car=4)
    assert w == pytest.approx(np.full(8, (8000.0 + 29200.0 / 4) * STANDARD_GRAVITY))
    assert w.sum() == pytest.approx(2 * (4 * 8000.0 + 29200.0) * STANDARD_GRAVITY)
    loads = np.array([40.0, 33.75, 27.5, 21.25, 15.0, 8.75, 2.5, -3.75])   # front at 40 m, 6.25 m apart
    for layout, n_spans in (("single_span", 4), ("two_span", 4)):
        at = np.array([[12.5, 37.5, 62.5]])
        got = static_line_deflection(layout, L, EI, n_spans, at, loads[None, :], w)[0]
        modes = BeamModes(BEAM.replace(n_modes=200), layout)
        blen = modes.beam_length
        want = np.zeros(3)
        for xk, wk in zip(loads, w):
            if 0 <= xk <= n_spans * L:
                b = min(int(xk // blen), n_spans * L // blen - 1)
                for i, xa in enumerate(at[0]):
                    if int(xa // blen) == b:
                        want[i] -= wk * modes.static_deflection(np.array([xa - b * blen]), xk - b * blen, 1.0)[0]
        assert np.allclose(got, want, rtol=1e-5, atol=1e-12), layout


# ------------------------------------------------------------------------------ crossings
@pytest.mark.parametrize("name", ["static_uncoupled", "static_coupled"])
def test_quasi_static_crossing_is_the_static_deflection(runs, name: str) -> None:
    g = analyze_run(runs[name] / "bag").numbers["guideway"]
    assert g["kind"] == "single_span" and g["coupling"] == name.split("_")[1]
    assert g["speed_ratio"] == pytest.approx(5.0 / V_C, rel=1e-6)
    assert g["total_weight_n"] == pytest.approx(P_LIGHT, rel=1e-12)
    (span,) = g["spans"]
    closed_form = P_LIGHT * L**3 / (48 * EI)
    assert span["static_max_abs_m"] == pytest.approx(closed_form, rel=1e-9)
    assert span["static_peak_xi"] == pytest.approx(0.5, abs=1e-6)
    assert span["max_abs_m"] == pytest.approx(closed_form, rel=0.01)
    assert span["peak_m"] < 0                                # the weight deflects the span down
    assert span["amplification"] == pytest.approx(1.0, abs=0.01)
    assert span["peak_xi"] == pytest.approx(0.5, abs=0.05)  # at the load's midspan position


def test_amplification_near_the_fryba_maximum(runs) -> None:
    unc = analyze_run(runs["alpha06_uncoupled"] / "bag").numbers["guideway"]
    cpl = analyze_run(runs["alpha06_coupled"] / "bag").numbers["guideway"]
    for g in (unc, cpl):
        assert g["speed_ratio"] == pytest.approx(0.6, rel=1e-6)
        assert g["spans"][0]["static_max_abs_m"] == pytest.approx(P_LIGHT * L**3 / (48 * EI), rel=1e-9)
    a_unc = unc["spans"][0]["amplification"]
    assert 1.60 < a_unc < 1.743
    assert a_unc == pytest.approx(1.658, abs=0.005)
    # uncoupled: the beam carries exactly the constant weight, i.e. the moving-force reference
    assert unc["moving_force_reference"]["max_relative_deviation"] < 1e-3
    assert unc["moving_force_reference"]["spans"][0]["amplification"] == pytest.approx(a_unc, rel=1e-3)
    a_cpl = cpl["spans"][0]["amplification"]
    assert 1.55 < a_cpl < 1.75
    assert unc["amplification"]["max"] == pytest.approx(a_unc)


def test_every_span_of_a_line(runs) -> None:
    result = analyze_run(runs["four_spans"] / "bag")
    g = result.numbers["guideway"]
    assert g["n_spans"] == 4 and [s["span"] for s in g["spans"]] == [0, 1, 2, 3]
    assert [s["start_m"] for s in g["spans"]] == [0.0, 25.0, 50.0, 75.0]
    amp = [s["amplification"] for s in g["spans"]]
    assert max(amp) - min(amp) < 1e-6
    assert 1.2 < amp[0] < 1.743                             # v/v_c = 0.40: clearly dynamic
    assert [s["static_peak_xi"] for s in g["spans"]] == pytest.approx([0.5] * 4, abs=1e-6)
    xi = [s["peak_xi"] for s in g["spans"]]
    assert max(xi) - min(xi) < 1e-9
    assert all(s["last_magnet_left_at_s"] == pytest.approx(0.1 + (i + 1) * L / 100.0, abs=2e-3)
               for i, s in enumerate(g["spans"]))
    assert g["moving_force_reference"]["max_relative_deviation"] < 1e-3
    # the deflection under the (only) magnet: static maximum P L^3/48EI, dynamic above it
    (m,) = g["under_magnets"]
    assert m["magnet"] == 0 and m["static_max_abs_m"] == pytest.approx(P_LIGHT * L**3 / (48 * EI), rel=1e-9)
    assert 1.0 < m["amplification"] < 1.743
    gw = result.guideway
    assert gw.midspan.shape == (len(gw.front), 4) and gw.static_midspan.shape == gw.midspan.shape
    # the ragged loaded_spans of a crossing are expected: no decoding warning
    assert not any("decoded one by one" in w for w in read_bag(runs["four_spans"] / "bag").warnings)


def test_two_span_quasi_static_matches_the_continuous_beam(runs) -> None:
    """On a continuous two-span beam the midspan influence line peaks a little off the
    midspan, towards the end support (load at 0.480 L: 1.0025 x 23 P L^3/(1536 EI)); the static
    reference is that maximum, here checked against the 200-mode series maximised on a
    5 mm grid."""
    g = analyze_run(runs["two_span_static"] / "bag").numbers["guideway"]
    assert g["kind"] == "two_span" and len(g["spans"]) == 2
    modes = BeamModes(BEAM.replace(n_modes=200), "two_span")
    a = np.arange(0.0, 2 * L + 1e-9, 0.005)
    phi = modes.shapes(a)
    for s in g["spans"]:
        mid = (s["span"] + 0.5) * L
        series = (phi * (modes.shapes(np.array([mid]))[0] / (modes.modal_masses * modes.omegas**2))).sum(axis=1)
        k = int(np.argmax(series))
        assert s["static_max_abs_m"] == pytest.approx(P_LIGHT * series[k], rel=2e-5)
        assert s["static_peak_front_position_m"] == pytest.approx(a[k], abs=0.02)
        ratio = s["static_max_abs_m"] / (23 * P_LIGHT * L**3 / (1536 * EI))
        assert 1.002 < ratio < 1.003
        assert s["amplification"] == pytest.approx(1.0, abs=0.01)
    assert [round(s["static_peak_xi"], 3) for s in g["spans"]] == [0.48, 0.52]
    assert g["static_reference"]["whole_weight_at_midspan_formula"] == "23 P L^3/(1536 EI)"


# ------------------------------------------------------------------------------ report and viewers
def test_report_has_the_guideway_section_and_figures(runs) -> None:
    run = runs["four_spans"]
    result = analyze_run(run / "bag")
    out = run / "analysis"
    md = write_report(result, out).read_text(encoding="utf-8")
    assert "## Guideway" in md and "v/v_c = 0.4012" in md
    section = md.split("## Guideway", 1)[1].split("\n## ", 1)[0]
    rows = [r for r in section.splitlines() if r.startswith("| ") and r.split("|")[1].strip().isdigit()]
    assert [r.split("|")[1].strip() for r in rows[:4]] == ["1", "2", "3", "4"]
    for fig in ("fig_guideway_midspan.png", "fig_guideway_amplification.png", "fig_guideway_under_magnets.png"):
        assert (out / fig).stat().st_size > 10_000 and f"]({fig})" in section
    saved = json.loads((out / "analysis.json").read_text(encoding="utf-8"))
    assert len(saved["guideway"]["spans"]) == 4 and saved["guideway"]["amplification"]["max"] > 1.2
    line = [x for x in summary_lines(result) if x.startswith("  guideway ")]
    assert line and "single_span (uncoupled), 4 span(s)" in line[0] and "amplification 1.55" in line[0]
    series = plotjuggler_series((out / "plotjuggler_layout.xml").read_text(encoding="utf-8"))
    for name in ("/maglev/guideway/midspan_deflection[0]", "/maglev/guideway/midspan_deflection[3]",
                 "/maglev/state/beam_deflection[0]", "/maglev/guideway/front_position"):
        assert name in series, name
    assert "/maglev/guideway/midspan_deflection[4]" not in series


def test_rigid_run_has_no_guideway(tmp_path) -> None:
    run = tmp_path / "rigid"
    simulate_run(RunConfig(design="tr06_passive", scenario="step", duration=0.4), run)
    result = analyze_run(run / "bag")
    assert result.numbers["guideway"] is None and result.guideway is None
    assert result.numbers["step_response"] is not None                 # the rigid report is unchanged
    md = write_report(result, tmp_path / "out").read_text(encoding="utf-8")
    assert "## Guideway" not in md and not list((tmp_path / "out").glob("fig_guideway_*"))
    assert not any(x.startswith("  guideway") for x in summary_lines(result))
    xml = (tmp_path / "out" / "plotjuggler_layout.xml").read_text(encoding="utf-8")
    assert 'tab_name="guideway"' not in xml and "/maglev/guideway" not in xml


def test_viewer_layouts_show_the_guideway() -> None:
    shipped = json.loads((ROOT / "viewers" / "foxglove_layout.json").read_text(encoding="utf-8"))
    assert shipped == foxglove_layout()
    paths = foxglove_paths(shipped)
    for p in ("/maglev/guideway.midspan_deflection[0]", "/maglev/guideway.midspan_deflection[-1]",
              "/maglev/state.beam_deflection[0]", "/maglev/state.beam_deflection[-1]"):
        assert p in paths, p
    assert foxglove_x_paths(shipped) == ["/maglev/guideway.front_position"]
    pj = (ROOT / "viewers" / "plotjuggler_layout.xml").read_text(encoding="utf-8")
    assert pj == plotjuggler_layout(1, 1)
    assert [t.get("tab_name") for t in ET.fromstring(pj).iter("Tab")] == ["maglev run", "guideway"]
    assert {"/maglev/guideway/midspan_deflection[0]", "/maglev/state/beam_deflection[0]"} <= set(plotjuggler_series(pj))
    big = plotjuggler_series(plotjuggler_layout(2, 4, spans=8))
    assert {"/maglev/guideway/midspan_deflection[7]", "/maglev/state/beam_deflection[7]"} <= set(big)
    assert not any("[-" in c for c in big)
    assert "/maglev/guideway" not in plotjuggler_layout(2, 4, spans=None)
    with pytest.raises(ValueError):
        plotjuggler_layout(1, 1, spans=0)

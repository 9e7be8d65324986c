"""The report as a vehicle-dynamics engineer reads it (issue 19, items 2, 6 and 17).

Runs of the numeric path (maglev_numeric.simulate_run: the graph's loop without DDS,
recorded in the graph's bag layout), analysed as analyze_bag.py does, against numbers
that do not come from the analysis: the recording itself (its own samples), closed forms,
or the run's summary.json.

The model beside a recording (item 2) is the continuous-time LTI loop of what the run
simulated; the recording is the same linear loop closed once per control period T
(exact ZOH of the plant, the lag-lead discretised with Tustin, the skyhook on the
integrated mean accelerometer). Their difference is the sampling: the loop's force is
held over a period, about T/2 of extra delay, and the recorded response is sampled every
T. So the tolerances are: peak time within one control period (1 ms), steady state
within 1e-3 of the unit step (the DC gains of the sampled and the continuous loop are
equal, what is left is the last 5 % of the window not being perfectly flat), overshoot
within 0.1 percentage points (measured: 0.03 at most). The old model (the car-level
values of the vehicle set) missed table1's steady state by 0.35 and its peak by 0.8 s.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maglev_analysis import analyze_run, read_bag, summary_lines, write_report
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate_run
from maglev_sim.step_metrics import step_metrics

PERIOD = 1.0e-3
AMPLITUDE = 1.0e-3


def _run(tmp_path_factory, name: str, **settings) -> Path:
    run = tmp_path_factory.mktemp("review") / name
    simulate_run(RunConfig(**settings), run)
    return run


@pytest.fixture(scope="module")
def table1_1x1(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "table1_1x1", vehicle="table1", scenario="step", duration=2.0)


@pytest.fixture(scope="module")
def table2_1x1(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "table2_1x1", scenario="step", duration=6.0)


@pytest.fixture(scope="module")
def consist_2x4(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "2x4", scenario="step", duration=3.0, cars=2, magnets_per_car=4)


def _recorded_metrics(run: Path, channel: str, column: int, arrival: float) -> tuple:
    """Step metrics straight from the recording's samples (the ground truth of the bag)."""
    bag = read_bag(run / "bag")
    state = bag.topic("/maglev/state")
    field = "primary_displacement" if channel == "y_p" else "secondary_displacement"
    y = state[field][:, column] / bag.run_config["scenario"]["amplitude"]
    keep = state.stamp >= arrival - 1e-9
    return step_metrics(state.stamp[keep] - arrival, y[keep])


# --------------------------------------------------------------------------- item 2
@pytest.mark.parametrize("fixture", ["table1_1x1", "table2_1x1", "consist_2x4"])
def test_the_model_is_the_model_of_what_was_simulated(fixture: str, request) -> None:
    """Steady state and peak time of every channel: the model beside the recording agrees
    with the recording (to the sampling tolerances of the module doc), for table1's 1 x 1
    car (8128 kg, 1.16e8 N/m per magnet), table2's and a 2 x 4 consist of distributed magnets."""
    run = request.getfixturevalue(fixture)
    cfg = read_bag(run / "bag").run_config
    s = analyze_run(run / "bag").numbers["step_response"]
    assert s["model_exact"] is True
    t0 = cfg["scenario"]["start_time"]
    checked = 0
    for group, name in [(m, "y_p") for m in s["magnets"]] + [(c, "y_s") for c in s["cars"]]:
        e = group["channels"][name]
        rec = _recorded_metrics(run, name, group["index"], e["arrival_s"])
        where = (fixture, group["label"], name)
        # the model over the recorded window, with the recording's own definitions
        assert e["predicted"]["steady_state"] == pytest.approx(rec.steady_state, abs=1e-3), where
        assert e["predicted"]["peak_time"] == pytest.approx(rec.peak_time, abs=PERIOD), where
        assert e["predicted"]["overshoot"] == pytest.approx(rec.overshoot, abs=0.1), where
        # the model's whole response peaks where the recording does (the peak is inside the window)
        assert e["predicted_complete"]["peak_time"] == pytest.approx(rec.peak_time, abs=PERIOD), where
        if name == "y_p":
            assert e["arrival_s"] == pytest.approx(t0 + group["offset_m"] / cfg["scenario"]["roughness"]["speed"])
        checked += 1
    assert checked == len(s["magnets"]) + len(s["cars"])


def test_table1_model_is_the_cars_not_an_8_magnet_cars(table1_1x1: Path) -> None:
    """The 1 x 1 Table 1 car: the plant's car totals (8 x 1016 kg, 8 x 1.45e7 N/m); the
    steady state of y_p is the static stiffness ratio k_p / (k_p + K a / b) of the
    lag-lead (closed form)."""
    cfg = read_bag(table1_1x1 / "bag").run_config
    assert cfg["vehicle"]["primary_mass"] == pytest.approx(8 * 1016.0)
    kp, law = cfg["vehicle"]["primary_stiffness"], cfg["primary_control"]
    closed_form = kp / (kp + law["gain"] * law["zero"] / law["pole"])
    assert closed_form == pytest.approx(0.9116, abs=1e-4)
    result = analyze_run(table1_1x1 / "bag")
    y_p = result.numbers["step_response"]["channels"]["y_p"]
    assert y_p["predicted_complete"]["steady_state"] == pytest.approx(closed_form, rel=1e-9)
    assert y_p["measured"]["steady_state"] == pytest.approx(closed_form, abs=1e-3)
    assert "m_p 8128 kg" in result.numbers["model"]["description"]


# ------------------------------------------------------------- item 17: a short window
@pytest.fixture(scope="module")
def step_1s(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "step_1s", scenario="step", duration=1.0)


def test_a_short_recording_is_compared_over_its_own_window(step_1s: Path, table2_1x1: Path) -> None:
    """1 s of a step run: y_s has not settled 0.9 s after the step (the model settles at
    0.96 s). Its overshoot, settling time and steady state are marked not available with
    the reason; the model's metrics over the same window agree with the recording's
    (the old report put 12.3 % beside the window's 4.4 %: a -7.9 % "deviation"); the
    model's complete response is the 6 s run's recorded one."""
    result = analyze_run(step_1s / "bag")
    y_s = result.step.channels["y_s"]
    assert set(y_s.not_available) == {"overshoot", "settling_time", "steady_state"}
    assert "not settled within the recording" in y_s.not_available["overshoot"]
    assert y_s.predicted_complete.settling_time > 0.95 * y_s.window
    rec = _recorded_metrics(step_1s, "y_s", 0, 0.1)
    assert abs(y_s.deviation["overshoot"]) < 0.1
    assert y_s.predicted.overshoot == pytest.approx(rec.overshoot, abs=0.1)
    assert abs(rec.overshoot - y_s.predicted_complete.overshoot) > 5.0      # the window is not the step
    long = _recorded_metrics(table2_1x1, "y_s", 0, 0.1)                   # the same loop, recorded 6 s
    assert y_s.predicted_complete.overshoot == pytest.approx(long.overshoot, abs=0.1)
    assert y_s.predicted_complete.settling_time == pytest.approx(long.settling_time, abs=2 * PERIOD)
    # y_p settles within 0.11 s: everything available
    assert result.step.channels["y_p"].not_available == {}
    md = write_report(result, step_1s / "analysis").read_text(encoding="utf-8")
    rows = {line.split(" | ")[1]: line for line in md.splitlines() if line.startswith("| y_s | ")}
    assert "n/a [1]" in rows["overshoot"] and "n/a [1]" in rows["steady state"]
    assert "[1] not available: not settled within the recording: the model settles 0.96" in md
    assert "12.3 %" in rows["overshoot"]                                    # the complete response beside
    line = next(x for x in summary_lines(result) if x.startswith("  step y_s"))
    assert "overshoot n/a" in line


# --------------------------------------------------------- item 17: every magnet listed
@pytest.fixture(scope="module")
def train_4x8_1s(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "train_4x8", scenario="step", duration=1.0, cars=4, magnets_per_car=8,
                vehicle="table1")


def test_every_magnet_of_a_4x8_train_is_counted_and_listed(train_4x8_1s: Path) -> None:
    """1 s of a 4 x 8 train at 100 m/s: the inputs of the last three magnets (offsets 90.6,
    93.75, 96.9 m) arrive after 1 s. They are counted and listed, with the reason in plain
    words, not dropped (the old report said "all 29 magnets" and printed step_metrics'
    internal error)."""
    cfg = read_bag(train_4x8_1s / "bag").run_config
    offsets = np.asarray(cfg["magnet_offsets"])
    late = [j for j in range(32) if 0.1 + offsets[j] / 100.0 > 1.0 - PERIOD]
    assert late == [29, 30, 31]
    result = analyze_run(train_4x8_1s / "bag")
    s = result.numbers["step_response"]
    assert len(s["magnets"]) == 32
    for name in ("y_p", "air_gap"):
        assert s["summary"][name]["count"] == 32 and s["summary"][name]["without_metrics"] == 3
    for j in late:
        e = s["magnets"][j]["channels"]["y_p"]
        assert e["measured"] is None and "after the recording ends" in e["missing"]
    md = write_report(result, train_4x8_1s / "analysis").read_text(encoding="utf-8")
    for j in range(32):
        label = f"car {j // 8 + 1} magnet {j % 8 + 1}"
        assert md.count(f"| y_p {label} |") == 1 and md.count(f"| air_gap {label} |") == 1, label
    assert "| y_p car 4 magnet 8 | 1.0688 | no metrics: its input arrives at 1.069 s, after the recording ends" in md
    text = md + "\n".join(summary_lines(result))
    assert "step_metrics:" not in text and "must be 1-D" not in text
    assert "all 29" not in text and "all 32 magnets y_p (3 without metrics" in text
    notes = "\n".join(result.notes)
    assert "y_p and air gap of 3 magnet(s) (car 4 magnet 6 … car 4 magnet 8): no step metrics: their inputs " \
           "arrive at 1.006–1.069 s, after the recording ends at 1 s" in notes
    # the intercar-coupled train's magnets move before their own input arrives (body and
    # couplers), which is no reason to doubt the offsets: no such warning
    assert "magnet_offsets" not in notes


# ------------------------------------------------ item 17: the arrival check, coupled
@pytest.fixture(scope="module")
def coupled_guideway(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "coupled", scenario="step", duration=1.0, cars=2, magnets_per_car=4,
                guideway="single_span", spans=8)


def test_the_arrival_check_on_a_coupled_guideway(coupled_guideway: Path) -> None:
    """On the coupled flexible guideway y_p moves with the beams long before the step (the
    old check read its first motion: 'magnet_offsets or speed wrong?' for a correct run).
    The check reads the recorded input (y_i less the beam's deflection): each magnet's
    steps within a control period of start_time + offset / speed, and no warning; with a
    wrong speed in the run config the warning comes."""
    from maglev_analysis.step_analysis import analyze_step

    bag = read_bag(coupled_guideway / "bag")
    cfg = bag.run_config
    assert cfg["guideway"]["coupling"] == "coupled"
    state = bag.topic("/maglev/state")
    yp = state["primary_displacement"]
    speed = cfg["scenario"]["roughness"]["speed"]
    result = analyze_run(coupled_guideway / "bag")
    s = result.numbers["step_response"]
    early = 0
    for j, m in enumerate(s["magnets"]):
        expected = 0.1 + cfg["magnet_offsets"][j] / speed
        got = m["channels"]["y_p"]["input_arrival_measured_s"]
        assert 0.0 <= got - expected <= PERIOD + 1e-9, (j, got, expected)
        k = int(np.argmax(np.abs(yp[:, j] - yp[0, j]) > 0.01 * AMPLITUDE))
        early += state.stamp[k] < expected - 3 * PERIOD       # y_p moved before its input came
    assert early >= 3
    assert not any("magnet_offsets" in n for n in result.notes)
    wrong = dict(cfg, scenario=dict(cfg["scenario"], roughness=dict(cfg["scenario"]["roughness"], speed=0.8 * speed)))
    notes = analyze_step(bag, wrong).notes
    assert any("did not step within one control period" in n and "magnet_offsets" in n for n in notes)


# ------------------------------------------------------------------ item 6: touchdown
@pytest.fixture(scope="module")
def touchdown(tmp_path_factory) -> Path:
    """The README's crossing example: it touches down at 0.26 s (exit 6)."""
    return _run(tmp_path_factory, "touchdown", scenario="crossing", guideway="single_span", spans=4,
                coupling="uncoupled", speed=150.0)


def test_a_touchdown_run_is_reported_as_what_happened(touchdown: Path) -> None:
    """The report agrees with the recorded state and summary.json: the lowest air gap is the
    ground truth's at the touchdown step (the sensed gap ends a step earlier, 0.16 mm), the
    header says the loop stopped the run at that step and why, and the spans never reached
    are not given an amplification of 0 (they pulled the mean to 0.41)."""
    import json

    from maglev_sim.constants import STANDARD_GRAVITY

    summary = json.loads((touchdown / "summary.json").read_text(encoding="utf-8"))
    assert summary["exit_code"] == 6
    lowest = summary["air_gap"]["min"]
    assert lowest < 0.0
    bag = read_bag(touchdown / "bag")
    cfg = bag.run_config
    state = bag.topic("/maglev/state")
    truth = cfg["nominal_air_gap"] + state["primary_displacement"] - state["guideway_displacement"]
    assert float(truth.min()) == pytest.approx(lowest, rel=1e-12)
    assert float(bag.topic("/maglev/sensors")["air_gap"].min()) > 1e-4      # what the old report showed
    result = analyze_run(touchdown / "bag")
    veh = result.numbers["guideway"]["vehicle"]
    assert veh["min_air_gap_all_m"] == pytest.approx(lowest, rel=1e-12) and veh["touched_down"] is True
    rs = result.numbers["run_status"]
    assert rs["stopped_by_loop"] and rs["exit_code"] == 6 and rs["stop_event"] == "touchdown"
    assert rs["steps"] == summary["steps"] and rs["steps_planned"] == summary["steps_planned"]
    md = write_report(result, touchdown / "analysis").read_text(encoding="utf-8")
    header = md.split("## ", 1)[0]
    assert f"stopped by the loop at step {summary['steps']} of {summary['steps_planned']} " \
           f"(t = {summary['steps'] * cfg['control_period']:.6g} s)" in header
    assert "touchdown: magnet 0 (car 1 magnet 1) touched the guideway" in header and "exit code 6" in header
    assert "(complete)" not in header
    assert f"the lowest air gap is {1e3 * lowest:.4g} mm" in md and "0.1636" not in md
    # spans: the front magnet never got past x = 25 m (recorded front position)
    front = bag.topic("/maglev/guideway")["front_position"]
    span = cfg["guideway"]["beam"]["span_length"]
    assert float(front.max()) < span
    gw = result.numbers["guideway"]
    assert gw["spans_not_reached"] == [1, 2, 3] and gw["spans_partly_crossed"] == [0]
    assert [s["amplification"] for s in gw["spans"][1:]] == [None, None, None]
    # the mean is span 1's: its recorded max |w| over P L^3 / (48 EI), P = (m_p + m_s) g0
    v, b = cfg["vehicle"], cfg["guideway"]["beam"]
    static = (v["primary_mass"] + v["secondary_mass"]) * STANDARD_GRAVITY * span ** 3 / (48 * b["bending_stiffness"])
    w1 = float(np.max(np.abs(bag.topic("/maglev/guideway")["midspan_deflection"][:, 0])))
    assert gw["amplification"]["mean"] == pytest.approx(w1 / static, rel=1e-3)
    assert gw["amplification"]["mean"] > 1.5
    for k in (2, 3, 4):
        assert f"| {k} | not reached |" in md
    assert "spans 2–4; left out of the amplification" in md
    assert any("the loop stopped the run at step" in x for x in summary_lines(result))


# ------------------------------------------------ item 17: short roughness runs, the PSD
BODY_MODE_TR06 = float(np.sqrt(7.37e5 / 2.92e4) / (2 * np.pi))   # sqrt(k_s / m_s) / 2 pi, Table 2: 0.80 Hz


@pytest.fixture(scope="module")
def roughness_4s(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "rough_4s", scenario="roughness", duration=4.0)


@pytest.fixture(scope="module")
def roughness_16s(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "rough_16s", scenario="roughness", duration=16.0)


def test_a_roughness_run_too_short_for_spectra_says_so(roughness_4s: Path) -> None:
    """4 s of roughness: the stationary part starts at 0.1 + 2 (fade-in) + 3 = 5.1 s, after the
    end. The report says what is missing and the durations that give it: any run past 5.1 s,
    and 5.1 s + 4 half-overlapping segments of 4096 samples (10.24 s) = 15.34 s to resolve
    below half the body mode (the old report said nothing)."""
    result = analyze_run(roughness_4s / "bag")
    n = result.numbers
    assert n["body_acceleration"] is None and n["frequency_response"] is None
    assert n["stationary_from_s"] == pytest.approx(0.1 + 2.0 + 3.0)
    md = write_report(result, roughness_4s / "analysis").read_text(encoding="utf-8")
    section = md.split("## Body acceleration and ride comfort", 1)[1].split("## ", 1)[0]
    assert "No PSD, ride comfort or H1" in section and "the recording ends at 4 s" in section
    assert "more than 5.12 s gives them" in section
    assert f"at least {5.1 + 2.5 * 4096 / 1000:.3g} s resolves down to {1000 / 4096:.3g} Hz" in section
    assert f"body mode ({BODY_MODE_TR06:.2f} Hz)" in section


def test_the_psd_resolves_the_body_mode_when_the_run_allows(roughness_16s: Path) -> None:
    """16 s of roughness (10.9 s stationary): 4 segments of 4096 samples put the lowest bin
    at 0.244 Hz, below half the 0.80 Hz body mode (the old rule, 8 segments, gave 2048: 0.49
    Hz). The figure's title names the design, the speed and the band actually shown."""
    from maglev_analysis.report_figures import psd_title

    result = analyze_run(roughness_16s / "bag")
    ba = result.numbers["body_acceleration"]
    assert ba["nperseg"] == 4096 and ba["segments"] == 1 + (10900 - 4096) // 2048
    assert ba["lowest_bin_hz"] == pytest.approx(1000 / 4096) and ba["lowest_bin_hz"] < BODY_MODE_TR06 / 2
    assert ba["body_mode_hz"] == pytest.approx(BODY_MODE_TR06, rel=1e-12) and ba["body_mode_resolved"] is True
    # the recorded PSD has its low-frequency peak at the body mode
    f, p = np.asarray(ba["f_hz"]), np.asarray(ba["psd_g2_hz"])
    low = (f > 0) & (f < 2.0)
    assert abs(f[low][np.argmax(p[low])] - BODY_MODE_TR06) < 2 * ba["resolution_hz"]
    title = psd_title(result)
    assert title.startswith("active_primary_semiactive_secondary, 100 m/s: body-acceleration PSD, 0.244–")
    assert "Δf = 0.244 Hz (4 segments of 4096 samples)" in title and "roughness band 0.1–50 Hz" in title
    assert not any("not resolved" in x for x in result.notes)


@pytest.fixture(scope="module")
def roughness_9s(tmp_path_factory) -> Path:
    return _run(tmp_path_factory, "rough_9s", scenario="roughness", duration=9.0)


def test_a_short_psd_says_the_body_mode_is_not_resolved(roughness_9s: Path) -> None:
    """9 s of roughness (3.9 s stationary): 512-sample segments, lowest bin 1.95 Hz; the
    report says the body mode is not resolved and which run would resolve it."""
    result = analyze_run(roughness_9s / "bag")
    ba = result.numbers["body_acceleration"]
    assert ba["nperseg"] == 512 and ba["body_mode_resolved"] is False
    note = next(x for x in result.notes if x.startswith("PSD: its lowest bin"))
    assert "1.95 Hz" in note and f"at least {5.1 + 10.24:.3g} s resolves it" in note


# --------------------------------------------------- item 17: the ride-comfort table
def test_the_ride_comfort_table_in_words_units_and_bands(roughness_16s: Path) -> None:
    """Sensible digits and units, plain words, and the band or weighting of each r.m.s.: the
    time-domain r.m.s. is of the whole stationary record, a_rms integrates the PSD from its
    lowest bin to fs/2 (both recomputed here from the recorded accelerometer with scipy)."""
    import re

    from scipy import signal

    from maglev_sim.constants import STANDARD_GRAVITY
    from maglev_sim.ride_comfort import example_limit_curve_path

    result = analyze_run(roughness_16s / "bag", limit_curve=example_limit_curve_path())
    md = write_report(result, roughness_16s / "analysis").read_text(encoding="utf-8")
    section = md.split("## Body acceleration and ride comfort", 1)[1].split("\n## ", 1)[0]
    sensors = read_bag(roughness_16s / "bag").topic("/maglev/sensors")
    a = sensors["body_acceleration"][sensors.stamp >= 5.1 - 1e-9, 0]
    rms = float(np.std(a))
    f, p = signal.welch(a, fs=1000.0, window="hann", nperseg=4096, noverlap=2048, detrend="linear")
    a_rms = float(np.sqrt(np.trapezoid(p[1:], f[1:])))
    rows = {line.split(" | ")[0].lstrip("| "): line for line in section.splitlines() if line.startswith("| ")}
    assert f"| the whole stationary record, mean removed (0–500 Hz) | {rms / STANDARD_GRAVITY:.3g} g ({rms:.3g} m/s²)" \
        in rows["r.m.s. acceleration, time domain"]
    assert f"| PSD integrated over its bins, 0.244–500 Hz | {a_rms:.3g} m/s²" in rows["a_rms, unweighted"]
    assert "ISO 2631-1 W_k" in rows["a_w, weighted"] and " m/s² |" in rows["a_w, weighted"]
    assert "| not uncomfortable |" in rows["comfort"]
    assert re.search(r"\| \d\.\d\d: good to satisfactory \|", rows["Sperling ride index W_z, vertical"])
    assert "passes (at most" in rows["limit curve"]
    assert "['" not in section and not re.search(r"\d\.\d{6,}", section)
    lines = "\n".join(summary_lines(result))
    assert "a_w " in lines and "m/s² (ISO 2631-1 W_k): not uncomfortable" in lines and "(time domain, 0–500 Hz)" in lines


# ------------------------------------------------------------ item 17: the H1 figure
def test_the_h1_figure_has_phase_a_title_and_greys_incoherent_bins(roughness_9s: Path) -> None:
    """Magnitude, phase and coherence; the title says what and for which run; the bins where
    the coherence (recomputed here with scipy from the recorded y_i, y_s) is below 0.9 are
    left out of the coloured curves (drawn grey); the phase is H1's (scipy's P_xy / P_xx)."""
    from scipy import signal

    from maglev_analysis.report_figures import h1_figure

    result = analyze_run(roughness_9s / "bag")
    fig = h1_figure(result)
    mag, phase, coh = fig.axes
    assert "phase" in phase.get_ylabel() and "coherence" in coh.get_ylabel()
    title = fig._suptitle.get_text()
    assert title.startswith("active_primary_semiactive_secondary, 100 m/s: frequency response H1")
    assert "grey: coherence γ² < 0.9" in title
    assert any("threshold γ² = 0.9" in t.get_text() for t in coh.get_legend().get_texts())
    state = read_bag(roughness_9s / "bag").topic("/maglev/state")
    keep = state.stamp >= 5.1 - 1e-9
    x, y = state["guideway_displacement"][keep, 0], state["secondary_displacement"][keep, 0]
    kw = dict(fs=1000.0, window="hann", nperseg=512, noverlap=256, detrend="linear")
    f, gamma2 = signal.coherence(x, y, **kw)
    _, pxy = signal.csd(x, y, **kw)
    _, pxx = signal.welch(x, **kw)
    shown = (f >= 0.1) & (f <= 50.0)
    low = gamma2[shown] < 0.9
    assert 1 <= low.sum() < shown.sum()
    line = next(ln for ln in mag.get_lines() if ln.get_label() == "H1 y_s/y_i")
    ydata = np.asarray(line.get_ydata(), dtype=float)
    assert np.array_equal(np.isnan(ydata), low)
    assert np.allclose(ydata[~low], np.abs(pxy / pxx)[shown][~low], rtol=1e-9)
    colour = line.get_color()
    ph = next(ln for ln in phase.get_lines() if ln.get_color() == colour and ln.get_linestyle() == "-")
    got = np.asarray(ph.get_ydata(), dtype=float)
    want = np.degrees(np.unwrap(np.angle((pxy / pxx)[shown])))
    assert np.allclose(got[~low], want[~low], atol=1e-6)
    import matplotlib.pyplot as plt
    plt.close(fig)


# ------------------------------------------------------------- item 17: plain notes
INTERNAL = ("step_metrics:", "welch_psd:", "h1_estimate:", "weighted_rms:", "must be 1-D", "got (", "Traceback",
            "KeyError", "LinAlgError")


@pytest.mark.parametrize("fixture", ["step_1s", "train_4x8_1s", "roughness_4s", "roughness_9s", "touchdown",
                                     "coupled_guideway"])
def test_the_notes_are_plain_statements(fixture: str, request) -> None:
    """No note quotes an internal error: each says what could not be computed and why."""
    run = request.getfixturevalue(fixture)
    result = analyze_run(run / "bag")
    assert result.notes
    for note in result.notes:
        assert not any(x in note for x in INTERNAL), note


def test_a_limit_curve_outside_the_psd_is_named_and_the_comfort_kept(tmp_path: Path) -> None:
    """A limit curve that does not overlap the PSD (150-300 Hz, the PSD ends at 100 Hz): a note
    names it and its range; a_w and the comfort reaction are still there (they were lost
    with 'ride comfort not evaluated: <the limit check's error>')."""
    import json

    from maglev_analysis.bag_writer import RunBagWriter, default_run_config
    from maglev_sim.ride_comfort import weighted_rms

    fs, n = 200.0, 12_000
    a = 0.05 * np.random.default_rng(3).standard_normal(n)
    cfg = default_run_config(scenario={"kind": "roughness", "roughness": {"amplitude": 1e-6, "speed": 100.0}})
    with RunBagWriter(tmp_path / "bag", topics=["/maglev/run_config", "/maglev/sensors"]) as w:
        T = w.store.types
        w.write("/maglev/run_config", T["std_msgs/msg/String"](data=json.dumps(cfg)), 0)
        for k in range(n):
            ns = int(round(k / fs * 1e9))
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9,
                                                                                    nanosec=ns % 10**9), frame_id="")
            one = np.zeros(1)
            w.write("/maglev/sensors", T["maglev_msgs/msg/SuspensionSensors"](
                header=hdr, step=k, air_gap=one, magnet_acceleration=one, body_acceleration=a[k:k + 1],
                guideway_deflection=one), ns)
    limit = tmp_path / "high.yaml"
    limit.write_text("name: high\npoints: [[150, 1e-3], [300, 1e-3]]\n", encoding="utf-8")
    result = analyze_run(tmp_path / "bag", limit_curve=limit)
    ba = result.numbers["body_acceleration"]
    rc = ba["ride_comfort"]
    assert rc is not None and rc["limit"] is None
    f, p = np.asarray(ba["f_hz"]), np.asarray(ba["psd_g2_hz"]) * 9.80665 ** 2
    assert rc["a_w"] == pytest.approx(weighted_rms(f[1:], p[1:]), rel=1e-9)
    assert rc["comfort"] == ["not uncomfortable"]
    assert any(x.startswith("limit curve 'high' not checked: it covers 150–300 Hz, the PSD") for x in result.notes)


# ------------------------------------------------------------------ item 17: the title
def test_the_report_is_titled_with_the_run(step_1s: Path, train_4x8_1s: Path, tmp_path: Path) -> None:
    """Not 'Run analysis: bag' for every run: the run directory, design, scenario (and the
    consist of a train); a bare .mcap copied elsewhere by its file name."""
    import shutil

    for run, extra in ((step_1s, ""), (train_4x8_1s, ", 4 x 8")):
        md = write_report(analyze_run(run / "bag"), tmp_path / run.name).read_text(encoding="utf-8")
        design = "active_primary_semiactive_secondary"
        assert md.splitlines()[0] == f"# Run analysis: {run.parent.name}/{run.name} — {design}, step{extra}"
    mcap = next((step_1s / "bag").glob("*.mcap"))
    copy = tmp_path / "loose" / "my_recording.mcap"
    copy.parent.mkdir()
    shutil.copy(mcap, copy)
    md = write_report(analyze_run(copy), tmp_path / "loose_out").read_text(encoding="utf-8")
    assert md.splitlines()[0].startswith("# Run analysis: my_recording — active_primary_semiactive_secondary, step")

"""The report's files: ``write_report(result, out_dir)`` writes ``report.md`` (Markdown),
``analysis.json`` (every number of :class:`~.run_analysis.RunAnalysis`), the figures of
:mod:`.report_figures` and ``plotjuggler_layout.xml`` for the run's consist."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .report_figures import draw_figures, draw_guideway_figures
from .report_format import fmt, mm, shown_spans, steady_md, value_range
from .run_analysis import COHERENCE_MIN, RunAnalysis
from .step_analysis import StepAnalysis

#: the report's span table lists every span up to this many, else the first and last half of it
GUIDEWAY_TABLE_ROWS = 24


def write_report(result: RunAnalysis, out_dir: str | Path) -> Path:
    """Write report.md, analysis.json, the figures and plotjuggler_layout.xml (the run's
    consist) into ``out_dir``; returns report.md."""
    from .viewer_layouts import plotjuggler_layout

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "analysis.json").write_text(json.dumps(json_safe(result.numbers), indent=1), encoding="utf-8")
    figs = draw_figures(result, out)
    gw_figs = draw_guideway_figures(result, out)
    lay = result.layout
    n_spans = result.guideway.n_spans if result.guideway is not None else None
    if lay is not None:
        pitched = bool(((result.bag.run_config or {}).get("consist") or {}).get("pitch"))
        (out / "plotjuggler_layout.xml").write_text(plotjuggler_layout(lay.n_cars, lay.magnets_per_car,
                                                                       spans=n_spans, pitch=pitched),
                                                    encoding="utf-8")
    n = result.numbers
    md = _header_md(result)
    if result.step:
        md += _step_md(result.step, n.get("model"), (result.bag.run_config or {}).get("control_period"))
    md += _psd_md(n)
    md += _fr_md(n)
    if n.get("guideway"):
        md += _guideway_md(n["guideway"], gw_figs)
    md += _loop_health_md(n["loop_health"])
    if n.get("notes"):
        md += ["## Notes", ""] + [f"- {x}" for x in n["notes"]] + [""]
    for title, name in figs:
        md += [f"## Figure: {title}", "", f"![{title}]({name})", ""]
    path = out / "report.md"
    path.write_text("\n".join(md), encoding="utf-8")
    return path


def window_md(window: dict | None) -> list[str]:
    """The header's line for a windowed analysis (numbers['bag']['window']; none for the whole bag)."""
    if not window:
        return []
    from .run_analysis import window_note

    return [f"- {window_note(window, window.get('chosen', 'given'))}; every number below is of this window"]


def _header_md(result: RunAnalysis) -> list[str]:
    """Title, the run (bag, design, scenario, consist, guideway), warnings and message counts."""
    lay, gw = result.layout, result.guideway
    cfg = result.bag.run_config or {}
    md: list[str] = [f"# {report_title(result)}", "",
                     f"- bag: `{result.bag.path}` ({'every file complete' if result.bag.complete else 'INCOMPLETE'})",
                     run_status_md(result.numbers.get("run_status") or {}),
                     *window_md(result.numbers["bag"].get("window")),
                     f"- design: {cfg.get('design', 'unknown')}; scenario: "
                     f"{json.dumps(cfg.get('scenario')) if cfg.get('scenario') else 'unknown'}"]
    if lay is not None:
        md.append(f"- consist: {lay.n_cars} car(s) x {lay.magnets_per_car} magnet(s) per car "
                  f"(magnet j = car * {lay.magnets_per_car} + magnet, front to rear)"
                  + ("" if lay.single else f"; offsets behind the front magnet "
                     f"{value_range(list(lay.offsets), 'm')}, speed {fmt(lay.speed, 'm/s')}"))
    if gw is not None:
        md.append(f"- guideway: {gw.kind} ({gw.coupling}), {gw.n_spans} span(s) of {gw.span_length:g} m")
    steady = (result.numbers.get("run_status") or {}).get("steady")
    if steady:
        md.append(steady_md(steady))
    md += ["- every number below is in `analysis.json`; `plotjuggler_layout.xml` plots the first and last "
           "magnet and car of this consist" + ("" if gw is None else
                                              ", and the first and last span and magnet on the guideway"), ""]
    if result.bag.warnings:
        md += ["## Warnings", ""] + [f"- {w}" for w in result.bag.warnings] + [""]
    md += ["## Messages", "", "| topic | messages | bulk | fallback |", "|---|---|---|---|"]
    for topic, e in result.numbers["bag"]["topics"].items():
        md.append(f"| {topic} | {e['messages']} | {e['bulk_decoded']} | {e['fallback_decoded']} |")
    md.append("")
    return md


def run_label(path: Path) -> str:
    """The run a bag belongs to: '<time>-<design>/<scenario>' for a run directory of
    run_graph.py / simulate.py (its bag/ or a file in it), else the bag's own name."""
    path = Path(path)
    bag_dir = path.parent if path.is_file() else path
    if bag_dir.name.startswith("bag"):          # bag/, bag_1/ of a run directory
        run = bag_dir.parent
        if any((run / f).exists() for f in ("summary.json", "params.yaml", "run_config.json")):
            return f"{run.parent.name}/{run.name}" if run.parent.name else run.name
    return path.stem if path.is_file() else path.name


def report_title(result: RunAnalysis) -> str:
    """'Run analysis: <run> — <design>, <scenario>[, M x N]'."""
    cfg = result.bag.run_config or {}
    lay = result.layout
    what = [str(cfg.get("design") or "unknown design"), str((cfg.get("scenario") or {}).get("kind") or "unknown scenario")]
    if lay is not None and not lay.single:
        what.append(f"{lay.n_cars} x {lay.magnets_per_car}")
    return f"Run analysis: {run_label(result.bag.path)} — {', '.join(what)}"


def run_status_md(rs: dict[str, Any]) -> str:
    """How the run ended: complete, stopped by the loop (at which step, when, why), or unknown."""
    planned = f" of {rs['steps_planned']}" if rs.get("steps_planned") else ""
    code = rs.get("exit_code")
    agree = ""
    if rs.get("summary_exit_code") is not None:
        agree = "; summary.json agrees" if rs["summary_exit_code"] == code else \
            f"; summary.json says exit code {rs['summary_exit_code']}"
    if not rs.get("finished"):
        return ("- run: the bag has no run_finished event: how the run ended is not recorded"
                + (f" (summary.json: exit code {code}, {rs.get('exit_meaning')})" if code is not None else ""))
    at = f"step {rs['steps']}{planned} (t = {rs['time_s']:.6g} s)"
    if rs.get("stopped_by_loop"):
        why = f"{rs['stop_event']}: {rs['reason']}" if rs.get("stop_event") else rs.get("exit_meaning", "")
        return (f"- run: **stopped by the loop at {at}**, {why}; exit code {code} ({rs.get('exit_name')}){agree}; "
                f"everything below ends there")
    if code:
        return f"- run: ended at {at} with exit code {code} ({rs.get('exit_meaning')}){agree}"
    return f"- run: complete, {at}, exit code 0{agree}"


def _loop_health_md(lh: dict[str, Any]) -> list[str]:
    """Round-trip percentiles and command statuses per actuator, missed deadlines, events."""
    md = ["## Loop health", "", "| actuator | p50 | p90 | p99 | max | ok | late | rejected | fallback | missing |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for act, e in lh["actuators"].items():
        rt = e.get("round_trip_s", {})
        sc = e.get("status_counts", {})
        ms = lambda v: "—" if v is None else f"{v * 1e3:.3g} ms"  # noqa: E731
        md.append(f"| {act} | {ms(rt.get('p50'))} | {ms(rt.get('p90'))} | {ms(rt.get('p99'))} | {ms(rt.get('max'))} | "
                  f"{sc.get('ok', '—')} | {sc.get('late', '—')} | {sc.get('rejected', '—')} | "
                  f"{sc.get('fallback', '—')} | {e.get('commands', {}).get('missing', '—')} |")
    if "deadline_missed" in lh:
        md.append(f"\nDeadline missed in {lh['deadline_missed']} cycle(s).")
    if lh["events"]:
        md += ["", "| time [s] | step | level | source | code | detail |", "|---|---|---|---|---|---|"]
        for ev in lh["events"][:200]:
            md.append(f"| {ev['time_s']:.6g} | {ev['step']} | {ev['level']} | {ev['source']} | {ev['code']} | {ev['detail']} |")
    md.append("")
    return md


def json_safe(x: Any) -> Any:
    """``x`` with numpy values as Python ones, NaN as null and +-Inf as "inf" / "-inf" (analysis.json)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return json_safe(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    if isinstance(x, complex):
        return [x.real, x.imag]
    if hasattr(x, "as_dict"):
        return json_safe(x.as_dict())
    return x


_UNITS = {"overshoot": "%", "peak_time": "s", "settling_time": "s", "steady_state": "m/m"}
_METRIC_WORDS = {"overshoot": "overshoot", "peak_time": "peak time", "settling_time": "5 % settling time",
                 "steady_state": "steady state"}


def model_md(model: dict[str, Any] | None, period: float | None) -> str:
    """What the model beside the recording is, and whether it is the run's loop or a reference."""
    if not model:
        return "Model: none (the run config has no vehicle to build it from)."
    rate = f" at {1.0 / period:g} Hz" if period else ""
    if model["exact"]:
        return (f"Model: the run's loop, {model['description']}: it is what the run simulated, apart from the "
                f"sampling of the laws{rate} (the run closes the loop once per control period).")
    return (f"Model: {model['description']}. It leaves out " + "; ".join(model["left_out"])
            + ": a **reference, not an exact prediction**.")


def _step_md(s: StepAnalysis, model: dict[str, Any] | None = None, period: float | None = None) -> list[str]:
    """The step response: the first magnet and car against the model over the recorded
    window (and every channel for M x N > 1)."""
    lay = s.layout
    md = ["## Step response", "",
          f"Step of {s.amplitude:g} m at {s.start_time:g} s ({s.source}); responses divided by the amplitude"
          + ("" if lay is None or lay.single else
             f"; each channel measured from the time its own input arrives (start_time + offset / speed, "
             f"speed {fmt(lay.speed, 'm/s')})")
          + f". The recording ends at {s.end_time:.4g} s, {s.end_time - s.start_time:.4g} s after the step: "
          "recorded and model are compared over that window (the model's metrics computed with the same "
          "definitions on the same window); the last column is the model's whole response.", "",
          model_md(model, period), ""]
    if lay is not None and not lay.single:
        first = s.channels["y_p"].label if "y_p" in s.channels else "—"
        md += [f"First magnet ({first}) and first car:", ""]
    md += ["| channel | metric | recorded | model, same window | deviation | model, complete response |",
           "|---|---|---|---|---|---|"]
    reasons: list[str] = []
    for name, cs in s.channels.items():
        if cs.measured is None:
            md.append(f"| {name} | — | no metrics: {cs.missing} | | | |")
            continue
        for key, unit in _UNITS.items():
            pc = getattr(cs.predicted_complete, key) if cs.predicted_complete else None
            if cs.available(key):
                md.append(f"| {name} | {_METRIC_WORDS[key]} | {fmt(getattr(cs.measured, key), unit)} | "
                          f"{fmt(getattr(cs.predicted, key) if cs.predicted else None, unit)} | "
                          f"{fmt(cs.deviation.get(key), unit)} | {fmt(pc, unit)} |")
            else:
                why = cs.not_available[key]
                if why not in reasons:
                    reasons.append(why)
                md.append(f"| {name} | {_METRIC_WORDS[key]} | n/a [{reasons.index(why) + 1}] | n/a | — | "
                          f"{fmt(pc, unit)} |")
        if "response_rms" in cs.deviation:
            md.append(f"| {name} | recorded − model, r.m.s. / max over the window | | | "
                      f"{cs.deviation['response_rms']:.3g} / {cs.deviation['response_max_abs']:.3g} | |")
    md.append("")
    if reasons:
        md += [f"[{k + 1}] not available: {why}." for k, why in enumerate(reasons)] + [""]
    if lay is None or lay.single:
        return md
    return md + _step_channels_md(s)


def _step_channels_md(s: StepAnalysis) -> list[str]:
    """M x N > 1: every channel's metrics (recorded / model over the same window), one table per car."""
    lay = s.layout
    md = ["### Every channel, grouped by car", "",
          "Each metric: recorded / model over the same window (n/a: the window cannot give it, see the Notes). "
          "Arrival: run time at which the channel's input arrives, with the recorded input's step in brackets "
          "(the first sample past half the step). Max deviation: max |recorded − model| over the window.", ""]
    header = ("| channel | arrival [s] | overshoot [%] | peak time [s] | settling time [s] | steady state [m/m] | "
              "max deviation |", "|---|---|---|---|---|---|---|")
    count = {k: len(s.all_channels(k)) for k in ("y_p", "air_gap", "y_s")}
    md += [f"Channels: {count['y_p']} magnets (y_p and air gap) and {count['y_s']} car(s) (y_s), every one listed.",
           ""]
    for i in range(lay.n_cars):
        mags = list(lay.magnets_of(i))
        md += [f"#### Car {i + 1} (magnets {mags[0]}–{mags[-1]}, offsets "
               f"{', '.join(f'{lay.offsets[j]:g}' for j in mags)} m)", "", *header]
        if i < len(s.cars) and "y_s" in s.cars[i]:
            md.append(_step_row("y_s", s.cars[i]["y_s"]))
        for name in ("y_p", "air_gap"):
            for j in mags:
                if j < len(s.magnets) and name in s.magnets[j]:
                    md.append(_step_row(name, s.magnets[j][name]))
        md.append("")
    return md


def _pair(cs, key: str) -> str:
    """'recorded / model' of one metric over the window, 'n/a' if the window cannot give it."""
    if not cs.available(key):
        return "n/a"
    a = getattr(cs.measured, key)
    b = getattr(cs.predicted, key) if cs.predicted is not None else None
    return f"{fmt(a)} / {fmt(b)}"


def _step_row(name: str, cs) -> str:
    """One channel's row of a car's table: arrival, metrics against the model, max deviation."""
    arr = f"{cs.arrival:.5g}" + (f" ({cs.input_arrival_measured:.5g})" if cs.input_arrival_measured is not None else "")
    if cs.measured is None:
        return f"| {name} {cs.label} | {arr} | no metrics: {cs.missing} | | | | |"
    dev = fmt(cs.deviation.get("response_max_abs"))
    return (f"| {name} {cs.label} | {arr} | {_pair(cs, 'overshoot')} | {_pair(cs, 'peak_time')} | "
            f"{_pair(cs, 'settling_time')} | {_pair(cs, 'steady_state')} | {dev} |")


def _psd_md(n: dict[str, Any]) -> list[str]:
    """Welch PSD, band r.m.s. against the model and ride comfort (a table per car for M > 1)."""
    per_car = n.get("body_acceleration_per_car") or ([n["body_acceleration"]] if n.get("body_acceleration") else [])
    if not per_car:
        missing = n.get("spectra_missing")
        return ["## Body acceleration and ride comfort", "", missing["text"][0].upper() + missing["text"][1:] + ".",
                ""] if missing else []
    ba = per_car[0]
    since = n.get("stationary_from_s") or 0.0
    md = ["## Body acceleration and ride comfort", "",
          f"Welch PSD of the car-body accelerometer{' of each car' if len(per_car) > 1 else ''}"
          + (f", t ≥ {since:.3g} s" if since else "") + f" ({ba['record_s']:.3g} s): {ba['segments']} segments of "
          f"{ba['nperseg']} samples at {ba['fs_hz']:g} Hz (Δf = {ba['resolution_hz']:.3g} Hz), {ba['dof']:.3g} degrees "
          f"of freedom, {100 * ba['confidence']:g} % chi-square band"
          + ("" if ba.get("body_mode_hz") is None else
             f"; body mode {ba['body_mode_hz']:.2f} Hz " + ("resolved" if ba["body_mode_resolved"] else
                                                           f"**not resolved** (lowest bin {ba['lowest_bin_hz']:.3g} Hz)"))
          + ".", ""]
    if len(per_car) == 1:
        return md + _comfort_table(ba) + [""]
    md += ["| car | r.m.s., time domain [g] | roughness-band r.m.s. recorded / model [g] | ratio | "
           "a_w, ISO 2631-1 W_k [m/s²] | comfort (ISO 2631-1) | Sperling W_z | limit |",
           "|---|---|---|---|---|---|---|---|"]
    for ba in per_car:
        b = ba.get("band_rms") or {}
        rc = ba.get("ride_comfort") or {}
        ratio = "—" if b.get("ratio") is None else f"{b['ratio']:.3f}"
        wz = "—" if rc.get("sperling_wz") is None else f"{rc['sperling_wz']:.3g} ({_words(rc.get('sperling'))})"
        md.append(f"| {ba['car'] + 1} | {ba['rms_g']:.3g} | "
                  f"{_num(b.get('measured_g'))} / {_num(b.get('model_g'))} | {ratio} | "
                  f"{_num(rc.get('a_w'))} | {_words(rc.get('comfort'))} | {wz} | "
                  f"{_limit_text(rc.get('limit'), named=False)} |")
    b = per_car[0].get("band_rms") or {}
    lim = (per_car[0].get("ride_comfort") or {}).get("limit")
    md += ["", "Bands: the time-domain r.m.s. is of the whole stationary record (mean removed, 0 to "
           f"{per_car[0]['fs_hz'] / 2:g} Hz)"
           + (f"; the roughness-band r.m.s. integrates the PSD over {b['band_hz'][0]:g}–{b['band_hz'][1]:g} Hz"
              if b else "") + "; a_w is the W_k-weighted r.m.s. of the PSD (ISO 2631-1 Annex A)"
           + (f"; limit curve: {lim['curve']}" if lim else "") + ".", ""]
    if any(ba.get("body_points") for ba in per_car):   # a pitch run: each car's centre and ends
        md += ["| car | body point | r.m.s., body_points.json [m/s²] | r.m.s., model, roughness band [m/s²] | "
               "recorded / model |", "|---|---|---|---|---|"]
        for ba in per_car:
            bp = ba.get("body_points") or {}
            for point, mod in (bp.get("model_m_s2") or {}).items():
                rec = bp["recorded_m_s2"].get(point)
                ratio = f"{rec / mod:.3f}" if rec is not None and mod else "—"
                md.append(f"| {ba['car'] + 1} | {point}{' end' if point != 'centre' else ''} | {_num(rec)} | "
                          f"{_num(mod)} | {ratio} |")
        md.append("")
    return md


def _num(v: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits ('—' for None)."""
    return "—" if v is None else f"{v:.{digits}g}"


def _words(v: Any) -> str:
    """A list of words as plain text ('not uncomfortable', 'a or b')."""
    if not v:
        return "—"
    return " or ".join(str(x) for x in v) if isinstance(v, (list, tuple)) else str(v)


def _limit_text(lim: dict[str, Any] | None, named: bool = True) -> str:
    """Whether the PSD stays below a limit curve, and its closest approach."""
    if not lim:
        return "—"
    name = f" {lim['curve']}" if named else ""
    if lim.get("passes"):
        return (f"passes{name} (at most {lim['worst_ratio']:.2g} × the limit, at "
                f"{lim['worst_frequency_hz']:.3g} Hz)")
    return f"exceeds{name}: up to {lim['worst_ratio']:.3g} × the limit, at {lim['worst_frequency_hz']:.3g} Hz"


def _body_point_rows(ba: dict[str, Any]) -> list[str]:
    """A pitch run: the r.m.s. acceleration at the body's centre and ends, the run's
    body_points.json (recorded, its whole stationary part) beside the model's (roughness band)."""
    bp = ba.get("body_points")
    if not bp:
        return []
    lo, hi = bp["band_hz"]
    rows = []
    for point in ("centre", "front", "rear"):
        rec, mod = bp["recorded_m_s2"].get(point), bp["model_m_s2"].get(point)
        ratio = f" (recorded / model {rec / mod:.3f})" if rec is not None and mod else ""
        rows.append(f"| r.m.s. acceleration at the body's {point}{' end' if point != 'centre' else ''} | "
                    f"recorded: body_points.json, its PSD's bins; model: {lo:g}–{hi:g} Hz | "
                    f"{_num(rec)} m/s² | {_num(mod)} m/s²{ratio} |")
    return rows


def _comfort_table(ba: dict[str, Any]) -> list[str]:
    """One car: every r.m.s. figure with its band or weighting, recorded and model, and ride comfort."""
    from maglev_sim.constants import STANDARD_GRAVITY as G0

    rows = ["| quantity | band / weighting | recorded | model |", "|---|---|---|---|",
            f"| r.m.s. acceleration, time domain | the whole stationary record, mean removed (0–{ba['fs_hz'] / 2:g} Hz) "
            f"| {ba['rms_g']:.3g} g ({ba['rms_m_s2']:.3g} m/s²) | — |"]
    b = ba.get("band_rms")
    if b:
        inside = ba.get("model_inside_band_fraction")
        rows.append(f"| r.m.s. acceleration, roughness band | PSD integrated over {b['band_hz'][0]:g}–{b['band_hz'][1]:g} Hz "
                    f"| {b['measured_g']:.3g} g | {b['model_g']:.3g} g (recorded / model "
                    + ("—" if b.get("ratio") is None else f"{b['ratio']:.3f}")
                    + (f"; the model inside the {100 * ba['confidence']:g} % band at {100 * inside:.0f} % of its bins"
                       if inside is not None else "") + ") |")
    rows += _body_point_rows(ba)
    rc = ba.get("ride_comfort")
    if rc:
        lo, hi = ba.get("lowest_bin_hz"), ba["fs_hz"] / 2
        rows += [f"| a_rms, unweighted | PSD integrated over its bins, {lo:.3g}–{hi:g} Hz | {rc['a_rms']:.3g} m/s² "
                 f"({rc['a_rms'] / G0:.3g} g) | — |",
                 f"| a_w, weighted | ISO 2631-1 W_k (Annex A; band-limited 0.4–100 Hz) | "
                 f"{rc['a_w']:.3g} m/s² | — |",
                 f"| comfort | ISO 2631-1 Annex C.2.3, from a_w | {_words(rc.get('comfort'))} | — |",
                 f"| Sperling ride index W_z, vertical | Sperling's F(f), 0.5–30 Hz | {rc['sperling_wz']:.3g}: "
                 f"{_words(rc.get('sperling'))} | — |"]
        if rc.get("limit"):
            rows.append(f"| limit curve | {rc['limit']['curve']} | {_limit_text(rc['limit'], named=False)} | — |")
    return rows


def _fr_md(n: dict[str, Any]) -> list[str]:
    """H1 against the model G in the coherent band, per output channel."""
    chans = n.get("frequency_response_channels") or []
    if not chans:
        return []
    md = ["## Frequency response (H1 estimate vs model)", "",
          f"| output | input | coherent band (γ² > {COHERENCE_MIN:g}) | median |H1/G − 1| | max |H1/G − 1| |",
          "|---|---|---|---|---|"]
    single = len(chans) <= 2 and all(e["index"] == 0 for e in chans)
    for e in chans:
        cb = e.get("coherent_band")
        name = e["channel"] if single else f"{e['channel']} {e['label']}"
        if cb:
            md.append(f"| {name} | {e['input']} | {cb['f_min_hz']:.3g}–{cb['f_max_hz']:.3g} Hz ({cb['bins']} bins) | "
                      f"{cb['median_rel_error']:.3g} | {cb['max_rel_error']:.3g} |")
        else:
            md.append(f"| {name} | {e['input']} | none | — | — |")
    md.append("")
    return md


def _guideway_md(gw: dict[str, Any], figs: list[tuple[str, str]]) -> list[str]:
    """The "Guideway" section: the beams, the critical speed, the static reference, the span
    table, the vehicle on the beams and the guideway figures."""
    alpha = gw.get("speed_ratio")
    b = gw["beam"]
    sr = gw["static_reference"]
    md = ["## Guideway", "",
          f"{gw['n_spans']} {'simply supported spans' if gw['kind'] == 'single_span' else 'spans of two-span continuous beams'}"
          f" of L = {gw['span_length_m']:g} m (EI {b['bending_stiffness']:.4g} N m², m {b['mass_per_length']:.4g} kg/m, "
          f"ζ {b['modal_damping']:g}, {b['n_modes']} modes per beam), {gw['coupling']} "
          + ("(the beams carry the vehicle's constant weights only)" if gw["coupling"] == "uncoupled" else
             "(the beams carry the magnets' dynamic forces)") + ".",
          "",
          f"- f_1 = {gw['fundamental_frequency_hz']:.4g} Hz, critical speed v_c = 2 f_1 L = "
          f"{gw['critical_speed_m_s']:.4g} m/s; speed {fmt(gw.get('speed_m_s'), 'm/s')} (from the recorded front "
          f"position), **v/v_c = {fmt(alpha)}**",
          f"- static weight {gw['total_weight_n']:.4g} N on {len(gw['static_weights_n'])} magnet(s), "
          f"(m_p + m_s/N) g0 each" + (f"; at a midspan {sr['whole_weight_at_midspan_formula']} = "
                                       f"{mm(-sr['whole_weight_at_midspan_m'])} mm"
                                       if len(gw["static_weights_n"]) == 1 else ""),
          "- static reference: " + sr["method"] + "; amplification = max |recorded midspan deflection| / "
          "max |static midspan deflection| per span",
          ]
    sm = gw.get("static_modal_series") or {}
    ratios = [e["ratio"] for e in sm.get("at_static_peak", []) if e.get("ratio") is not None]
    if ratios:
        md.append(f"- the run's {sm['n_modes']}-mode series gives {value_range(ratios, '')} of the exact static value "
                  f"(truncation; the recorded deflections carry it)")
    ref = gw.get("moving_force_reference")
    if ref:
        md.append("- moving-force reference: " + ref["method"] + "; " + ref["meaning"]
                  + (f": max relative deviation {ref['max_relative_deviation']:.3g}"
                     if ref.get("max_relative_deviation") is not None else ""))
    md.append("")
    md += _guideway_spans_md(gw)
    md += _guideway_study_md(gw)
    md += _guideway_vehicle_md(gw)
    md.append("")
    for title, name in figs:
        md += [f"![{title}]({name})", ""]
    return md


def _guideway_study_md(gw: dict[str, Any]) -> list[str]:
    """Section 2.5's normalisation per span (Figs. 3-5): Y_g = max |w| / y_m on the span and with
    the free vibration after it, xi_v at the maximum on the span, the acceleration ratios."""
    st = gw.get("study_normalisation")
    if not st:
        return []
    spans = st["spans"]
    shown = shown_spans(len(spans), GUIDEWAY_TABLE_ROWS, GUIDEWAY_TABLE_ROWS // 2)
    md = ["", f"Section 2.5's normalisation: y_m = {st['y_m_formula']} = {mm(st['y_m_m'])} mm "
              f"({st['y_m_over_pl3_48ei']:.4f} × P L³/48EI); accelerations by ω_1² y_m = "
              f"{st['acceleration_reference_m_s2']:.4g} m/s² (first magnet, first car, while the front magnet is "
              "on the span). *On the span*: while a magnet is on it; *with free vibration*: also after the last "
              "magnet left it.", "",
          "| span | Y_g on the span | ξ_v at its max | Y_g with free vibration | max \\|ÿ_p\\|/ω_1² y_m | "
          "max \\|ÿ_s\\|/ω_1² y_m |", "|---|---|---|---|---|---|"]
    for k, i in enumerate(shown):
        if k and shown[k - 1] != i - 1:
            md.append(f"| … {i - shown[k - 1] - 1} more | | | | | |")
        r = spans[i]
        md.append(f"| {i + 1} | {fmt(r.get('y_g_on_span'))} | {fmt(r.get('xi_v_at_max_on_span'))} | "
                  f"{fmt(r.get('y_g_with_free_vibration'))} | {fmt(r.get('magnet_acceleration_ratio'))} | "
                  f"{fmt(r.get('body_acceleration_ratio'))} |")
    return md


def _guideway_spans_md(gw: dict[str, Any]) -> list[str]:
    """The midspan deflection per span (every span up to GUIDEWAY_TABLE_ROWS, else the first
    and the last half of that) and the amplification over the spans."""
    ref = gw.get("moving_force_reference")
    spans = gw["spans"]
    ref_spans = {e["span"]: e for e in (ref or {}).get("spans", [])}
    shown = shown_spans(len(spans), GUIDEWAY_TABLE_ROWS, GUIDEWAY_TABLE_ROWS // 2)
    md = ["Midspan deflection per span (up positive; x_f: front magnet's position, ξ = (x_f − span start)/L):", "",
          "| span | max \\|w\\| [mm] | at x_f [m] (ξ) | static max \\|w\\| [mm] (ξ) | amplification (with free "
          "vibration) | amplification on the span | moving-force amplification | max upward [mm] | "
          "max \\|w\\| after the train [mm] |",
          "|---|---|---|---|---|---|---|---|---|"]
    for k, i in enumerate(shown):
        if k and shown[k - 1] != i - 1:
            md.append(f"| … {i - shown[k - 1] - 1} more | | | | | | | | |")
        e = spans[i]
        r = ref_spans.get(i, {})
        if not e.get("reached", True):
            md.append(f"| {i + 1} | not reached | — | {mm(e['static_max_abs_m'])} ({e['static_peak_xi']:.3g}) | "
                      f"— | — | — | — | — |")
            continue
        at = "—" if e.get("peak_front_position_m") is None else \
            f"{e['peak_front_position_m']:.4g} ({e['peak_xi']:.3g})"
        if not e.get("crossed", True):
            at += " (partly crossed)"
        md.append(f"| {i + 1} | {mm(e.get('max_abs_m'))} | {at} | {mm(e['static_max_abs_m'])} "
                  f"({e['static_peak_xi']:.3g}) | {fmt(e.get('amplification'))} | {fmt(e.get('amplification_on_span'))} | "
                  f"{fmt(r.get('amplification'))} | "
                  f"{mm(e.get('max_m'))} | {mm(e.get('free_vibration_max_abs_m'))} |")
    amp = gw.get("amplification")
    gone, partly = gw.get("spans_not_reached") or [], gw.get("spans_partly_crossed") or []
    if amp:
        n = len(amp.get("over_spans") or spans)
        md += ["", f"Amplification on the one span the vehicle reached: {amp['max']:.4g}." if n == 1 else
               f"Amplification over the {n} spans the vehicle reached: {amp['min']:.4g} … {amp['max']:.4g} "
               f"(mean {amp['mean']:.4g}, largest on span {amp['span_of_max'] + 1})."]
    if gone:
        md.append(f"Not reached (no magnet got onto them before the recording ends): {len(gone)} span(s), "
                  f"{_spans_text(gone)}; left out of the amplification.")
    if partly:
        md.append(f"Partly crossed (the recording ends with a magnet still on them): {_spans_text(partly)}; their "
                  f"largest deflection may still have been to come (a lower bound).")
    return md


def _spans_text(spans: list[int]) -> str:
    """'span 2', 'spans 2–4' or 'spans 2, 5, 7' (1-based)."""
    k = [i + 1 for i in spans]
    if len(k) == 1:
        return f"span {k[0]}"
    if k == list(range(k[0], k[-1] + 1)):
        return f"spans {k[0]}–{k[-1]}"
    return "spans " + ", ".join(str(x) for x in k)


def _guideway_vehicle_md(gw: dict[str, Any]) -> list[str]:
    """The deflection under the magnets against the static one; the vehicle's air gaps and
    body accelerations during the run."""
    md: list[str] = []
    if gw.get("under_magnets"):
        md += ["", "Deflection under the magnets (`beam_deflection`; static: the train's weights at rest, the "
               "magnet at the worst position of a beam):", "",
               "| magnet | max \\|w\\| [mm] | at its position [m] | static max \\|w\\| [mm] | ratio |", "|---|---|---|---|---|"]
        for m in gw["under_magnets"]:
            md.append(f"| {m['label']} ([{m['magnet']}]) | {mm(m['max_abs_m'])} | {m['peak_position_m']:.4g} | "
                      f"{mm(m['static_max_abs_m'])} | {fmt(m.get('amplification'))} |")
    veh = gw.get("vehicle") or {}
    if veh.get("magnets") or veh.get("cars"):
        parts = [f"{m['label']} min air gap {mm(m['min_air_gap_m'])} mm at {m['at_s']:.4g} s"
                 for m in veh.get("magnets", [])]
        parts += [f"{c['label']} max |body acceleration| {c['max_abs_body_acceleration_m_s2']:.4g} m/s² "
                  f"({c['max_abs_body_acceleration_g']:.3g} g)" for c in veh.get("cars", [])]
        low = ""
        if veh.get("touched_down"):
            low = (f" **A magnet touched the guideway**: the lowest air gap is {mm(veh['min_air_gap_all_m'])} mm "
                   f"(magnet {veh['min_air_gap_magnet']}, at {veh['min_air_gap_at_s']:.4g} s).")
        elif veh.get("below_limit"):
            low = (f" **The air gap fell below the limit {mm(veh.get('min_air_gap_limit_m'))} mm** (lowest "
                   f"{mm(veh['min_air_gap_all_m'])} mm, magnet {veh['min_air_gap_magnet']}, at "
                   f"{veh['min_air_gap_at_s']:.4g} s).")
        src = f" Air gaps from {veh['air_gap_source']}." if veh.get("air_gap_source") else ""
        md += ["", "Vehicle during the run: " + "; ".join(parts) + "." + low + src]
    return md


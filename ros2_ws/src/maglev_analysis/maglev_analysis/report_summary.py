"""The terminal summary of a run's analysis (``summary_lines``): what run_graph.py,
simulate.py and analyze_bag.py print after a run."""
from __future__ import annotations

from typing import Any

from .report_format import fmt, mm, steady_md, value_range
from .run_analysis import RunAnalysis


def summary_lines(result: RunAnalysis) -> list[str]:
    """Short terminal summary."""
    n = result.numbers
    cfg = result.bag.run_config or {}
    lay = result.layout
    consist = f", {lay.n_cars} car(s) x {lay.magnets_per_car} magnet(s)" if lay and not lay.single else ""
    lines = [f"run {result.bag.path}: design {cfg.get('design', '?')}, scenario "
             f"{(cfg.get('scenario') or {}).get('kind', '?')}{consist}, "
             f"{sum(len(t) for t in result.bag.topics.values())} messages"
             + ("" if result.bag.complete else " (INCOMPLETE bag)")]
    window = n["bag"].get("window")
    if window:
        end = "end" if window["end_s"] is None else f"{window['end_s']:.6g} s"
        lines.append(f"  analysed window {window['start_s']:.6g} s to {end} of {window['bag_start_s']:.6g}-"
                     f"{window['bag_end_s']:.6g} s ({'--window' if window.get('chosen') == 'given' else 'default for a long bag'})")
    if result.step:
        lines += _step_summary(result)
    lines += _body_acceleration_summary(n)
    gw = n.get("guideway")
    if gw:
        lines.extend(_guideway_summary(gw))
    rs = n.get("run_status") or {}
    if rs.get("steady"):
        lines.append("  " + steady_md(rs["steady"])[2:])
    if rs.get("stopped_by_loop"):
        lines.append(f"  the loop stopped the run at step {rs['steps']} (t = {rs['time_s']:.6g} s): "
                     f"{rs.get('stop_event') or rs.get('exit_name')}, exit code {rs['exit_code']}")
    lines += _loop_health_summary(n.get("loop_health", {}))
    for w in result.bag.warnings:
        lines.append(f"  WARNING: {w}")
    return lines


def _metric(cs, key: str, unit: str) -> str:
    """'recorded (model over the same window)', or 'n/a (model, complete: ...)' when the
    recorded window cannot give the metric."""
    pc = getattr(cs.predicted_complete, key) if cs.predicted_complete else None
    if cs.measured is None or not cs.available(key):
        return f"n/a (model, complete response: {fmt(pc, unit)})"
    p = getattr(cs.predicted, key) if cs.predicted else None
    return f"{fmt(getattr(cs.measured, key), unit)} (model {fmt(p, unit)})"


def _step_summary(result: RunAnalysis) -> list[str]:
    """Overshoot and settling time of the first magnet and car against the model over the
    recorded window, and (M x N > 1) their range over every channel."""
    lay = result.layout
    lines = []
    for name, cs in result.step.channels.items():
        where = f" ({cs.label})" if lay and not lay.single else ""
        if cs.measured is None:
            lines.append(f"  step {name:8s} no metrics: {cs.missing}{where}")
            continue
        lines.append(f"  step {name:8s} overshoot {_metric(cs, 'overshoot', '%')}, "
                     f"settling {_metric(cs, 'settling_time', 's')}{where}")
    if lay and not lay.single:
        for name in ("y_p", "air_gap", "y_s"):
            chans = result.step.all_channels(name)
            if len(chans) > 1:
                what = "cars" if name == "y_s" else "magnets"
                have = [c for c in chans if c.measured is not None]
                dev = [c.deviation.get("response_max_abs") for c in have]
                gone = len(chans) - len(have)
                lines.append(f"    all {len(chans)} {what} {name}"
                             + (f" ({gone} without metrics, see the report)" if gone else "")
                             + ": overshoot "
                             + value_range([c.measured.overshoot for c in have if c.available("overshoot")], "%")
                             + ", settling "
                             + value_range([c.measured.settling_time for c in have if c.available("settling_time")],
                                           "s")
                             + f", max |recorded - model| {value_range(dev, '')}")
    return lines


def _body_acceleration_summary(n: dict[str, Any]) -> list[str]:
    """Body-acceleration r.m.s. (each with its band, against the model in the roughness
    band) and ride comfort per car, in plain words and units."""
    lines = []
    per_car = n.get("body_acceleration_per_car") or ([n["body_acceleration"]] if n.get("body_acceleration") else [])
    if not per_car and n.get("spectra_missing"):
        lines.append(f"  {n['spectra_missing']['text']}")
    for ba in per_car:
        who = f" car {ba['car'] + 1}" if len(per_car) > 1 else ""
        line = f"  body acceleration{who} r.m.s. {ba['rms_g']:.3g} g (time domain, 0–{ba['fs_hz'] / 2:g} Hz)"
        if ba.get("band_rms"):
            b = ba["band_rms"]
            line += (f"; {b['band_hz'][0]:g}–{b['band_hz'][1]:g} Hz {b['measured_g']:.3g} g, "
                     f"recorded / model {fmt(b['ratio'])}")
        lines.append(line)
        rc = ba.get("ride_comfort")
        if rc:
            comfort = " or ".join(rc.get("comfort") or []) or "—"
            lines.append(f"  ride comfort{who}: a_w {rc['a_w']:.3g} m/s² (ISO 2631-1 W_k): {comfort}; "
                         f"a_rms {rc['a_rms']:.3g} m/s² (unweighted, {ba['lowest_bin_hz']:.3g}–{ba['fs_hz'] / 2:g} Hz); "
                         f"Sperling W_z {rc['sperling_wz']:.3g} ({rc.get('sperling')})")
    return lines


def _loop_health_summary(lh: dict[str, Any]) -> list[str]:
    """Round trip and command statuses per actuator; the number of events and the first."""
    lines = []
    for act, e in lh.get("actuators", {}).items():
        rt = e.get("round_trip_s")
        if rt and rt.get("count"):
            sc = e.get("status_counts", {})
            lines.append(f"  {act:9s} round trip p50 {rt['p50'] * 1e3:.3g} ms, p99 {rt['p99'] * 1e3:.3g} ms, "
                         f"max {rt['max'] * 1e3:.3g} ms; late {sc.get('late', 0)}, rejected "
                         f"{sc.get('rejected', 0)}, fallback {sc.get('fallback', 0)}, missing "
                         f"{e.get('commands', {}).get('missing', 0)}")
    if lh.get("events"):
        lines.append(f"  {len(lh['events'])} event(s), first: {lh['events'][0]['code']} at "
                     f"{lh['events'][0]['time_s']:.4g} s")
    return lines


def _guideway_summary(gw: dict[str, Any]) -> list[str]:
    amp = gw.get("amplification") or {}
    spans = gw.get("spans") or []
    top = max((s for s in spans if s.get("max_abs_m") is not None), key=lambda s: s["max_abs_m"], default=None)
    alpha = gw.get("speed_ratio")
    line = (f"  guideway {gw['kind']} ({gw['coupling']}), {gw['n_spans']} span(s), v/v_c "
            f"{fmt(alpha)} (v_c {gw['critical_speed_m_s']:.4g} m/s): max |midspan| "
            f"{mm(top['max_abs_m']) if top else '—'} mm"
            + (f" (span {top['span'] + 1})" if top and len(spans) > 1 else "")
            + f", static {mm(gw.get('static_max_abs_midspan_m'))} mm, amplification "
            + (value_range([s.get("amplification") for s in spans], "") if amp else "—"))
    ref = gw.get("moving_force_reference") or {}
    if gw.get("coupling") == "uncoupled" and ref.get("max_relative_deviation") is not None:
        line += f"; recorded vs moving-force reference {ref['max_relative_deviation']:.2g} (relative)"
    lines = [line]
    veh = gw.get("vehicle") or {}
    if gw.get("spans_not_reached"):
        lines.append(f"  guideway: {len(gw['spans_not_reached'])} of {gw['n_spans']} span(s) not reached (left out "
                     f"of the amplification)")
    if veh.get("touched_down"):
        lines.append(f"  guideway: a magnet touched the guideway: lowest air gap {mm(veh['min_air_gap_all_m'])} mm "
                     f"(magnet {veh['min_air_gap_magnet']}) at {veh['min_air_gap_at_s']:.4g} s")
    elif veh.get("below_limit"):
        lines.append(f"  guideway: min air gap {mm(veh['min_air_gap_all_m'])} mm (magnet "
                     f"{veh['min_air_gap_magnet']}) is below the limit {mm(veh.get('min_air_gap_limit_m'))} mm")
    return lines

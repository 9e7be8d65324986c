"""What the study writes besides the figures: ``guideway_study.json`` (every number) and
``summary.md`` (the statements against the recomputation, tables, checks)."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from .configs import StudyGrid
from .metrics import PSD_F_MAX
from .references import TWO_SPAN_MODES, table1_beam


def _json_ready(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_ready(v) for k, v in obj.items() if not str(k).startswith("_")}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _strip_spectra(psd: dict[str, Any], every: int = 1) -> dict[str, Any]:
    """PSD results for the JSON: spectra up to PSD_F_MAX only."""
    out = {}
    for k, v in psd.items():
        if isinstance(v, dict) and "cars" in v:
            cars = []
            for car in v["cars"]:
                c = dict(car)
                m = c["f"] <= PSD_F_MAX
                mw = c["f_whole"] <= PSD_F_MAX
                c["f"], c["psd_g2"] = c["f"][m][::every], c["psd_g2"][m][::every]
                c["f_whole"], c["psd_whole_g2"] = c["f_whole"][mw][::every], c["psd_whole_g2"][mw][::every]
                cars.append(c)
            out[k] = {**v, "cars": cars}
        elif isinstance(v, dict):
            out[k] = _strip_spectra(v, every)
        else:
            out[k] = v
    return out


def write_json(path: Path, result: dict[str, Any], meta: dict[str, Any]) -> None:
    data = {k: v for k, v in result.items() if k != "_plot"}
    if "psd" in result:
        data["psd"] = _strip_spectra(result["psd"])
    data["meta"] = meta
    path.write_text(json.dumps(_json_ready(data), indent=1), encoding="utf-8")


def _fmt(x: float, d: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{d}f}"


def write_cases_summary(path: Path, result: dict[str, Any], meta: dict[str, Any]) -> None:
    """summary.md of a study run by case: the cases, Fig. 5's maxima (and the exact steady
    state), Fig. 7's sags; the statements need the whole study and are not judged."""
    c = result["cases"]
    lines = ["# Section 2.5 by case", "",
             f"Figures {', '.join(map(str, c['figures']))}; control rate {c['rate_hz']:g} Hz; modes "
             f"{c['modes'] or 'the defaults (5 per span, 10 per two-span beam)'}; steady state: {c['steady']}"
             + (f" (lead-in {c['lead_in_s']:g} s)" if c["steady"] == "lead-in" else
                f" (the fixed point, beside the plant's lead-in of {c['lead_in_s']:g} s)")
             + f"; {meta['points']} points ({meta['ran']} run, {meta['reused']} reused). The statements need "
             "the whole study and are not judged here.", ""]
    two = result.get("two_dof")
    if two:
        sw = two["sweeps"]
        lines += ["## Fig. 5: max Y_g (steady state: the last span / beam)", "",
                  "| v/v_c | single uncoupled | single coupled | two-span uncoupled | two-span coupled |",
                  "|---|---|---|---|---|"]
        for i, a in enumerate(sw["alphas"]):
            lines.append(f"| {a:g} | " + " | ".join(_fmt(sw[k][i]["steady"]["max_yg"]) for k in
                                                    ("single_span/uncoupled", "single_span/coupled",
                                                     "two_span/uncoupled", "two_span/coupled")) + " |")
        ex = two.get("steady_exact")
        if ex:
            lines += ["", f"Exact repetitive state ({ex['method']}, {ex['rate_hz']:g} Hz); cross-check: "
                      f"{ex['cross_check']}. Max Y_g with the free vibration after the span (the lead-in "
                      "sweeps' measure) and on the span:", "",
                      "| case | v/v_c | plant exact | residual | plant lead-in | lead-in − exact (rel.) "
                      "| model exact | plant − model (rel.) | on the span: plant / model |",
                      "|---|---|---|---|---|---|---|---|---|"]
            for case, rows in ex["rows"].items():
                for r in rows:
                    m, d = r.get("model"), r.get("plant_minus_model")
                    lines.append(f"| {case} | {r['alpha']:g} | {r['max_yg_exact']:.5f} | {r['residual']:.1e} | "
                                 f"{r['max_yg_plant_lead_in']:.5f} | {r['lead_in_relative_difference']:+.2e} | "
                                 + (f"{m['max_yg']:.5f} | {d['max_yg']:+.2e} | "
                                    f"{r['plant']['max_yg_on_span']:.5f} / {m['max_yg_on_span']:.5f} |" if m else
                                    "n/a | n/a | n/a |"))
    mag = result.get("magnets")
    if mag:
        lines += ["", "## Fig. 7: max midspan sag [mm] over speed, one car", "",
                  "| v [m/s] | " + " | ".join(f"N = {n}" for n in mag["sweep"]) + " |",
                  "|---" * (1 + len(mag["sweep"])) + "|"]
        for i, v in enumerate(mag["speeds"]):
            lines.append(f"| {v:g} | " + " | ".join(_fmt(1e3 * mag["sweep"][n][i]["max_sag_m"], 2)
                                                    for n in mag["sweep"]) + " |")
    lines += refine_lines(result)
    lines += ["", "All numbers: `guideway_study.json`."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def refine_lines(result: dict[str, Any]) -> list[str]:
    """summary.md's table of the refined Fig. 5 / Fig. 7 maxima (nothing without refinement)."""
    ref = result.get("refinement") or {}
    if not ref.get("enabled"):
        return []
    lines = ["", "## Figs. 5 and 7 refined", "",
             f"Each curve's maximum refined after the grid ({ref['method']}), at most "
             f"{ref['max_points_per_curve']} added points a curve; Fig. 5 to {ref['fig5']['tolerance']:g} in v/v_c "
             f"(limits {', '.join(f'{x:g}' for x in ref['fig5']['limits'])}), Fig. 7 to "
             f"{ref['fig7']['tolerance']:g} m/s (limits {', '.join(f'{x:g}' for x in ref['fig7']['limits'])} m/s: "
             f"{ref['fig7']['limits_why']}); {ref['points_added']} points added in {ref['time_s']:.0f} s.", "",
             "| figure | curve | max | at | coarse best | bracket | points added | tolerance met |",
             "|---|---|---|---|---|---|---|---|"]
    for fig, unit, scale, d in (("fig5", "v/v_c", 1.0, 4), ("fig7", "m/s", 1e3, 2)):
        for name, r in ref[fig]["curves"].items():
            label = name if fig == "fig5" else f"N = {name} (sag [mm])"
            if r.get("value") is None:
                lines.append(f"| {fig[3:]} | {label} | {r.get('status')} | | | | {r.get('points_added', 0)} | no |")
                continue
            lo, hi = r["bracket"]
            ext = r.get("extension") or {}
            lines.append(f"| {fig[3:]} | {label} | {scale * r['value']:.{d}f} | {unit} {r['position']:.4f} | "
                         f"{scale * r['coarse_best']:.{d}f} | [{lo:g}, {hi:g}]"
                         + (f" (the axis extended: {', '.join(f'{x:g}' for x in ext['extended'])}; {ext['stopped']})"
                            if ext.get("extended") else "")
                         + ((f" (at the edge: {ext['stopped']})" if ext and not ext.get("extended") else
                             " (at the edge)") if r.get("bracket_at_grid_edge") else "")
                         + f" | {r['points_added']} | {'yes' if r['tolerance_met'] else 'no: ' + r['status']} |")
    return lines


def write_summary(path: Path, result: dict[str, Any], grid: StudyGrid, meta: dict[str, Any],
                  figures: list[Path]) -> None:
    """summary.md: the run, the statements against the recomputation, the tables and checks."""
    lines = _intro_lines(result, grid, meta)
    lines += _two_dof_lines(result, grid)
    lines += _magnet_lines(result)
    lines += _car_lines(result, grid)
    lines += _psd_lines(result, grid)
    lines += refine_lines(result)
    lines += ["", "## Figures", ""] + [f"* `{p.name}`" for p in figures]
    lines += ["", "All numbers: `guideway_study.json`."]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _intro_lines(result: dict[str, Any], grid: StudyGrid, meta: dict[str, Any]) -> list[str]:
    """The run (mode, points, times, backend), the units, the statements' table."""
    two = result["two_dof"]
    lines = [
        "# The study's Section 2.5, Figs. 3-17, recomputed with the plant",
        "",
        f"Mode: **{grid.name}**; {meta['points']} numeric-path runs (and {meta['refine_points']} the refinement added), "
        f"{meta['steps']} steps; wall time "
        f"**{meta['wall_time']:.0f} s** ({meta['run_time']:.0f} s for the runs, of which {meta['refine_time']:.0f} s "
        f"the refinement's {meta['refine_points']} added points, {meta['analysis_time']:.0f} s "
        f"checks/analysis, {meta['figure_time']:.0f} s figures), CPU time of this process {meta['cpu_time']:.0f} s, "
        f"on {meta['machine']} (load average at the start {meta['load_start']}, at the end {meta['load_end']}). "
        f"The points ran through the parameter sweep (`maglev_sweeps`, {meta['backend']}): {meta['ran']} run "
        f"now ({meta['points_run_time']:.0f} s of point compute, summed over the workers), {meta['reused']} reused "
        f"from `{Path(meta['sweep_dir']).name}/points.jsonl`.",
        "",
        "Every simulated number comes from `maglev_numeric.simulate.simulate` (the plant, beams and loop of the "
        "graph; scenario `crossing`, design `tr06_passive`). Speed sweeps and the Table 1 runs use a "
        f"{grid.sweep_rate:.0f} Hz control rate, the Figs. 3-4 time histories {grid.history_rate:.0f} Hz"
        + (" (rate check below)." if grid.rate_check else "."),
        f"Steady state: a window starts {grid.settle_time} s of crossing after the whole train is on the spans; "
        "the 2-DOF maxima are those of the last span (single) / last two-span beam, and the change from the "
        "previous span/beam is recorded as `steady_residual` in the JSON.",
        "",
        "**Units.** Y_g = w_mid / y_m with y_m = 2 (m_p + m_s) g / (m L omega_1^2) "
        f"= {1e3 * abs(two['y_m']):.3f} mm (sag positive). The study's acceleration ratio ydd / y_m has the unit "
        "1/s^2; we plot the dimensionless ydd / (omega_1^2 |y_m|) "
        f"(omega_1^2 = {two['omega_1'] ** 2:.1f} s^-2), which for (m_p + m_s)/(m L) = 0.5 is exactly ydd / g. "
        "Accelerations are the plant's accelerometer channel: the mean over each control period.",
        "",
        "## The study's statements against the recomputation",
        "",
        "| figure statement (study) | ours | verdict | why |",
        "|---|---|---|---|",
    ]
    for r in result["statements"]:
        lines.append(f"| {r['study']} | {r['ours']} | **{r['verdict']}** | {r['why']} |")
    return lines


def _two_dof_lines(result: dict[str, Any], grid: StudyGrid) -> list[str]:
    """Figs. 3-5: the vehicle's parameters, the sweep table, residuals, air gaps, the checks."""
    two = result["two_dof"]
    lines: list[str] = []
    lines += ["", "## The 2-DOF vehicle (Figs. 3-5)", "",
              "Per-car parameters from Table 1's beam (m L = "
              f"{table1_beam().mass_per_length * table1_beam().span_length:.0f} kg, omega_1 = {two['omega_1']:.3f} rad/s, "
              f"v_c = {two['critical_speed']:.1f} m/s), zeta_n = 2 %, 5 modes single span, {TWO_SPAN_MODES} per "
              "two-span beam:", "",
              "| parameter | value |", "|---|---|"]
    for k, v in two["vehicle_parameters"].items():
        lines.append(f"| {k} | {v:.5g} |")
    lines += ["", "Recomputed ratios: " + ", ".join(f"{k} = {v:.4f}" for k, v in two["ratios"].items()), "",
              "| v/v_c | single unc. max Y_g | single cpl. | single cpl. 1st span | two-span unc. xi 0.5 / 1.5 "
              "| two-span cpl. xi 0.5 / 1.5 | single unc. Ydd_p / Ydd_s | single cpl. Ydd_p / Ydd_s |",
              "|---|---|---|---|---|---|---|---|"]
    sw = two["sweeps"]
    for i, a in enumerate(sw["alphas"]):
        su, sc = sw["single_span/uncoupled"][i], sw["single_span/coupled"][i]
        tu, tc = sw["two_span/uncoupled"][i], sw["two_span/coupled"][i]
        lines.append(f"| {a:.2f} | {_fmt(su['steady']['max_yg'])} | {_fmt(sc['steady']['max_yg'])} | "
                     f"{_fmt(sc['first']['max_yg'])} | {_fmt(tu['steady']['max_yg_xi0.5'])} / "
                     f"{_fmt(tu['steady']['max_yg_xi1.5'])} | {_fmt(tc['steady']['max_yg_xi0.5'])} / "
                     f"{_fmt(tc['steady']['max_yg_xi1.5'])} | {_fmt(su['steady']['max_yp_acc'])} / "
                     f"{_fmt(su['steady']['max_ys_acc'])} | {_fmt(sc['steady']['max_yp_acc'])} / "
                     f"{_fmt(sc['steady']['max_ys_acc'])} |")
    res_max = max(r["steady_residual"]["max_yg"] for k in sw if k != "alphas" for r in sw[k])
    lines += ["", f"Largest steady-state residual of max Y_g (last vs previous span/beam): {res_max:.3f}.", ""]
    gaps = []
    for k in sw:
        if k == "alphas":
            continue
        low = [a for a, r in zip(sw["alphas"], sw[k]) if r["touchdown_steps"] > 0]
        gmin = min(r["min_air_gap"] for r in sw[k])
        gaps.append(f"{k.replace('_', ' ')}: smallest gap {1e3 * gmin:.1f} mm"
                    + (f", negative at v/v_c = {', '.join(f'{a:.2f}' for a in low)}" if low else ""))
    lines += ["Air gap (the plant's nominal 10 mm; the study's 2-DOF model has none, so every study run is made "
              "with `touchdown: continue`, the plant's default would stop it): " + "; ".join(gaps) + ". The magnet "
              "of this nondimensional vehicle (f_p = 16.6 Hz, zeta_p 10 %) does not follow a 10-20 mm beam "
              "deflection within an EMS gap.", "", "Checks:", ""]
    lib = two["check_library_uncoupled"]
    lines.append(f"* uncoupled plant ({grid.sweep_rate:.0f} Hz) vs `moving_force_response` (library, Fryba-checked, "
                 f"h = 1 ms): largest |diff| of max Y_g {lib['single_span']['max_abs_deviation']:.1e} (single, at "
                 f"v/v_c = {lib['single_span']['at_alpha']}), {lib['two_span']['max_abs_deviation']:.1e} (two-span, at "
                 f"{lib['two_span']['at_alpha']}); the plant's peak is sampled every control period and its load "
                 "positions are per period: at 1 kHz the two agree to about 1e-4.")
    for c in two["check_ode_coupled"]:
        lines.append(f"* coupled plant ({c['plant_rate_hz']:.0f} Hz) vs an independent DOP853 solution of the moving "
                     f"2-DOF oscillator, v/v_c = {c['alpha']}: per-span max Y_g "
                     + ", ".join(f"{a:.4f}/{b:.4f}" for a, b in zip(c["plant_yg"], c["ode_yg"]))
                     + f" (plant/ODE), largest |diff| {c['max_abs_deviation']:.1e}.")
    fe = two["frozen_eigen"]
    lines.append("* frozen-position eigenvalues of vehicle + span (lowest mode): " + ", ".join(
        f"load at xi = {xi}: {m[0]['frequency_hz']:.2f} Hz, zeta {m[0]['damping']:.3f} (v/L equal at v/v_c = "
        f"{m[0]['alpha_span_passing']:.3f})" for xi, m in fe.items()) + ".")
    if "check_rate" in two:
        cr = two["check_rate"]
        lines.append(f"* control-rate check at v/v_c = {cr['alpha']} (coupled, single span), {grid.sweep_rate:.0f} Hz "
                     "vs 1 kHz: " + ", ".join(f"{k} {100 * v:+.2f} %" for k, v in cr["relative"].items()) + ".")
    return lines


def _magnet_lines(result: dict[str, Any]) -> list[str]:
    """Figs. 6-9: one car with N magnets; the smallest air gap of the Table 1 runs."""
    lines: list[str] = []
    mag = result["magnets"]
    lines += ["", "## One car with N magnets (Figs. 6-9)", "",
              f"Car weight W = {mag['car_weight']:.0f} N (kept for every N), W L^3 / 48 EI = "
              f"{1e3 * mag['static_point_sag']:.2f} mm.", "",
              "| N | quasi-static max sag [mm] | max sag at 100 m/s [mm] | ratio to W L^3/48EI | steady pk-pk body [g] "
              "| whole-crossing pk-pk [g] |", "|---|---|---|---|---|---|"]
    for n, r in mag["steady"].items():
        lines.append(f"| {n} | {1e3 * mag['quasi_static'][n]:.2f} | {1e3 * r['max_sag_m']:.2f} | "
                     f"{r['max_sag_ratio']:.3f} | {r['pkpk_steady_max_g']:.4f} | {max(r['pkpk_whole_g']):.4f} |")
    lines += ["", "Fig. 7, max sag [mm] over speed:", "",
              "| v [m/s] | " + " | ".join(f"N = {n}" for n in mag["sweep"]) + " |",
              "|---" * (1 + len(mag["sweep"])) + "|"]
    for i, v in enumerate(mag["speeds"]):
        lines.append(f"| {v:.0f} | " + " | ".join(f"{1e3 * mag['sweep'][n][i]['max_sag_m']:.2f}"
                                                 for n in mag["sweep"]) + " |")
    t1_gap = min([r["min_air_gap"] for r in mag["steady"].values()]
                 + [r["min_air_gap"] for rows in mag["sweep"].values() for r in rows]
                 + [r["min_air_gap"] for rows in result["cars"]["sweep"].values() for r in rows])
    lines += ["", f"Smallest air gap of all Table 1 runs (nominal 10 mm): {1e3 * t1_gap:.2f} mm."]
    return lines


def _car_lines(result: dict[str, Any], grid: StudyGrid) -> list[str]:
    """Figs. 10-14: M cars, the intercar stiffness, the diagnosis and rate-check runs."""
    lines: list[str] = []
    cars = result["cars"]
    lines += ["", "## M cars x 8 magnets (Figs. 10-14)", "",
              "| cars | v [m/s] | max sag [mm] | steady pk-pk per car [g] | whole-crossing pk-pk per car [g] |",
              "|---|---|---|---|---|"]
    for c, rows in cars["sweep"].items():
        for v, r in zip(cars["speeds"][c], rows):
            lines.append(f"| {c} | {v:.0f} | {1e3 * r['max_sag_m']:.2f} | "
                         + "/".join(f"{x:.4f}" for x in r["pkpk_steady_g"]) + " | "
                         + "/".join(f"{x:.4f}" for x in r["pkpk_whole_g"]) + " |")
    inter = result["intercar"]
    lines += ["", "Fig. 14, two cars at 100 m/s:", "",
              "| k_v [N/m] | steady pk-pk front/rear [g] | whole crossing front/rear [g] | body modes on a rigid "
              "guideway [Hz] |", "|---|---|---|---|"]
    for kv, r in sorted(inter["runs"].items(), key=lambda kv: float(kv[0])):
        lines.append(f"| {float(kv):.3g}{' (Table 1, corrected)' if float(kv) == inter['default_kv'] else ''} | "
                     + "/".join(f"{x:.4f}" for x in r["pkpk_steady_g"]) + " | "
                     + "/".join(f"{x:.4f}" for x in r["pkpk_whole_g"]) + " | "
                     + ", ".join(f"{m['frequency_hz']:.3f} (zeta {m['damping']:.2f})" for m in r["body_modes_rigid"])
                     + " |")
    if "diagnosis" in inter:
        d = inter["diagnosis"]
        lines.append("")
        lines.append("Diagnosis (uncoupled beams, so the cars interact only through where their weights sit): "
                     f"1 car {d['diag/1car/uncoupled']['pkpk_steady_max_g']:.4f} g; 2 cars with k_v = 0: "
                     + "/".join(f"{x:.4f}" for x in d["diag/2cars/kv0/uncoupled"]["pkpk_steady_g"]) + " g.")
    if "check_rate" in inter:
        cr = inter["check_rate"]
        lines.append("")
        lines.append(f"Control-rate check (1 car x 8 at 100 m/s): max sag {1e3 * cr['rate_1000']['max_sag_m']:.3f} mm "
                     f"at 1 kHz vs {1e3 * cr[f'rate_{grid.sweep_rate:.0f}']['max_sag_m']:.3f} mm; steady pk-pk "
                     f"{cr['rate_1000']['pkpk_steady_max_g']:.4f} g vs "
                     f"{cr[f'rate_{grid.sweep_rate:.0f}']['pkpk_steady_max_g']:.4f} g.")
    return lines


def _psd_lines(result: dict[str, Any], grid: StudyGrid) -> list[str]:
    """Figs. 15-17: a_w, the band and raw-PSD checks, the span-passing lines per run."""
    lines: list[str] = []
    psd = result["psd"]
    lines += ["", "## Ride comfort (Figs. 15-17)", "",
              "No UTACV curve is shipped (its numbers are not in the study; docs/design-toolkit.md): the PSDs are "
              f"drawn against the EXAMPLE curve `{psd['limit_curve']}` and judged with ISO 2631-1 W_k (a_w). The "
              "steady-state spectra are lines at the span-passing harmonics k v/L; a line's height in g^2/Hz is its "
              "mean square divided by the resolution (one Hann segment over the record, resolution "
              f"{psd['by_cars'][str(grid.cars[0])]['resolution_hz']:.3f} Hz), so only a_w and the line r.m.s. are "
              "resolution-free.", "",
              "The band check compares each one-third-octave band's mean square with the curve's level times the "
              "band width (the curve is defined as one band alone reaching a_w = 0.315 m/s^2), which a line passes "
              "or fails at any resolution.", "",
              "| run | car | a_w steady [m/s^2] | band check (worst band / allowance at [Hz]) | raw PSD below curve "
              "(worst ratio at [Hz]) | lines k=1..4 [mg rms] | a_w whole crossing |",
              "|---|---|---|---|---|---|---|"]

    def psd_rows(label, r):
        for i, car in enumerate(r["cars"]):
            lim, band = car["limit"], car["limit_bands"]
            lines.append(f"| {label} | {i + 1} | {car['a_w']:.4f} | {'passes' if band['passes'] else 'FAILS'} "
                         f"({band['worst_ratio']:.2g} at {band['worst_band_hz']:.2f}) | {lim['passes']} "
                         f"({lim['worst_ratio']:.2g} at {lim['worst_frequency_hz']:.2f}) | "
                         + ", ".join(f"{1e3 * x:.2f}" for x in car["lines_rms_g"][:4]) + f" | {car['a_w_whole']:.4f} |")
    for c, r in psd["by_cars"].items():
        psd_rows(f"{c} car(s), 100 m/s", r)
    for tag, c in (("one_car", 1), ("two_cars", 2)):
        for v, r in psd[tag].items():
            if float(v) != grid.reference_speed:
                psd_rows(f"{c} car(s), {v} m/s", r)
    return lines

"""The design toolkit's gain sweeps (Figs. 48-53) in the time domain, through the sweep.

``maglev_control.design_report`` computes the sweeps of the lag-lead gain K and the skyhook
damping c_sky on the LTI closed loop (python-control: step responses, body-acceleration
PSD under the roughness spectrum). This module runs the same gains through the numeric
loop (``maglev_sweeps.run_sweep``: Dask workers, resumable in ``OUT/time_domain/``,
failures recorded) on two scenarios each, the guideway step and the random roughness, and
sets the sweep's metrics beside the LTI numbers:

- step (1 mm, ``STEP_DURATION`` = 6 s): overshoot, peak time and 5 % settling time of y_p and y_s per
  unit step (``maglev_sweeps.metrics``: the loop's state arrays, ``maglev_sim.step_metrics``),
  against ``maglev_control.designs.step_metrics_of`` of the LTI loop;
- roughness (A, v of the study or the script's --roughness / --speed; default 30 s, seed
  0): the body-acceleration r.m.s. in the roughness band 0.1-50 Hz (``body_band_rms_g``,
  Welch PSD of the stationary part) and the ISO 2631-1 a_w, against the LTI PSD integrated
  over the same band (and its a_w over that band).

Where both apply they agree to ``TOLERANCE`` (the loop is sampled at 1 kHz with a Tustin
lag-lead and a rectangular velocity integrator; the PSD is one seeded 27 s record):
tests/test_study_sweeps.py checks it. The package order is kept: maglev_control stays
free of the sweeps and studies; scripts/design.py calls this module and hands its section
to ``design_report.run``.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from maglev_bringup.graph_config import RunConfig
from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sweeps.axes import Axis
from maglev_sweeps.execution import SweepOutcome, run_sweep
from maglev_sweeps.points import Point, build_points

DESIGN = "active_primary_semiactive_secondary"
SWEEP_DIR = "time_domain"
PARAMETERS = ("primary_gain", "skyhook_damping")
SCENARIOS = ("step", "roughness")
#: [s] step runs: long enough for the lightest skyhook (c_sky = 3e4, t_s 1.5 s) to settle, so
#: that the steady state (the mean of the record's tail) is the final value
STEP_DURATION = 6.0
STEP_SIGNALS = ("y_p", "y_s")

#: how closely the numeric loop (1 kHz) reproduces the LTI sweep: absolute for the overshoot
#: [percentage points] and times [s], relative for the r.m.s. values
TOLERANCE = {"overshoot_pp": 0.3, "peak_time_s": 0.003, "settling_time_s": 0.003, "settling_time_rel": 0.01,
             "band_rms_rel": 0.05, "a_w_rel": 0.05}


def sweep_values(parameter: str) -> tuple[float, ...]:
    from maglev_control.designs import PRIMARY_SWEEP_GAINS, SKYHOOK_SWEEP_DAMPINGS

    return {"primary_gain": PRIMARY_SWEEP_GAINS, "skyhook_damping": SKYHOOK_SWEEP_DAMPINGS}[parameter]


def base_run(speed: float | None = None, amplitude: float | None = None, **overrides: Any) -> dict[str, Any]:
    """The base run of the time-domain sweeps: design 4, ideal actuators and sensors,
    the study's roughness (or the given v [m/s], A [m]); each scenario's default duration."""
    base = {"design": DESIGN, "record": False, "speed": speed, "roughness": amplitude, "duration": None}
    base.update(overrides)
    return base


def build_design_points(base: dict[str, Any], parameters: Sequence[str] = PARAMETERS,
                        scenarios: Sequence[str] = SCENARIOS, values: dict[str, Sequence[float]] | None = None
                        ) -> tuple[list[Point], list[Axis]]:
    """Points: for each swept parameter, its values x the scenarios (the other gain at the
    design's value). Returns (points, axes) for run_sweep."""
    points: list[Point] = []
    for name in parameters:
        vals = tuple((values or {}).get(name) or sweep_values(name))
        for scenario in scenarios:
            b = dict(base)
            if scenario == "step" and b.get("duration") is None:
                b["duration"] = STEP_DURATION
            for p in build_points(b, [Axis("scenario", (scenario,)), Axis(name, vals)]):
                p.index = len(points)
                points.append(p)
    axes = [Axis("scenario", tuple(scenarios))] + [Axis(n, tuple((values or {}).get(n) or sweep_values(n)))
                                                   for n in parameters]
    return points, axes


def run_time_domain(out: str | Path, speed: float | None = None, amplitude: float | None = None,
                    workers: int | None = None, scheduler: str | None = None, retry_failed: bool = False,
                    progress: bool = True, base_overrides: dict[str, Any] | None = None,
                    values: dict[str, Sequence[float]] | None = None, **kwargs: Any) -> SweepOutcome:
    """Run the time-domain gain sweeps into ``out`` (``OUT/time_domain/`` from scripts/design.py)."""
    base = base_run(speed, amplitude, **(base_overrides or {}))
    points, axes = build_design_points(base, values=values)
    return run_sweep(points, out, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
                     progress=progress, axes=axes, base=base, figures="none", limit_curve=None, **kwargs)


def lti_band(design, roughness, f_lo: float | None = None, f_hi: float | None = None, n: int = 4000
             ) -> dict[str, float]:
    """The LTI body acceleration over the roughness band: r.m.s. [g] of the PSD integrated
    over f_lo..f_hi (default 0.1-50 Hz, the band the roughness input has) and the ISO 2631-1
    a_w [m/s^2] of that band."""
    from maglev_control.designs import body_acceleration_psd
    from maglev_sim.ride_comfort import evaluate_ride_comfort
    from maglev_sim.roughness import DEFAULT_F_MAX_HZ, DEFAULT_F_MIN_HZ

    f = np.geomspace(f_lo or DEFAULT_F_MIN_HZ, f_hi or DEFAULT_F_MAX_HZ, n)
    psd_si = body_acceleration_psd(design, f, roughness, unit="si")
    return {"band_rms_g": math.sqrt(float(np.trapezoid(psd_si, f))) / G0,
            "a_w_m_s2": evaluate_ride_comfort(f, psd_si).a_w}


def compare(outcome: SweepOutcome, study=None, speed: float | None = None, amplitude: float | None = None
            ) -> dict[str, Any]:
    """The time-domain rows beside the LTI numbers per gain, the differences and the verdict
    against TOLERANCE (JSON-able)."""
    from maglev_control.design_report import roughness_of
    from maglev_control.designs import gain_sweep, step_metrics_of
    from maglev_sim.parameters import load_study_parameters

    study = study if study is not None else load_study_parameters()
    rough = roughness_of(study, speed, amplitude)
    by = {(r["scenario"], p, r.get(p)): r for r in outcome.rows for p in PARAMETERS if r.get(p) is not None}
    out: dict[str, Any] = {"tolerance": TOLERANCE, "design": DESIGN, "sweep_dir": str(outcome.out),
                           "backend": outcome.backend, "ran": outcome.ran, "skipped": outcome.skipped,
                           "elapsed_s": outcome.elapsed, "roughness": rough.as_dict(), "sweeps": {}}
    worst_ok = True
    for name in PARAMETERS:
        values = sorted({v for (sc, p, v) in by if p == name})
        designs = gain_sweep(name, values, study=study)
        rows = []
        for v, d in zip(values, designs):
            e: dict[str, Any] = {name: v, "title": d.title, "checks": {}}
            step_row = by.get(("step", name, v))
            rough_row = by.get(("roughness", name, v))
            lti_step = step_metrics_of(d)
            e["lti"] = {s: lti_step[s].as_dict() for s in STEP_SIGNALS}
            e["lti"].update(lti_band(d, rough))
            e["time_domain"] = {}
            if step_row is not None and step_row["status"] == "ok":
                for s in STEP_SIGNALS:
                    td = {m: step_row[f"step_{s}_{m}"] for m in ("overshoot", "peak_time", "settling_time",
                                                                   "steady_state")}
                    e["time_domain"][s] = td
                    li = e["lti"][s]
                    e["checks"][f"{s}_overshoot_pp"] = _check(td["overshoot"] - li["overshoot"],
                                                             TOLERANCE["overshoot_pp"])
                    e["checks"][f"{s}_peak_time_s"] = _check(td["peak_time"] - li["peak_time"],
                                                            TOLERANCE["peak_time_s"])
                    e["checks"][f"{s}_settling_time_s"] = _check(
                        td["settling_time"] - li["settling_time"],
                        max(TOLERANCE["settling_time_s"], TOLERANCE["settling_time_rel"] * li["settling_time"]))
            elif step_row is not None:
                e["time_domain"]["step_error"] = step_row["error"]
                e["checks"]["step_run"] = {"difference": None, "tolerance": None, "ok": False}
            if rough_row is not None and rough_row["status"] == "ok":
                e["time_domain"]["band_rms_g"] = rough_row["body_band_rms_g"]
                e["time_domain"]["a_w_m_s2"] = rough_row["a_w_m_s2"]
                for key, col, tol in (("band_rms_rel", "band_rms_g", "band_rms_rel"),
                                      ("a_w_rel", "a_w_m_s2", "a_w_rel")):
                    e["checks"][key] = _check(e["time_domain"][col] / e["lti"][col] - 1.0, TOLERANCE[tol])
            elif rough_row is not None:
                e["time_domain"]["roughness_error"] = rough_row["error"]
                e["checks"]["roughness_run"] = {"difference": None, "tolerance": None, "ok": False}
            e["agree"] = all(c["ok"] for c in e["checks"].values())
            worst_ok &= e["agree"]
            rows.append(e)
        out["sweeps"][name] = rows
    out["agree"] = worst_ok
    return out


def _check(diff: float, tol: float) -> dict[str, Any]:
    ok = diff is not None and math.isfinite(diff) and abs(diff) <= tol
    return {"difference": diff, "tolerance": tol, "ok": bool(ok)}


def format_comparison(cmp: dict[str, Any]) -> str:
    """The comparison as text (appended to the design report's tables)."""
    t = cmp["tolerance"]
    L = ["", "Gain sweeps in the time domain (numeric loop, 1 kHz, through maglev_sweeps: "
         f"{cmp['ran']} point(s) run, {cmp['skipped']} reused from {cmp['sweep_dir']}) against the LTI loop",
         f"  tolerance: overshoot {t['overshoot_pp']} pp, peak time {1e3 * t['peak_time_s']:.0f} ms, settling "
         f"max({1e3 * t['settling_time_s']:.0f} ms, {100 * t['settling_time_rel']:.0f} %), band r.m.s. and a_w "
         f"{100 * t['band_rms_rel']:.0f} %",
         f"  {'gain':<22}{'y_p Mp % LTI/loop':>20}{'y_p ts s LTI/loop':>22}{'y_s Mp % LTI/loop':>20}"
         f"{'y_s ts s LTI/loop':>22}{'rms mg LTI/loop':>18}{'a_w LTI/loop':>16}  agree"]

    def pair(e, sig, key, fmt, scale=1.0):
        td = e["time_domain"].get(sig) if sig else e["time_domain"]
        li = e["lti"][sig] if sig else e["lti"]
        if not isinstance(td, dict) or td.get(key) is None:
            return f"{format(scale * li[key], fmt)}/-"
        return f"{format(scale * li[key], fmt)}/{format(scale * td[key], fmt)}"
    for name, title in (("primary_gain", "K sweep (Figs. 48-50)"), ("skyhook_damping", "c_sky sweep (Figs. 51-53)")):
        L.append(f"  {title}")
        for e in cmp["sweeps"].get(name, []):
            L.append(f"  {e['title']:<22}{pair(e, 'y_p', 'overshoot', '.2f'):>20}"
                     f"{pair(e, 'y_p', 'settling_time', '.4f'):>22}{pair(e, 'y_s', 'overshoot', '.2f'):>20}"
                     f"{pair(e, 'y_s', 'settling_time', '.4f'):>22}{pair(e, None, 'band_rms_g', '.2f', 1e3):>18}"
                     f"{pair(e, None, 'a_w_m_s2', '.3f'):>16}  {'yes' if e['agree'] else 'NO'}")
    L.append(f"  all within tolerance: {'yes' if cmp['agree'] else 'NO'}")
    return "\n".join(L)


def write_figure(out_dir: Path, cmp: dict[str, Any]) -> Path:
    """sweep_time_domain.png: LTI (lines) and numeric loop (markers) over each gain."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for row, name in enumerate(PARAMETERS):
        es = cmp["sweeps"].get(name, [])
        x = [e[name] for e in es]
        for col, (sig, key, label, scale) in enumerate((("y_p", "overshoot", "y_p overshoot [%]", 1.0),
                                                        ("y_s", "overshoot", "y_s overshoot [%]", 1.0),
                                                        (None, "band_rms_g", "body r.m.s. 0.1-50 Hz [mg]", 1e3))):
            ax = axes[row, col]
            li = [scale * (e["lti"][sig][key] if sig else e["lti"][key]) for e in es]
            td = [scale * ((e["time_domain"].get(sig) or {}).get(key, np.nan) if sig
                           else e["time_domain"].get(key, np.nan)) for e in es]
            ax.plot(x, li, "-", label="LTI (python-control)")
            ax.plot(x, [np.nan if v is None else v for v in td], "o", label="numeric loop (sweep)")
            ax.set_xlabel(name + (" K [N/m]" if name == "primary_gain" else " c_sky [N s/m]"))
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("Gain sweeps: LTI loop against the time-domain numeric loop")
    fig.tight_layout()
    path = out_dir / "sweep_time_domain.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_config_of(point: Point) -> RunConfig:
    """The RunConfig of a design-sweep point (for direct runs in tests)."""
    return RunConfig.from_mapping(point.config)

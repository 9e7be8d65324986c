"""Section 3 of the study, recomputed: numbers (JSON), tables (text) and figures (PNG).

``run(out_dir, ...)`` is what scripts/design.py calls. ``compute`` returns a JSON-able
dict; ``format_tables`` turns it into the side-by-side text; ``write_figures`` draws the
PNGs (matplotlib, Agg backend). No rclpy.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable, Sequence

import control
import numpy as np

from maglev_sim.parameters import RoughnessParameters, StudyParameters, load_study_parameters
from maglev_sim.ride_comfort import G0, LimitCurve, evaluate_ride_comfort, example_limit_curve_path

from . import study_tables as st
from .designs import (DESIGN_NAMES, Design, all_designs, body_acceleration_psd, closed_loop_eigenvalues,
                      design_closed_loop, design_model_eigenvalues, gain_sweep, passive_adjustment_candidates,
                      primary_root_locus, skyhook_root_locus, step_metrics_of, transfer_functions)

F_GRID_HZ = np.geomspace(0.1, 200.0, 2000)  # PSD / Bode grid [Hz]: 0.4 % steps, W_k band covered
STEP_T_FINAL = 3.0  # s, plots


def _rel(ours: float | None, theirs: float | None) -> float | None:
    if ours is None or theirs is None or theirs == 0:
        return None
    return 100.0 * (ours - theirs) / abs(theirs)


def _match_table3(name: str, model_eigs: list[dict], coupled: list[dict]) -> list[dict]:
    rows = []
    for susp, re_, im_, f_, z_ in st.TABLE3[name]:
        lam = complex(re_, im_)

        def nearest(eigs):
            cand = [e for e in eigs if e["suspension"] == susp] or eigs
            return min(cand, key=lambda e: abs(complex(e["real"], e["imag"]) - lam))
        m, c = nearest(model_eigs), nearest(coupled)
        rows.append({
            "suspension": susp, "study": {"real": re_, "imag": im_, "frequency_hz": f_, "damping_ratio": z_},
            "design_model": m, "coupled": c,
            "design_model_deviation_pct": 100.0 * abs(complex(m["real"], m["imag"]) - lam) / abs(lam),
            "coupled_deviation_pct": 100.0 * abs(complex(c["real"], c["imag"]) - lam) / abs(lam),
        })
    return rows


def _step_compare(name: str, metrics: dict) -> dict:
    out = {}
    for sig, table in st.STEP_TABLES.items():
        mp, tp, ts = table[name]
        m = metrics[sig]
        out[sig] = {
            "study": {"overshoot": mp, "peak_time": tp, "settling_time": ts},
            "ours": m.as_dict(),
            "overshoot_diff_pp": m.overshoot - mp,
            "peak_time_dev_pct": _rel(m.peak_time, tp),
            "settling_time_dev_pct": _rel(m.settling_time, ts),
        }
    return out


def _sweep(parameter: str, study: StudyParameters, roughness: RoughnessParameters,
           limit: LimitCurve | None) -> list[dict]:
    rows = []
    for d in gain_sweep(parameter, study=study):
        m = step_metrics_of(d)
        psd = body_acceleration_psd(d, F_GRID_HZ, roughness, unit="si")
        rc = evaluate_ride_comfort(F_GRID_HZ, psd, limit)
        rows.append({"name": d.name, "title": d.title,
                     "primary_gain": d.primary.gain, "skyhook_damping": d.secondary.skyhook_damping,
                     "step": {k: v.as_dict() for k, v in m.items()},
                     "closed_loop_eigenvalues": closed_loop_eigenvalues(d),
                     "ride_comfort": rc.as_dict()})
    return rows


def roughness_of(study: StudyParameters, speed: float | None = None, amplitude: float | None = None):
    """The study's guideway roughness with v [m/s] and A [m] overridden where given."""
    rough = study.roughness
    if speed is not None:
        rough = rough.replace(speed=speed)
    if amplitude is not None:
        rough = rough.replace(amplitude=amplitude)
    return rough


def compute(study: StudyParameters | None = None, speed: float | None = None,
            amplitude: float | None = None, limit: LimitCurve | None = None) -> dict[str, Any]:
    """Every number of the report as a JSON-able dict.

    Args:
        speed, amplitude: override v [m/s] and A [m] of the study's roughness.
        limit: PSD limit curve for the verdicts (None: none).
    """
    study = study if study is not None else load_study_parameters()
    rough = roughness_of(study, speed, amplitude)
    designs = all_designs(study)
    data: dict[str, Any] = {
        "source": "Cai, Chen & Rote, Dynamics and Controls in Maglev Systems, ANL-92/43 (1992), Sec. 3",
        "study_parameters": study.as_dict(),
        "roughness": rough.as_dict(),
        "g0_m_s2": G0,
        "limit_curve": None if limit is None else {"name": limit.name, "source": limit.source},
        "tolerances": st.TOLERANCE,
        "designs": {},
    }
    cands = passive_adjustment_candidates(study.vehicle, study.passive_adjustment_poles)
    data["passive_adjustment"] = {
        "target_poles": [[p.real, p.imag] for p in study.passive_adjustment_poles],
        "chosen": designs[1].vehicle.as_dict(),
        "candidates": [c.as_dict() for c in cands],
        "rule": "positive solution closest to TR06 (sum of squared log ratios); the other keeps no stiff primary",
    }
    for d in designs:
        metrics = step_metrics_of(d)
        model_eigs, coupled = design_model_eigenvalues(d), closed_loop_eigenvalues(d)
        psd = body_acceleration_psd(d, F_GRID_HZ, rough, unit="si")
        rc = evaluate_ride_comfort(F_GRID_HZ, psd, limit)
        k = int(np.argmax(psd))
        data["designs"][d.name] = {
            "title": d.title,
            "vehicle": d.vehicle.as_dict(),
            "primary": None if d.primary is None else d.primary.as_dict(),
            "secondary": None if d.secondary is None else d.secondary.as_dict(),
            "design_model_eigenvalues": model_eigs,
            "closed_loop_eigenvalues": coupled,
            "table3": _match_table3(d.name, model_eigs, coupled),
            "step": _step_compare(d.name, metrics),
            "ride_comfort": rc.as_dict(),
            "psd_peak": {"f_hz": float(F_GRID_HZ[k]), "g2_per_hz": float(psd[k] / G0**2)},
        }
    data["sweeps"] = {"primary_gain": _sweep("primary_gain", study, rough, limit),
                      "skyhook_damping": _sweep("skyhook_damping", study, rough, limit)}
    d4 = designs[3]
    data["root_loci"] = {
        "primary_design_model": primary_root_locus(d4, model="design").as_dict(),
        "primary_coupled": primary_root_locus(d4, model="coupled").as_dict(),
        "skyhook_design_model": skyhook_root_locus(d4, model="design").as_dict(),
        "skyhook_coupled": skyhook_root_locus(d4, model="coupled").as_dict(),
    }
    data["psd_g2_per_hz"] = {"f_hz": F_GRID_HZ.tolist(),
                        **{d.name: body_acceleration_psd(d, F_GRID_HZ, rough).tolist() for d in designs}}
    return data


# ------------------------------------------------------------------------------ text
def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "-" if x is None else format(x, spec)


def _fmt_pct(x: float | None) -> str:
    return "-" if x is None else f"{x:+.1f}%"


def format_tables(data: dict[str, Any]) -> str:
    """Tables 3, 4, 5 side by side with the study, passive parameters, ride comfort."""
    L: list[str] = []
    r = data["roughness"]
    L.append("Table 3 - eigenvalues [1/s]; 'design model' = the per-suspension models the study used,")
    L.append("          'coupled' = full 2-DOF closed loop; dev = |lambda - lambda_study| / |lambda_study|")
    L.append(f"{'design':<37}{'susp':<10}{'study':>18}{'design model':>19}{'dev':>7}"
             f"{'f Hz':>7}{'zeta':>6}{'coupled':>19}{'dev':>7}")
    for name in DESIGN_NAMES:
        for row in data["designs"][name]["table3"]:
            s, m, c = row["study"], row["design_model"], row["coupled"]
            L.append(f"{name:<37}{row['suspension']:<10}{s['real']:>9.3f}{s['imag']:>+8.3f}j "
                     f"{m['real']:>9.3f}{m['imag']:>+8.3f}j {row['design_model_deviation_pct']:>5.2f}%"
                     f"{m['frequency_hz']:>7.2f}{m['damping_ratio']:>6.2f}"
                     f"{c['real']:>10.3f}{c['imag']:>+8.3f}j {row['coupled_deviation_pct']:>5.2f}%")
    for sig, title in (("y_p", "Table 4 - unit step of y_p (primary)"), ("y_s", "Table 5 - unit step of y_s (secondary)")):
        L.append("")
        L.append(f"{title}; metrics relative to the final value y(inf)")
        L.append(f"{'design':<37}{'Mp % study/ours (pp)':>26}{'tp s study/ours (dev)':>28}"
                 f"{'ts s study/ours (dev)':>28}{'y(inf)':>8}")
        for name in DESIGN_NAMES:
            c = data["designs"][name]["step"][sig]
            s, o = c["study"], c["ours"]
            L.append(f"{name:<37}{s['overshoot']:>8.1f} {o['overshoot']:>7.2f} ({c['overshoot_diff_pp']:+5.2f})"
                     f"{_fmt(s['peak_time']):>9} {_fmt(o['peak_time'], '.4f'):>7} {_fmt_pct(c['peak_time_dev_pct']):>8}"
                     f"{_fmt(s['settling_time']):>11} {o['settling_time']:>7.4f} {_fmt_pct(c['settling_time_dev_pct']):>8}"
                     f"{o['steady_state']:>8.3f}")
    pa = data["passive_adjustment"]
    L.append("")
    L.append("Passive adjustment (solved; the study does not print them), TR06 in brackets:")
    tr = data["designs"]["tr06_passive"]["vehicle"]
    for key, unit in (("primary_damping", "N s/m"), ("secondary_damping", "N s/m"),
                      ("primary_stiffness", "N/m"), ("secondary_stiffness", "N/m")):
        L.append(f"  {key:<20} {pa['chosen'][key]:.5g} {unit}   [{tr[key]:.4g}]")
    others = [c for c in pa["candidates"] if c != pa["chosen"]]
    for c in others:
        L.append("  other positive root (rejected: soft primary, modes swapped): "
                 + ", ".join(f"{k}={c[k]:.4g}" for k in ("primary_damping", "secondary_damping",
                                                          "primary_stiffness", "secondary_stiffness")))
    L.append("")
    L.append(f"Ride comfort, roughness A = {r['amplitude']:.3g} m, v = {r['speed']:.4g} m/s "
             f"(PSD one-sided, 0.1-200 Hz)")
    lim = data.get("limit_curve")
    L.append(f"{'design':<37}{'a_rms':>8}{'a_w':>8}  {'ISO 2631-1 Annex C':<42}{'W_z':>6}  "
             f"{'PSD peak g^2/Hz @ Hz':<22}{'limit verdict' if lim else ''}")
    for name in DESIGN_NAMES:
        d = data["designs"][name]
        rc, pk = d["ride_comfort"], d["psd_peak"]
        verdict = ""
        if rc["limit"] is not None:
            v = rc["limit"]
            verdict = ("passes" if v["passes"] else "EXCEEDS") + \
                f" (worst {v['worst_ratio']:.2f}x at {v['worst_frequency_hz']:.2f} Hz)"
        L.append(f"{name:<37}{rc['a_rms']:>8.3f}{rc['a_w']:>8.3f}  {' / '.join(rc['comfort']):<42}"
                 f"{rc['sperling_wz']:>6.2f}  {pk['g2_per_hz']:.3e} @ {pk['f_hz']:<6.2f}   {verdict}")
    L.append("  a_rms, a_w in m/s^2 (a_w: ISO 2631-1 W_k weighting); W_z: Sperling (1/3-octave, 0.5-30 Hz)")
    if lim:
        L.append(f"  limit curve: {lim['name']}")
    for key, title in (("primary_gain", "Sweep of K (c_sky = design), Figs. 48-50"),
                       ("skyhook_damping", "Sweep of c_sky (K = design), Figs. 51-53")):
        L.append("")
        L.append(title)
        for row in data["sweeps"][key]:
            yp, ys, rc = row["step"]["y_p"], row["step"]["y_s"], row["ride_comfort"]
            L.append(f"  {row['title']:<22} y_p Mp {yp['overshoot']:6.2f}% ts {yp['settling_time']:.4f} s | "
                     f"y_s Mp {ys['overshoot']:6.2f}% ts {ys['settling_time']:.4f} s | a_w {rc['a_w']:.3f} m/s^2")
    return "\n".join(L)


# --------------------------------------------------------------------------- figures
def _step(d: Design, out: str, t: np.ndarray) -> np.ndarray:
    cl = design_closed_loop(d)
    from .designs import CLOSED_LOOP_OUTPUTS
    return np.squeeze(control.step_response(cl[CLOSED_LOOP_OUTPUTS.index(out), 0], T=t).outputs)


def write_figures(out_dir: Path, study: StudyParameters, data: dict[str, Any],
                  limit: LimitCurve | None) -> list[Path]:
    """Draw the PNGs into ``out_dir``; returns the paths."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rough = RoughnessParameters.from_mapping(data["roughness"])
    designs = all_designs(study)
    t = np.linspace(0.0, STEP_T_FINAL, 6001)
    f = F_GRID_HZ
    w = 2 * math.pi * f
    paths: list[Path] = []

    def save(fig, name):
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    # step responses (Figs. 20-21, 25-26, 35-36, 44-45)
    fig, axes = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    for d in designs:
        for ax, sig in zip(axes, ("y_p", "y_s")):
            ax.plot(t, _step(d, sig, t), label=d.title)
    for ax, sig in zip(axes, ("y_p", "y_s")):
        ax.set_ylabel(f"{sig} [m] per 1 m step of y_i")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[1].set_xlabel("t [s]")
    fig.suptitle("Unit-step responses (Tables 4, 5)")
    save(fig, "step_responses.png")

    # Bode of Gp, Gs
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    for d in designs:
        for col, g in enumerate(transfer_functions(d)):
            resp = g(1j * w)
            axes[0, col].loglog(f, np.abs(resp), label=d.title)
            axes[1, col].semilogx(f, np.degrees(np.unwrap(np.angle(resp))))
    for col, nm in enumerate(("G_p = Y_p/Y_i", "G_s = Y_s/Y_i")):
        axes[0, col].set_title(nm)
        axes[0, col].set_ylabel("|G| [-]")
        axes[1, col].set_ylabel("phase [deg]")
        axes[1, col].set_xlabel("f [Hz]")
        for r in (0, 1):
            axes[r, col].grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    save(fig, "bode.png")

    # PSD with criteria
    fig, ax = plt.subplots(figsize=(9, 6))
    for d in designs:
        ax.loglog(f, body_acceleration_psd(d, f, rough), label=d.title)
    if limit is not None:
        ax.loglog(limit.frequency_hz, limit.limit_g2_per_hz, "k--", lw=2, label=limit.name)
    ax.set_xlim(0.1, 100)
    ax.set_ylim(1e-9, 1e-2)
    ax.set_xlabel("f [Hz]")
    ax.set_ylabel("body acceleration PSD [g^2/Hz] (one-sided)")
    ax.set_title(f"Car-body acceleration PSD, A = {rough.amplitude:.2g} m, v = {rough.speed:.4g} m/s")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    save(fig, "psd.png")

    # root loci
    for key, title, fname in (("primary", "lag-lead gain K", "root_locus_primary.png"),
                              ("skyhook", "skyhook damping c_sky", "root_locus_skyhook.png")):
        fig, axes = plt.subplots(1, 2, figsize=(12, 5))
        for ax, model in zip(axes, ("design_model", "coupled")):
            rl = data["root_loci"][f"{key}_{model}"]
            g = np.array(rl["gains"])
            re_, im_ = np.array(rl["roots_real"]), np.array(rl["roots_imag"])
            colour = np.log10(np.maximum(g, g[g > 0].min()))[:, None] * np.ones_like(re_)
            sc = ax.scatter(re_.ravel(), im_.ravel(), c=colour.ravel(), s=3, cmap="viridis")
            ax.plot(re_[0], im_[0], "kx", ms=8, label="gain 0 (open loop)")
            dr = np.array(rl["design_roots"])
            ax.plot(dr[:, 0], dr[:, 1], "r*", ms=11, label=f"design gain {rl['design_gain']:.3g}")
            ax.set_title(f"{title}: {model.replace('_', ' ')}")
            ax.set_xlabel("Re [1/s]")
            ax.set_ylabel("Im [1/s]")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7)
            lim_re = min(-1.0, 1.3 * float(np.min(dr[:, 0])))
            ax.set_xlim(max(lim_re * 3, float(re_.min()) * 1.05), 5)
            fig.colorbar(sc, ax=ax, label="log10 gain")
        save(fig, fname)

    # sweeps (Figs. 48-50 and 51-53)
    for param, sig, gi, fname in (("primary_gain", "y_p", 0, "sweep_primary_gain.png"),
                                  ("skyhook_damping", "y_s", 1, "sweep_skyhook.png")):
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
        for d in gain_sweep(param, study=study):
            axes[0].plot(t, _step(d, sig, t), label=d.title)
            axes[1].loglog(f, np.abs(transfer_functions(d)[gi](1j * w)))
            axes[2].loglog(f, body_acceleration_psd(d, f, rough))
        if limit is not None:
            axes[2].loglog(limit.frequency_hz, limit.limit_g2_per_hz, "k--", label="limit (example)")
        axes[0].set_title(f"unit step {sig}")
        axes[0].set_xlabel("t [s]")
        axes[1].set_title(f"|G_{sig[-1]}|")
        axes[1].set_xlabel("f [Hz]")
        axes[2].set_title("body acceleration PSD [g^2/Hz]")
        axes[2].set_xlabel("f [Hz]")
        axes[2].set_ylim(1e-9, 1e-2)
        for ax in axes:
            ax.grid(True, which="both", alpha=0.3)
        axes[0].legend(fontsize=8)
        save(fig, fname)
    return paths


def run(out_dir: str | Path = "out/design", speed: float | None = None, amplitude: float | None = None,
        limit_curve: str | Path | None = None, study_file: str | Path | None = None,
        figures: bool = True, sections: Sequence[Callable[..., tuple[str, dict, str, list[Path]]]] = ()
        ) -> tuple[dict[str, Any], str, list[Path]]:
    """Compute, print-format and write everything. ``limit_curve`` None -> the shipped EXAMPLE
    curve (clearly labelled; not UTACV). Returns (data, text, written paths).

    ``sections``: further parts of the report computed elsewhere (scripts/design.py passes
    the time-domain gain sweeps of ``maglev_studies.design_sweeps``, which this package must
    not import): each is called as ``section(out_dir, study, data, figures)`` and returns
    (JSON key, JSON-able dict, text appended to the tables, figure paths)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    study = load_study_parameters(study_file)
    limit = LimitCurve.load(limit_curve if limit_curve is not None else example_limit_curve_path())
    data = compute(study, speed=speed, amplitude=amplitude, limit=limit)
    text = format_tables(data)
    paths = write_figures(out, study, data, limit) if figures else []
    for section in sections:
        key, part, part_text, part_paths = section(out, study, data, figures)
        data[key] = part
        text += "\n" + part_text
        paths += part_paths
    jp = out / "design_report.json"
    jp.write_text(json.dumps(data, indent=1, default=float), encoding="utf-8")
    tp = out / "tables.txt"
    tp.write_text(text + "\n", encoding="utf-8")
    return data, text, [jp, tp, *paths]

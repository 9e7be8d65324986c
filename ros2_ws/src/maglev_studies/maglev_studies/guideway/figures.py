"""The study's PNG figures (matplotlib, Agg), one per figure group of Figs. 3-17."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0

from .configs import START_TIME, StudyGrid
from .metrics import PSD_F_MAX
from .runs import Run, crossed_spans

#: save(fig, file name): lay out, write into the output directory, close, remember the path
Save = Callable[..., None]


def _grid_and_legend(axes, **legend) -> None:
    """A light grid and a legend (``legend``: matplotlib legend options) on every panel."""
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(**legend)


def write_figures(out_dir: Path, result: dict[str, Any], grid: StudyGrid) -> list[Path]:
    """The PNG figures (matplotlib, Agg)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths: list[Path] = []

    def save(fig, name: str) -> None:
        p = out_dir / name
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    for draw in (_figs_3_4, _fig_5, _figs_6_8, _fig_7, _fig_9, _figs_10_12, _figs_11_13, _fig_14, _figs_15_17):
        draw(plt, result, grid, save)
    return paths


def _figs_3_4(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Figs. 3-4: the 2-DOF time histories on the last span, uncoupled and coupled."""
    plot = result["_plot"]
    alphas = grid.history_alphas
    fig, axes = plt.subplots(3, len(alphas), figsize=(6 * len(alphas), 8.5), sharex=True, squeeze=False)
    for j, a in enumerate(alphas):
        for coupling, style in (("uncoupled", "--"), ("coupled", "-")):
            h = plot[f"history/{coupling}/{a:.2f}"]
            axes[0, j].plot(h["xi"], h["yg"], style, label=coupling)
            axes[1, j].plot(h["xi_acc"], h["yp_acc"], style, label=coupling)
            axes[2, j].plot(h["xi_acc"], h["ys_acc"], style, label=coupling)
        axes[0, j].set_title(f"Fig. {3 + j}: v/v_c = {a:.2f} (steady state, last span)")
        axes[0, j].set_ylabel("Y_g = w_mid / y_m (sag +)")
        axes[1, j].set_ylabel("primary ydd_p / (omega_1^2 |y_m|)")
        axes[2, j].set_ylabel("secondary ydd_s / (omega_1^2 |y_m|)")
        axes[2, j].set_xlabel("xi_v = v t / L on the last span")
        for ax in axes[:, j]:
            ax.axvspan(0, 1, color="0.93", zorder=0)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    save(fig, "fig03_04_time_histories.png")


def _fig_5(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Fig. 5: the 2-DOF maxima over v/v_c, single and two-span, with the library check."""
    sw = result["two_dof"]["sweeps"]
    al = np.asarray(sw["alphas"])
    lib = result["two_dof"]["check_library_uncoupled"]
    fig, axes = plt.subplots(3, 1, figsize=(8, 10), sharex=True)
    colors = {"uncoupled": "C0", "coupled": "C3"}
    for coupling in ("uncoupled", "coupled"):
        rows = sw[f"single_span/{coupling}"]
        axes[0].plot(al, [r["steady"]["max_yg"] for r in rows], "-o", ms=3, color=colors[coupling],
                     label=f"single span, {coupling}")
        rows2 = sw[f"two_span/{coupling}"]
        axes[0].plot(al, [r["steady"]["max_yg_xi0.5"] for r in rows2], "--s", ms=3, color=colors[coupling],
                     label=f"two-span xi=0.5, {coupling}")
        axes[0].plot(al, [r["steady"]["max_yg_xi1.5"] for r in rows2], ":^", ms=3, color=colors[coupling],
                     label=f"two-span xi=1.5, {coupling}")
        for i, key in ((1, "max_yp_acc"), (2, "max_ys_acc")):
            axes[i].plot(al, [r["steady"][key] for r in rows], "-o", ms=3, color=colors[coupling],
                         label=f"single span, {coupling}")
            axes[i].plot(al, [r["steady"][key] for r in rows2], "--s", ms=3, color=colors[coupling],
                         label=f"two-span, {coupling}")
    axes[0].plot(al, [r["first"]["max_yg"] for r in sw["single_span/coupled"]], "-", color="C1", lw=1,
                 label="single span, coupled, first span (from rest)")
    axes[0].plot(al, [r["xi0.5"] for r in lib["single_span"]["max_yg"]], "kx", ms=5,
                 label="moving-force library (uncoupled check)")
    for name, r in ((result.get("refinement") or {}).get("fig5", {}).get("curves") or {}).items():
        if r.get("value") is not None:
            layout, coupling = name.split("/")
            axes[0].plot([r["position"]], [r["value"]], "P" if layout == "single_span" else "X", ms=10, mfc="none",
                         color=colors[coupling], label=f"refined max, {layout.replace('_', ' ')} {coupling}: "
                                                       f"{r['value']:.3f} at {r['position']:.4f}")
    axes[0].plot([0.6], [1.7], "k*", ms=12, label="study: 1.7 at 0.6 (uncoupled)")
    axes[0].plot([0.4], [1.5], "r*", ms=12, label="study: 1.5 at 0.4 (coupled)")
    axes[0].set_ylabel("max Y_g (steady state)")
    axes[1].set_ylabel("max |ydd_p| / (omega_1^2 |y_m|)")
    axes[2].set_ylabel("max |ydd_s| / (omega_1^2 |y_m|)")
    axes[2].set_xlabel("v / v_c")
    axes[0].set_title("Fig. 5: 2-DOF vehicle, maxima over the last span (single) / last beam (two-span)")
    _grid_and_legend(axes, fontsize=7, ncol=2)
    save(fig, "fig05_max_ratios.png")


def _figs_6_8(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Figs. 6, 8: one car with N magnets at 100 m/s: midspan deflection, body acceleration."""
    plot = result["_plot"]
    ns = list(grid.magnets) + list(grid.magnet_check)
    fig, axes = plt.subplots(2, 1, figsize=(9, 8))
    span = min(int(crossed_spans(plot[f"magnets/{n}"])[-1]) for n in ns) - 1
    for n in ns:
        run: Run = plot[f"magnets/{n}"]
        t_in = START_TIME + span * run.span_length / run.speed
        axes[0].plot(run.t_state - t_in, 1e3 * run.midspan[:, span], label=f"N = {n}")
        on = run.x_acc >= -run.speed * 0.05
        axes[1].plot(run.t_acc[on] - START_TIME, run.body_acc[on, 0] / G0, lw=0.8, label=f"N = {n}")
    axes[0].set_xlim(-0.1, 0.8)
    axes[0].set_xlabel(f"time since the front magnet entered span {span + 1} [s]")
    axes[0].set_ylabel("midspan deflection [mm] (up +)")
    axes[0].set_title("Fig. 6: one Table 1 car with N magnets at 100 m/s (coupled)")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    axes[1].set_ylabel("body acceleration [g]")
    axes[1].set_title("Fig. 8: car-body acceleration (entry transient, then steady state)")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig06_08_magnets_100ms.png")


def _fig_7(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Fig. 7: max midspan sag over speed per N, with the quasi-static values."""
    mag = result["magnets"]
    fig, ax = plt.subplots(figsize=(8, 5))
    for i, n in enumerate(grid.magnets):
        ax.plot(mag["speeds"], [1e3 * r["max_sag_m"] for r in mag["sweep"][str(n)]], "-o", ms=3, color=f"C{i}",
                label=f"N = {n}")
        ax.plot([0.0], [1e3 * mag["quasi_static"][str(n)]], "D", color=f"C{i}", ms=6)
        r = ((result.get("refinement") or {}).get("fig7", {}).get("curves") or {}).get(str(n)) or {}
        if r.get("value") is not None:
            ax.plot([r["position"]], [1e3 * r["value"]], "P", ms=10, mfc="none", color=f"C{i}",
                    label=f"refined max, N = {n}: {1e3 * r['value']:.2f} mm at {r['position']:.1f} m/s")
    ax.plot([], [], "kD", label="quasi-static (influence lines)")
    ax.set_xlabel("speed [m/s]")
    ax.set_ylabel("max midspan sag [mm]")
    ax.set_title("Fig. 7: max midspan deflection, one car with N magnets (4 spans, coupled)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, "fig07_max_midspan_magnets.png")


def _fig_9(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Fig. 9: steady body and magnet accelerations, one car x 8 magnets (when N = 8 ran)."""
    plot = result["_plot"]
    ns = list(grid.magnets) + list(grid.magnet_check)
    if 8 in ns:
        run = plot["magnets/8"]
        w0, w1 = run.window
        m = (run.t_acc >= w0) & (run.t_acc <= min(w1, w0 + 1.0))
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
        axes[0].plot(run.t_acc[m] - w0, run.body_acc[m, 0] / G0)
        axes[0].set_ylabel("body [g]")
        axes[0].set_title("Fig. 9: steady state, one car x 8 magnets at 100 m/s")
        axes[1].plot(run.t_acc[m] - w0, run.magnet_acc[m, 0] / G0, label="magnet 1")
        axes[1].plot(run.t_acc[m] - w0, run.magnet_acc[m, 7] / G0, label="magnet 8")
        axes[1].set_ylabel("magnet [g]")
        axes[1].set_xlabel("time in the steady window [s]")
        for ax in axes:
            ax.grid(alpha=0.3)
        axes[1].legend(fontsize=8)
        save(fig, "fig09_car_and_magnets.png")


def _figs_10_12(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Figs. 10, 12: M cars x 8 magnets at 100 m/s: midspan deflection, body accelerations."""
    plot = result["_plot"]
    fig, axes = plt.subplots(3, 1, figsize=(9, 11))
    span = min(int(crossed_spans(plot[f"cars/{c}"])[-1]) for c in grid.cars) - 1
    for c in grid.cars:
        run = plot[f"cars/{c}"]
        t_in = START_TIME + span * run.span_length / run.speed
        axes[0].plot(run.t_state - t_in, 1e3 * run.midspan[:, span], label=f"{c} car(s)")
        on = run.x_acc >= -run.speed * 0.05
        axes[1].plot(run.t_acc[on] - START_TIME, run.body_acc[on, 0] / G0, lw=0.8, label=f"{c} car(s), front car")
    axes[0].set_xlim(-0.1, 0.25 * max(grid.cars) + 0.6)
    axes[0].set_xlabel(f"time since the front magnet entered span {span + 1} [s]")
    axes[0].set_ylabel("midspan deflection [mm] (up +)")
    axes[0].set_title("Fig. 10: midspan deflection, M cars x 8 magnets at 100 m/s")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    axes[1].set_ylabel("front car body acceleration [g]")
    axes[1].set_title("Fig. 12: car-body acceleration at 100 m/s")
    longest = max(grid.cars)
    run = plot[f"cars/{longest}"]
    w0, w1 = run.window
    m = (run.t_acc >= w0) & (run.t_acc <= min(w1, w0 + 1.0))
    for i in range(run.body_acc.shape[1]):
        axes[2].plot(run.t_acc[m] - w0, run.body_acc[m, i] / G0, lw=0.9, label=f"car {i + 1}")
    axes[2].set_xlabel("time in the steady window [s]")
    axes[2].set_ylabel("body acceleration [g]")
    axes[2].set_title(f"Fig. 12: every car of the {longest}-car train, steady state")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig10_12_cars_100ms.png")


def _figs_11_13(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Figs. 11, 13: max sag and steady peak-to-peak body acceleration over speed."""
    cars = result["cars"]
    mag = result["magnets"]
    fig, axes = plt.subplots(2, 1, figsize=(8, 8), sharex=True)
    for i, c in enumerate(grid.cars):
        sp = cars["speeds"][str(c)]
        rows = cars["sweep"][str(c)]
        axes[0].plot(sp, [1e3 * r["max_sag_m"] for r in rows], "-o", ms=3, color=f"C{i}", label=f"{c} car(s)")
        axes[1].plot(sp, [r["pkpk_steady_max_g"] for r in rows], "-o", ms=3, color=f"C{i}",
                     label=f"{c} car(s), max over cars")
        axes[1].plot(sp, [r["pkpk_steady_mean_g"] for r in rows], "--", color=f"C{i}", lw=1)
    axes[0].plot([0.0], [1e3 * mag["quasi_static"].get("8", np.nan)], "kD", label="quasi-static, 8 magnets")
    axes[0].set_ylabel("max midspan sag [mm]")
    axes[0].set_title("Fig. 11: max midspan deflection, M cars x 8 magnets")
    axes[1].set_ylabel("steady peak-to-peak body acc. [g]")
    axes[1].set_title("Fig. 13: steady peak-to-peak car-body acceleration (dashed: mean over the cars)")
    axes[1].set_xlabel("speed [m/s]")
    _grid_and_legend(axes, fontsize=8)
    save(fig, "fig11_13_cars_speed.png")


def _fig_14(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Fig. 14: two cars, the intercar stiffness varied."""
    plot = result["_plot"]
    inter = result["intercar"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for i, kv in enumerate(sorted(inter["runs"], key=float)):
        run = plot[f"intercar/{kv}"]
        on = (run.x_acc >= -run.speed * 0.05) & (run.t_acc <= START_TIME + 5.0)
        for car, ax in enumerate(axes):
            ax.plot(run.t_acc[on] - START_TIME, run.body_acc[on, car] / G0, lw=0.8, color=f"C{i}",
                    label=f"k_v = {float(kv):.3g} N/m")
    axes[0].set_title("Fig. 14: two cars x 8 magnets at 100 m/s, intercar stiffness varied")
    axes[0].set_ylabel("front car [g]")
    axes[1].set_ylabel("rear car [g]")
    axes[1].set_xlabel("time since the front magnet reached the first span [s]")
    _grid_and_legend(axes, fontsize=7)
    save(fig, "fig14_intercar_stiffness.png")


def _figs_15_17(plt, result: dict[str, Any], grid: StudyGrid, save: Save) -> None:
    """Figs. 15-17: body-acceleration PSDs with the EXAMPLE limit curve."""
    plot = result["_plot"]
    psd = result["psd"]
    limit = plot["limit"]
    fl = np.geomspace(limit.frequency_hz[0], min(limit.frequency_hz[-1], PSD_F_MAX), 200)

    def psd_panel(ax, entries, title, whole=False):
        for lab, r in entries:
            car = r["cars"][0]
            f, p = (car["f_whole"], car["psd_whole_g2"]) if whole else (car["f"], car["psd_g2"])
            m = (f > 0) & (f <= PSD_F_MAX)
            ax.semilogy(f[m], np.maximum(p[m], 1e-16), lw=0.9, label=lab)
        ax.semilogy(fl, limit.limit_at(fl), "k--", lw=1.2, label="EXAMPLE ISO-derived limit (not UTACV)")
        ax.set_ylim(1e-12, 1e-1)
        ax.set_xlim(0, PSD_F_MAX)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("body acceleration PSD [g^2/Hz]")
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)

    fig, axes = plt.subplots(1, 2, figsize=(13, 5))
    entries = [(f"{c} car(s)", psd["by_cars"][str(c)]) for c in grid.cars]
    res = psd["by_cars"][str(grid.cars[0])]["resolution_hz"]
    psd_panel(axes[0], entries, f"Fig. 15: front car, steady state, 100 m/s (resolution {res:.2f} Hz)")
    psd_panel(axes[1], entries, "Fig. 15 (whole crossing from entry: body mode excited)", whole=True)
    save(fig, "fig15_psd_cars.png")
    for c, tag, name in ((1, "one_car", "fig16_psd_one_car_speeds.png"), (2, "two_cars", "fig17_psd_two_cars_speeds.png")):
        if psd[tag]:
            fig, ax = plt.subplots(figsize=(8, 5))
            psd_panel(ax, [(f"{v} m/s (v/L = {r['span_frequency_hz']:.1f} Hz)", r) for v, r in psd[tag].items()],
                      f"Fig. {15 + c}: {c} car(s) x 8 magnets, front car, steady state, speeds")
            save(fig, name)

"""The report's figures (matplotlib, Agg): PNG files next to report.md.

``draw_figures(result, out)`` draws the step response, the step metrics per channel (M x N
> 1), the body-acceleration PSD, the H1 frequency response, the faults and the loop's
reactions and the round-trip histogram, each when the run has what it needs;
``draw_guideway_figures(result, out)`` the flexible guideway's midspan deflections,
dynamic amplification and the deflection under the first and last magnet. Both return
(title, file name) of every figure written, in the order report.md shows them.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from maglev_sim.topics import LOOP_STATUS, SENSORS, STATE

from .report_format import fmt, shown_spans
from .run_analysis import COHERENCE_MIN, RunAnalysis, fault_windows
from .step_analysis import StepAnalysis

#: figures draw every channel of a kind up to this many, else the first, the last and an envelope
MAX_LINES = 6
#: a guideway figure of more spans than MAX_LINES shows the first and the last this many
GUIDEWAY_FIGURE_EDGE = 3


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def draw_figures(result: RunAnalysis, out: Path) -> list[tuple[str, str]]:
    """The figures of the run's analysis into ``out``; (title, file name) of each written."""
    plt = _pyplot()
    figs: list[tuple[str, str]] = []
    step = result.step
    if step and step.channels and _step_figure(step, out, plt):
        figs.append(("Step response", "fig_step_response.png"))
    if step and step.channels and _step_metrics_figure(step, out, plt):
        figs.append(("Step metrics per channel", "fig_step_metrics_per_channel.png"))
    if _psd_figure(result, out, plt):
        figs.append(("Body-acceleration PSD", "fig_body_acceleration_psd.png"))
    if _body_points_psd_figure(result, out, plt):
        figs.append(("Acceleration PSD at each car body's centre and ends", "fig_body_points_psd.png"))
    if _h1_figure(result, out, plt):
        figs.append(("Frequency response (H1)", "fig_frequency_response.png"))
    if _faults_figure(result, out, plt):
        figs.append(("Faults and the loop's reactions", "fig_faults.png"))
    if _round_trip_figure(result, out, plt):
        figs.append(("Loop round trip", "fig_round_trip.png"))
    return figs


def _envelope(chans: list, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Min and max over channels of y (each on its own time since arrival) on ``grid``, over
    the channels recorded that long (a channel whose input came late has a shorter record)."""
    ys = np.vstack([np.interp(grid, c.t, c.y, right=np.nan) for c in chans])
    with np.errstate(all="ignore"):
        return np.nanmin(ys, axis=0), np.nanmax(ys, axis=0)


def _step_figure(step: StepAnalysis, out: Path, plt) -> bool:
    def recorded(name: str) -> list:
        return [c for c in step.all_channels(name) if c.measured is not None]

    kinds = [k for k in ("y_p", "air_gap", "y_s") if recorded(k)]
    if not kinds:
        return False
    fig, axes = plt.subplots(len(kinds), 1, figsize=(8, 2.6 * len(kinds)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, name in zip(axes, kinds):
        chans = recorded(name)
        every = len(step.all_channels(name))
        shown = chans if len(chans) <= MAX_LINES else [chans[0], chans[-1]]
        if len(shown) < len(chans):
            grid = max((c.t for c in chans), key=len)
            lo, hi = _envelope(chans, grid)
            what = "cars" if name == "y_s" else "magnets"
            ax.fill_between(grid, lo, hi, alpha=0.25, color="0.5", lw=0,
                            label=f"all {every} {what} (min–max)" if len(chans) == every else
                            f"the {len(chans)} of {every} {what} recorded after their input (min–max)")
        for c in shown:
            ax.plot(c.t, c.y, lw=1.1, label=c.label if len(chans) > 1 else "recorded")
        for k, c in enumerate(shown):   # each channel's own model (its position, its delay)
            if c.t_model is not None and c.t_model.size:
                ax.plot(c.t_model, c.y_model, "--", color="k" if len(shown) == 1 else f"C{k}", lw=1.0,
                        label="model" if len(shown) == 1 else f"model, {c.label}")
        ax.set_ylabel(f"{name} / amplitude")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[-1].set_xlabel("time since the channel's input arrived [s]")
    fig.suptitle(f"Step response (amplitude {step.amplitude:g} m)")
    fig.tight_layout()
    fig.savefig(out / "fig_step_response.png", dpi=110)
    plt.close(fig)
    return True


def _step_metrics_figure(step: StepAnalysis, out: Path, plt) -> bool:
    """Overshoot and settling time per channel (M x N > 1): magnets against the magnet
    index (left), cars against the car index (right); dashed: the model over the same window
    (each channel its own); metrics the window cannot give are left out."""
    lay = step.layout
    if lay is None or lay.single:
        return False
    fig, axes = plt.subplots(2, 2, figsize=(10, 5.5), sharex="col",
                             gridspec_kw={"width_ratios": [max(2.0, min(4.0, lay.n_magnets / 4)), 1.0]})

    def metric(c, key: str, of: str = "measured") -> float:
        m = getattr(c, of)
        v = getattr(m, key) if m is not None and c.available(key) else None
        return np.nan if v is None or not np.isfinite(v) else float(v)

    for row, (key, unit) in enumerate((("overshoot", "%"), ("settling_time", "s"))):
        ax = axes[row, 0]
        for name, style in (("y_p", dict(marker="o", ms=5, ls="none")),
                            ("air_gap", dict(marker="s", ms=8, ls="none", mfc="none"))):
            chans = step.all_channels(name)
            if not chans:
                continue
            line, = ax.plot([c.index for c in chans], [metric(c, key) for c in chans], label=name, **style)
            ax.plot([c.index for c in chans], [metric(c, key, "predicted") for c in chans], ls="--", lw=0.8,
                    color=line.get_color(), label=f"{name} model")
        for i in range(1, lay.n_cars):
            ax.axvline(i * lay.magnets_per_car - 0.5, color="0.6", lw=0.8)
        ax.set_ylabel(f"{key.replace('_', ' ')} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax = axes[row, 1]
        chans = step.all_channels("y_s")
        if chans:
            line, = ax.plot([c.index + 1 for c in chans], [metric(c, key) for c in chans], "D", ms=6,
                            color="tab:green", label="y_s")
            ax.plot([c.index + 1 for c in chans], [metric(c, key, "predicted") for c in chans], "D--", ms=9,
                    mfc="none", lw=0.8, color=line.get_color(), label="y_s model")
        ax.grid(True, alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=7)
    axes[0, 1].legend(loc="best", fontsize=7)
    axes[0, 0].set_title("magnets (vertical lines: car boundaries)", fontsize=9)
    axes[0, 1].set_title("car bodies", fontsize=9)
    hidden = sum(1 for c in step.all_channels("y_p")
                 if not (c.available("overshoot") and c.available("settling_time")))
    axes[1, 0].set_xlabel("magnet index j = car * N + magnet"
                          + (f"\n(not shown: {hidden} magnet(s) whose recorded window cannot give these; see the report)"
                             if hidden else ""))
    axes[1, 1].set_xlabel("car")
    axes[1, 1].set_xticks(range(1, lay.n_cars + 1))
    axes[1, 0].set_xlim(-0.5, lay.n_magnets - 0.5)     # every magnet, also those without metrics
    axes[1, 1].set_xlim(0.5, lay.n_cars + 0.5)
    fig.suptitle("Step metrics per channel (dashed: the model over the same window; n/a left out)")
    fig.tight_layout()
    fig.savefig(out / "fig_step_metrics_per_channel.png", dpi=110)
    plt.close(fig)
    return True


def psd_shown(result: RunAnalysis) -> np.ndarray:
    """Which bins of the first car's PSD the figure shows (f > 0, inside the roughness band)."""
    p0 = result.psd_per_car[0].psd_g2
    m = p0.f_hz > 0
    if result.psd_band_hz is not None:  # outside its band the input has no power to compare
        m &= (p0.f_hz >= result.psd_band_hz[0]) & (p0.f_hz <= result.psd_band_hz[1])
    return m


def psd_title(result: RunAnalysis) -> str:
    """The PSD figure's title: design, speed, the band actually shown, the resolution."""
    p0 = result.psd_per_car[0].psd_g2
    shown = p0.f_hz[psd_shown(result)]
    cfg = result.bag.run_config or {}
    speed = (result.layout.speed if result.layout is not None else None) or \
        ((cfg.get("scenario") or {}).get("roughness") or {}).get("speed")
    band = (f"roughness band {result.psd_band_hz[0]:g}–{result.psd_band_hz[1]:g} Hz; "
            if result.psd_band_hz is not None else "")
    return (f"{cfg.get('design', 'unknown design')}" + (f", {speed:g} m/s" if speed else "")
            + (f": body-acceleration PSD, {shown[0]:.3g}–{shown[-1]:.3g} Hz shown" if shown.size else "")
            + f"\n{band}Δf = {p0.fs_hz / p0.nperseg:.3g} Hz ({p0.n_segments} segments of {p0.nperseg} samples)")


def _body_points_psd_figure(result: RunAnalysis, out: Path, plt) -> bool:
    """A pitch run: the recorded acceleration PSD at the centre, front and rear end of the first
    and last car (from the bag's pitch topics) beside the model's (dashed)."""
    psds = result.body_point_psds
    if not psds:
        return False
    cars = sorted({car for car, _ in psds})
    cars = cars if len(cars) <= 2 else [cars[0], cars[-1]]
    fig, axes = plt.subplots(len(cars), 1, figsize=(8, 3.6 * len(cars)), squeeze=False)
    colors = {"centre": "tab:blue", "front": "tab:red", "rear": "tab:green"}
    for ax, car in zip(axes[:, 0], cars):
        for point in ("centre", "front", "rear"):
            if (car, point) not in psds:
                continue
            psd, pm = psds[(car, point)]
            lo, hi = result.psd_band_hz or (0.0, np.inf)   # the band the roughness covers (the model's input)
            m = (psd.f_hz > 0) & (psd.f_hz >= lo) & (psd.f_hz <= hi)
            ax.loglog(psd.f_hz[m], psd.psd[m], color=colors[point], lw=1.0, label=f"{point}, recorded (Welch)")
            ax.loglog(psd.f_hz[m], pm[m], color=colors[point], ls="--", lw=0.9, label=f"{point}, model")
        ax.set_title(f"car {car + 1}: vertical acceleration at the body's centre and ends", fontsize=9)
        ax.set_ylabel("PSD [(m/s²)²/Hz]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(loc="best", fontsize=7, framealpha=0.85, ncol=2)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    fig.tight_layout()
    fig.savefig(out / "fig_body_points_psd.png", dpi=110)
    plt.close(fig)
    return True


def _psd_figure(result: RunAnalysis, out: Path, plt) -> bool:
    cars = result.psd_per_car
    if not cars:
        return False
    p0 = cars[0].psd_g2
    m = psd_shown(result)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if len(cars) == 1:
        ax.fill_between(p0.f_hz[m], p0.lower[m], p0.upper[m], alpha=0.3, label=f"{100 * p0.confidence:g} % band")
        ax.loglog(p0.f_hz[m], p0.psd[m], lw=1.0, label="recorded (Welch)")
    else:
        shown = cars if len(cars) <= MAX_LINES else [cars[0], cars[-1]]
        if len(cars) > MAX_LINES:
            stack = np.vstack([c.psd_g2.psd[m] for c in cars])
            ax.fill_between(p0.f_hz[m], stack.min(axis=0), stack.max(axis=0), alpha=0.25, color="0.5",
                            lw=0, label=f"all {len(cars)} cars (min–max)")
        for c in shown:
            ax.loglog(p0.f_hz[m], c.psd_g2.psd[m], lw=1.0, label=f"car {c.car + 1} (Welch)")
    if result.psd_model_g2 is not None:
        ax.loglog(p0.f_hz[m], result.psd_model_g2[m], "k--", label="model" + ("" if len(cars) == 1 else ", car 1"))
    if len(cars) > 1 and cars[-1].model_g2 is not None:
        ax.loglog(p0.f_hz[m], cars[-1].model_g2[m], "k:", label=f"model, car {cars[-1].car + 1}")
    lim = result.limit_curve
    if lim is not None:
        ax.loglog(lim.frequency_hz, lim.limit_g2_per_hz, color="tab:red", ls="-.", lw=0.8, label=f"limit {lim.name}")
    body = result.model.body_mode_hz() if result.model is not None else None
    if body is not None:
        low = float(p0.f_hz[1]) if len(p0.f_hz) > 1 else np.inf
        ax.axvline(body, color="0.4", lw=0.8, ls=":", label=f"body mode {body:.2f} Hz (√(N k_s/m_s)/2π)"
                   + ("" if low <= body / 2 else f": not resolved, the lowest bin is {low:.3g} Hz"))
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("body acceleration PSD [g²/Hz]")
    ax.set_title(psd_title(result), fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7, framealpha=0.85)
    fig.tight_layout()
    fig.savefig(out / "fig_body_acceleration_psd.png", dpi=110)
    plt.close(fig)
    return True


def h1_title(result: RunAnalysis) -> str:
    """The H1 figure's title: what is estimated, the run, the resolution, the coherence threshold."""
    cfg = result.bag.run_config or {}
    speed = (result.layout.speed if result.layout is not None else None) or \
        ((cfg.get("scenario") or {}).get("roughness") or {}).get("speed")
    est = next(iter((result.h1_channels or result.h1).values()))[0]
    return (f"{cfg.get('design', 'unknown design')}" + (f", {speed:g} m/s" if speed else "")
            + ": frequency response H1 = P_xy / P_xx against the model"
            + f"\nΔf = {est.f_hz[1] - est.f_hz[0]:.3g} Hz ({est.n_segments} segments of {est.nperseg}); grey: "
              f"coherence γ² < {COHERENCE_MIN:g} (not compared)")


def h1_figure(result: RunAnalysis, plt=None):
    """Magnitude, phase and coherence of the H1 estimates against the model (a matplotlib
    Figure, None without an estimate). Bins of coherence below COHERENCE_MIN are drawn grey
    and left out of the coloured curves."""
    plt = plt or _pyplot()
    items = result.h1_channels or {k: v for k, v in result.h1.items()}
    if not items:
        return None
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.6]})
    single = result.layout is None or result.layout.single
    drawn_model: set[str] = set()
    band = result.psd_band_hz
    for key, (est, g) in items.items():
        name = key.split(" ", 1)[0]
        label = name if single else key
        m = est.f_hz > 0
        if band is not None:  # outside the roughness band the input has no power: H1 is noise there
            m &= (est.f_hz >= band[0]) & (est.f_hz <= band[1])
        f = est.f_hz[m]
        coherent = est.coherence[m] >= COHERENCE_MIN
        mag = np.abs(est.h[m])
        phase = np.degrees(np.unwrap(np.angle(est.h[m])))
        axes[0].loglog(f, mag, color="0.75", lw=0.8, zorder=1)          # every bin, grey
        axes[1].semilogx(f, phase, color="0.75", lw=0.8, zorder=1)
        line, = axes[0].loglog(f, np.where(coherent, mag, np.nan), lw=1.1, zorder=2, label=f"H1 {label}/y_i")
        axes[1].semilogx(f, np.where(coherent, phase, np.nan), lw=1.1, color=line.get_color(), zorder=2)
        if g is not None and name not in drawn_model:  # the first channel's model
            axes[0].loglog(f, np.abs(g[m]), "--", color=line.get_color(), label=f"model {name}/y_i")
            axes[1].semilogx(f, np.degrees(np.unwrap(np.angle(g[m]))), "--", color=line.get_color())
            drawn_model.add(name)
        axes[2].semilogx(f, est.coherence[m], color=line.get_color(), label=label)
    axes[0].plot([], [], color="0.75", lw=0.8, label=f"H1 where γ² < {COHERENCE_MIN:g}")
    axes[2].axhline(COHERENCE_MIN, color="tab:red", lw=0.8, ls=":", label=f"threshold γ² = {COHERENCE_MIN:g}")
    axes[2].axhspan(0.0, COHERENCE_MIN, color="0.9", zorder=0)
    axes[2].set_ylim(0.0, 1.02)
    axes[0].set_ylabel("|Y / Y_i|")
    axes[1].set_ylabel("phase [deg]")
    axes[2].set_ylabel("coherence γ²")
    axes[2].set_xlabel("frequency [Hz]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="best", fontsize=7)
    axes[2].legend(loc="lower right", fontsize=7)
    fig.suptitle(h1_title(result), fontsize=9)
    fig.tight_layout()
    return fig


def _h1_figure(result: RunAnalysis, out: Path, plt) -> bool:
    fig = h1_figure(result, plt)
    if fig is None:
        return False
    fig.savefig(out / "fig_frequency_response.png", dpi=110)
    plt.close(fig)
    return True


def _faults_figure(result: RunAnalysis, out: Path, plt) -> bool:
    """Air gap and forces of the first magnet over the run, the fault windows shaded and the
    loop's reactions (fallback, recovery, touchdown, divergence) marked."""
    windows = fault_windows(result.bag)
    state, sensors = result.bag.topic(STATE), result.bag.topic(SENSORS)
    if not windows or state is None or not len(state):
        return False
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    if sensors is not None and len(sensors):
        axes[0].plot(sensors.stamp, sensors["air_gap"][:, 0] * 1e3, lw=0.8, label="air gap, magnet 0 (sensed)")
    axes[0].set_ylabel("air gap [mm]")
    axes[1].plot(state.stamp, state["primary_force_command"][:, 0], lw=0.8, label="commanded")
    axes[1].plot(state.stamp, state["primary_force"][:, 0], lw=0.8, ls="--", label="delivered")
    axes[1].set_ylabel("primary force [N]")
    axes[2].plot(state.stamp, state["secondary_force_command"][:, 0], lw=0.8, label="commanded")
    axes[2].plot(state.stamp, state["secondary_force"][:, 0], lw=0.8, ls="--", label="delivered")
    axes[2].set_ylabel("secondary force [N]")
    t_end = float(state.stamp[-1])
    for i, (t0, t1, label) in enumerate(windows):
        for ax in axes:
            ax.axvspan(t0, t1 if t1 is not None else t_end, color=f"C{(i % 7) + 2}", alpha=0.15)
        axes[0].text(t0, 0.97, f" {label.split()[0]}", transform=axes[0].get_xaxis_transform(), fontsize=6,
                     va="top", rotation=90, clip_on=True)
    for e in result.numbers.get("loop_health", {}).get("events", []):
        if e["code"] in ("fallback_passive", "controller_recovered", "touchdown", "unstable", "controller_lost"):
            for ax in axes:
                ax.axvline(e["time_s"], color="k" if e["code"] == "controller_recovered" else "r", lw=0.6, ls=":")
    for ax in axes:
        ax.legend(loc="upper right", fontsize=7)
    axes[-1].set_xlabel("time [s] (shaded: injected faults; dotted: fallback red, recovery black)")
    fig.tight_layout()
    fig.savefig(out / "fig_faults.png", dpi=110)
    plt.close(fig)
    return True


def _round_trip_figure(result: RunAnalysis, out: Path, plt) -> bool:
    """Histogram of both controllers' round trips (a note when none were recorded)."""
    status = result.bag.topic(LOOP_STATUS)
    if status is None or not len(status):
        return False
    fig, ax = plt.subplots(figsize=(8, 3.5))
    drawn = False
    for act in ("primary", "secondary"):
        x = status[f"{act}_round_trip"]
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x * 1e3, bins=60, alpha=0.5, label=act)
            drawn = True
    ax.set_xlabel("round trip [ms]")
    ax.set_ylabel("steps")
    ax.set_yscale("log")
    if drawn:
        ax.legend(loc="best")
    else:
        ax.text(0.5, 0.5, "no round trips recorded (numeric loop, or no commands)", ha="center",
                va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(out / "fig_round_trip.png", dpi=110)
    plt.close(fig)
    return True


# ---------------------------------------------------------------------------- the guideway
def draw_guideway_figures(result: RunAnalysis, out: Path) -> list[tuple[str, str]]:
    """The flexible guideway's figures into ``out`` (none for a rigid guideway)."""
    gw = result.guideway
    if gw is None or not len(gw.time):
        return []
    plt = _pyplot()
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    _guideway_midspan_figure(gw, out, plt, colors)
    figs = [("Midspan deflection against the vehicle position", "fig_guideway_midspan.png")]
    _guideway_amplification_figure(gw, out, plt)
    figs.append(("Dynamic amplification per span", "fig_guideway_amplification.png"))
    if gw.magnet_curves:
        _guideway_under_magnets_figure(gw, out, plt, colors)
        figs.append(("Deflection under the first and last magnet", "fig_guideway_under_magnets.png"))
    return figs


def _guideway_midspan_figure(gw, out: Path, plt, colors: list[str]) -> None:
    """Midspan deflection of the shown spans against the front magnet's position (top) and
    normalised against xi = (x_f - span start) / L (bottom), with the static curves."""
    shown = shown_spans(gw.n_spans, MAX_LINES, GUIDEWAY_FIGURE_EDGE)
    fig, axes = plt.subplots(2, 1, figsize=(9, 7))
    ax = axes[0]
    def reached(i: int) -> bool:
        return gw.spans[i].get("reached", True)

    for c, i in enumerate(shown):
        col = colors[c % len(colors)]
        ax.plot(gw.front, 1e3 * gw.midspan[:, i], color=col, lw=1.1,
                label=f"span {i + 1}" + ("" if reached(i) else " (not reached)"))
        ax.plot(gw.front, 1e3 * gw.static_midspan[:, i], color=col, lw=0.8, ls="--")
    for k in range(gw.n_spans + 1):
        ax.axvline(k * gw.span_length, color="0.8", lw=0.6, zorder=0)
    if len(gw.front) and not all(s.get("crossed", True) for s in gw.spans):
        ax.axvline(float(gw.front[-1]), color="tab:red", lw=0.8, ls=":",
                   label=f"the recording ends (x_f = {float(gw.front[-1]):.4g} m)")
    ax.plot([], [], "k--", lw=0.8, label="static (closed form)")
    ax.set_xlabel("front magnet position x_f [m]")
    ax.set_ylabel("midspan deflection [mm]")
    more = "" if len(shown) == gw.n_spans else f" (first and last {GUIDEWAY_FIGURE_EDGE} of {gw.n_spans} spans)"
    ax.set_title(f"{gw.kind} ({gw.coupling}), v/v_c = {fmt(gw.speed_ratio)}{more}", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    ax = axes[1]
    for c, i in enumerate(shown):
        col = colors[c % len(colors)]
        smax = gw.spans[i]["static_max_abs_m"]
        if smax > 0 and reached(i):
            ax.plot(gw.xi(i), gw.midspan[:, i] / smax, color=col, lw=1.1, label=f"span {i + 1}")
    per_beam = 2 if gw.kind == "two_span" else 1
    for r, style in zip(range(per_beam), ("k--", "k:")):  # the static curve of each span of a beam
        i = next((i for i in shown if i % per_beam == r), None)
        if i is not None and gw.spans[i]["static_max_abs_m"] > 0:
            what = "" if per_beam == 1 else (" (first span of a beam)" if r == 0 else " (second span of a beam)")
            ax.plot(gw.xi(i), gw.static_midspan[:, i] / gw.spans[i]["static_max_abs_m"], style, lw=0.8,
                    label=f"static{what}")
    ax.axhline(-1.0, color="0.5", lw=0.6)
    ax.set_xlim(-0.25, max(2.0, 1.0 + float(gw.offsets.max(initial=0.0)) / gw.span_length + 0.5))
    ax.set_xlabel("ξ = (x_f − span start) / L")
    ax.set_ylabel("w / max |static w|")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / "fig_guideway_midspan.png", dpi=110)
    plt.close(fig)


def _guideway_amplification_figure(gw, out: Path, plt) -> None:
    """Recorded and static max |midspan| per span (top), their ratio and the moving-force
    reference's (bottom)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    idx = np.arange(1, gw.n_spans + 1)
    dyn = np.array([np.nan if s.get("max_abs_m") is None else s["max_abs_m"] for s in gw.spans])
    sta = np.array([s["static_max_abs_m"] for s in gw.spans])
    axes[0].plot(idx, 1e3 * dyn, "o-", ms=4, label="recorded max |w|")
    axes[0].plot(idx, 1e3 * sta, "k--", lw=0.9, label="static max |w| (closed form)")
    axes[0].set_ylabel("midspan [mm]")
    axes[1].plot(idx, gw.amplification(), "o-", ms=4, label="recorded / static")
    if gw.reference:
        ra = [np.nan if e.get("amplification") is None else e["amplification"] for e in gw.reference["spans"]]
        axes[1].plot(idx[:len(ra)], ra, "s", mfc="none", ms=6, color="tab:gray",
                     label="moving-force reference / static")
    axes[1].axhline(1.0, color="0.5", lw=0.6)
    gone = [s["span"] + 1 for s in gw.spans if not s.get("reached", True)]
    for k in gone:   # no magnet got onto these spans before the recording ends: no amplification
        for ax in axes:
            ax.axvspan(k - 0.4, k + 0.4, color="0.85", lw=0, zorder=0)
        axes[1].text(k, 0.5, "not reached", transform=axes[1].get_xaxis_transform(), rotation=90, ha="center",
                     va="center", fontsize=7, color="0.4")
    axes[1].set_ylabel("dynamic amplification")
    axes[1].set_xlabel("span")
    from matplotlib.ticker import MaxNLocator
    axes[1].xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[0].set_title(f"v/v_c = {fmt(gw.speed_ratio)}" + (f"; {len(gone)} of {gw.n_spans} spans not reached "
                                                         f"(grey, left out)" if gone else ""), fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "fig_guideway_amplification.png", dpi=110)
    plt.close(fig)


def _guideway_under_magnets_figure(gw, out: Path, plt, colors: list[str]) -> None:
    """The deflection under the first and last magnet against its position, with the static one."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for c, (j, cur) in enumerate(sorted(gw.magnet_curves.items())):
        col = colors[c % len(colors)]
        label = next((m["label"] for m in gw.magnets if m["magnet"] == j), f"magnet {j}")
        ax.plot(cur["position"], 1e3 * cur["w"], color=col, lw=1.1, label=f"{label} [{j}]")
        ax.plot(cur["position"], 1e3 * cur["static"], color=col, lw=0.8, ls="--")
    ax.plot([], [], "k--", lw=0.8, label="static")
    for k in range(gw.n_spans + 1):
        ax.axvline(k * gw.span_length, color="0.8", lw=0.6, zorder=0)
    ax.set_xlim(-0.1 * gw.span_length, (gw.n_spans + 0.1) * gw.span_length)
    ax.set_xlabel("the magnet's position along the line [m]")
    ax.set_ylabel("deflection under the magnet [mm]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig_guideway_under_magnets.png", dpi=110)
    plt.close(fig)

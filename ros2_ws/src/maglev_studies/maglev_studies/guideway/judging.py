"""The study's statements (Sec. 2.5) beside our numbers, with a verdict and a reason each."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .configs import StudyGrid, alpha_index

#: add(key, ours, verdict, why=""): records one judged statement
Add = Callable[..., None]


STUDY_STATEMENTS = {
    "fig3_xi_at_max": "v/v_c = 0.25: the vehicle is at xi_v about 0.4 when Y_g is largest",
    "fig4_xi_at_max": "v/v_c = 0.5: xi_v about 0.65 at the largest Y_g",
    "fig34_secondary": "coupling has relatively little influence on the secondary suspension",
    "fig34_guideway": "the coupling effect on the guideway displacement is smaller at 0.25 than at 0.5",
    "fig34_primary": "the coupling effect on the primary acceleration is greater at 0.25 than at 0.5",
    "fig5_uncoupled_peak": "single span, uncoupled: peak max Y_g about 1.7 at v/v_c about 0.6",
    "fig5_coupled_peak": "single span, coupled: the peak declines to 1.5 at v/v_c about 0.4",
    "fig5_agreement": "below v/v_c = 0.4 coupled and uncoupled agree well",
    "fig5_two_span": "two-span: for v/v_c < 0.5 the max Y_g at xi = 0.5 and 1.5 are much smaller than single span",
    "fig5_two_span_coupling": "two-span: coupled/uncoupled differences smaller than single span",
    "fig5_two_span_acc": "two-span: max primary and secondary accelerations lower than single span",
    "fig67_one_magnet": "the one-magnet car deflects the span most",
    "fig7_four_eight": "4 and 8 magnets give almost the same deflection above 50 m/s",
    "fig8_levels": "distributed loads change the absolute acceleration level; more than 8 magnets change nothing",
    "fig1011_cars": "max midspan deflection the same for 1, 2, 3, 4 cars; it grows with speed",
    "fig1213_single_largest": "the single car has the largest peak-to-peak acceleration, much larger than multicar",
    "fig14_kv": "2 cars: as k_v decreases, the peak-to-peak acceleration increases",
    "fig15_criterion": "the PSDs satisfy the (UTACV) ride-comfort criterion at 100 m/s",
    "fig15_fundamental": "at the fundamental frequency the PSD decreases as the car number increases",
    "fig1617_harmonics": "the harmonic frequencies vary with the speed",
}


def judge(out: dict[str, Any], g: StudyGrid) -> list[dict[str, Any]]:
    """The study's statements beside our numbers, with a verdict each."""
    rows: list[dict[str, Any]] = []

    def add(key: str, ours: str, verdict: str, why: str = "") -> None:
        rows.append({"key": key, "study": STUDY_STATEMENTS[key], "ours": ours, "verdict": verdict, "why": why})

    for part in (_figs_3_4, _fig_5, _figs_6_9, _figs_10_14, _figs_15_17):
        part(add, out, g)
    return rows


def _figs_3_4(add: Add, out: dict[str, Any], g: StudyGrid) -> None:
    """Figs. 3-4: where the maximum sits; the coupling's effect on Y_g and the accelerations."""
    two = out["two_dof"]
    h = two["histories"]
    a25, a50 = (f"{a:.2f}" for a in g.history_alphas[:2])
    for key, tag, study_xi in (("fig3_xi_at_max", a25, 0.4), ("fig4_xi_at_max", a50, 0.65)):
        xu, xc = h[f"uncoupled/{tag}"]["steady"]["xi_at_max"], h[f"coupled/{tag}"]["steady"]["xi_at_max"]
        ok = abs(xu - study_xi) <= 0.05
        add(key, f"uncoupled xi = {xu:.2f} (max Y_g {h[f'uncoupled/{tag}']['steady']['max_yg']:.3f}); "
                 f"coupled xi = {xc:.2f} (max Y_g {h[f'coupled/{tag}']['steady']['max_yg']:.3f})",
            "reproduced (uncoupled)" if ok else "not reproduced",
            "the uncoupled maximum sits where the study says; the coupled one moves (coupled vehicle-beam "
            "resonance near v/v_c 0.3, see Fig. 5)")

    def rel(coupling_metric: str, tag: str) -> float:
        u, c = h[f"uncoupled/{tag}"]["steady"][coupling_metric], h[f"coupled/{tag}"]["steady"][coupling_metric]
        return abs(c - u) / abs(u)
    ds = {t: rel("max_ys_acc", t) for t in (a25, a50)}
    dg = {t: rel("max_yg", t) for t in (a25, a50)}
    dp = {t: rel("max_yp_acc", t) for t in (a25, a50)}
    add("fig34_secondary", f"coupled vs uncoupled max |Ydd_s|: {100 * ds[a25]:.0f} % at 0.25, {100 * ds[a50]:.0f} % at 0.5",
        "reproduced" if max(ds.values()) < 0.15 else "not reproduced",
        "with (m_p + m_s) = m L / 2 the vehicle is half the span's mass: coupling changes the body's input, "
        "the body mode on the loaded span (2.6-3.3 Hz, frozen-position eigenvalues) is near the span-passing "
        "frequency v/L = 2.5 Hz at 0.25")
    add("fig34_guideway", f"change of max Y_g by coupling: {100 * dg[a25]:.0f} % at 0.25, {100 * dg[a50]:.0f} % at 0.5",
        "reproduced" if dg[a25] < dg[a50] else "not reproduced",
        "" if dg[a25] < dg[a50] else "at 0.25 the steady state is near the coupled resonance (v/L close to "
        "the body mode on the span), which raises Y_g")
    add("fig34_primary", f"change of max |Ydd_p| by coupling: {100 * dp[a25]:.0f} % at 0.25, {100 * dp[a50]:.0f} % at 0.5",
        "reproduced" if dp[a25] > dp[a50] else "not reproduced")


def _fig_5(add: Add, out: dict[str, Any], g: StudyGrid) -> None:
    """Fig. 5: the single-span peaks, coupled against uncoupled, the two-span beam."""
    two = out["two_dof"]
    sw = two["sweeps"]
    alphas = np.asarray(sw["alphas"])
    su = np.array([r["steady"]["max_yg"] for r in sw["single_span/uncoupled"]])
    sc = np.array([r["steady"]["max_yg"] for r in sw["single_span/coupled"]])
    sc1 = np.array([r["first"]["max_yg"] for r in sw["single_span/coupled"]])
    iu, ic, ic1 = int(np.argmax(su)), int(np.argmax(sc)), int(np.argmax(sc1))
    add("fig5_uncoupled_peak", f"{su[iu]:.3f} at v/v_c = {alphas[iu]:.2f}",
        "reproduced" if abs(su[iu] - 1.7) < 0.05 and abs(alphas[iu] - 0.6) <= 0.1 else "not reproduced",
        "the moving-force problem: the library (Fryba-checked) gives the same to "
        f"{two['check_library_uncoupled']['single_span']['max_abs_deviation']:.1e}")
    ode_dev = max(c["max_abs_deviation"] for c in two["check_ode_coupled"]) if two["check_ode_coupled"] else float("nan")
    add("fig5_coupled_peak", f"steady state: {sc[ic]:.3f} at v/v_c = {alphas[ic]:.2f}, and "
                             f"{sc[alpha_index(g, 0.4)]:.3f} at 0.40; first span from rest: {sc1[ic1]:.3f} at "
                             f"{alphas[ic1]:.2f}",
        "not reproduced",
        "the coupled plant agrees with an independent ODE solution of the same equations to "
        f"{ode_dev:.1e} (in Y_g); the steady-state peak is a resonance of the body mode on the loaded span "
        f"({two['frozen_eigen']['0.50'][0]['frequency_hz']:.2f} Hz with the load at midspan, "
        f"{two['frozen_eigen']['0.00'][0]['frequency_hz']:.2f} Hz at a support) with the span-passing frequency "
        "v/L, i.e. v/v_c = f/(2 f_1) = 0.26-0.33; nothing in these equations gives 1.5 at 0.4")
    below = alphas < 0.4 - 1e-9
    dev_below = float(np.max(np.abs(sc[below] - su[below]) / su[below])) if below.any() else float("nan")
    add("fig5_agreement", f"largest coupled/uncoupled difference of max Y_g below 0.4: {100 * dev_below:.0f} % "
                          "(steady state)",
        "reproduced" if dev_below < 0.1 else "not reproduced",
        "" if dev_below < 0.1 else "agreement holds only below about 0.2; the resonance at 0.26-0.33 lies in "
        "the range the study calls 'good agreement'")
    tu = np.array([[r["steady"]["max_yg_xi0.5"], r["steady"]["max_yg_xi1.5"]] for r in sw["two_span/uncoupled"]])
    tc = np.array([[r["steady"]["max_yg_xi0.5"], r["steady"]["max_yg_xi1.5"]] for r in sw["two_span/coupled"]])
    lo = alphas < 0.5 - 1e-9
    ratio_lo = float(np.max(tu[lo].max(axis=1) / su[lo])) if lo.any() else float("nan")
    hi = alphas > 0.6 + 1e-9
    ratio_hi = float(np.max(tu[hi].max(axis=1) / su[hi])) if hi.any() else float("nan")
    add("fig5_two_span", f"uncoupled two-span / single-span max Y_g below 0.5: at most {ratio_lo:.2f}; "
                         f"above 0.6 up to {ratio_hi:.2f}",
        "reproduced (below 0.5)" if ratio_lo < 0.8 else "not reproduced",
        "above 0.6 the two-span beam is worse: the load reaches the second span while the beam still rings "
        "from the first (docs/guideway.md)")
    d1 = float(np.mean(np.abs(sc - su) / su))
    d2 = float(np.mean(np.abs(tc.max(axis=1) - tu.max(axis=1)) / tu.max(axis=1)))
    add("fig5_two_span_coupling", f"mean |coupled - uncoupled| / uncoupled of max Y_g: single {100 * d1:.0f} %, "
                                  f"two-span {100 * d2:.0f} %",
        "reproduced" if d2 < 0.8 * d1 else "not reproduced (about equal)" if d2 < 1.2 * d1 else "not reproduced")
    ap = {k: np.array([r["steady"]["max_yp_acc"] for r in sw[k]]) for k in sw if k != "alphas"}
    asx = {k: np.array([r["steady"]["max_ys_acc"] for r in sw[k]]) for k in sw if k != "alphas"}
    frac_p = float(np.mean(ap["two_span/uncoupled"][lo] < ap["single_span/uncoupled"][lo])) if lo.any() else float("nan")
    frac_s = float(np.mean(asx["two_span/uncoupled"][lo] < asx["single_span/uncoupled"][lo])) if lo.any() else float("nan")
    add("fig5_two_span_acc", f"uncoupled, v/v_c < 0.5: two-span primary max below single span at "
                             f"{100 * frac_p:.0f} % of the speeds, secondary at {100 * frac_s:.0f} %",
        "reproduced (below 0.5)" if frac_p >= 0.75 and frac_s >= 0.75 else "partly")


def _figs_6_9(add: Add, out: dict[str, Any], g: StudyGrid) -> None:
    """Figs. 6-9: one car with N magnets."""
    mag = out["magnets"]
    n_list = [str(n) for n in g.magnets]
    at100 = {n: mag["steady"][n]["max_sag_ratio"] for n in mag["steady"]}
    add("fig67_one_magnet", "max sag / (W L^3 / 48 EI) at 100 m/s: " + ", ".join(f"N={n}: {at100[n]:.3f}" for n in at100)
        + "; quasi-static: " + ", ".join(f"N={n}: {mag['quasi_static'][n] / mag['static_point_sag']:.3f}"
                                         for n in mag["quasi_static"]),
        "reproduced" if all(at100["1"] >= at100[n] for n in at100) else "not reproduced",
        "statically the N loads spread over the car give 0.6875 (N = 2), 0.6406 (4), 0.6289 (8) of the point "
        "load's deflection (influence lines); the limit of a uniform load is 5/8")
    if "4" in mag["sweep"] and "8" in mag["sweep"]:
        v = np.asarray(mag["speeds"])
        s4 = np.array([r["max_sag_m"] for r in mag["sweep"]["4"]])
        s8 = np.array([r["max_sag_m"] for r in mag["sweep"]["8"]])
        d48 = float(np.max(np.abs(s4 - s8)[v > 50] / s8[v > 50])) if (v > 50).any() else float("nan")
        add("fig7_four_eight", f"largest |N=4 - N=8| / N=8 above 50 m/s: {100 * d48:.1f} %",
            "reproduced" if d48 < 0.05 else "not reproduced")
    pp = {n: mag["steady"][n]["pkpk_steady_max_g"] for n in mag["steady"]}
    extra = ""
    if "16" in pp and "8" in pp:
        extra = f"; N = 16 vs 8: {100 * (pp['16'] - pp['8']) / pp['8']:+.0f} %"
    add("fig8_levels", "steady peak-to-peak body acceleration at 100 m/s: "
        + ", ".join(f"N={n}: {pp[n]:.3f} g" for n in pp) + extra,
        "reproduced" if pp["1"] > pp[n_list[-1]] else "not reproduced")


def _figs_10_14(add: Add, out: dict[str, Any], g: StudyGrid) -> None:
    """Figs. 10-14: M cars x 8 magnets; the intercar stiffness."""
    cars = out["cars"]
    c_list = list(cars["sweep"])
    sag100 = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["max_sag_m"] for c in c_list}
    spread = (max(sag100.values()) - min(sag100.values())) / min(sag100.values())
    grows = []
    for c in c_list:
        s = np.array([r["max_sag_m"] for r in cars["sweep"][c]])
        grows.append(bool(s[-1] > s[0]))
    add("fig1011_cars", "max sag at 100 m/s: " + ", ".join(f"{c} car(s): {1e3 * sag100[c]:.2f} mm" for c in c_list)
        + f" (spread {100 * spread:.1f} %); larger at the highest than at the lowest speed for "
          f"{sum(grows)}/{len(grows)} consists",
        "reproduced" if spread < 0.03 and all(grows) else "partly",
        "car length = span length: every span carries one car's worth of magnets, whatever the train length")
    pk = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["pkpk_steady_g"] for c in c_list}
    single = pk["1"][0]
    multi = max(max(p) for c, p in pk.items() if c != "1") if len(pk) > 1 else float("nan")
    inter = out["intercar"]
    diag = inter.get("diagnosis")
    why = ("the cars' bodies are mass-controlled at the span-passing frequency: m_s (2 pi v/L)^2 = "
           f"{inter['mass_controlled']['m_s_omega2_at_span_frequency']:.2e} N/m >> k_v = 2.26e5 N/m, so the "
           "intercar spring hardly matters; the multicar bodies ride smoother because their spans are loaded "
           "by the neighbouring cars' magnets too (more uniform deflection under each car)")
    if diag:
        d1c = diag["diag/1car/uncoupled"]["pkpk_steady_max_g"]
        d2c = diag["diag/2cars/kv0/uncoupled"]["pkpk_steady_g"]
        why += (f"; uncoupled with k_v = 0 (cars interact only through the beam loads): 1 car {d1c:.3f} g, "
                f"2 cars {d2c[0]:.3f} / {d2c[1]:.3f} g")
    means = {c: cars["sweep"][c][cars["speeds"][c].index(g.reference_speed)]["pkpk_steady_mean_g"] for c in c_list}
    add("fig1213_single_largest", "steady peak-to-peak at 100 m/s [g], per car front to rear: " + "; ".join(
        f"{c} car(s): " + "/".join(f"{x:.3f}" for x in p) for c, p in pk.items()) + "; mean over the cars: "
        + ", ".join(f"{c}: {means[c]:.3f}" for c in c_list) + "; at every speed of Fig. 13 the single car is "
        + ("the largest" if all(cars["sweep"]["1"][cars["speeds"]["1"].index(v)]["pkpk_steady_max_g"]
                                > cars["sweep"][c][i]["pkpk_steady_max_g"]
                                for c in c_list if c != "1" for i, v in enumerate(cars["speeds"][c])
                                if v in cars["speeds"]["1"]) else "not always the largest"),
        "reproduced" if single > multi else "not reproduced", why)
    runs = inter["runs"]
    kvs = sorted(runs, key=float)
    desc = [runs[k]["pkpk_steady_max_g"] for k in kvs]
    mono = all(desc[i] >= desc[i + 1] for i in range(len(desc) - 1))
    add("fig14_kv", "2 cars at 100 m/s, steady peak-to-peak (max over cars) [g]: " + ", ".join(
        f"k_v={float(k):.3g}: {runs[k]['pkpk_steady_max_g']:.4f}" for k in kvs) + "; whole crossing: " + ", ".join(
        f"{float(k):.3g}: {max(runs[k]['pkpk_whole_g']):.4f}" for k in kvs),
        "reproduced" if mono else "not reproduced",
        "" if mono else "between k_v = 0 and 2.26e6 N/m the accelerations change by a few per cent only "
        "(mass-controlled bodies, see Figs. 12-13); a very stiff k_v puts the cars' relative heave mode "
        f"({runs[kvs[-1]]['body_modes_rigid'][-1]['frequency_hz']:.1f} Hz at k_v = {float(kvs[-1]):.3g}) near the "
        "span-passing frequency and raises the rear car's acceleration")


def _figs_15_17(add: Add, out: dict[str, Any], g: StudyGrid) -> None:
    """Figs. 15-17: ride comfort, the fundamental line per car count, the harmonics over speed."""
    c_list = list(out["cars"]["sweep"])
    psd = out["psd"]
    ok_raw = all(car["limit"]["passes"] for r in psd["by_cars"].values() for car in r["cars"])
    ok_band = all(car["limit_bands"]["passes"] for r in psd["by_cars"].values() for car in r["cars"])
    worst = max(car["limit_bands"]["worst_ratio"] for r in psd["by_cars"].values() for car in r["cars"])
    aw = "; ".join(f"{c} car(s): a_w " + "/".join(f"{car['a_w']:.3f}" for car in r["cars"]) + " m/s^2"
                   for c, r in psd["by_cars"].items())
    aw_ok = all(car["a_w"] < 0.315 for r in psd["by_cars"].values() for car in r["cars"])
    add("fig15_criterion", f"ISO 2631-1 a_w (steady, per car): {aw} (all below 0.315, 'not uncomfortable': "
                           f"{aw_ok}); EXAMPLE curve, band check: {'passes' if ok_band else 'fails'} (worst band "
                           f"{worst:.2f} of its allowance); raw PSD below the curve: {ok_raw}",
        "not checkable (no UTACV curve)",
        "the UTACV curve's numbers are not in the study and not shipped; judged with ISO 2631-1 and the example "
        "ISO-derived curve instead. The steady spectra are lines, whose height in g^2/Hz grows with the record "
        "length (resolution); the band check (each third-octave band's mean square against the curve times the "
        "band width, how the example curve is defined) does not depend on it")
    l1 = {c: r["cars"][0]["lines_rms_g"][0] for c, r in psd["by_cars"].items()}
    lm = {c: float(np.sqrt(np.mean([car["lines_rms_g"][0] ** 2 for car in r["cars"]])))
          for c, r in psd["by_cars"].items()}
    bm = {c: r["cars"][0]["body_mode_peak_whole_g2"] for c, r in psd["by_cars"].items()}

    def decreasing(d: dict[str, float]) -> bool:   # strictly, by more than 1 % per added car
        vals = [d[c] or 0.0 for c in c_list]
        return all(vals[i + 1] < 0.99 * vals[i] for i in range(len(vals) - 1))
    dec_front, dec_mean = decreasing(l1), decreasing(lm)
    verdict = ("reproduced" if dec_front else "reproduced for the train (r.m.s. over its cars)" if dec_mean
               else "not reproduced")
    add("fig15_fundamental", "line at v/L = 4 Hz [mg rms], front car: " + ", ".join(
        f"{c} car(s) {1e3 * l1[c]:.2f}" for c in l1) + "; r.m.s. over the train's cars: " + ", ".join(
        f"{c}: {1e3 * lm[c]:.2f}" for c in lm) + "; front car's body-mode (0.5-1.6 Hz) peak over the whole "
        "crossing [g^2/Hz]: " + ", ".join(f"{c}: {bm[c]:.2e}" for c in bm),
        verdict, "'fundamental' read as the first span-passing harmonic v/L (the steady state has only the "
        "lines k v/L); the front car's line drops from 1 to 2 cars and then stays: a car is influenced by "
        "its neighbours' loads on the shared spans, the front car has one neighbour whatever the train length")
    ok = []
    for tag in ("one_car", "two_cars"):
        for v, r in psd[tag].items():
            lines = r["cars"][0]["lines_rms_g"]
            k = int(np.argmax(lines)) + 1
            ok.append(f"{tag} {v} m/s: strongest line k = {k} at {k * r['span_frequency_hz']:.2f} Hz")
    add("fig1617_harmonics", "; ".join(ok), "reproduced", "the lines sit at k v / L (span passing)")

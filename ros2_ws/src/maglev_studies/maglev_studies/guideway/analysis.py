"""All numbers of a study run from its points' records (``analyse``): the 2-DOF sweeps and
their checks, one car with N magnets, M cars, the intercar stiffness, the PSDs; then the
statements are judged (``maglev_studies.guideway.judging``)."""
from __future__ import annotations

import math
import sys
import time
from typing import Any, TextIO

import numpy as np

from maglev_sim.constants import STANDARD_GRAVITY as G0
from maglev_sim.guideway import static_midspan_deflection
from maglev_sim.parameters import load_study_parameters
from maglev_sweeps.progress import progress_bar

from .checks import frozen_eigen, library_moving_force, ode_two_dof_single_span, vehicle_body_modes
from .configs import EXACT_SPANS, StudyGrid, alpha_index
from .judging import judge
from .plan import Study, exact_key, history_key, sweep_key
from .references import (nondimensional_vehicle, omega_1, quasi_static_max_midspan, reference_deflection,
                         table1_beam, table1_car_weight, two_dof_beam)


def analyse(st: Study, progress: bool = False, stream: TextIO | None = None) -> dict[str, Any]:
    """All numbers of the study run (JSON-able, plus arrays for the figures under '_plot');
    ``progress``: a bar of the independent checks on ``stream`` (default stdout)."""
    out: dict[str, Any] = {"_plot": {}}
    plot = out["_plot"]
    g = st.grid
    with progress_bar(2 * len(g.alphas) + len(g.ode_alphas), "[guideway_study] checks", unit="check",
                      stream=stream or sys.stdout, enabled=progress) as bar:
        out["two_dof"] = _two_dof(st, plot, bar)
    out["magnets"] = _magnets(st, plot)
    out["cars"] = _cars(st, plot)
    out["intercar"] = _intercar(st, plot)
    out["psd"] = _psd(st, plot)
    out["statements"] = judge(out, st.grid)
    return out


def analyse_cases(st: Study) -> dict[str, Any]:
    """The numbers of a study run by case (``StudyGrid.figures``): the same JSON sections as
    the whole study's for the figures chosen (Fig. 5: ``two_dof.sweeps``, and with ``steady:
    exact`` ``two_dof.steady_exact``: the plant's exact repetitive state per layout, coupling
    and v/v_c beside its lead-in and, single span, the independent model's; Fig. 7: ``magnets.sweep``); no statements are judged
    (they need the whole study)."""
    g = st.grid
    out: dict[str, Any] = {"_plot": {}, "cases": {"figures": list(g.figures), "alphas": list(g.alphas),
                                                  "rate_hz": g.sweep_rate, "modes": g.modes, "steady": g.steady,
                                                  "lead_in_s": g.settle_time},
                           "statements": []}
    if g.wants(5):
        vehicle = nondimensional_vehicle()
        beam1 = two_dof_beam("single_span", g.modes)
        y_m = reference_deflection(beam1, vehicle)
        two: dict[str, Any] = {"vehicle_parameters": vehicle, "y_m": y_m, "critical_speed": beam1.critical_speed,
                               "acc_reference": omega_1(beam1) ** 2 * abs(y_m)}
        sweeps = {f"{layout}/{coupling}": [st.rec(sweep_key(layout, coupling, a))["two_dof"] for a in g.alphas]
                  for layout in ("single_span", "two_span") for coupling in ("uncoupled", "coupled")}
        two["sweeps"] = {"alphas": list(g.alphas), **sweeps}
        if g.steady == "exact":
            two["steady_exact"] = _steady_exact(st, g, vehicle, beam1, y_m, sweeps)
        out["two_dof"] = two
    if g.wants(7):
        beam = table1_beam() if g.modes is None else table1_beam().replace(n_modes=g.modes)
        w_car = table1_car_weight()
        mag: dict[str, Any] = {"car_weight": w_car, "sweep": {}, "quasi_static": {}, "speeds": list(g.magnet_speeds)}
        for n in g.magnets:
            mag["sweep"][str(n)] = [st.rec(f"magnets/{n}/sweep/{v:.0f}")["table1"] for v in g.magnet_speeds]
            offs = st.cfg(f"magnets/{n}/sweep/{g.magnet_speeds[0]:.0f}").consist().magnet_offsets
            mag["quasi_static"][str(n)] = quasi_static_max_midspan(beam, offs, np.full(offs.size, w_car / offs.size))
        out["magnets"] = mag
    return out


def _steady_exact(st: Study, g: StudyGrid, vehicle: dict[str, float], beam1, y_m: float,
                  sweeps: dict[str, Any]) -> dict[str, Any]:
    """Fig. 5 in the exact repetitive state, per layout, coupling and v/v_c: the plant's
    (``steady: exact`` runs, maglev_numeric.steady: the fixed point of the loop's own
    one-span map) max Y_g on the measured span and with the free vibration after it, its
    residual, beside the plant's lead-in (the sweep's last span / beam) and, single span, the
    independent model's exact state (maglev_studies.guideway.steady: DOP853 on the
    moving-oscillator equations, continuous time) and the plant's difference from it."""
    from .steady import exact_state

    out: dict[str, Any] = {
        "method": "the plant's own loop: steady exact (maglev_numeric.steady, the fixed point of the one-span map "
                  "of the numeric path's loop, set at the measured span's entry, the first of "
                  f"{EXACT_SPANS['single_span']} spans / beam of {EXACT_SPANS['two_span']})",
        "cross_check": "single span: the independent moving-oscillator model (maglev_studies.guideway.steady: "
                       "DOP853, rtol 1e-10, continuous time; linear, one solve); two-span: none",
        "rate_hz": g.sweep_rate, "rows": {}}
    for layout in ("single_span", "two_span"):
        for coupling in ("uncoupled", "coupled"):
            rows = []
            for a, lead_in in zip(g.alphas, sweeps[f"{layout}/{coupling}"]):
                p = st.rec(exact_key(layout, coupling, a))["two_dof_exact"]
                row: dict[str, Any] = {"alpha": a, "max_yg_exact": p["max_yg"], "plant": p,
                                       "residual": p["steady"]["residual"],
                                       "max_yg_plant_lead_in": lead_in["steady"]["max_yg"],
                                       "lead_in_relative_difference":
                                           (lead_in["steady"]["max_yg"] - p["max_yg"]) / p["max_yg"]}
                if layout == "single_span":
                    e = exact_state(vehicle, beam1, a * beam1.critical_speed, coupled=coupling == "coupled")
                    model = {"max_yg": e["max_sag_with_free_vibration_m"] / abs(y_m),
                             "max_yg_on_span": e["max_sag_on_span_m"] / abs(y_m), "xi_v_at_max": e["xi_v_at_max"],
                             "residual": e["residual"], "spectral_radius": e["spectral_radius"]}
                    row["model"] = model
                    row["plant_minus_model"] = {k: (p[k] - model[k]) / model[k] for k in ("max_yg", "max_yg_on_span")}
                    row["plant_minus_model"]["xi_v_at_max"] = p["xi_v_at_max"] - model["xi_v_at_max"]
                rows.append(row)
            out["rows"][f"{layout}/{coupling}"] = rows
    return out


def _two_dof(st: Study, plot: dict[str, Any], bar) -> dict[str, Any]:
    """Figs. 3-5: the nondimensional vehicle, its histories and sweeps, the checks (each
    moving-force and ODE check one step of ``bar``)."""
    g = st.grid
    vehicle = nondimensional_vehicle()
    beam1 = two_dof_beam("single_span")
    y_m = reference_deflection(beam1, vehicle)
    a_ref = omega_1(beam1) ** 2 * abs(y_m)
    vc = beam1.critical_speed
    L = beam1.span_length
    two = {"vehicle_parameters": vehicle, "y_m": y_m, "acc_reference": a_ref, "omega_1": omega_1(beam1),
           "critical_speed": vc,
           "ratios": {"mass_ratio": (vehicle["primary_mass"] + vehicle["secondary_mass"]) / (beam1.mass_per_length * L),
                      "primary_secondary": vehicle["primary_mass"] / vehicle["secondary_mass"],
                      "beam_primary": omega_1(beam1) / math.sqrt(vehicle["primary_stiffness"] / vehicle["primary_mass"]),
                      "secondary_primary": math.sqrt(vehicle["secondary_stiffness"] / vehicle["secondary_mass"]
                                                     / (vehicle["primary_stiffness"] / vehicle["primary_mass"]))}}
    hist = {}
    for alpha in g.history_alphas:
        for coupling in ("uncoupled", "coupled"):
            rec = st.rec(history_key("single_span", coupling, alpha))
            m = rec["two_dof"]
            hist[f"{coupling}/{alpha:.2f}"] = {k: m[k] for k in ("steady", "steady_residual", "spans", "speed")}
            plot[f"history/{coupling}/{alpha:.2f}"] = rec["history"]
    two["histories"] = hist
    sweeps: dict[str, Any] = {}
    for layout in ("single_span", "two_span"):
        for coupling in ("uncoupled", "coupled"):
            rows = [st.rec(sweep_key(layout, coupling, a))["two_dof"] for a in g.alphas]
            sweeps[f"{layout}/{coupling}"] = rows
    two["sweeps"] = {"alphas": list(g.alphas), **sweeps}
    # checks: library (uncoupled), ODE (coupled), eigenvalues, rate
    two["check_library_uncoupled"] = _library_check(g, vehicle, vc, y_m, sweeps, bar)
    two["check_ode_coupled"] = _ode_check(st, vehicle, beam1, y_m, bar)
    two["frozen_eigen"] = {f"{xi:.2f}": frozen_eigen(vehicle, beam1, xi) for xi in (0.0, 0.25, 0.5)}
    if g.rate_check:
        hi = st.rec("check/rate/2dof")["two_dof"]["steady"]
        lo = sweeps["single_span/coupled"][alpha_index(g, 0.3)]["steady"]
        two["check_rate"] = {"alpha": 0.3, "rate_1000": hi, f"rate_{g.sweep_rate:.0f}": lo,
                             "relative": {k: (lo[k] - hi[k]) / hi[k] for k in hi if k.startswith("max_")}}
    return two


def _library_check(g: StudyGrid, vehicle: dict[str, float], vc: float, y_m: float, sweeps: dict[str, Any],
                   bar) -> dict[str, Any]:
    """The uncoupled plant's max Y_g against the moving-force library, per layout and speed."""
    weight2 = (vehicle["primary_mass"] + vehicle["secondary_mass"]) * G0
    lib = {}
    for layout in ("single_span", "two_span"):
        b = two_dof_beam(layout)
        res = []
        for a in g.alphas:
            res.append(library_moving_force(b, layout, weight2, a * vc))
            bar.update()
        plant = [r["steady"] for r in sweeps[f"{layout}/uncoupled"]]
        keys = ["xi0.5"] if layout == "single_span" else ["xi0.5", "xi1.5"]
        devs = [max(abs(p["max_yg" + ("" if layout == "single_span" else "_" + k)] - r[k] / abs(y_m)) for k in keys)
                for p, r in zip(plant, res)]
        i = int(np.argmax(devs))
        lib[layout] = {"max_yg": [{k: r[k] / abs(y_m) for k in keys} for r in res], "max_abs_deviation": devs[i],
                       "at_alpha": g.alphas[i], "plant_rate_hz": g.sweep_rate}
    return lib


def _ode_check(st: Study, vehicle: dict[str, float], beam1, y_m: float, bar) -> list[dict[str, Any]]:
    """The coupled plant's per-span max Y_g against the independent ODE solution."""
    g = st.grid
    vc = beam1.critical_speed
    ode = []
    for alpha in g.ode_alphas:
        t0 = time.monotonic()
        sags = ode_two_dof_single_span(vehicle, beam1, alpha * vc, g.ode_spans)
        key = history_key("single_span", "coupled", alpha) if alpha in g.history_alphas else \
            sweep_key("single_span", "coupled", alpha)
        plant = [-x for x in st.rec(key)["span_min_midspan"][:g.ode_spans]]
        ode.append({"alpha": alpha, "ode_yg": [s / abs(y_m) for s in sags], "plant_yg": [p / abs(y_m) for p in plant],
                    "plant_rate_hz": 1.0 / st.cfg(key).control_period,
                    "max_abs_deviation": max(abs(a - b) / abs(y_m) for a, b in zip(sags, plant)),
                    "wall_time": time.monotonic() - t0})
        bar.update()
    return ode


def _magnets(st: Study, plot: dict[str, Any]) -> dict[str, Any]:
    """Figs. 6-9: one car, N magnets."""
    g = st.grid
    beam = table1_beam()
    w_car = table1_car_weight()
    static = -static_midspan_deflection(beam, -w_car)
    mag: dict[str, Any] = {"car_weight": w_car, "static_point_sag": static, "steady": {}, "sweep": {},
                           "quasi_static": {}}
    for n in g.magnets + g.magnet_check:
        mag["steady"][str(n)] = st.rec(f"magnets/{n}/steady")["table1"]
        offs = st.cfg(f"magnets/{n}/steady").consist().magnet_offsets
        mag["quasi_static"][str(n)] = quasi_static_max_midspan(beam, offs, np.full(offs.size, w_car / offs.size))
        plot[f"magnets/{n}"] = st.run(f"magnets/{n}/steady")
    for n in g.magnets:
        mag["sweep"][str(n)] = [st.rec(f"magnets/{n}/sweep/{v:.0f}")["table1"] for v in g.magnet_speeds]
    mag["speeds"] = list(g.magnet_speeds)
    return mag


def _cars(st: Study, plot: dict[str, Any]) -> dict[str, Any]:
    """Figs. 10-13: M cars x 8 magnets over speed."""
    g = st.grid
    cars: dict[str, Any] = {"sweep": {}, "speeds": {}}
    for c in g.cars:
        speeds = sorted({float(k.split("/")[2]) for k in st.records if k.startswith(f"cars/{c}/")}
                        | {float(k.split("/")[2]) for k in st.alias if k.startswith(f"cars/{c}/")})
        cars["speeds"][str(c)] = speeds
        cars["sweep"][str(c)] = [st.rec(f"cars/{c}/{v:.0f}")["table1"] for v in speeds]
        plot[f"cars/{c}"] = st.run(f"cars/{c}/{g.reference_speed:.0f}")
    return cars


def _intercar(st: Study, plot: dict[str, Any]) -> dict[str, Any]:
    """Fig. 14: two cars, the intercar stiffness varied; the diagnosis and rate-check runs."""
    g = st.grid
    beam = table1_beam()
    kv_default = load_study_parameters().vehicle_sets["table1"].intercar_stiffness
    inter = {"default_kv": kv_default, "runs": {}}
    for kv in g.intercar:
        m = dict(st.rec(f"intercar/{kv:g}")["table1"])
        m["body_modes_rigid"] = vehicle_body_modes(st.cfg(f"intercar/{kv:g}"))
        inter["runs"][f"{kv:g}"] = m
        plot[f"intercar/{kv:g}"] = st.run(f"intercar/{kv:g}")
    f_span = g.reference_speed / beam.span_length
    inter["mass_controlled"] = {"m_s_omega2_at_span_frequency": load_study_parameters().vehicle_sets["table1"]
                                .vehicle.secondary_mass * (2 * math.pi * f_span) ** 2, "span_frequency_hz": f_span}
    if g.diagnostics:
        inter["diagnosis"] = {k: st.rec(k)["table1"] for k in ("diag/1car/uncoupled", "diag/2cars/kv0/uncoupled")}
    if g.rate_check:
        hi = st.rec("check/rate/table1/1000")["table1"]
        lo = st.rec(f"check/rate/table1/{g.sweep_rate:.0f}")["table1"]
        inter["check_rate"] = {"rate_1000": {"max_sag_m": hi["max_sag_m"], "pkpk_steady_max_g": hi["pkpk_steady_max_g"]},
                               f"rate_{g.sweep_rate:.0f}": {"max_sag_m": lo["max_sag_m"],
                                                            "pkpk_steady_max_g": lo["pkpk_steady_max_g"]}}
    return inter


def _psd(st: Study, plot: dict[str, Any]) -> dict[str, Any]:
    """Figs. 15-17: the PSDs by car count at 100 m/s and by speed for one and two cars."""
    from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

    g = st.grid
    limit = LimitCurve.load(example_limit_curve_path())
    psd: dict[str, Any] = {"limit_curve": limit.name, "by_cars": {}, "one_car": {}, "two_cars": {}}
    for c in g.cars:
        psd["by_cars"][str(c)] = st.rec(f"cars/{c}/{g.reference_speed:.0f}")["psd"]
    for c, tag in ((1, "one_car"), (2, "two_cars")):
        if c in g.cars:
            for v in g.psd_speeds:
                psd[tag][f"{v:.0f}"] = st.rec(f"cars/{c}/{v:.0f}")["psd"]
    plot["limit"] = limit
    return psd

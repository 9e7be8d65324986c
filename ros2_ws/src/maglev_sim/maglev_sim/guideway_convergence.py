"""How close the flexible-guideway step (maglev_sim.guideway_coupling) comes to the exact
solution, and how fast it converges with the control period (docs/guideway.md).

The reference is an ODE solution written here apart from the step: the vehicle
(maglev_sim.vehicle's M, C, K) and the modes of every beam, the closed-form mode shapes
(``BeamModes.shapes/slopes``, not the step's table), y_i = w(x_j(t), t) and
y_i' = dw/dt + v dw/dx under each magnet, the force of Eq. 15 on the beam (coupled) or the
weight alone (uncoupled), solved by scipy's DOP853 (rtol 1e-11) piece by piece between the
times a magnet crosses a beam end. The plant runs passive (no actuator force) over a
crossing (no irregularity), as the study's Figs. 3-5 do.

    table = convergence_table()          # the 2-DOF TR06 case of docs/guideway.md
    python scripts/guideway_convergence.py   # prints it, saves out/bench/guideway_convergence.json
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from .consist import Consist
from .guideway import load_beam_parameters
from .guideway_coupling import FlexibleGuideway, GuidewayConfig
from .parameters import VehicleParameters, load_study_parameters

SAMPLE = 2.0e-3          # [s] the errors are taken at these times (at 4 ms below 500 Hz)
RATES = (250.0, 500.0, 1000.0, 2000.0, 4000.0, 8000.0)


@dataclass(frozen=True)
class Case:
    """A passive crossing: 2-DOF TR06 (Table 2) over two single spans at 150 m/s by default
    (v/v_c = 0.60), the front magnet on the line at ``entry`` [s], ``duration`` [s] simulated."""

    layout: str = "single_span"
    spans: int = 2
    coupling: str = "coupled"
    speed: float = 150.0
    entry: float = 0.02
    duration: float = 0.8
    cars: int = 1
    magnets_per_car: int = 1

    def guideway(self, vehicle: VehicleParameters | None = None) -> FlexibleGuideway:
        consist = Consist(n_cars=self.cars, magnets_per_car=self.magnets_per_car)
        cfg = GuidewayConfig(kind=self.layout, coupling=self.coupling, n_spans=self.spans,
                             beam=load_beam_parameters(), entry_time=self.entry)
        return FlexibleGuideway(cfg, vehicle or load_study_parameters().vehicle, consist, self.speed)


def sample_times(case: Case) -> np.ndarray:
    return np.arange(1, int(round(case.duration / SAMPLE)) + 1) * SAMPLE


def ode_reference(case: Case, rtol: float = 1e-11) -> np.ndarray:
    """DOP853 solution at ``sample_times(case)``: rows [y (nd), y' (nd), q (n_beams * n_modes),
    q' (...)] (y up positive about static equilibrium, q as FlexibleGuideway.q)."""
    from scipy.integrate import solve_ivp

    g = case.guideway()
    mck = g._mck
    nd, n, nm, nb = mck.m.shape[0], g.consist.n_magnets, g.n_modes, g.n_beams
    minv = 1.0 / np.diag(mck.m)
    m_n = g.modes.modal_masses
    c_n = 2.0 * g.modes.damping * g.modes.omegas * m_n
    k_n = g.modes.omegas ** 2 * m_n
    cp, kp, v = g.c_p, g.k_p, g.speed

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        y, yd = s[:nd], s[nd:2 * nd]
        q = s[2 * nd:2 * nd + nb * nm].reshape(nb, nm)
        qd = s[2 * nd + nb * nm:].reshape(nb, nm)
        beam, local = g.locate(g.positions(t))
        phi, slope = g.modes.shapes(local), g.modes.slopes(local)
        bq = np.vstack([q, np.zeros(nm)])[beam]
        bqd = np.vstack([qd, np.zeros(nm)])[beam]
        y_i = (phi * bq).sum(axis=1)
        dy_i = (phi * bqd).sum(axis=1) + v * (slope * bq).sum(axis=1)
        ydd = minv * (-mck.c @ yd - mck.k @ y + mck.c_g @ dy_i + mck.k_g @ y_i)
        force = -g.weights.copy()
        if g.coupled:
            force += cp * (yd[:n] - dy_i) + kp * (y[:n] - y_i)
        modal = np.zeros((nb + 1, nm))
        np.add.at(modal, beam, phi * force[:, None])
        qdd = (modal[:nb] - c_n * qd - k_n * q) / m_n
        return np.concatenate([yd, ydd, qd.ravel(), qdd.ravel()])

    t_s = sample_times(case)
    t_end = float(t_s[-1])
    events = g._events[(g._events > 0.0) & (g._events < t_end)]
    edges = np.unique(np.concatenate([[0.0], events, [t_end]]))
    state = np.zeros(2 * nd + 2 * nb * nm)
    out = np.zeros((t_s.size, state.size))
    for a, b in zip(edges[:-1], edges[1:]):
        sol = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=rtol, atol=1e-14, dense_output=True)
        inside = (t_s >= a) & (t_s <= b)
        if inside.any():
            out[inside] = sol.sol(t_s[inside]).T
        state = sol.y[:, -1]
    return out


def plant_history(case: Case, rate: float, substeps: int = 10) -> tuple[np.ndarray, float]:
    """FlexibleGuideway.step, passive, no irregularity, at ``rate`` [Hz] with ``substeps``
    per period: rows as ``ode_reference`` at the sample times, and the CPU time [s] per step."""
    g = case.guideway()
    period = 1.0 / rate
    n, nd = g.consist.n_magnets, g._mck.m.shape[0]
    every = max(1, int(round(SAMPLE * rate)))          # a period longer than SAMPLE: every other sample
    steps = int(round(sample_times(case)[-1] * rate))
    x = np.zeros(2 * nd)
    zero, r_mid = np.zeros(n), np.zeros((substeps, n))
    forces = (np.zeros(n), np.zeros(n))
    rows = []
    g.step(x.copy(), 0.0, period, r_mid, zero, zero, forces)   # compile / build outside the timing
    g.q[:] = 0.0
    g.qd[:] = 0.0
    c0 = time.process_time()
    for k in range(steps):
        x = g.step(x, k * period, period, r_mid, zero, zero, forces)
        if (k + 1) % every == 0:   # the plant's state: [y, z] with z = y' (no irregularity)
            rows.append(np.concatenate([x, g.q.ravel(), g.qd.ravel()]))
    return np.array(rows), (time.process_time() - c0) / steps


def errors(case: Case, history: np.ndarray, reference: np.ndarray) -> dict[str, float]:
    """Largest differences [m] over the samples: midspan deflection (any span), y_p (any
    magnet), y_s (any car). ``history`` may hold every stride-th sample of ``reference``
    (a period longer than SAMPLE)."""
    g = case.guideway()
    nd, n, nb, nm = g._mck.m.shape[0], g.consist.n_magnets, g.n_beams, g.n_modes

    def midspans(rows: np.ndarray) -> np.ndarray:
        q = rows[:, 2 * nd:2 * nd + nb * nm].reshape(len(rows), nb, nm)
        return (g._mid_phi[None] * q[:, g._mid_beam]).sum(axis=-1)

    stride = reference.shape[0] // history.shape[0]      # a long period samples every stride-th time
    reference = reference[stride - 1::stride][:history.shape[0]]
    d = history - reference
    return {"midspan": float(np.abs(midspans(history) - midspans(reference)).max()),
            "y_p": float(np.abs(d[:, :n]).max()), "y_s": float(np.abs(d[:, n:nd]).max()),
            "peak_midspan": float(np.abs(midspans(reference)).max())}


def convergence_table(case: Case = Case(), rates: tuple[float, ...] = RATES, substeps: int = 10,
                      self_reference: float = 8000.0) -> dict[str, Any]:
    """Errors at each control rate against the DOP853 solution and against the plant itself
    at ``self_reference`` Hz (the docs' earlier measure), with the observed orders."""
    ref = ode_reference(case)
    runs = {rate: plant_history(case, rate, substeps) for rate in sorted(set(rates) | {self_reference})}
    rows = []
    for rate in rates:
        hist, cpu = runs[rate]
        rows.append({"rate_hz": rate, "vs_ode": errors(case, hist, ref),
                     "vs_self": errors(case, hist, runs[self_reference][0]), "cpu_per_step_s": cpu})
    for a, b in zip(rows[:-1], rows[1:]):
        b["order_vs_ode"] = {k: float(np.log2(a["vs_ode"][k] / b["vs_ode"][k]))
                             for k in ("midspan", "y_p", "y_s") if b["vs_ode"][k] > 0}
    return {"case": case.__dict__, "substeps": substeps, "rows": rows}

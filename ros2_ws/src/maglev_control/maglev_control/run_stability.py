"""The closed loop's poles of a run, and the start-up check that refuses an unstable one (no rclpy).

``loop_poles(run)`` gives the continuous closed loop of one car and the sampled-data loop
as the run closes it (``LoopPoles``); ``check_loop_stability(run)`` raises ParameterError
naming the unstable poles, the inputs and the way out. ``run`` is a run configuration
(maglev_bringup.graph_config.RunConfig: the law values of maglev_control.law_params and
the plant side's of maglev_sim.run_params).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from maglev_sim.actuators import PrimaryActuatorConfig
from maglev_sim.parameters import ParameterError
from maglev_sim.sensors import SensorConfig


UNSTABLE_TOLERANCE = 1e-9   # |z| > 1 + tol (sampled) or Re(s) > tol |s| (continuous) is unstable


@dataclass(frozen=True)
class LoopPoles:
    """The poles the start-up stability check looks at (``loop_poles``).

    ``continuous``: eigenvalues [1/s] of ``maglev_control.designs.closed_loop`` of one car
    (the design's vehicle and laws with this run's overrides, per-car totals).
    ``sampled``: eigenvalues z of that car's sampled-data loop as the run closes it: the
    vehicle held over each control period (exact ZOH), the lag-lead discretised as the
    controller does (``discretisation``), the skyhook on the integrated mean accelerometer
    (``integrator``), the electro-hydraulic actuator's lag if selected, and the loop's
    transport delay (``sensors.delay_steps``, plus one period in real-time mode). Not in
    the model: intercar coupling, a flexible guideway, the complementary estimator, sensor
    noise, force/stroke limits and the ER damper's clipping (nonlinear), and a channel run
    by a plug-in law or an external controller (left out: that actuator counts as passive).
    """

    continuous: np.ndarray
    sampled: np.ndarray
    period: float

    def unstable_continuous(self) -> list[complex]:
        return sorted((complex(p) for p in self.continuous
                       if p.real > UNSTABLE_TOLERANCE * max(1.0, abs(p)) and p.imag >= 0), key=lambda p: -p.real)

    def unstable_sampled(self) -> list[complex]:
        return sorted((complex(z) for z in self.sampled if abs(z) > 1.0 + UNSTABLE_TOLERANCE and z.imag >= 0),
                      key=lambda z: -abs(z))

    @property
    def stable(self) -> bool:
        return not self.unstable_continuous() and not self.unstable_sampled()


def _sampled_loop_poles(vehicle, primary, secondary, period: float, discretisation: str, integrator: str,
                        delay: int, eh_bandwidth_hz: float | None) -> np.ndarray:
    """Eigenvalues z of one car's sampled-data closed loop (see LoopPoles)."""
    from scipy.linalg import expm

    from .lag_lead import discrete_coefficients
    from maglev_sim.vehicle import STATE_NAMES, vehicle_matrices

    m = vehicle_matrices(vehicle)
    a, bf = m.a, m.b[:, 1:]                       # inputs f_p, f_s (y_i = 0 for the poles)
    if eh_bandwidth_hz is not None:               # realised f_p' = w (f_p,cmd - f_p)
        w, n0 = 2.0 * math.pi * eh_bandwidth_hz, a.shape[0]
        a2 = np.zeros((n0 + 1, n0 + 1))
        a2[:n0, :n0], a2[:n0, n0], a2[n0, n0] = a, bf[:, 0], -w
        b2 = np.zeros((n0 + 1, 2))
        b2[n0, 0], b2[:n0, 1] = w, bf[:, 1]
        a, bf = a2, b2
    n = a.shape[0]
    blk = np.zeros((n + 2, n + 2))
    blk[:n, :n], blk[:n, n:] = a * period, bf * period
    e = expm(blk)
    ad, bd = e[:n, :n], e[:n, n:]
    sel = np.zeros((2, n))                        # measured: y_p (gap + guideway), v_s (integrated)
    sel[0, STATE_NAMES.index("y_p")] = sel[1, STATE_NAMES.index("v_s")] = 1.0
    # controller: xc' = Ac xc + Bc y, f = Cc xc + Dc y
    ac, bc, cc = [], [], []
    dc = np.zeros((2, 2))
    if primary is not None:                       # u = b0 y + xi, xi' = -a1 xi + (b1 - a1 b0) y, f = -u
        b0, b1, a1 = discrete_coefficients(primary, period, discretisation)
        ac.append(-a1), bc.append([b1 - a1 * b0, 0.0]), cc.append([-1.0, 0.0])
        dc[0, 0] = -b0
    if secondary is not None:
        c = secondary.skyhook_damping
        if integrator == "trapezoidal":           # v_hat_k = (v_k + v_{k-1})/2 (+ a constant)
            ac.append(0.0), bc.append([0.0, 1.0]), cc.append([0.0, -0.5 * c])
            dc[1, 1] = -0.5 * c
        else:                                     # rectangular on the mean accelerometer: v_k
            dc[1, 1] = -c
    nc = len(ac)
    ac_m, bc_m = np.diag(ac) if nc else np.zeros((0, 0)), np.array(bc).reshape(nc, 2)
    cc_m = np.array(cc).T.reshape(2, nc)
    nq = 2 * delay
    big = np.zeros((n + nc + nq, n + nc + nq))
    ix, ic = slice(0, n), slice(n, n + nc)
    f_x, f_c = dc @ sel, cc_m                     # the force computed from sample k
    big[ic, ix], big[ic, ic] = bc_m @ sel, ac_m
    if delay == 0:
        big[ix, ix], big[ix, ic] = ad + bd @ f_x, bd @ f_c
    else:                                         # q_1 <- f; q_{i+1} <- q_i; applied: q_d
        big[ix, ix] = ad
        big[ix, n + nc + nq - 2: n + nc + nq] = bd
        big[n + nc: n + nc + 2, ix], big[n + nc: n + nc + 2, ic] = f_x, f_c
        for i in range(1, delay):
            r = n + nc + 2 * i
            big[r: r + 2, r - 2: r] = np.eye(2)
    return np.linalg.eigvals(big)


def loop_poles(cfg: Any, primary_gain: float | None = None,
               skyhook_damping: float | None = None) -> LoopPoles:
    """The closed loop's poles of ``cfg`` (optionally with another K or c_sky): LoopPoles."""
    from .designs import closed_loop

    vehicle_car, primary, secondary = cfg.project_laws()   # a plug-in's or an external node's law: not known here
    if primary is not None and primary_gain is not None:
        primary = primary.replace(gain=primary_gain)
    if secondary is not None and skyhook_damping is not None:
        secondary = secondary.replace(skyhook_damping=skyhook_damping)
    vehicle = cfg.vehicle_set().per_magnet(1, vehicle_car)      # the whole car (per-car totals)
    continuous = np.linalg.eigvals(closed_loop(vehicle, primary, secondary).A)
    act = PrimaryActuatorConfig(**cfg.primary_actuator)
    sens = SensorConfig(**cfg.sensors)
    delay = int(sens.delay_steps) + (1 if cfg.mode == "realtime" else 0)
    sampled = _sampled_loop_poles(vehicle, primary, secondary, cfg.control_period, cfg.discretisation,
                                  cfg.integrator, delay,
                                  act.bandwidth_hz if act.model == "electrohydraulic" and primary else None)
    return LoopPoles(continuous, sampled, cfg.control_period)


def _largest_stable(cfg: Any, name: str, value: float) -> float | None:
    """The largest stable value of primary_gain / skyhook_damping below ``value`` (bisection),
    None if even zero is unstable."""
    def stable(x: float) -> bool:
        return loop_poles(cfg, **{name: x}).stable
    if not stable(0.0):
        return None
    lo, hi = 0.0, value
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        if hi - lo < 1e-3 * hi:
            break
    return lo


def _z_text(z: complex, period: float) -> str:
    s = np.log(complex(z)) / period
    return (f"z = {z.real:.4g}{z.imag:+.4g}j (|z| = {abs(z):.4g}: grows x{abs(z):.3g} per period; "
            f"s = {s.real:.4g}{abs(s.imag):+.4g}j 1/s, {abs(s.imag) / (2 * math.pi):.4g} Hz)")


def check_loop_stability(cfg: Any) -> None:
    """Refuse a run whose closed loop is unstable (ParameterError naming the inputs, the
    unstable poles and the way out: ``allow_unstable: true`` / ``--allow-unstable``)."""
    poles = loop_poles(cfg)
    if poles.stable:
        return
    vehicle_car, primary, secondary = cfg.project_laws()
    inputs = [f"design = {cfg.design!r}"]
    if primary is not None:
        inputs.append(f"primary_gain = {primary.gain:.4g} N/m" + (" (the design's)" if cfg.primary_gain is None else ""))
    if secondary is not None:
        inputs.append(f"skyhook_damping = {secondary.skyhook_damping:.4g} N s/m"
                      + (" (the design's)" if cfg.skyhook_damping is None else ""))
    inputs.append(f"control_rate = {cfg.control_rate:g} Hz, mode = {cfg.mode!r}")
    if SensorConfig(**cfg.sensors).delay_steps:
        inputs.append(f"sensors.delay_steps = {SensorConfig(**cfg.sensors).delay_steps}")
    if cfg.vehicle_parameters:
        inputs.append(f"vehicle_parameters = {cfg.vehicle_parameters}")
    parts = []
    cont = poles.unstable_continuous()
    if cont:
        parts.append("continuous closed-loop pole(s) " + ", ".join(f"s = {p.real:.4g}{p.imag:+.4g}j 1/s"
                                                                    for p in cont[:4]))
    samp = poles.unstable_sampled()
    if samp:
        parts.append(f"sampled-data pole(s) at {cfg.control_rate:g} Hz " + ", ".join(_z_text(z, poles.period)
                                                                                   for z in samp[:4]))
    hints = []
    for name, law, attr in (("primary_gain", primary, "gain"), ("skyhook_damping", secondary, "skyhook_damping")):
        if law is not None and getattr(law, attr) > 0:
            best = _largest_stable(cfg, name, getattr(law, attr))
            if best is not None and best > 0:
                hints.append(f"{name} below about {best:.3g} is stable here")
    raise ParameterError(
        f"the closed loop is unstable with {', '.join(inputs)}: {'; '.join(parts)}; expected every pole "
        f"inside the unit circle (|z| < 1, Re s < 0)" + (f" ({'; '.join(hints)})" if hints else "")
        + ". Lower the gain, raise control_rate, or set allow_unstable: true (--allow-unstable) to run it anyway")

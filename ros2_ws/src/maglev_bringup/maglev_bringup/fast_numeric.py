"""The numeric loop's fast path: the 2-DOF vehicle's lockstep steps on plain floats.

``maglev_bringup.simulate`` runs read / update / write through ``maglev_sim.loop.ControlLoop``
with the controller classes called directly: about 60 numpy calls on one-element arrays
per step (~70 us). For the common case this module runs the same steps with the same
arithmetic on plain Python floats (~5 us): the plant's update is the same function
(``maglev_sim.plant.affine4``) the plant uses everywhere, and every other operation is the
element-wise operation the array code performs, in the same order, so the result is
bit-identical to the general path (tests/test_fast_numeric.py holds one against the other
for every design and scenario, and through a hand-over).

It applies when (``eligible``): one car with one magnet, ideal actuators, a rigid
guideway, ideal sensors, the mean accelerometer, no fault schedule, no bag being written,
the gap/guideway position estimator and the rectangular velocity integrator; and it takes
over (``resumable``) whenever both command gates are settled (every accepted step leaves
them so).

Hand-over: what the general path reports with an event (the first air gap below the limit,
a touchdown, a non-finite sample, command or state, a diverging loop) is never handled here.
Before it commits step k, the fast path checks for each of them; if one occurs it writes its
state back into the plant, the controllers, the command gates and the loop, and returns k,
so the general path performs step k itself (with its events); ``simulate`` then lets the
fast path take over again. Steps are deterministic, so redoing step k there gives what it
would have given from the start. Later air-gap violations (after the first, no touchdown)
only count, and are counted here.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from maglev_sim.loop import DIVERGED_GAPS, ControlLoop, Recorder
from maglev_sim.plant import affine4


def eligible(loop: ControlLoop, primary: Any, secondary: Any, writing_bag: bool) -> bool:
    """True if ``run`` applies to this run (see the module docstring)."""
    p = loop.plant
    pc, sc = primary.config, secondary.config
    return (p.scalar and p.ideal and p.beam is None and loop.sensors.config.ideal and not loop.faults
            and not writing_bag and loop.settings.accelerometer == "mean"
            and pc.estimator == "gap_guideway" and pc.n_magnets == 1
            and sc.integrator == "rectangular" and sc.n_cars == 1 and sc.n_magnets == 1)


def resumable(loop: ControlLoop) -> bool:
    """True if the fast path can take the loop over at its current step."""
    return not loop.done and all(ch.settled() for ch in loop.channels.values())


def run(loop: ControlLoop, primary: Any, secondary: Any, recorder: Recorder, sensor_log: Any,
        progress: Callable[[int, int], None] | None = None) -> int:
    """Run steps from the current one until the end of the run or a hand-over; returns the step reached.

    ``recorder`` (maglev_sim.loop.Recorder) and ``sensor_log`` (simulate's log: ``arrays``
    with step, time, air_gap, magnet_acceleration, body_acceleration, guideway_deflection,
    and ``count``) are filled for the completed steps, as the general path fills them.
    """
    plant = loop.plant
    n_steps = loop.settings.n_steps
    T = plant.period
    g0 = plant.nominal_air_gap
    diverged = DIVERGED_GAPS * plant.nominal_air_gap
    phi, gf = plant.scalar_coefficients()
    # the laws (maglev_control.controllers): coefficients and state as floats
    b0, b1, a1 = primary.filter.coefficients
    g0_p = primary.estimator.g0
    y_prev, u_prev = primary.filter.scalar_state()
    sc = secondary.config
    leak, dt_s = secondary.body_velocity.leak, secondary.body_velocity.dt
    c_sky = sc.law.skyhook_damping
    share = secondary.share
    semi, g0_s, T_s = sc.semi_active, sc.nominal_air_gap, sc.control_period
    v_s_est, y_p_prev = secondary.scalar_state()
    every = max(1, n_steps // 100)
    gap_limit = loop.settings.min_air_gap
    counted = loop.gap_violations > 0     # the first violation (its event) is the general path's

    x = plant.x.tolist()
    v_prev_p, v_prev_s = plant.previous_velocities()
    rows_state: list[tuple] = []
    rows_sensor: list[tuple] = []
    min_gap = loop.min_gap
    violations = 0
    block_start, blk_yi, blk_dyi, blk_out, blk_xu = -1, None, None, None, None

    def block(k: int):
        start, b = plant.input_block(k)
        return (start, b["y_i"][:, 0].tolist(), b["dy_i"][:, 0].tolist(), b["out_u"][:, :4].tolist(),
                b["x_u"].tolist())

    k = plant.step_index
    # outputs at step k (after the update of step k-1): y_i, dy_i, y_p, y_s, v_p, v_s
    block_start, blk_yi, blk_dyi, blk_out, blk_xu = block(k)
    r = k - block_start
    o = blk_out[r]
    y_i, dy_i = blk_yi[r], blk_dyi[r]
    y_p, y_s, v_p, v_s = x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3]
    while k < n_steps:
        # read: the sensors (ideal: the true channels) and the air-gap watch
        a_p = (v_p - v_prev_p) / T
        a_s = (v_s - v_prev_s) / T
        gap = g0 + y_p - y_i
        below = not gap >= gap_limit   # also NaN (a NaN in the guideway input or the state shows here or in s below)
        if below and not (counted and gap >= 0.0):   # NaN, touchdown, or the first violation: its event
            break
        # update: the lag-lead on the gap/guideway estimate, the skyhook on the integrated body accelerometer
        y_est = gap - g0_p + y_i
        u = b0 * y_est + b1 * y_prev - a1 * u_prev
        f_p = -u
        v_new = leak * v_s_est + dt_s * a_s
        f_s = -c_sky * v_new
        if share != 1.0:
            f_s = f_s * share
        if semi:
            y_p_est = gap - g0_s + y_i
            v_p_est = 0.0 if y_p_prev is None else (y_p_est - y_p_prev) / T_s
            if not f_s * (v_new - v_p_est) < 0.0:
                f_s = 0.0
        # write: advance the plant (affine4, as Plant.advance does)
        r = k - block_start
        x_new = affine4(phi, gf, x, blk_xu[r], f_p, f_s)
        # one test for NaN/Inf anywhere (a NaN or an Inf in the sum makes s - s NaN; a finite sum
        # that overflows only hands over needlessly), then the general path's divergence test
        s = a_p + a_s + f_p + f_s + x_new[0] + x_new[1] + x_new[2] + x_new[3]
        if s - s != 0.0 or abs(x_new[0]) > diverged or abs(x_new[1]) > diverged:
            break
        # commit step k
        if gap < min_gap:
            min_gap = gap
        if below:
            violations += 1
        rows_sensor.append((k, k * T, gap, a_p, a_s, y_i))
        y_prev, u_prev, v_s_est = y_est, u, v_new
        if semi:
            y_p_prev = y_p_est
        v_prev_p, v_prev_s = v_p, v_s
        x = x_new
        k += 1
        r += 1
        if r >= len(blk_yi):
            block_start, blk_yi, blk_dyi, blk_out, blk_xu = block(k)
            r = 0
        o = blk_out[r]
        y_i, dy_i = blk_yi[r], blk_dyi[r]
        y_p, y_s, v_p, v_s = x[0] + o[0], x[1] + o[1], x[2] + o[2], x[3] + o[3]
        rows_state.append((k, k * T, y_i, dy_i, y_p, v_p, y_s, v_s, f_p, f_s))
        if progress and k % every == 0:
            _write_back(loop, primary, secondary, recorder, sensor_log, rows_state, rows_sensor, k, x,
                        (v_prev_p, v_prev_s), (f_p, f_s), (y_prev, u_prev), v_s_est, y_p_prev, min_gap, violations)
            rows_state, rows_sensor, violations = [], [], 0
            progress(k, n_steps)
    if rows_state:
        _write_back(loop, primary, secondary, recorder, sensor_log, rows_state, rows_sensor, k, x,
                    (v_prev_p, v_prev_s), (rows_state[-1][8], rows_state[-1][9]), (y_prev, u_prev), v_s_est,
                    y_p_prev, min_gap, violations)
    return k


def _write_back(loop: ControlLoop, primary: Any, secondary: Any, recorder: Recorder, sensor_log: Any,
                rows_state: list[tuple], rows_sensor: list[tuple], k: int, x: list[float],
                v_prev: tuple[float, float], forces: tuple[float, float], lag_lead: tuple[float, float],
                v_s_est: float, y_p_prev: float | None, min_gap: float, violations: int) -> None:
    """Put the fast path's state into the plant, laws, gates, loop and logs at step k."""
    plant = loop.plant
    done = len(rows_state)
    if done:
        s = np.array(rows_state)
        i = recorder.count
        j = slice(i, i + done)
        recorder.step[j] = s[:, 0].astype(np.int64)
        recorder.time[j] = s[:, 1]
        a = recorder.arrays
        for col, name in enumerate(("guideway_displacement", "guideway_velocity", "primary_displacement",
                                    "primary_velocity", "secondary_displacement", "secondary_velocity"), start=2):
            a[name][j, 0] = s[:, col]
        a["primary_force_command"][j, 0] = a["primary_force"][j, 0] = s[:, 8]
        a["secondary_force_command"][j, 0] = a["secondary_force"][j, 0] = s[:, 9]
        a["primary_status"][j] = 0
        a["secondary_status"][j] = 0
        recorder.count += done
    if rows_sensor:
        s = np.array(rows_sensor)
        i = sensor_log.count
        j = slice(i, i + len(rows_sensor))
        a = sensor_log.arrays
        a["step"][j] = s[:, 0].astype(np.int64)
        a["time"][j] = s[:, 1]
        for col, name in enumerate(("air_gap", "magnet_acceleration", "body_acceleration",
                                    "guideway_deflection"), start=2):
            a[name][j, 0] = s[:, col]
        sensor_log.count += len(rows_sensor)
    accepted = k - plant.step_index
    plant.resume(k, np.array(x), v_prev, forces)
    primary.filter.set_scalar_state(*lag_lead)
    secondary.resume(v_s_est, y_p_prev)
    for name, f in zip(("primary", "secondary"), forces):
        ch = loop.channels[name]
        ch.counters.accepted += accepted
        if accepted:
            ch.last_force = np.array([f])
    loop.min_gap = min_gap
    loop.gap_violations += violations


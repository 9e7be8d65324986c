"""Compiled inner loops of the flexible-guideway step (maglev_sim.guideway_coupling).

Numba kernels (``cache=True``: compiled once per checkout into ``__pycache__``, loaded from
there afterwards); without numba the same functions run as plain Python (correct, about
100x slower). Nothing here allocates per call except what numba's dispatch does.

Layout (every array float64 and C-contiguous unless said otherwise):

    x        vehicle state [y (nd), z (nd)], z = y' - G r (maglev_sim.vehicle), updated in place
    q, qd    modal displacements / velocities of every beam (n_beams, n_modes), in place
    pos      magnet positions along the line at the first time of the call [m] (n)
    tab      mode shapes on a uniform grid over one beam (n_pts, n_modes, 3): phi, phi', phi''
    par      scalars, see the P_* indices below
    modal    per mode (n_modes): rows M_n, a11, a12, a21, a22, g0q, g0v, g1q, g1v (the exact
             substep map of maglev_sim.guideway.ModalPropagator, the last four for a modal
             force linear over the substep)

Coupled step (``coupled_substeps``): Strang splitting of the substep h. The vehicle on a
rigid guideway (its exact ZOH map ``ad``, ``bd``) and the free modes of the beams (exact)
advance between kicks at the substep boundaries; a kick applies, with the positions frozen,
what couples them over the time it stands for (h/2 on each side): the primary spring and
damper between each magnet and the beam point under it, both ways, the static weight, the
actuator reaction -f_p and the irregularity's terms. The damper terms read velocities that
the kick changes, so the kick is the trapezoidal rule in them (one n_modes x n_modes solve
per loaded beam), which keeps the splitting symmetric and second order. A magnet that
crosses a beam end within a substep gives the part of the substep before the crossing to
the kick on its old beam and the rest to the kick on its new beam (without this a support
crossing is a first-order error).

Uncoupled step (``uncoupled_substeps``): the beams carry the known moving weights, advanced
exactly for a modal force linear over each substep; the vehicle sees their deflection under
each magnet as an input linear over the substep (first-order hold, exact map ``g0``, ``g1``).
"""
from __future__ import annotations

import numpy as np

try:  # pragma: no cover - exercised by the environment, not by a test
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def njit(*args, **kwargs):   # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

# indices into ``par``
P_H, P_V, P_BEAM, P_LINE, P_DX, P_CP, P_KP, P_MP = range(8)
N_PAR = 8
# rows of ``modal``
M_MASS, M_A11, M_A12, M_A21, M_A22, M_G0Q, M_G0V, M_G1Q, M_G1V = range(9)
N_MODAL = 9


@njit(cache=True, nogil=True)
def _locate(xg, beam_len, line_len, nb):
    """Beam index (-1 off the line) and local position of a global position."""
    if xg < 0.0 or xg > line_len:
        return -1, 0.0
    b = int(xg / beam_len)
    if b > nb - 1:
        b = nb - 1
    return b, xg - b * beam_len


@njit(cache=True, nogil=True)
def _shape(tab, dx, xi, phi, slope):
    """Cubic Hermite interpolation of phi (from phi, phi') and phi' (from phi', phi'') at the
    local position xi into phi[:], slope[:]."""
    npts = tab.shape[0]
    nm = tab.shape[1]
    s = xi / dx
    i = int(s)
    if i > npts - 2:
        i = npts - 2
    if i < 0:
        i = 0
    t = s - i
    t2 = t * t
    omt = 1.0 - t
    h00 = (1.0 + 2.0 * t) * omt * omt
    h10 = t * omt * omt * dx
    h01 = t2 * (3.0 - 2.0 * t)
    h11 = t2 * (t - 1.0) * dx
    for n in range(nm):
        phi[n] = h00 * tab[i, n, 0] + h10 * tab[i, n, 1] + h01 * tab[i + 1, n, 0] + h11 * tab[i + 1, n, 1]
        slope[n] = h00 * tab[i, n, 1] + h10 * tab[i, n, 2] + h01 * tab[i + 1, n, 1] + h11 * tab[i + 1, n, 2]


@njit(cache=True, nogil=True)
def _matvec_t(a_t, x, out):
    """out = a @ x given a_t = a.T (C-contiguous): column by column, so the inner loop runs
    over contiguous memory without a dependency between its iterations (it vectorises)."""
    m, n = a_t.shape
    for i in range(n):
        out[i] = 0.0
    for j in range(m):
        xj = x[j]
        if xj != 0.0:
            for i in range(n):
                out[i] += a_t[j, i] * xj


@njit(cache=True, nogil=True)
def _solve(a, b):
    """Solve a u = b in place (b becomes u) by Gaussian elimination with partial pivoting;
    a (n, n) is overwritten."""
    n = b.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        if p != k:
            for j in range(n):
                tmp = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        piv = a[k, k]
        for i in range(k + 1, n):
            f = a[i, k] / piv
            if f != 0.0:
                for j in range(k, n):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= a[k, j] * b[j]
        b[k] = s / a[k, k]


@njit(cache=True, nogil=True)
def _free_beams(q, qd, modal, active):
    """Free vibration of the beams with ``active[b]`` over one substep (exact)."""
    nb, nm = q.shape
    for b in range(nb):
        if not active[b]:
            continue
        for n in range(nm):
            q0 = q[b, n]
            v0 = qd[b, n]
            q[b, n] = modal[M_A11, n] * q0 + modal[M_A12, n] * v0
            qd[b, n] = modal[M_A21, n] * q0 + modal[M_A22, n] * v0


@njit(cache=True, nogil=True)
def _mark_moving(q, qd, active):
    """active[b] = the beam is not at rest (a beam at rest and unloaded stays at rest)."""
    nb, nm = q.shape
    for b in range(nb):
        moving = False
        for n in range(nm):
            if q[b, n] != 0.0 or qd[b, n] != 0.0:
                moving = True
                break
        active[b] = moving


@njit(cache=True, nogil=True)
def _kick(x, q, qd, nd, front, offsets, t, left, right, r_k, dr, fp_left, fp_right, weights, par, modal, tab,
          beam_of, tau, phi, slope, amat, rhs, avg, am, fpos):
    """The coupling over the kick's cell at time t after the front magnet was at ``front``
    (magnet j at front - offsets[j] + v t), positions frozen.

    left / right: the cell reaches h/2 before / after t (False at the first / last time of
    a call: the neighbouring call's kick has that half). r_k: irregularity at t; dr: its
    change over the cell (the damper's impulse r' on the beam). fp_left / fp_right: the
    primary actuator forces over the cell's halves (their reaction is on the beam). Work arrays: beam_of (n,)
    int, tau (n,), phi/slope (n, nm), amat (nm, nm), rhs (nm,), avg (nm,), am (n,), fpos (n,).
    """
    h = par[P_H]
    v = par[P_V]
    beam_len = par[P_BEAM]
    line_len = par[P_LINE]
    dx = par[P_DX]
    cp = par[P_CP]
    kp = par[P_KP]
    mp = par[P_MP]
    n = offsets.shape[0]
    nb, nm = q.shape
    gp = cp / mp
    any_on = False
    for j in range(n):
        xg = front - offsets[j] + v * t
        b, xi = _locate(xg, beam_len, line_len, nb)
        beam_of[j] = b
        if b < 0:
            continue
        any_on = True
        _shape(tab, dx, xi, phi[j], slope[j])
        w_l = 0.0
        if left:
            w_l = 0.5 * h
            bl, _ = _locate(xg - v * h, beam_len, line_len, nb)
            if bl != b:     # arrived on this beam within the last substep
                w_l = min(max((xg - b * beam_len) / v, 0.0), h)
        w_r = 0.0
        if right:
            w_r = 0.5 * h
            br, _ = _locate(xg + v * h, beam_len, line_len, nb)
            if br != b:     # leaves this beam within the next substep
                w_r = min(max(((b + 1) * beam_len - xg) / v, 0.0), h)
        tau[j] = w_l + w_r
        fpos[j] = (w_l * fp_left[j] + w_r * fp_right[j]) / tau[j] if tau[j] > 0.0 else fp_right[j]
    if not any_on:
        return
    # the magnets' accelerations from the beams' positions (the kick changes no position)
    for j in range(n):
        b = beam_of[j]
        if b < 0:
            continue
        w = 0.0
        ws = 0.0
        for i in range(nm):
            w += phi[j, i] * q[b, i]
            ws += slope[j, i] * q[b, i]
        am[j] = (kp * w + cp * v * ws) / mp
        fpos[j] = -weights[j] - fpos[j] + kp * (x[j] - r_k[j] - w) - cp * v * ws
    lo = nb
    hi = -1
    for j in range(n):
        b = beam_of[j]
        if b >= 0:
            lo = min(lo, b)
            hi = max(hi, b)
    for b in range(lo, hi + 1):
        count = 0
        last = -1
        for i in range(nm):
            rhs[i] = 2.0 * modal[M_MASS, i] * qd[b, i]
        for j in range(n):
            if beam_of[j] != b:
                continue
            count += 1
            last = j
            tj = tau[j]
            vp0 = x[nd + j] + gp * r_k[j]               # y_p' = z_p + (c_p/m_p) r
            coef = tj * (fpos[j] + cp * (vp0 + 0.5 * tj * am[j])) - cp * dr[j]
            for i in range(nm):
                rhs[i] += coef * phi[j, i]
        if count == 0:
            continue
        # [2 M + sum_j alpha_j phi_j phi_j^T] u = rhs, u the mean modal velocity over the kick
        if count == 1:   # one magnet: Sherman-Morrison
            j = last
            tj = tau[j]
            alpha = tj * cp * (1.0 - 0.5 * tj * gp)
            num = 0.0
            den = 0.0
            for i in range(nm):
                inv = 0.5 / modal[M_MASS, i]
                num += phi[j, i] * rhs[i] * inv
                den += phi[j, i] * phi[j, i] * inv
            c = alpha * num / (1.0 + alpha * den)
            for i in range(nm):
                avg[i] = (rhs[i] - c * phi[j, i]) * 0.5 / modal[M_MASS, i]
        else:
            for i in range(nm):
                for k in range(nm):
                    amat[i, k] = 0.0
                amat[i, i] = 2.0 * modal[M_MASS, i]
            for j in range(n):
                if beam_of[j] != b:
                    continue
                tj = tau[j]
                alpha = tj * cp * (1.0 - 0.5 * tj * gp)
                for i in range(nm):
                    pa = alpha * phi[j, i]
                    for k in range(nm):
                        amat[i, k] += pa * phi[j, k]
            _solve(amat, rhs)
            for i in range(nm):
                avg[i] = rhs[i]
        for j in range(n):
            if beam_of[j] != b:
                continue
            wd = 0.0
            for i in range(nm):
                wd += phi[j, i] * avg[i]
            x[nd + j] += tau[j] * (am[j] + gp * wd)
        for i in range(nm):
            qd[b, i] = 2.0 * avg[i] - qd[b, i]


@njit(cache=True, nogil=True)
def _irregularity(s, left, right, m, sub_per_row, r_mid, r0, r1, r_k, dr):
    """r at kick time s (mean over the kick's cell) and its jumps inside the cell.

    The irregularity is held at ``r_mid[row]`` over the ``sub_per_row`` substeps of each
    row (the plant's midpoint samples, as the rigid plant holds them); it steps from r0 to
    the first row at the period's start, between rows, and to r1 at the period's end. A
    step is an impulse c_p dr on the beam (the damper's r'); the vehicle's own share is in
    its z = y' - G r state. A jump at a boundary between two calls belongs to the call
    whose cell starts there (left / right: the cell has its half before / after s).
    """
    n = r0.shape[0]
    row_l = (s - 1) // sub_per_row
    row_r = s // sub_per_row
    jump_in = right and s % sub_per_row == 0
    for j in range(n):
        total = 0.0
        parts = 0
        if left:
            total += r_mid[row_l, j]
            parts += 1
        if right:
            total += r_mid[row_r, j]
            parts += 1
        r_k[j] = total / parts if parts else 0.0
        d = 0.0
        if jump_in:
            d += r_mid[row_r, j] - (r0[j] if s == 0 else r_mid[row_l, j])
        if s == m and left:
            d += r1[j] - r_mid[row_l, j]
        dr[j] = d


@njit(cache=True, nogil=True)
def _vehicle_substep(x, s, sub_per_row, last_row, r_mid, fp, fs, u, bu, ad, bd, tmp):
    """The vehicle on the rigid guideway over substep s, exact (x = Ad x + Bd u, in place), with
    u = [r, f_p, f_s] of the substep's input row; Bd u is recomputed only when the row's input
    changes (bu holds it). Returns the row, the next call's ``last_row``."""
    n = fp.shape[0]
    row = s // sub_per_row
    if row != last_row:
        same = last_row >= 0
        for j in range(n):
            if u[j] != r_mid[row, j]:
                same = False
            u[j] = r_mid[row, j]
            u[n + j] = fp[j]
            u[2 * n + j] = fs[j]
        if not same:    # the same irregularity as the last row: the same input term
            _matvec_t(bd, u, bu)
    _matvec_t(ad, x, tmp)
    for i in range(x.shape[0]):
        x[i] = tmp[i] + bu[i]
    return row


@njit(cache=True, nogil=True)
def coupled_substeps(x, q, qd, front, offsets, s0, s1, m, sub_per_row, r_mid, r0, r1, fp, fs, fp_prev, joined,
                     deferred, weights, par, modal, tab, ad, bd):
    """Substeps s0 .. s1-1 (of m in the period) of the vehicle on the beams, forces held.

    ``front``: the front magnet's position at substep s0's start [m] (magnet j at
    front - offsets[j]); ``ad``, ``bd``: the vehicle's maps, transposed; ``r_mid`` (rows, n): the
    irregularity at the midpoints of groups of ``sub_per_row`` substeps (the plant's
    substeps); r0, r1: at the period's start and end. The first kick covers only the
    half-substep after s0's start, the last only the half before s1's end (the calls for
    the neighbouring substeps hold the other halves), the ones between a whole substep.
    Calls one plant substep at a time (forces that change per substep) join their kicks
    instead: ``deferred`` leaves out the last kick, and ``joined`` makes the first kick the
    whole cell, its first half with the previous substep's force ``fp_prev``; so a run of
    such calls with constant forces is the single call (to round-off).
    """
    n = offsets.shape[0]
    nb, nm = q.shape
    ns = x.shape[0]
    nd = ns // 2
    beam_of = np.empty(n, np.int64)
    tau = np.empty(n)
    r_k = np.empty(n)
    dr = np.empty(n)
    phi = np.empty((n, nm))
    slope = np.empty((n, nm))
    amat = np.empty((nm, nm))
    rhs = np.empty(nm)
    avg = np.empty(nm)
    am = np.empty(n)
    fpos = np.empty(n)
    active = np.empty(nb, np.bool_)
    u = np.empty(3 * n)
    bu = np.empty(ns)
    tmp = np.empty(ns)
    h = par[P_H]
    last_row = -1
    for s in range(s0, s1 + 1):
        if s == s1 and deferred:
            break
        left = s > s0 or joined
        right = s < s1
        _irregularity(s, left, right, m, sub_per_row, r_mid, r0, r1, r_k, dr)
        _kick(x, q, qd, nd, front, offsets, (s - s0) * h, left, right, r_k, dr, fp_prev if s == s0 else fp, fp,
              weights, par, modal, tab, beam_of, tau, phi, slope, amat, rhs, avg, am, fpos)
        if s == s1:
            break
        # the vehicle on the rigid guideway and the free beams over substep s (exact)
        last_row = _vehicle_substep(x, s, sub_per_row, last_row, r_mid, fp, fs, u, bu, ad, bd, tmp)
        _mark_moving(q, qd, active)
        _free_beams(q, qd, modal, active)


@njit(cache=True, nogil=True)
def under_loads(q, qd, pos, par, tab, w, rate):
    """w and dw/dt + v dw/dx [m, m/s] under each magnet at global positions pos (0 off the line)."""
    v = par[P_V]
    nb, nm = q.shape
    phi = np.empty(nm)
    slope = np.empty(nm)
    for j in range(pos.shape[0]):
        b, xi = _locate(pos[j], par[P_BEAM], par[P_LINE], nb)
        if b < 0:
            w[j] = 0.0
            rate[j] = 0.0
            continue
        _shape(tab, par[P_DX], xi, phi, slope)
        a = 0.0
        c = 0.0
        d = 0.0
        for i in range(nm):
            a += phi[i] * q[b, i]
            c += phi[i] * qd[b, i]
            d += slope[i] * q[b, i]
        w[j] = a
        rate[j] = c + v * d


@njit(cache=True, nogil=True)
def _modal_forces(front, offsets, t, weights, par, tab, beam_of, phi, slope, u, loaded):
    """u[b, n] = sum over the loads on beam b of -W_j phi_n(x_j), x_j = front - offsets[j] + v t."""
    nb, nm = u.shape
    for b in range(nb):
        loaded[b] = False
        for i in range(nm):
            u[b, i] = 0.0
    v = par[P_V]
    for j in range(offsets.shape[0]):
        b, xi = _locate(front - offsets[j] + v * t, par[P_BEAM], par[P_LINE], nb)
        beam_of[j] = b
        if b < 0:
            continue
        _shape(tab, par[P_DX], xi, phi[j], slope[j])
        loaded[b] = True
        for i in range(nm):
            u[b, i] -= weights[j] * phi[j, i]


@njit(cache=True, nogil=True)
def _deflections(q, beam_of, phi, w):
    """w[j] = phi_j . q[beam_j] (0 off the line)."""
    nm = q.shape[1]
    for j in range(w.shape[0]):
        b = beam_of[j]
        a = 0.0
        if b >= 0:
            for i in range(nm):
                a += phi[j, i] * q[b, i]
        w[j] = a


@njit(cache=True, nogil=True)
def uncoupled_substeps(x, q, qd, front, offsets, s0, s1, sub_per_row, r_mid, fp, fs, weights, par, modal, tab,
                       ad, bd, g1):
    """Substeps s0 .. s1-1 of the uncoupled line: the beams under the moving weights, exact
    for a modal force linear over each substep; the vehicle exact for its guideway input
    r + w with w linear over each substep (``bd`` holds the held-input map of [r, f_p, f_s],
    ``g1`` (2 nd, n) the ramp part of the input y_i). ``x`` is in the plant's z = y' - G r;
    inside, the magnets' z also takes out G w (the vehicle's input is r + w)."""
    n = offsets.shape[0]
    nb, nm = q.shape
    ns = x.shape[0]
    nd = ns // 2
    h = par[P_H]
    gp = par[P_CP] / par[P_MP]
    beam_of = np.empty(n, np.int64)
    phi = np.empty((n, nm))
    slope = np.empty((n, nm))
    ua = np.empty((nb, nm))
    ub = np.empty((nb, nm))
    la = np.empty(nb, np.bool_)
    lb = np.empty(nb, np.bool_)
    moving = np.empty(nb, np.bool_)
    wa = np.empty(n)
    wb = np.empty(n)
    u = np.empty(3 * n)
    bu = np.empty(ns)
    tmp = np.empty(ns)
    _modal_forces(front, offsets, 0.0, weights, par, tab, beam_of, phi, slope, ua, la)
    _deflections(q, beam_of, phi, wa)
    for j in range(n):
        x[nd + j] -= gp * wa[j]
    last_row = -1
    for s in range(s0, s1):
        _mark_moving(q, qd, moving)
        _modal_forces(front, offsets, (s + 1 - s0) * h, weights, par, tab, beam_of, phi, slope, ub, lb)
        for b in range(nb):
            if not (moving[b] or la[b] or lb[b]):
                continue
            for i in range(nm):
                c0 = ua[b, i] / modal[M_MASS, i]
                c1 = ub[b, i] / modal[M_MASS, i] - c0
                q0 = q[b, i]
                v0 = qd[b, i]
                q[b, i] = modal[M_A11, i] * q0 + modal[M_A12, i] * v0 + modal[M_G0Q, i] * c0 + modal[M_G1Q, i] * c1
                qd[b, i] = modal[M_A21, i] * q0 + modal[M_A22, i] * v0 + modal[M_G0V, i] * c0 + modal[M_G1V, i] * c1
        _deflections(q, beam_of, phi, wb)
        last_row = _vehicle_substep(x, s, sub_per_row, last_row, r_mid, fp, fs, u, bu, ad, bd, tmp)
        for j in range(n):
            wj = wa[j]
            dj = wb[j] - wa[j]
            if wj != 0.0 or dj != 0.0:
                for i in range(ns):
                    x[i] += bd[j, i] * wj + g1[j, i] * dj
        for j in range(n):
            wa[j] = wb[j]
        for b in range(nb):
            la[b] = lb[b]
            for i in range(nm):
                ua[b, i] = ub[b, i]
    for j in range(n):
        x[nd + j] += gp * wa[j]


@njit(cache=True, nogil=True)
def line_outputs(q, qd, front, offsets, par, tab, span_len, mid_phi, mid_beam, w, rate, midspan, span_of, beam_of):
    """What the plant reads after a step, in one call: w and dw/dt + v dw/dx under each
    magnet (front: the front magnet's position [m], magnet j at front - offsets[j]), every
    span's midspan deflection, and each magnet's span and beam (-1 off the line), written
    into span_of / beam_of; returns True if any of those changed."""
    v = par[P_V]
    nb, nm = q.shape
    phi = np.empty(nm)
    slope = np.empty(nm)
    changed = False
    n_spans = mid_phi.shape[0]
    for j in range(offsets.shape[0]):
        xg = front - offsets[j]
        b, xi = _locate(xg, par[P_BEAM], par[P_LINE], nb)
        sp = -1
        if b >= 0:
            sp = int(xg / span_len)
            if sp > n_spans - 1:
                sp = n_spans - 1
        if sp != span_of[j] or b != beam_of[j]:
            changed = True
            span_of[j] = sp
            beam_of[j] = b
        if b < 0:
            w[j] = 0.0
            rate[j] = 0.0
            continue
        _shape(tab, par[P_DX], xi, phi, slope)
        a = 0.0
        c = 0.0
        d = 0.0
        for i in range(nm):
            a += phi[i] * q[b, i]
            c += phi[i] * qd[b, i]
            d += slope[i] * q[b, i]
        w[j] = a
        rate[j] = c + v * d
    for k in range(n_spans):
        b = mid_beam[k]
        a = 0.0
        for i in range(nm):
            a += mid_phi[k, i] * q[b, i]
        midspan[k] = a
    return changed


@njit(cache=True, nogil=True)
def period_outputs(coupled, x, q, qd, front, offsets, m, per_row, r_mid, r0, r1, fp, fs, weights, par, modal, tab,
                   ad, bd, g1, front_end, span_len, mid_phi, mid_beam, w, rate, midspan, span_of, beam_of):
    """A whole period with held forces (coupled_substeps or uncoupled_substeps) and then
    line_outputs at its end (front_end: the front magnet's position then): one call per
    step for the 2-DOF plant on floats (maglev_sim.plant_flexible). Returns line_outputs'."""
    if coupled:
        coupled_substeps(x, q, qd, front, offsets, 0, m, m, per_row, r_mid, r0, r1, fp, fs, fp, False, False,
                         weights, par, modal, tab, ad, bd)
    else:
        uncoupled_substeps(x, q, qd, front, offsets, 0, m, per_row, r_mid, fp, fs, weights, par, modal, tab, ad, bd,
                           g1)
    return line_outputs(q, qd, front_end, offsets, par, tab, span_len, mid_phi, mid_beam, w, rate, midspan, span_of,
                        beam_of)

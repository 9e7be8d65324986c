"""The M x N vehicle on the flexible guideway: the beams of maglev_sim.guideway as moving-load
problems coupled to the vehicle of maglev_sim.vehicle (no rclpy). Section 2.3-2.4.

Geometry: the guideway is a line of K spans from x = 0 to K L (K independent simply
supported spans, or K/2 two-span continuous beams) between rigid approach and exit. The
front magnet reaches x = 0 at ``entry_time`` and every magnet moves at the vehicle speed
v; magnet j is at x_j(t) = v (t - entry_time) - offset_j (offsets: maglev_sim.consist).

Signs (docs/conventions.md, docs/guideway.md): everything up positive about static
equilibrium on a rigid guideway. The guideway displacement under magnet j is
    y_i[j] = r_j(t) + w(x_j(t), t),   w = sum_n phi_n(x) q_n (the beam's modes)
(r the irregularity of the scenario), so y_i' = r' + sum phi_n q_n' + v sum phi_n' q_n.
The force magnet j puts on its beam (up positive) is
    F_j = -W_j + c_p (y_p' - y_i') + k_p (y_p - y_i) - f_p[j],   W_j = (m_p + m_s / N) g0,
its static weight share plus the dynamic primary suspension and actuator reactions.

Couplings:
    uncoupled  the beams carry only the constant moving weights -W_j; their deflection is
               a known input to the vehicle (the study's "moving force" model).
    coupled    the beams carry F_j, and their motion drives the magnets back.

Integration (maglev_sim.guideway_kernel, compiled with numba): the beams' modes are linear
and time-invariant and only the coupling moves with the magnets, so each period is split
into substeps (the plant's substeps, at least 4), and each substep is a Strang splitting:
the vehicle on a rigid guideway (its exact ZOH map, built once) and the free modes of the
beams (exact, built once) advance between kicks at the substep boundaries, and a kick
applies the coupling between each magnet and the beam point under it (primary spring and
damper both ways, weight, actuator reaction, irregularity) with the positions frozen, the
damper terms by the trapezoidal rule (one small solve per loaded beam). A magnet crossing a
beam end within a substep is coupled to each beam for the time it is on it. Mode shapes
come from a table of phi, phi', phi'' (cubic Hermite). Second order in the substep
(measured in docs/guideway.md); uncoupled, the beams carry the known moving weights and the
vehicle rides on their deflection, by the same kicks without the beams' reaction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Union

import numpy as np
from scipy.linalg import expm

from . import guideway_kernel as kernel
from .consist import Consist
from .constants import STANDARD_GRAVITY
from .guideway import BeamModes, BeamParameters, ModalPropagator, load_beam_parameters
from .parameters import ParameterError, VehicleParameters
from .vehicle import first_order, mck_matrices

MIN_SUBSTEPS = 4   # internal substeps per control period at least (the error is second order in them)

GUIDEWAY_KINDS = ("rigid", "single_span", "two_span")
# the forces of a period: (f_p, f_s) held, or f(s, y_p, y_i, v_p, v_s) -> (f_p, f_s) per substep
ForceSource = Union[tuple[np.ndarray, np.ndarray], Callable[..., tuple[np.ndarray, np.ndarray]]]
COUPLINGS = ("coupled", "uncoupled")


def units_behind(train_length: float, unit_length: float) -> int:
    """Beams (single_span: spans) of length ``unit_length`` [m] behind the front magnet's that a
    train whose last magnet is ``train_length`` [m] behind its front one still loads when the
    front magnet enters a beam: ceil(train_length / unit_length) (a last magnet exactly on a
    support is on the beam it enters)."""
    return max(0, int(math.ceil(train_length / unit_length - 1e-9)))


def _c(a: np.ndarray) -> np.ndarray:
    """``a`` as a C-contiguous float64 array (a copy only when it is not one)."""
    if type(a) is np.ndarray and a.dtype == np.float64 and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=np.float64)


def _default_beam() -> BeamParameters:
    return load_beam_parameters()


@dataclass(frozen=True)
class GuidewayConfig:
    """Which guideway a run has. ``beam`` defaults to Table 1's span (the study YAML)."""

    kind: str = "rigid"                 # rigid | single_span | two_span
    coupling: str = "coupled"           # coupled | uncoupled
    n_spans: int = 1                    # K spans crossed (even for two_span)
    beam: BeamParameters = field(default_factory=_default_beam)
    entry_time: float = 0.1             # [s] the front magnet reaches x = 0

    def __post_init__(self) -> None:
        if self.kind not in GUIDEWAY_KINDS:
            raise ParameterError(f"guideway.kind = {self.kind!r}: expected one of {GUIDEWAY_KINDS}")
        if self.coupling not in COUPLINGS:
            raise ParameterError(f"guideway.coupling = {self.coupling!r}: expected one of {COUPLINGS}")
        if isinstance(self.n_spans, bool) or not isinstance(self.n_spans, int) or self.n_spans < 1:
            raise ParameterError(f"guideway.spans = {self.n_spans!r}: expected an integer >= 1")
        if self.kind == "two_span" and self.n_spans % 2:
            raise ParameterError(f"guideway.spans = {self.n_spans}: expected an even number of spans for "
                                 "two_span beams (each beam has two spans)")
        if not (isinstance(self.entry_time, (int, float)) and math.isfinite(self.entry_time)
                and self.entry_time >= 0):
            raise ParameterError(f"guideway.entry_time = {self.entry_time!r}: expected a finite value >= 0 s")

    @property
    def flexible(self) -> bool:
        return self.kind != "rigid"


@dataclass
class BeamSnapshot:
    """The guideway at one instant: loaded spans, midspan deflections, modal amplitudes."""

    front_position: float        # [m] front magnet's position along the line
    spans: np.ndarray            # indices of the spans some magnet is on (0-based)
    midspan: np.ndarray          # [m] midspan deflection of every span of the line (K)
    beams: np.ndarray            # beams that carry a load
    modal: np.ndarray            # (len(beams), n_modes) their modal displacements [m per unit shape]


class FlexibleGuideway:
    """Beam states of the line and the coupled step of vehicle + loaded beams.

    Args:
        config: the guideway (flexible kinds only).
        vehicle: per-magnet / per-link vehicle parameters.
        consist: the consist (offsets, magnets per car).
        speed: vehicle speed v [m/s] (> 0).
    """

    def __init__(self, config: GuidewayConfig, vehicle: VehicleParameters, consist: Consist,
                 speed: float) -> None:
        if not config.flexible:
            raise ParameterError("FlexibleGuideway needs guideway.kind single_span or two_span")
        if not (math.isfinite(speed) and speed > 0):
            raise ParameterError(f"speed = {speed!r}: expected a finite value > 0 m/s on a flexible guideway")
        self.config = config
        self.modes = BeamModes(config.beam, config.kind)
        self.speed = float(speed)
        self.consist = consist
        self.n_spans = config.n_spans
        self.span_length = config.beam.span_length
        self.beam_length = self.modes.beam_length
        self.n_beams = self.n_spans if config.kind == "single_span" else self.n_spans // 2
        self.line_length = self.n_spans * self.span_length
        nm = self.modes.n_modes
        self.n_modes = nm
        self.q = np.zeros((self.n_beams, nm))
        self.qd = np.zeros((self.n_beams, nm))
        self.offsets = consist.magnet_offsets
        n = consist.n_magnets
        self.weights = np.full(n, (vehicle.primary_mass + vehicle.secondary_mass / consist.magnets_per_car)
                               * STANDARD_GRAVITY)
        self.c_p, self.k_p = vehicle.primary_damping, vehicle.primary_stiffness
        self.coupled = config.coupling == "coupled"
        self._mck = mck_matrices(vehicle, consist)
        self._schemes: dict[tuple[float, int], dict] = {}
        self._mck_g = np.diag(1.0 / np.diag(self._mck.m)) @ self._mck.c_g     # vehicle: v = w + G r
        self._tab, dx = self.modes.table()
        self._par = np.zeros(kernel.N_PAR)
        self._par[[kernel.P_V, kernel.P_BEAM, kernel.P_LINE, kernel.P_DX, kernel.P_CP, kernel.P_KP,
                   kernel.P_MP]] = (self.speed, self.beam_length, self.line_length, dx, self.c_p, self.k_p,
                                    vehicle.primary_mass)
        self._out_t, self._out, self._front = math.nan, None, 0.0
        self._off0 = float(self.offsets[0]) if self.offsets.size else 0.0   # magnet 0: the snapshot's front
        self._loaded: tuple[np.ndarray, np.ndarray] | None = None
        self._span_of = np.full(n, -2, dtype=np.int64)     # each magnet's span / beam at _out_t (-1: off the line)
        self._beam_of = np.full(n, -2, dtype=np.int64)
        # largest substep of the coupled splitting: c_p h / m_p <= 0.05 and omega_p h <= 0.25
        mp = vehicle.primary_mass
        self._max_substep = min(0.05 * mp / self.c_p if self.c_p > 0 else math.inf,
                                0.25 * math.sqrt(mp / self.k_p) if self.k_p > 0 else math.inf)
        # every time a magnet crosses a beam end (entry and exit of the line included)
        ends = np.arange(self.n_beams + 1) * self.beam_length
        self._events = np.sort((config.entry_time + (ends[None, :] + self.offsets[:, None]) / self.speed).ravel())
        self._mid_local = (np.arange(self.n_spans) % (2 if config.kind == "two_span" else 1) + 0.5) * self.span_length
        self._mid_beam = np.arange(self.n_spans) // (2 if config.kind == "two_span" else 1)
        self._mid_phi = self.modes.shapes(self._mid_local)                      # (K, nm)
        self._m_modal = self.modes.modal_masses

    # ------------------------------------------------------------------ geometry
    def units_behind(self) -> int:
        """B: the beams (single_span: spans) behind the front magnet's that the train still loads
        when the front magnet enters a beam: the last magnet, ``max(offsets)`` [m] behind it, is on
        the B-th beam back (0 for one magnet). The repetitive state of a crossing holds their modal
        states (maglev_numeric.steady)."""
        return units_behind(float(np.max(self.offsets)) if self.offsets.size else 0.0, self.beam_length)

    def lead_unit(self, t: float) -> int:
        """The beam the front magnet is on at time t [s] (a beam entered at t counts as entered:
        positions within 1e-6 of a beam length of its start round up to it)."""
        return int(math.floor(self.speed * (t - self.config.entry_time) / self.beam_length + 1e-6))

    def positions(self, t: float) -> np.ndarray:
        """Global position of each magnet at time t [m] (negative: on the approach)."""
        return self.speed * (t - self.config.entry_time) - self.offsets

    def locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(beam index, local position) of global positions; beam = n_beams off the line."""
        on = (x >= 0.0) & (x <= self.line_length)
        beam = np.minimum(np.floor(x / self.beam_length), self.n_beams - 1)
        beam = np.where(on, beam, self.n_beams).astype(np.intp)
        local = np.where(on, x - np.minimum(beam, self.n_beams - 1) * self.beam_length, -1.0)
        return beam, local

    def _outputs(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w, rate, midspan) at time t, with the loaded spans / beams kept up to date; one
        kernel call per time (the plant asks for them after every step)."""
        if t == self._out_t and self._out is not None:
            return self._out
        n = self.consist.n_magnets
        w, rate, mid = np.empty(n), np.empty(n), np.empty(self.n_spans)
        front = self.speed * (t - self.config.entry_time)
        if kernel.line_outputs(self.q, self.qd, front, self.offsets, self._par, self._tab, self.span_length,
                               self._mid_phi, self._mid_beam, w, rate, mid, self._span_of, self._beam_of) \
                or self._loaded is None:
            on = self._beam_of >= 0
            spans, beams = np.unique(self._span_of[on]), np.unique(self._beam_of[on])
            self._loaded = (spans, beams)
        self._out_t, self._out, self._front = t, (w, rate, mid), front
        return self._out

    def _step_held(self, sc: dict, xc: np.ndarray, t0: float, t1: float, r_mid: np.ndarray, r0: np.ndarray,
                   r1: np.ndarray, fp: np.ndarray, fs: np.ndarray, w: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """``step`` over [t0, t1] with held forces and the outputs at t1 in one kernel call
        (kernel.period_outputs), for maglev_sim.plant_flexible: the same numbers as step()
        then _outputs(t1). w, rate: buffers (n) for the outputs; returns the midspans."""
        entry = self.config.entry_time
        mid = np.empty(self.n_spans)
        if kernel.period_outputs(self.coupled, xc, self.q, self.qd, self.speed * (t0 - entry), self.offsets, sc["m"],
                                 sc["per_row"], r_mid, r0, r1, fp, fs, self.weights, sc["par"], sc["modal"], self._tab,
                                 sc["ad"], sc["bd"], sc["g1"], self.speed * (t1 - entry), self.span_length,
                                 self._mid_phi, self._mid_beam, w, rate, mid, self._span_of, self._beam_of) \
                or self._loaded is None:
            on = self._beam_of >= 0
            self._loaded = (np.unique(self._span_of[on]), np.unique(self._beam_of[on]))
        self._out_t, self._out, self._front = t1, (w, rate, mid), self.speed * (t1 - entry)
        return mid

    def under_magnets(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(w [m], dw/dt along the magnet's path [m/s]) under each magnet at time t."""
        w, rate, _ = self._outputs(t)
        return w, rate

    def snapshot(self, t: float) -> BeamSnapshot:
        """Loaded spans and beams, every span's midspan deflection and the loaded beams' modes at t."""
        _, _, mid = self._outputs(t)
        spans, beams = self._loaded
        return BeamSnapshot(self._front - self._off0, spans, mid, beams, self.q[beams])

    def midspan_deflections(self) -> np.ndarray:
        """Midspan deflection of every span [m] now."""
        return (self._mid_phi * self.q[self._mid_beam]).sum(axis=1)

    # ------------------------------------------------------------------ stepping
    def _substeps(self, period: float, S: int) -> tuple[int, int]:
        """(m, per_row): the substeps of a period the plant splits into S: S x per_row, at
        least MIN_SUBSTEPS and, coupled, no longer than ``_max_substep`` (the splitting's
        error grows with c_p h / m_p: a light magnet on a stiff damper relaxes within a
        substep)."""
        per_row = max(-(-MIN_SUBSTEPS // S), 1)
        if self.coupled:
            per_row = max(per_row, int(math.ceil(period / (S * self._max_substep) - 1e-9)))
        return S * per_row, per_row

    def _scheme(self, period: float, S: int) -> dict:
        """The substep maps of a period the plant splits into S: the vehicle's exact ZOH on a
        rigid guideway (inputs [r, f_p, f_s]) and the beams' exact modal maps, built once."""
        key = (period, S)
        m, per_row = self._substeps(period, S)
        h = period / m
        mck = self._mck
        a, b, _ = first_order(mck.m, mck.c, mck.k, mck.c_g, mck.k_g, mck.b_f)
        ns, ni = a.shape[0], b.shape[1]
        aug = np.zeros((ns + ni, ns + ni))
        aug[:ns, :ns], aug[:ns, ns:] = a * h, b * h
        e = expm(aug)
        # the ramp part of a guideway input linear over the substep (uncoupled: y_i = r + w)
        n = self.consist.n_magnets
        ramp = np.zeros((ns + 2 * n, ns + 2 * n))
        ramp[:ns, :ns], ramp[:ns, ns:ns + n], ramp[ns:ns + n, ns + n:] = a * h, b[:, :n] * h, np.eye(n)
        g1 = expm(ramp)[:ns, ns + n:]
        prop = ModalPropagator.build(self.modes.omegas, self.modes.damping, h)
        modal = np.zeros((kernel.N_MODAL, self.n_modes))
        modal[kernel.M_MASS] = self._m_modal
        for row, name in ((kernel.M_A11, "a11"), (kernel.M_A12, "a12"), (kernel.M_A21, "a21"),
                          (kernel.M_A22, "a22"), (kernel.M_G0Q, "g0q"), (kernel.M_G0V, "g0v"),
                          (kernel.M_G1Q, "g1q"), (kernel.M_G1V, "g1v")):
            modal[row] = getattr(prop, name)
        par = self._par.copy()
        par[kernel.P_H] = h
        # the kernels take the transposed maps (their products run column by column)
        sc = {"ad": np.ascontiguousarray(e[:ns, :ns].T), "bd": np.ascontiguousarray(e[:ns, ns:].T),
              "g1": np.ascontiguousarray(g1.T), "modal": modal, "par": par, "h": h, "m": m, "per_row": per_row}
        if len(self._schemes) > 8:
            self._schemes.pop(next(iter(self._schemes)))
        self._schemes[key] = sc
        return sc

    def step(self, x: np.ndarray, t0: float, period: float, r_mid: np.ndarray, r0: np.ndarray, r1: np.ndarray,
             forces: ForceSource) -> np.ndarray:
        """Advance vehicle + beams over [t0, t0 + period]; returns the vehicle state.

        Args:
            x: vehicle state [y (nd), w (nd)] (maglev_sim.vehicle), w = y' - G r.
            r_mid: irregularity at the substep midpoints, (S, n) [m].
            r0, r1: irregularity at t0 and t0 + period [m].
            forces: (f_p, f_s) held over the period (ideal actuators), or a function
                forces(s, y_p, y_i, v_p, v_s) -> (f_p, f_s) giving the forces over substep s
                from the motion at its start (actuator models).

        Each of the S substeps (split evenly into MIN_SUBSTEPS at least, and finer for a
        light magnet, see ``_substeps``) is a Strang splitting of exact vehicle and beam
        maps with the coupling kicks between them (module docstring); second order in the
        substep, also across supports.
        """
        S = r_mid.shape[0]
        sc = self._schemes.get((period, S))
        if sc is None:
            sc = self._scheme(period, S)
        m, per_row = sc["m"], sc["per_row"]
        xc = np.array(x, dtype=float)
        r_mid, r0, r1 = _c(r_mid), _c(r0), _c(r1)
        front = self.speed * (t0 - self.config.entry_time)
        if not callable(forces):
            fp = _c(forces[0])
            self._run(sc, xc, front, 0, m, r_mid, r0, r1, fp, _c(forces[1]), fp, False, False)
        else:   # one plant substep at a time, the kicks between them joined (coupled_substeps)
            n, nd = self.consist.n_magnets, self._mck.m.shape[0]
            w, rate = np.empty(n), np.empty(n)
            fp_prev = None
            for i in range(S):
                f_i = front + self.speed * (i * per_row * sc["h"])
                kernel.under_loads(self.q, self.qd, f_i - self.offsets, sc["par"], self._tab, w, rate)
                vel = xc[nd:] + self._mck_g @ r_mid[i]
                f_p, f_s = forces(i, xc[:n], r_mid[i] + w, vel[:n], vel[n:])
                fp = np.array(f_p, dtype=float)
                self._run(sc, xc, f_i, i * per_row, (i + 1) * per_row, r_mid, r0, r1, fp, _c(f_s),
                          fp if fp_prev is None else fp_prev, fp_prev is not None, i < S - 1)
                fp_prev = fp
        self._out_t = math.nan      # the beams moved: the outputs of any time are stale
        return xc

    def _run(self, sc: dict, xc: np.ndarray, front: float, s0: int, s1: int, r_mid: np.ndarray, r0: np.ndarray,
             r1: np.ndarray, fp: np.ndarray, fs: np.ndarray, fp_prev: np.ndarray, joined: bool,
             deferred: bool) -> None:
        """Substeps s0 .. s1-1 of the period by the kernel (coupled or uncoupled), in place
        (joined / deferred kicks: kernel.coupled_substeps)."""
        if self.coupled:
            kernel.coupled_substeps(xc, self.q, self.qd, front, self.offsets, s0, s1, sc["m"], sc["per_row"], r_mid,
                                    r0, r1, fp, fs, fp_prev, joined, deferred, self.weights, sc["par"], sc["modal"],
                                    self._tab, sc["ad"], sc["bd"])
        else:
            kernel.uncoupled_substeps(xc, self.q, self.qd, front, self.offsets, s0, s1, sc["per_row"], r_mid, fp, fs,
                                      self.weights, sc["par"], sc["modal"], self._tab, sc["ad"], sc["bd"], sc["g1"])

"""The plant the loop integrates: M x N vehicle + guideway input + actuator hardware.

One control period T is split into ``substeps`` equal steps h = T/substeps. Over each
substep the actuator forces and the guideway displacement (sampled at the substep's
midpoint) are held, and the linear vehicle (maglev_sim.vehicle) is advanced exactly with
the matrix exponential (no integration error for the linear part; with ideal actuators
and a step input on a step boundary the sampled response is exact).

With ideal actuators the forces are constant over the period, so the substeps collapse
into one update x+ = Phi x + G_y y_mid + G_f f, and the guideway's part G_y y_mid (and
the outputs' guideway part) is computed for blocks of steps at once: the per-step work
is two small matrix products.

Arrays: per magnet (M*N: air gap, y_p, f_p, the secondary link forces f_s), per car
(M: y_s, body acceleration), indexing as in maglev_sim.consist.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from .actuators import PrimaryActuator, PrimaryActuatorConfig, SecondaryActuator, SecondaryActuatorConfig
from .consist import Consist
from .constants import NOMINAL_AIR_GAP
from .finite import all_finite
from .guideway_coupling import FlexibleGuideway
from .guideway_inputs import GuidewayInput
from .parameters import ParameterError, VehicleParameters, check_period
from .body_points import BODY_POINTS
from .vehicle import SINGLE, dofs, vehicle_matrices

BLOCK_STEPS = 512  # steps of guideway input precomputed at once (ideal actuators)


class SensorSample(NamedTuple):
    """What the sensors report at step ``step`` (time ``time`` [s]); arrays per magnet / car
    (one-element lists from the 2-DOF plant on floats, maglev_sim.plant_scalar)."""

    step: int
    time: float
    air_gap: np.ndarray                # [m]
    magnet_acceleration: np.ndarray    # [m/s^2]
    body_acceleration: np.ndarray      # [m/s^2]
    guideway_deflection: np.ndarray    # [m]
    pitch_rate: np.ndarray | None = None   # [rad/s] per car, nose-up positive (a gyro; pitch only)
    body_acceleration_front: np.ndarray | None = None   # [m/s^2] per car at x = +l_b/2 (pitch only)
    body_acceleration_rear: np.ndarray | None = None    # [m/s^2] per car at x = -l_b/2 (pitch only)

    def as_dict(self) -> dict[str, np.ndarray]:
        """The four channels by name (maglev_sim.sensors.CHANNELS), with pitch also the three
        pitch channels (maglev_sim.sensors.PITCH_CHANNELS)."""
        out = {"air_gap": self.air_gap, "magnet_acceleration": self.magnet_acceleration,
               "body_acceleration": self.body_acceleration, "guideway_deflection": self.guideway_deflection}
        if self.pitch_rate is not None:
            out.update(pitch_rate=self.pitch_rate, body_acceleration_front=self.body_acceleration_front,
                       body_acceleration_rear=self.body_acceleration_rear)
        return out


class PlantTruth(NamedTuple):
    """Ground truth at one instant [m, m/s, N]: per magnet y_i, dy_i, y_p, v_p, f_p, f_s
    (link forces); per car y_s, v_s."""

    y_i: np.ndarray
    dy_i: np.ndarray
    y_p: np.ndarray
    v_p: np.ndarray
    y_s: np.ndarray
    v_s: np.ndarray
    f_p: np.ndarray
    f_s: np.ndarray
    beam_deflection: np.ndarray | None = None   # [m] w under each magnet (flexible guideway)
    theta: np.ndarray | None = None     # [rad] pitch of each car body, nose-up positive (pitch only)
    omega: np.ndarray | None = None     # [rad/s] its rate


def affine4(phi: tuple, g: tuple, x: list, u: list, f_p: float, f_s: float) -> list[float]:
    """x+ = Phi x + u + G [f_p, f_s] for the 4-state 2-DOF vehicle, on plain floats.

    One fixed order of operations (row by row, left to right), so the graph's plant and
    the 2-DOF plant on floats (maglev_sim.plant_scalar) give bit-identical states;
    against ``phi @ x + u + g @ f`` it differs only by round-off (tests/test_plant_scalar.py).
    ``phi``: 4 rows of 4 floats; ``g``: 4 rows of 2 floats; ``x``, ``u``: 4 floats [m, m/s].
    """
    x0, x1, x2, x3 = x
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = phi
    (ga, ha), (gb, hb), (gc, hc), (gd, hd) = g
    return [a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3 + u[0] + ga * f_p + ha * f_s,
            b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3 + u[1] + gb * f_p + hb * f_s,
            c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3 + u[2] + gc * f_p + hc * f_s,
            d0 * x0 + d1 * x1 + d2 * x2 + d3 * x3 + u[3] + gd * f_p + hd * f_s]


def discretise(a: np.ndarray, b: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Ad, Bd) over h [s]."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a * h, b * h
    e = expm(big)
    return e[:n, :n], e[:n, n:]


class Plant:
    """Vehicle + guideway + actuators, stepped one control period at a time.

    Args:
        vehicle: per-magnet / per-link parameters (maglev_sim.vehicle).
        guideway: the guideway input (one column per magnet).
        control_period: T [s].
        substeps: integration steps per control period (>= 1).
        primary, secondary: actuator hardware configurations.
        nominal_air_gap: air gap at equilibrium [m].
        consist: M cars x N magnets (default: the 2-DOF vehicle).
        beam: the flexible guideway (maglev_sim.guideway_coupling), or None for a rigid
            one. With a beam, ``guideway`` is the irregularity on top of its deflection.
    """

    def __init__(self, vehicle: VehicleParameters, guideway: GuidewayInput, control_period: float,
                 substeps: int = 10, primary: PrimaryActuatorConfig | None = None,
                 secondary: SecondaryActuatorConfig | None = None,
                 nominal_air_gap: float = NOMINAL_AIR_GAP, consist: Consist = SINGLE,
                 beam: FlexibleGuideway | None = None) -> None:
        check_period(control_period)
        if not isinstance(substeps, int) or substeps < 1:
            raise ParameterError(f"substeps = {substeps!r}: expected an integer >= 1")
        if not (math.isfinite(nominal_air_gap) and nominal_air_gap > 0):
            raise ParameterError(f"nominal_air_gap = {nominal_air_gap!r}: expected a finite value > 0 m")
        if guideway.offsets.shape != (consist.n_magnets,):
            raise ParameterError(f"guideway input has {guideway.offsets.size} magnet column(s), the consist "
                                 f"{consist.n_magnets} magnet(s)")
        self.vehicle = vehicle
        self.consist = consist
        self.beam = beam
        self.guideway = guideway
        self.period = control_period
        self.substeps = substeps
        self.h = control_period / substeps
        self.nominal_air_gap = nominal_air_gap
        n, cars = consist.n_magnets, consist.n_cars
        self.n_magnets, self.n_cars = n, cars
        self._car = consist.magnet_car
        self.primary = PrimaryActuator(primary or PrimaryActuatorConfig(), n)
        self.secondary = SecondaryActuator(secondary or SecondaryActuatorConfig(), n)
        m = vehicle_matrices(vehicle, consist)
        nd = dofs(consist)
        # output row blocks: y_p, y_s, v_p, v_s, a_p, a_s (and theta, omega, alpha with pitch)
        self.pitch = consist.pitch
        self._rows = {"y_p": slice(0, n), "y_s": slice(n, n + cars), "v_p": slice(nd, nd + n),
                      "v_s": slice(nd + n, nd + n + cars), "a_p": slice(2 * nd, 2 * nd + n),
                      "a_s": slice(2 * nd + n, 2 * nd + n + cars)}
        if self.pitch:
            self._rows.update(theta=slice(n + cars, nd), omega=slice(nd + n + cars, 2 * nd),
                              alpha=slice(2 * nd + n + cars, 3 * nd))
            self._lever = consist.link_levers   # x_j of each link [m] (maglev_sim.consist)
            # the end accelerometers' positions x [m] ahead of the centre (maglev_sim.body_points)
            self._ends = tuple(BODY_POINTS[end] * 0.5 * consist.body_length for end in ("front", "rear"))
            self._omega_prev = np.zeros(cars)   # omega at the previous step (rest before t=0)
        self._c, self._d_y, self._d_f = m.c, m.d[:, :n], m.d[:, n:]
        self._n_pv, self._n_out = 2 * nd, 3 * nd      # position + velocity rows; all rows
        # the C rows of positions and velocities are identities and D_f is zero there: the
        # fast path of _now() relies on it
        assert np.array_equal(m.c[:2 * nd, :], np.eye(2 * nd)) and not np.any(m.d[:2 * nd, n:])
        self._acc_done = False
        self._w_under = np.zeros(n)
        self._impulse = vehicle.primary_damping / vehicle.primary_mass   # a_p gets (c_p/m_p) y_i'
        self._ad, self._bd = discretise(m.a, m.b, self.h)
        powers = [np.linalg.matrix_power(self._ad, substeps - 1 - s) for s in range(substeps)]
        self._phi = np.linalg.matrix_power(self._ad, substeps)
        self._gy = np.hstack([pw @ self._bd[:, :n] for pw in powers])        # nx x (substeps * n)
        self._gf = sum(pw @ self._bd[:, n:] for pw in powers)                # nx x 2n
        self._mid = (np.arange(substeps) + 0.5) * self.h                    # substep midpoints [s]
        # the 2-DOF vehicle (1 car x 1 magnet, 4 states) steps on plain floats (affine4): a
        # 4 x 4 product in numpy costs more in call overhead than in arithmetic
        self.scalar = (n == 1 and cars == 1 and beam is None)
        assert not self.scalar or self._phi.shape == (4, 4)
        self._phi4 = tuple(map(tuple, self._phi.tolist())) if self.scalar else ()
        self._gf4 = tuple(map(tuple, self._gf.tolist())) if self.scalar else ()
        self.x = np.zeros(m.a.shape[0])
        self.step_index = 0
        self.f_p = np.zeros(n)          # forces realised over the last substep
        self.f_s = np.zeros(n)
        self.f_p_cmd = np.zeros(n)
        self.f_s_cmd = np.zeros(n)
        self._f_last = np.zeros(2 * n)   # [f_p; f_s] realised over the last substep
        self._v_prev = (np.zeros(n), np.zeros(cars))   # v_p, v_s at the previous step (rest before t=0)
        self._block_start = -2 * BLOCK_STEPS  # no block yet
        self._block: dict[str, np.ndarray] = {}
        self._cache_step = -1
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] = (np.zeros(0), np.zeros(0), np.zeros(0))

    @property
    def time(self) -> float:
        """Simulated time of the current step [s]."""
        return self.step_index * self.period

    @property
    def ideal(self) -> bool:
        return self.primary.ideal and self.secondary.ideal

    # ------------------------------------------------------------------ guideway input
    def _input_block(self, k: int) -> int:
        """Precompute the guideway input of steps [k, k + BLOCK_STEPS); returns k's row."""
        if not (self._block_start <= k < self._block_start + BLOCK_STEPS):
            steps = np.arange(k, k + BLOCK_STEPS)
            t = (steps * self.period)[:, None]
            y_i, dy_i = self.guideway.sample(t)                                   # B x n
            out_u = y_i @ self._d_y.T
            out_u[:, self._rows["a_p"]] += self._impulse * dy_i
            blk = {"y_i": y_i, "dy_i": dy_i, "out_u": out_u}
            if self.beam is not None:
                t_mid = (t + self._mid[None, :]).reshape(-1, 1)
                blk["y_mid"] = self.guideway.sample(t_mid)[0].reshape(BLOCK_STEPS, self.substeps, -1)
            elif self.ideal:
                t_mid = (t + self._mid[None, :]).reshape(-1, 1)                   # B*S x 1
                y_mid, _ = self.guideway.sample(t_mid)                            # B*S x n
                blk["x_u"] = y_mid.reshape(BLOCK_STEPS, -1) @ self._gy.T          # B x nx
            self._block, self._block_start = blk, k
        return k - self._block_start

    def input_block(self, k: int) -> tuple[int, dict[str, np.ndarray]]:
        """(first step, arrays) of the precomputed guideway-input block holding step k:
        ``y_i``, ``dy_i`` (B x n), ``out_u`` (B x outputs), ``x_u`` (B x states, ideal rigid)."""
        row = self._input_block(k)
        return k - row, self._block

    def _outputs(self, x: np.ndarray, y_i: np.ndarray, dy_i: np.ndarray, f_p: np.ndarray,
                 f_s: np.ndarray) -> np.ndarray:
        out = self._c @ x + self._d_y @ y_i + self._d_f @ np.concatenate([f_p, f_s])
        out[self._rows["a_p"]] += self._impulse * dy_i
        return out

    def _now(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(y_i, dy_i, outputs) at the current step, computed once per step.

        The position and velocity rows are the state plus the guideway's part (the C rows
        of y and w are identities), so only they are formed here; the acceleration rows
        are filled in when asked for (``_accelerations``), i.e. for the instantaneous
        accelerometer or ``channel('a_p')``.
        """
        if self._cache_step != self.step_index:
            r = self._input_block(self.step_index)
            b = self._block
            out = np.empty(self._n_out)
            out[:self._n_pv] = self.x + b["out_u"][r, :self._n_pv]
            out[self._n_pv:] = np.nan
            y_i, dy_i = b["y_i"][r], b["dy_i"][r]
            if self.beam is not None:   # the guideway under the magnets: irregularity + deflection
                w, rate = self.beam.under_magnets(self.time)
                self._w_under = w
                y_i, dy_i = y_i + w, dy_i + rate
            self._cache = (y_i, dy_i, out)
            self._cache_step = self.step_index
            self._acc_done = False
        return self._cache

    def _accelerations(self) -> np.ndarray:
        """The outputs now with their acceleration rows filled in."""
        y_i, dy_i, out = self._now()
        if not self._acc_done:
            r = self._input_block(self.step_index)
            acc = slice(self._n_pv, self._n_out)
            out[acc] = self._c[acc] @ self.x + self._block["out_u"][r, acc] + self._d_f[acc] @ self._f_last
            self._acc_done = True
        return out

    def max_displacement(self) -> float:
        """The largest |y_p|, |y_s| of the state [m] (the divergence watch)."""
        return float(np.abs(self.x[:self.n_magnets + self.n_cars]).max())

    def guideway_snapshot(self):
        """The flexible guideway now (maglev_sim.guideway_coupling.BeamSnapshot), or None."""
        return None if self.beam is None else self.beam.snapshot(self.time)

    def channel(self, name: str) -> np.ndarray:
        """One output block now: y_p, y_s, v_p, v_s, a_p, a_s (per magnet or per car); with
        pitch also theta, omega, alpha (per car)."""
        out = self._accelerations() if name in ("a_p", "a_s", "alpha") else self._now()[2]
        return out[self._rows[name]]

    def truth(self) -> PlantTruth:
        """Ground truth now (forces: those realised over the last substep)."""
        y_i, dy_i, out = self._now()
        r = self._rows
        # f_p, f_s are replaced (never changed in place) by advance(): no copies needed
        if self.pitch:
            return PlantTruth(y_i=y_i, dy_i=dy_i, y_p=out[r["y_p"]], v_p=out[r["v_p"]], y_s=out[r["y_s"]],
                              v_s=out[r["v_s"]], f_p=self.f_p, f_s=self.f_s,
                              beam_deflection=self._w_under if self.beam is not None else None,
                              theta=out[r["theta"]], omega=out[r["omega"]])
        return PlantTruth(y_i=y_i, dy_i=dy_i, y_p=out[r["y_p"]], v_p=out[r["v_p"]], y_s=out[r["y_s"]],
                          v_s=out[r["v_s"]], f_p=self.f_p, f_s=self.f_s,
                          beam_deflection=self._w_under if self.beam is not None else None)

    def sense(self, accelerometer: str = "mean") -> SensorSample:
        """True sensor channels at the current step (a sample of ideal sensors).

        accelerometer:
            "mean"           mean acceleration over the last control period, (v_k - v_{k-1})/T:
                             an accelerometer with a boxcar anti-aliasing filter (what a
                             delta-velocity output gives). Integrating it recovers the
                             velocity exactly, impulses (a guideway step) included.
            "instantaneous"  a(t_k), with the forces applied over the last substep.
        """
        y_i, dy_i, out = self._now()
        r = self._rows
        if accelerometer == "mean":
            a_p = (out[r["v_p"]] - self._v_prev[0]) / self.period
            a_s = (out[r["v_s"]] - self._v_prev[1]) / self.period
        elif accelerometer == "instantaneous":
            out = self._accelerations()
            a_p, a_s = out[r["a_p"]], out[r["a_s"]]
        else:
            raise ParameterError(f"accelerometer = {accelerometer!r}: expected 'mean' or 'instantaneous'")
        if self.pitch:   # an ideal gyro per car, accelerometers at the body's ends too
            omega = out[r["omega"]]
            if accelerometer == "mean":   # (v_k - v_{k-1}) / T of v_s + x omega, as body_point_accelerations
                v_s, v_prev, om_prev = out[r["v_s"]], self._v_prev[1], self._omega_prev
                front, rear = ((v_s + x * omega - (v_prev + x * om_prev)) / self.period for x in self._ends)
            else:                         # a_s + x alpha
                alpha = out[r["alpha"]]
                front, rear = (a_s + x * alpha for x in self._ends)
            return SensorSample(self.step_index, self.time, air_gap=self.nominal_air_gap + out[r["y_p"]] - y_i,
                                magnet_acceleration=a_p, body_acceleration=a_s, guideway_deflection=y_i,
                                pitch_rate=omega, body_acceleration_front=front, body_acceleration_rear=rear)
        return SensorSample(self.step_index, self.time, air_gap=self.nominal_air_gap + out[r["y_p"]] - y_i,
                            magnet_acceleration=a_p,
                           body_acceleration=a_s, guideway_deflection=y_i)

    # ------------------------------------------------------------------ stepping
    def _link_velocity(self, body: np.ndarray) -> np.ndarray:
        """Each link's body-side velocity [m/s] from the body rates ``body`` = [v_s (M)] or, with
        pitch, [v_s (M), omega (M)]: v_s[car] (+ x_j omega[car])."""
        cars = self.n_cars
        v = body[:cars][self._car]
        return v + self._lever * body[cars:2 * cars][self._car] if self.pitch else v

    def _check_command(self, name: str, command: np.ndarray) -> np.ndarray:
        f = np.asarray(command, dtype=float)
        if f.shape != (self.n_magnets,):
            raise ParameterError(f"{name} command has {f.size} force(s), expected {self.n_magnets} "
                                 f"(one per {'magnet' if name == 'primary' else 'secondary link'})")
        return f

    def _advance_flexible(self, t0: float) -> None:
        """One period of vehicle + flexible guideway (maglev_sim.guideway_coupling)."""
        row = self._input_block(self.step_index)
        b = self._block
        r_mid, r0 = b["y_mid"][row], b["y_i"][row]
        r1 = b["y_i"][row + 1] if row + 1 < BLOCK_STEPS else self.guideway.sample(t0 + self.period)[0]
        self._step_beam(t0, self.period, r_mid, r0, r1)

    def _step_beam(self, t0: float, duration: float, r_mid: np.ndarray, r0: np.ndarray, r1: np.ndarray) -> None:
        """Vehicle + beams over [t0, t0 + duration] with the commands f_p_cmd, f_s_cmd: held
        (ideal) or through the actuator models, one plant substep (duration / substeps) at a time."""
        if self.ideal:
            self.f_p, self.f_s = self.f_p_cmd, self.f_s_cmd
            forces = (self.f_p, self.f_s)
        else:
            h = duration / self.substeps

            def forces(s: int, y_p: np.ndarray, y_i: np.ndarray, v_p: np.ndarray, v_s: np.ndarray):
                self.f_p = self.primary.force(self.f_p_cmd, y_p - y_i, h)
                self.f_s = self.secondary.force(self.f_s_cmd, self._link_velocity(v_s) - v_p, h)
                return self.f_p, self.f_s
        self.x = self.beam.step(self.x, t0, duration, r_mid, r0, r1, forces)

    def advance(self, f_p_command: np.ndarray, f_s_command: np.ndarray) -> None:
        """Apply commands over one control period and move to the next step.

        Args:
            f_p_command: primary force per magnet [N].
            f_s_command: secondary force per link (= per magnet) [N].
        Raises:
            ParameterError: a command array has the wrong length.
            FloatingPointError: a command or the state is NaN/Inf (the run must stop).
        """
        self.f_p_cmd = self._check_command("primary", f_p_command)
        self.f_s_cmd = self._check_command("secondary", f_s_command)
        t0 = self.time
        f = np.concatenate([self.f_p_cmd, self.f_s_cmd])
        if not all_finite(f):
            # an actuator model would hide a NaN in its state (e.g. the ER damper's clipping)
            raise FloatingPointError(
                f"non-finite force command while advancing to step {self.step_index + 1} "
                f"(t = {t0:.6f} s): f_p = {self.f_p_cmd.tolist()}, f_s = {self.f_s_cmd.tolist()}")
        out0 = self._now()[2]
        r = self._rows
        self._v_prev = (out0[r["v_p"]], out0[r["v_s"]])
        if self.pitch:
            self._omega_prev = out0[r["omega"]]
        if self.beam is not None:
            self._advance_flexible(t0)
        elif self.ideal:
            row = self._input_block(self.step_index)
            self.f_p, self.f_s = self.f_p_cmd, self.f_s_cmd
            if self.scalar:
                self.x = np.array(affine4(self._phi4, self._gf4, self.x.tolist(), self._block["x_u"][row].tolist(),
                                          float(f[0]), float(f[1])))
            else:
                self.x = self._phi @ self.x + self._block["x_u"][row] + self._gf @ f
        else:
            nd_v = slice(r["v_s"].start, r["omega"].stop if self.pitch else r["v_s"].stop)
            for s in range(self.substeps):
                y_i, dy_i = self.guideway.sample(t0 + self._mid[s])
                out = self._outputs(self.x, y_i, dy_i, self.f_p, self.f_s)
                stroke = out[r["y_p"]] - y_i
                v_rel = self._link_velocity(out[nd_v]) - out[r["v_p"]]
                self.f_p = self.primary.force(self.f_p_cmd, stroke, self.h)
                self.f_s = self.secondary.force(self.f_s_cmd, v_rel, self.h)
                u = np.concatenate([y_i, self.f_p, self.f_s])
                self.x = self._ad @ self.x + self._bd @ u
        self._f_last = f if self.ideal else np.concatenate([self.f_p, self.f_s])
        if not all_finite(self.x):
            raise FloatingPointError(
                f"plant state is not finite at step {self.step_index + 1} (t = {t0 + self.period:.6f} s): "
                f"x = {self.x.ravel().tolist()}, last forces f_p = {self.f_p.tolist()}, f_s = {self.f_s.tolist()}")
        self.step_index += 1

    # ------------------------------------------------------------------ the loop state
    # The repetitive state of a crossing (maglev_numeric.steady, docs/guideway.md "The
    # repetitive state in the plant"): what the plant carries from one sample to the next,
    # with the modal states of the beams behind the front magnet's that the train still
    # loads, counted from the front magnet's beam at the current time (so that after one beam
    # time the same names are the beams one further back: the one-span map's shift).
    @property
    def linear(self) -> bool:
        """False with an actuator model (the electro-hydraulic actuator's force limit and end
        stop, the ER damper's clipping): the one-span map is then not affine."""
        return self.ideal

    def _loop_blocks(self) -> list[tuple[str, int, float]]:
        """(name, size, scale) of each block of the loop state, in order."""
        n, cars, nd = self.n_magnets, self.n_cars, dofs(self.consist)
        v = self.vehicle
        # [N] each spring's force at 1 mm (1 N without the spring)
        f_p, f_s = v.primary_stiffness * 1e-3 or 1.0, v.secondary_stiffness * 1e-3 or 1.0
        blocks = [("y_p", n, 1e-3), ("y_s", cars, 1e-3)]
        if self.pitch:
            blocks.append(("theta", nd - n - cars, 1e-3))
        blocks += [("v_p", n, 1e-2), ("v_s", cars, 1e-2)]
        if self.pitch:
            blocks.append(("omega", nd - n - cars, 1e-2))
        blocks += [("v_p_previous", n, 1e-2), ("v_s_previous", cars, 1e-2)]
        if self.pitch:
            blocks.append(("omega_previous", cars, 1e-2))
        blocks += [("f_p_last", n, f_p), ("f_s_last", n, f_s)]   # the instantaneous accelerometer's D f
        if not self.primary.ideal:
            blocks.append(("primary_actuator_force", n, f_p))
        if not self.secondary.ideal:
            blocks.append(("er_damper_field_force", n, f_s))
        if self.beam is not None:
            nm = self.beam.n_modes
            for back in range(1, self.beam.units_behind() + 1):
                blocks += [(f"beam_back{back}_q", nm, 1e-3), (f"beam_back{back}_qdot", nm, 1e-2)]
        return blocks

    @property
    def LOOP_STATE(self) -> tuple[str, ...]:   # noqa: N802 (the protocol's name)
        """Names of the loop state's entries [m, rad, m/s, rad/s, N; beams: modal m, m/s]."""
        return tuple(name if size == 1 else f"{name}[{i}]" for name, size, _ in self._loop_blocks()
                     for i in range(size))

    loop_vehicle_states = property(lambda self: 2 * dofs(self.consist),
                                   doc="the leading loop states that are the vehicle's (positions, velocities)")

    def loop_scales(self) -> list[float]:
        """A size of each state (1 mm, 1 mrad, 1 cm/s, a spring's force at 1 mm): the finite
        differences' steps, the residual's units."""
        return [scale for _, size, scale in self._loop_blocks() for _ in range(size)]

    def _loop_time(self) -> float:
        return self.time + getattr(self, "_partial", 0.0)

    def _loop_beams(self) -> list[int]:
        """The beams behind the front magnet's, nearest first (maglev_sim.guideway_coupling.units_behind)."""
        if self.beam is None:
            return []
        lead = self.beam.lead_unit(self._loop_time())
        beams = [lead - back for back in range(1, self.beam.units_behind() + 1)]
        if beams and not 0 <= beams[-1]:
            raise ParameterError(f"loop state at t = {self._loop_time():.6g} s: the train still loads beam "
                                 f"{beams[-1]}, before the line's first: expected the front magnet on beam "
                                 f">= {len(beams)}")
        return beams

    def loop_state(self) -> list[float]:
        """The loop state now, in LOOP_STATE order: the vehicle's state, the velocities one
        sample earlier, the realised forces of the last substep, the actuator models' states,
        the modal displacements and rates of the beams behind the front magnet's."""
        parts = [self.x, self._v_prev[0], self._v_prev[1]]
        if self.pitch:
            parts.append(self._omega_prev)
        parts.append(self._f_last)
        if not self.primary.ideal:
            parts.append(self.primary.state)
        if not self.secondary.ideal:
            parts.append(self.secondary.state)
        for b in self._loop_beams():
            parts += [self.beam.q[b], self.beam.qd[b]]
        return np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts]).tolist()

    def set_loop_state(self, values) -> None:
        """Set what ``loop_state`` gives; the front magnet's beam (and those ahead) are left as
        they are (at rest at an entry), the beams further back than the train untouched."""
        z = np.asarray(values, dtype=float).ravel()
        blocks = self._loop_blocks()
        if z.size != sum(size for _, size, _ in blocks):
            raise ParameterError(f"Plant loop state: {z.size} values, expected {sum(s for _, s, _ in blocks)} "
                                 f"({', '.join(name for name, _, _ in blocks)})")
        out, i = {}, 0
        for name, size, _ in blocks:
            out[name], i = z[i:i + size].copy(), i + size
        nd = dofs(self.consist)
        self.x = z[:2 * nd].copy()
        self._v_prev = (out["v_p_previous"], out["v_s_previous"])
        if self.pitch:
            self._omega_prev = out["omega_previous"]
        self._f_last = np.concatenate([out["f_p_last"], out["f_s_last"]])
        self.f_p, self.f_s = out["f_p_last"], out["f_s_last"]   # what truth() reports as realised
        if not self.primary.ideal:
            self.primary.state[:] = out["primary_actuator_force"]
        if not self.secondary.ideal:
            self.secondary.state[:] = out["er_damper_field_force"]
        for back, b in enumerate(self._loop_beams(), start=1):
            self.beam.q[b], self.beam.qd[b] = out[f"beam_back{back}_q"], out[f"beam_back{back}_qdot"]
        if self.beam is not None:
            self.beam._out_t = math.nan   # the beams' outputs of any time are stale
        self._cache_step = -1

    def advance_partial(self, f_p_command: np.ndarray, f_s_command: np.ndarray, duration: float) -> None:
        """Advance vehicle and beams (flexible guideway) over ``duration`` [s] (0 < duration <
        period) from the current step with these commands, as a period is stepped (the same
        kernel, the same substeps per step, the actuator models on substeps of duration /
        substeps): the last, partial period of a span time that is not a whole number of periods.
        The plant is left between samples (its step index unchanged): only ``loop_state`` is
        meaningful afterwards (the beams counted from the front magnet at the time reached)."""
        if self.beam is None:
            raise ParameterError("advance_partial: expected a flexible guideway (the repetitive state of a crossing)")
        if not 0.0 < duration < self.period:
            raise ParameterError(f"advance_partial: duration = {duration!r} s, expected 0 < duration < "
                                 f"{self.period:g} s (the control period)")
        self.f_p_cmd = self._check_command("primary", f_p_command)
        self.f_s_cmd = self._check_command("secondary", f_s_command)
        out0 = self._now()[2]
        r = self._rows
        self._v_prev = (out0[r["v_p"]], out0[r["v_s"]])
        if self.pitch:
            self._omega_prev = out0[r["omega"]]
        S, t0 = self.substeps, self.time
        r_mid = self.guideway.sample((t0 + (np.arange(S) + 0.5) * duration / S)[:, None])[0].reshape(S, -1)
        r0, r1 = self.guideway.sample(t0)[0], self.guideway.sample(t0 + duration)[0]
        self._step_beam(t0, duration, r_mid, r0, r1)
        f = np.concatenate([self.f_p_cmd, self.f_s_cmd])
        self._f_last = f if self.ideal else np.concatenate([self.f_p, self.f_s])
        self._partial = duration
        self._cache_step = -1

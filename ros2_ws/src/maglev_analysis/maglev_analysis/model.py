"""The LTI model of what a recorded run simulated, and what the analysis compares with it.

The model is built from the run config the plant publishes on ``/maglev/run_config``
(``maglev_sim.plant_setup.PlantSetup.run_config_fields`` over
``maglev_bringup.graph_config.run_config_document``), i.e. from what the plant and the
controllers of this run used, for every vehicle set and consist:

- the vehicle: ``vehicle``, the plant's per-magnet / per-link values (the set already
  shared out over the N magnets by ``VehicleSet.per_magnet``; for Table 1 on a 1 x 1 car
  the car's m_p 8128 kg, k_p 1.16e8 N/m, not the per-magnet values of an 8-magnet car);
- the consist: ``consist`` (M cars, N magnets per car, the intercar k_v, c_v), assembled
  by ``maglev_sim.vehicle.vehicle_matrices`` (Eqs. 1-4, 11); every magnet j has its own
  input y_i[j], which meets the scenario's input ``offset_j / speed`` after the front
  magnet (the caller passes these delays);
- the primary law: ``primary_control`` is the car's lag-lead K (s + a)/(s + b); each
  magnet runs it with K / N on its own y_p (``maglev_control.law_params``: the
  controller node's gain);
- the secondary law: ``secondary_control`` is the car's skyhook c_sky on its body
  velocity; each of the car's N links carries 1/N of the force (docs/conventions.md);
- an electro-hydraulic primary actuator (``primary_actuator.model``): its first-order lag
  of ``bandwidth_hz`` on each magnet's force;
- pitch (``consist.pitch``, issue 24): the consist's whole section (magnet positions, so the
  levers x_n; body length l_b; J) into the same ``vehicle_matrices`` (heave y_s and pitch
  theta per car, nose-up positive, docs/conventions.md "Pitch"); the skyhook as the run's
  ``run.skyhook`` resolved by ``maglev_control.law_params.resolve_skyhook``: heave (c_sky/N
  per link on the centre's v_s), local (link n: -(c_sky/N)(v_s + x_n omega)), modal
  (F = -c_sky v_s, M = -c_theta omega, c_theta by ``law_params.pitch_skyhook_damping``,
  shared out by ``maglev_control.controllers.modal_share``). The outputs add theta [rad],
  omega [rad/s], alpha [rad/s^2] per car after y_s, v_s, a_s, and after f_s the
  acceleration [m/s^2] at each body's centre, front and rear end (``PITCH_OUTPUTS``, the
  points of ``maglev_sim.body_points``; a_centre = a_s). y_s is the centre's.

It is continuous time (python-control ``StateSpace``, input y_i per magnet; outputs y_p,
v_p, a_p, f_p, f_s per magnet / link and y_s, v_s, a_s per car, and with pitch
``PITCH_OUTPUTS`` per car). The run closes the same
loop sampled at ``control_period`` (exact ZOH of the plant, the laws discretised), which
the model does not contain: at the default 1 kHz that moves step metrics by about a
control period and fractions of a percent (tests/test_report_review.py). What else of a
run the model leaves out is listed in ``LoopModel.left_out`` (nonlinear actuators, the
semi-active clipping, sensor noise and delay, faults, a flexible guideway, ...): with any
of it the model is a reference, without it the prediction of every channel.

Imported lazily so that reading bags needs only numpy and rosbags.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from maglev_sim.parameters import (ParameterError, PrimaryControlParameters, RoughnessParameters,
                                   SecondaryControlParameters, VehicleParameters)
from .errors import BagError

STEP_CHANNELS = ("y_p", "y_s", "air_gap")
#: outputs per magnet (M*N wide) and per car (M wide), in the model's output order
MAGNET_OUTPUTS = ("y_p", "v_p", "a_p", "f_p", "f_s")
CAR_OUTPUTS = ("y_s", "v_s", "a_s")
#: the outputs a pitch run's model adds, per car (M wide): theta [rad], omega [rad/s],
#: alpha [rad/s^2], and the body acceleration [m/s^2] at the centre, front and rear end
#: (maglev_sim.body_points.BODY_POINTS: x = 0, +l_b/2, -l_b/2; a_centre = a_s)
PITCH_OUTPUTS = ("theta", "omega", "alpha", "a_centre", "a_front", "a_rear")


def has_model(config: Mapping[str, Any] | None) -> bool:
    """Whether the run config carries a vehicle to build the model from, and a model of every
    law that ran (``why_no_model``)."""
    return bool(config) and bool(config.get("vehicle") or config.get("vehicle_per_car")) and not why_no_model(config)


def why_no_model(config: Mapping[str, Any] | None) -> str:
    """'' when every controller of the run has a known linear model, else why not: an external
    controller (docs/controller-protocol.md), or a plug-in law that supplies none (docs/control-laws.md)."""
    for channel, entry in ((config or {}).get("controllers") or {}).items():
        kind = (entry or {}).get("kind")
        if kind == "external":
            return (f"no model is known for this run: the {channel} controller is external (a node outside the "
                    f"project on {entry.get('topic', 'its command topic')}), so the recording is shown without a "
                    "model")
        if kind == "plugin" and not entry.get("linear_model"):
            return (f"no model is known for this run: the {channel} law is the plug-in {entry.get('law')}, which "
                    "supplies no linear model (linear_model(), docs/control-laws.md), so the recording is shown "
                    "without a model")
    return ""


@dataclass(frozen=True)
class LoopModel:
    """The continuous closed loop of a run: x' = A x + B y_i, y = C x + D y_i (y_i per magnet)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    n_cars: int
    magnets_per_car: int
    rows: dict[str, slice]              # output name -> its rows of C, D
    left_out: tuple[str, ...]           # what of the run the model does not contain
    vehicle: VehicleParameters          # per magnet / link
    description: str
    pitch: bool = False                 # the bodies pitch: the rows add PITCH_OUTPUTS

    @property
    def n_magnets(self) -> int:
        return self.n_cars * self.magnets_per_car

    @property
    def exact(self) -> bool:
        """Whether the model is the run's loop (apart from the sampling of the laws)."""
        return not self.left_out

    def state_space(self):
        """The model as a python-control ``StateSpace`` with named inputs and outputs."""
        import control

        n, m = self.n_magnets, self.n_cars
        outputs = [f"{name}[{k}]" for name, s in sorted(self.rows.items(), key=lambda kv: kv[1].start)
                   for k in range(s.stop - s.start)]
        return control.ss(self.a, self.b, self.c, self.d, inputs=[f"y_i[{j}]" for j in range(n)],
                          outputs=outputs, name=f"loop_{m}x{self.magnets_per_car}")

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.a)

    def split(self, y: np.ndarray) -> dict[str, np.ndarray]:
        """Output rows (last axis) by name."""
        return {name: y[..., s] for name, s in self.rows.items()}

    def steady_state(self) -> dict[str, np.ndarray]:
        """Final values after a unit step of every magnet's input (the DC gain summed over the inputs)."""
        u = np.ones(self.n_magnets)
        x = -np.linalg.solve(self.a, self.b @ u)
        return self.split(self.c @ x + self.d @ u)

    def frequency_response(self, f_hz: np.ndarray, delays: Sequence[float]) -> dict[str, np.ndarray]:
        """Y(j w) per output (frequency x channel) when magnet j's input is one common input
        delayed by ``delays[j]`` [s]: C (j w I - A)^-1 B e + D e, e_j = exp(-j w d_j)."""
        from scipy.linalg import schur, solve_triangular

        f = np.asarray(f_hz, dtype=float).reshape(-1)
        d = np.asarray(delays, dtype=float).reshape(-1)
        tri, q = schur(self.a, output="complex")       # A = Q T Q^H: one triangular solve per frequency
        cq, qb = self.c @ q, q.conj().T @ self.b
        eye = np.eye(self.a.shape[0])
        out = np.empty((f.size, self.c.shape[0]), dtype=complex)
        for k, fk in enumerate(f):
            s = 2j * math.pi * fk
            e = np.exp(-s * d)
            out[k] = cq @ solve_triangular(s * eye - tri, qb @ e) + self.d @ e
        return self.split(out)

    def step_response(self, delays: Sequence[float], t_end: float, dt: float | None = None
                      ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Response to a unit step of every magnet's input, magnet j's at ``delays[j]`` [s],
        on t = 0, dt, ... >= t_end [s]: exact for this input (the step inside a grid
        interval is integrated from its own time). Returns t and the outputs (time x channel)."""
        from scipy.linalg import expm

        d = np.asarray(delays, dtype=float).reshape(-1)
        dt = dt or self.grid_step(t_end)
        n_t = int(math.ceil(t_end / dt - 1e-9)) + 1
        t = np.arange(n_t) * dt
        nx = self.a.shape[0]

        def gamma(tau: float) -> tuple[np.ndarray, np.ndarray]:
            """(e^{A tau}, int_0^tau e^{A s} ds)."""
            blk = np.zeros((2 * nx, 2 * nx))
            blk[:nx, :nx], blk[:nx, nx:] = self.a * tau, np.eye(nx) * tau
            e = expm(blk)
            return e[:nx, :nx], e[:nx, nx:]

        ad, gam = gamma(dt)
        on_at = np.clip(np.ceil(d / dt - 1e-9).astype(int), 0, None)   # first grid index with t >= d_j
        switch: dict[int, list[int]] = {}
        for j, i in enumerate(on_at):
            switch.setdefault(int(i), []).append(j)
        x = np.zeros(nx)
        u = np.zeros(self.n_magnets)
        drive = np.zeros(nx)                               # gam @ B u of the inputs already on
        xs = np.empty((n_t, nx))
        for i in range(n_t):
            if i:
                x = ad @ x + drive
            on = switch.get(i)
            if on:
                for j in on:     # switched on inside (t_{i-1}, t_i]: integrated from d_j
                    if i and d[j] < t[i]:
                        x = x + gamma(t[i] - d[j])[1] @ self.b[:, j]
                    u[j] = 1.0
                drive = gam @ (self.b @ u)
            xs[i] = x
        inputs = (np.arange(n_t)[:, None] >= on_at[None, :]).astype(float)
        return t, self.split(xs @ self.c.T + inputs @ self.d.T)

    def grid_step(self, t_end: float) -> float:
        """A grid fine against the fastest pole and short against the slowest, at most 200 000 steps."""
        p = self.poles()
        fastest = float(np.max(np.abs(p))) if p.size else 1.0
        stable = -p.real[p.real < 0]
        slowest = float(np.min(stable)) if stable.size else 1.0
        dt = min(0.02 / fastest, 1.0 / (2000.0 * slowest), t_end / 2000.0)
        return max(dt, t_end / 200_000.0)

    def settle_horizon(self) -> float:
        """[s] after which every mode has decayed to e^-12 of its start (at most 60 s)."""
        p = self.poles()
        stable = -p.real[p.real < 0]
        return float(min(60.0, 12.0 / np.min(stable))) if stable.size else 10.0

    def body_mode_hz(self) -> float:
        """The car body's natural frequency on its secondary suspension, sqrt(N k_s / m_s) / (2 pi) [Hz]."""
        v = self.vehicle
        return math.sqrt(self.magnets_per_car * v.secondary_stiffness / v.secondary_mass) / (2.0 * math.pi)


def _section(config: Mapping[str, Any], key: str, cls, where: str):
    raw = config.get(key)
    if not raw:
        return None
    try:
        return cls.from_mapping(raw, where=where)
    except (ParameterError, TypeError) as exc:
        raise BagError(f"run_config: {exc}") from None


def _consist_of(config: Mapping[str, Any], n_cars: int | None, magnets_per_car: int | None
                ) -> tuple[int, int, float, float]:
    """(M, N, k_v, c_v) of the run config (M, N as the analysis found them when given)."""
    c = config.get("consist") or {}
    m = n_cars or int(c.get("n_cars") or config.get("n_cars") or 1)
    n = magnets_per_car or int(c.get("magnets_per_car") or 0) or max(1, int(config.get("n_magnets") or m) // m)
    try:
        kv, cv = float(c.get("intercar_stiffness") or 0.0), float(c.get("intercar_damping") or 0.0)
    except (TypeError, ValueError):
        raise BagError(f"run_config: consist intercar_stiffness / intercar_damping "
                       f"{c.get('intercar_stiffness')!r}, {c.get('intercar_damping')!r}: expected numbers") from None
    if not (math.isfinite(kv) and kv >= 0 and math.isfinite(cv) and cv >= 0):
        raise BagError(f"run_config: consist intercar k_v = {kv!r}, c_v = {cv!r}: expected finite values >= 0")
    return m, n, kv, cv


def _left_out(config: Mapping[str, Any]) -> list[str]:
    """What of the run the LTI model does not contain."""
    out: list[str] = []
    pa = config.get("primary_actuator") or {}
    if pa.get("model") == "electrohydraulic":
        out.append("the electro-hydraulic actuator's force and stroke limits (its lag is in the model)")
    if (config.get("secondary_actuator") or {}).get("model") == "er_damper":
        out.append("the ER damper (a damper can only dissipate; its lag, force limit and zero-field damping)")
    if config.get("semi_active") and config.get("secondary_control"):
        out.append("the semi-active clipping of the skyhook force")
    s = config.get("sensors") or {}
    noisy = [k for k in s if (k.endswith("_noise") or k.endswith("_bias")) and s.get(k)]
    if noisy:
        out.append("sensor noise and bias (" + ", ".join(noisy) + ")")
    if s.get("delay_steps"):
        out.append(f"the sensors' delay of {s['delay_steps']} period(s)")
    if s.get("accelerometer") == "instantaneous":
        out.append("the instantaneous accelerometer sample (the skyhook's velocity offset after a step)")
    if config.get("mode") == "realtime":
        out.append("the real-time loop's extra period of delay")
    if config.get("estimator") == "complementary" and config.get("primary_control"):
        out.append("the complementary estimator (the model takes y_p as measured exactly)")
    if config.get("faults"):
        out.append("the injected faults")
    g = config.get("guideway") or {}
    if g.get("kind") in ("single_span", "two_span"):
        out.append(f"the flexible guideway ({g['kind']}, {g.get('coupling', 'coupled')}): the model's input is "
                   "the scenario's irregularity, the beams add their deflection")
    return out


def loop_model(config: Mapping[str, Any], n_cars: int | None = None, magnets_per_car: int | None = None
               ) -> LoopModel:
    """The run's closed loop (cached per parameter set). Raises BagError naming a bad section."""
    key = json.dumps([config.get("vehicle"), config.get("vehicle_per_car"), config.get("consist"),
                      config.get("primary_control"), config.get("secondary_control"), config.get("primary_actuator"),
                      config.get("secondary_actuator"), config.get("semi_active"), config.get("sensors"),
                      config.get("mode"), config.get("estimator"), bool(config.get("faults")),
                      config.get("guideway"), config.get("n_cars"), config.get("n_magnets"),
                      config.get("controllers"), (config.get("run") or {}).get("skyhook"),
                      (config.get("run") or {}).get("pitch_skyhook_damping"), n_cars,
                      magnets_per_car], sort_keys=True, default=str)
    found = _MODELS.get(key)
    if found is None:
        found = _build(config, n_cars, magnets_per_car)
        if len(_MODELS) > 16:
            _MODELS.clear()
        _MODELS[key] = found
    return found


_MODELS: dict[str, LoopModel] = {}


def _consist(config: Mapping[str, Any], m_cars: int, n_per: int, kv: float, cv: float):
    """The run's Consist: M, N, k_v, c_v (heave only: the magnets' positions do not enter), and
    with ``consist.pitch`` the whole section (positions, l_b, J) the plant used."""
    from maglev_sim.consist import Consist

    c = config.get("consist") or {}
    try:
        if not c.get("pitch"):
            return Consist(n_cars=m_cars, magnets_per_car=n_per, intercar_stiffness=kv, intercar_damping=cv)
        return Consist.from_mapping({**c, "n_cars": m_cars, "magnets_per_car": n_per, "intercar_stiffness": kv,
                                     "intercar_damping": cv}, where="run_config.consist")
    except (ParameterError, TypeError) as exc:
        raise BagError(f"run_config: {exc}") from None


def _build(config: Mapping[str, Any], n_cars: int | None, magnets_per_car: int | None) -> LoopModel:
    from maglev_sim.body_points import BODY_POINTS
    from maglev_sim.vehicle import dofs, pitch_inertia, vehicle_matrices

    m_cars, n_per, kv, cv = _consist_of(config, n_cars, magnets_per_car)
    left = _left_out(config)
    vehicle = _section(config, "vehicle", VehicleParameters, "run_config.vehicle")
    if vehicle is None:   # a bag without the plant's per-magnet values: the car's, shared out as for Table 2
        car = _section(config, "vehicle_per_car", VehicleParameters, "run_config.vehicle_per_car")
        if car is None:
            raise BagError("run_config: no vehicle section; cannot build the model")
        vehicle = car.replace(primary_mass=car.primary_mass / n_per, primary_damping=car.primary_damping / n_per,
                              primary_stiffness=car.primary_stiffness / n_per,
                              secondary_damping=car.secondary_damping / n_per,
                              secondary_stiffness=car.secondary_stiffness / n_per)
        left.append("the plant's own vehicle values (the bag has only the car's, shared out over the N magnets)")
    primary = _section(config, "primary_control", PrimaryControlParameters, "run_config.primary_control")
    secondary = _section(config, "secondary_control", SecondaryControlParameters, "run_config.secondary_control")
    consist = _consist(config, m_cars, n_per, kv, cv)
    laws, skyhook = _laws(config, primary, secondary, consist)
    vm = vehicle_matrices(vehicle, consist)   # the plant's matrices (with pitch: y_s, theta per car)
    n, m = consist.n_magnets, consist.n_cars
    nv, nd = vm.a.shape[0], dofs(consist)
    car = consist.magnet_car
    pa = config.get("primary_actuator") or {}
    lag = laws["primary"] is not None and pa.get("model") == "electrohydraulic"
    per_link = {ch: (list(law) if isinstance(law, (list, tuple)) else [law] * n) if law is not None else None
                for ch, law in laws.items()}        # each magnet's / link's law
    sizes = {ch: (law[0].a.shape[0] if law is not None else 0) for ch, law in per_link.items()}
    nz, ns = n * sizes["primary"], n * sizes["secondary"]
    nq = n if lag else 0
    nx = nv + nz + ns + nq
    a = np.zeros((nx, nx))
    a[:nv, :nv] = vm.a
    b = np.zeros((nx, n))
    b[:nv] = vm.b[:, :n]
    # the forces as functions of the state and the input: f = F x + G y_i (per magnet / link)
    force = {ch: (np.zeros((n, nx)), np.zeros((n, n))) for ch in laws}
    start = {"primary": nv, "secondary": nv + nz}
    for ch, links in per_link.items():   # each magnet / link runs its own copy of the law
        if links is None:
            continue
        size = sizes[ch]
        F, G = force[ch]
        for j, law in enumerate(links):
            sx, su = _magnet_signals(vm, law.inputs, j, int(car[j]), nv, nx, nd)
            sl = slice(start[ch] + j * size, start[ch] + (j + 1) * size)
            a[sl] += law.b @ sx
            a[sl, sl] += law.a
            b[sl] += law.b @ su
            F[j] = law.scale * (law.d @ sx)[0]
            F[j, sl] += law.scale * law.c[0]
            G[j] = law.scale * (law.d @ su)[0]
    (f_p, g_p), (f_s, g_s) = force["primary"], force["secondary"]
    if lag:                              # realised f' = w (command - f)
        w = 2.0 * math.pi * float(pa.get("bandwidth_hz") or 100.0)
        cmd, cmd_u = f_p, g_p
        f_p, g_p = np.zeros((n, nx)), np.zeros((n, n))
        for j in range(n):
            q = nv + nz + ns + j
            a[q] += w * cmd[j]
            a[q, q] -= w
            b[q] += w * cmd_u[j]
            f_p[j, q] = 1.0
    b_f = vm.b[:, n:]
    a[:nv] += b_f @ np.vstack([f_p, f_s])
    b[:nv] += b_f @ np.vstack([g_p, g_s])
    # outputs: the vehicle's [y_p, y_s, v_p, v_s, a_p, a_s] (with pitch [y_p, y_s, theta, v_p,
    # v_s, omega, a_p, a_s, alpha]) with the forces, then f_p, f_s (then the body points)
    c_v = np.hstack([vm.c, np.zeros((vm.c.shape[0], nx - nv))]) + vm.d[:, n:] @ np.vstack([f_p, f_s])
    c = np.vstack([c_v, f_p, f_s])
    d = np.vstack([vm.d[:, :n] + vm.d[:, n:] @ np.vstack([g_p, g_s]), g_p, g_s])
    layout = (("y_p", n), ("y_s", m), ("v_p", n), ("v_s", m), ("a_p", n), ("a_s", m), ("f_p", n), ("f_s", n))
    if consist.pitch:
        layout = (("y_p", n), ("y_s", m), ("theta", m), ("v_p", n), ("v_s", m), ("omega", m), ("a_p", n),
                  ("a_s", m), ("alpha", m), ("f_p", n), ("f_s", n))
    rows, at = {}, 0
    for name, width in layout:
        rows[name] = slice(at, at + width)
        at += width
    if consist.pitch:                    # a point x ahead of the centre: a_s + x alpha (maglev_sim.body_points)
        half = 0.5 * consist.body_length
        a_s, alpha = rows["a_s"], rows["alpha"]
        for point, share in BODY_POINTS.items():
            c = np.vstack([c, c[a_s] + share * half * c[alpha]])
            d = np.vstack([d, d[a_s] + share * half * d[alpha]])
            rows[f"a_{point}"] = slice(at, at + m)
            at += m
    controllers = config.get("controllers") or {}

    def plugin(ch: str) -> str:
        entry = controllers.get(ch) or {}
        return f"{ch} plug-in {entry.get('law')} (its linear model)" if entry.get("kind") == "plugin" else ""
    named = ", ".join(x for x in (
        plugin("primary") or (f"lag-lead K/N = {primary.gain / n_per:.4g} N/m per magnet" if primary else ""),
        plugin("secondary") or (_skyhook_words(skyhook, secondary) if secondary else ""),
        f"actuator lag {pa.get('bandwidth_hz'):g} Hz" if lag else "") if x) or "passive"
    desc = (f"{m} x {n_per} vehicle (maglev_sim.vehicle, the plant's per-magnet values: m_p {vehicle.primary_mass:.5g} kg,"
            f" k_p {vehicle.primary_stiffness:.4g} N/m, c_p {vehicle.primary_damping:.4g} N s/m per magnet, "
            f"m_s {vehicle.secondary_mass:.5g} kg per car" + (f", k_v {kv:.4g} N/m, c_v {cv:.4g} N s/m" if m > 1 else "")
            + (f"; pitch: J {pitch_inertia(vehicle, consist):.4g} kg m^2, l_b {consist.body_length:g} m, levers x_n "
               + ", ".join(f"{x:g}" for x in consist.link_levers[:n_per]) + " m" if consist.pitch else "")
            + f"), {named}; continuous time")
    return LoopModel(a, b, c, d, m, n_per, rows, tuple(left), vehicle, desc, consist.pitch)


def _skyhook_words(skyhook: dict[str, Any], secondary) -> str:
    """The secondary law in the model's description."""
    kind = skyhook.get("kind", "heave")
    words = f"skyhook c_sky = {secondary.skyhook_damping:.4g} N s/m per car"
    if kind == "local":
        return words + " (local: each link -(c_sky/N)(v_s + x_n omega))"
    if kind == "modal":
        return words + f" (modal: c_theta = {skyhook['c_theta']:.4g} N m s/rad, shared over the links)"
    return words


def _laws(config: Mapping[str, Any], primary, secondary, consist) -> tuple[dict[str, Any], dict[str, Any]]:
    """Each channel's law per magnet / link as a maglev_control.law_models.LinearLaw (or a
    list of one per link): the lag-lead with K / N, the skyhook with c_sky / N, or a plug-in's
    own linear model (per magnet / link, as the plug-in runs) where the run config's
    ``controllers`` has one. With pitch the skyhook is the run's variant (``run.skyhook``,
    maglev_control.law_params.resolve_skyhook): heave as without pitch; local, link n
    -(c_sky/N)(v_s + x_n omega); modal, F = -c_sky v_s and M = -c_theta omega shared out by
    maglev_control.controllers.modal_share. Also returns the skyhook's kind and c_theta."""
    from maglev_control.controllers import modal_share
    from maglev_control.law_models import LinearLaw, from_document
    from maglev_control.law_params import pitch_skyhook_damping, resolve_skyhook

    n_per = consist.magnets_per_car
    run = config.get("run") or {}
    kind = resolve_skyhook(run.get("skyhook"), consist.pitch)
    skyhook: dict[str, Any] = {"kind": kind}
    laws: dict[str, Any] = {"primary": None, "secondary": None}
    if primary is not None:              # u = K/N [y_p + (a - b) z], z' = -b z + y_p, command -u
        k = primary.gain / n_per
        laws["primary"] = LinearLaw(np.array([[-primary.pole]]), np.array([[1.0]]),
                                    np.array([[-k * (primary.zero - primary.pole)]]), np.array([[-k]]), ("y_p",))
    if secondary is not None and kind == "heave":   # per link of car i: -c_sky v_s[i] / N
        laws["secondary"] = LinearLaw(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)),
                                      np.array([[-secondary.skyhook_damping / n_per]]), ("v_s",))
    elif secondary is not None:          # per link j: f_j = -g_v v_s[i] - g_w omega[i]
        c_sky, levers = secondary.skyhook_damping, consist.link_levers[:n_per]
        if kind == "local":
            gains = [(c_sky / n_per, c_sky / n_per * x) for x in levers]
        elif kind == "modal":
            c_theta = pitch_skyhook_damping(c_sky, levers, run.get("pitch_skyhook_damping"))
            skyhook["c_theta"] = c_theta
            share = modal_share(levers)
            gains = [(c_sky * share[k, 0], c_theta * share[k, 1]) for k in range(n_per)]
        else:
            raise BagError(f"run_config: run.skyhook = {kind!r}: expected heave, local or modal")
        laws["secondary"] = [LinearLaw(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)),
                                       np.array([[-g_v, -g_w]]), ("v_s", "omega"))
                             for _ in range(consist.n_cars) for g_v, g_w in gains]
    for ch, entry in (config.get("controllers") or {}).items():
        if ch in laws and (entry or {}).get("kind") == "plugin" and entry.get("linear_model"):
            try:
                laws[ch] = from_document(entry["linear_model"])
            except (KeyError, TypeError, ValueError) as exc:
                raise BagError(f"run_config: controllers.{ch}.linear_model: {exc}") from None
    return laws, skyhook


def _magnet_signals(vm, names: Sequence[str], j: int, i_car: int, nv: int, nx: int, nd: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(S_x, S_u): the signals ``names`` (maglev_control.law_models.MODEL_INPUTS, and with pitch
    ``omega``, the car's pitch rate) of magnet j and its car i_car as S_x x + S_u y_i, over the
    loop's state x (nx wide) and y_i (n wide); nd: the vehicle's DOFs (its velocity rows follow
    its nd positions)."""
    n, m = vm.n_magnets, vm.n_cars
    rows = {"y_p": j, "y_s": n + i_car, "v_p": nd + j, "v_s": nd + n + i_car}   # the vehicle's outputs
    if nd > n + m:                       # pitch: theta after y_s, omega after v_s
        rows.update(theta=n + m + i_car, omega=nd + n + m + i_car)
    sx, su = np.zeros((len(names), nx)), np.zeros((len(names), n))
    for r, name in enumerate(names):
        if name == "gap":                # y_p - y_i
            sx[r, :nv], su[r] = vm.c[rows["y_p"]], vm.d[rows["y_p"], :n]
            su[r, j] -= 1.0
        elif name == "y_i":
            su[r, j] = 1.0
        else:
            sx[r, :nv], su[r] = vm.c[rows[name]], vm.d[rows[name], :n]
    return sx, su


def roughness_of(config: Mapping[str, Any]) -> RoughnessParameters | None:
    """Roughness (A, v) of the run's scenario, or None."""
    r = (config.get("scenario") or {}).get("roughness")
    if not r:
        return None
    try:
        return RoughnessParameters.from_mapping(r, where="run_config.scenario.roughness")
    except (ParameterError, TypeError) as exc:
        raise BagError(f"run_config: {exc}") from None


def step_initial(channel: str) -> float:
    """Value of the unit-step response right after the step: the air gap jumps by -1."""
    return -1.0 if channel == "air_gap" else 0.0


def body_acceleration_psd_g2(model: LoopModel, rough: RoughnessParameters, f_hz: np.ndarray,
                             delays: Sequence[float]) -> np.ndarray:
    """Analytic one-sided body-acceleration PSD [g^2/Hz] of every car (frequency x car) under
    roughness S(w) = A v / w^2 met by magnet j ``delays[j]`` after the front (Eq. 45:
    2 pi A v w^2 |Y_s / Y_i|^2 / g^2); NaN at f = 0."""
    from maglev_sim.constants import STANDARD_GRAVITY as G0

    f = np.asarray(f_hz, dtype=float)
    out = np.full((f.size, model.n_cars), np.nan)
    pos = f > 0
    ys = model.frequency_response(f[pos], delays)["y_s"]
    w = 2.0 * math.pi * f[pos]
    out[pos] = 2.0 * math.pi * rough.amplitude * rough.speed * (w[:, None] ** 2) * np.abs(ys) ** 2 / G0 ** 2
    return out


def body_point_psd(model: LoopModel, rough: RoughnessParameters, f_hz: np.ndarray, delays: Sequence[float],
                   point: str) -> np.ndarray:
    """Analytic one-sided PSD [(m/s^2)^2/Hz] of the vertical acceleration at each car body's
    ``point`` (maglev_sim.body_points.BODY_POINTS: centre, front, rear; a pitch model's
    ``a_<point>`` rows) under the roughness of ``body_acceleration_psd_g2``:
    2 pi A v |A_point / Y_i|^2 / w^2 (frequency x car); NaN at f = 0."""
    name = f"a_{point}"
    if name not in model.rows:
        raise ValueError(f"body_point_psd: point {point!r}: expected one of "
                         f"{sorted(k[2:] for k in model.rows if k in ('a_centre', 'a_front', 'a_rear'))} "
                         "(the body points are a pitch model's outputs)")
    f = np.asarray(f_hz, dtype=float)
    out = np.full((f.size, model.n_cars), np.nan)
    pos = f > 0
    h = model.frequency_response(f[pos], delays)[name]
    w = 2.0 * math.pi * f[pos]
    out[pos] = 2.0 * math.pi * rough.amplitude * rough.speed * np.abs(h) ** 2 / (w[:, None] ** 2)
    return out

"""The repetitive ("steady") state of a crossing in the plant's own loop: the fixed point of
the one-span map of the whole loop, not a lead-in (``steady: exact``; issue 22).

A magnet entering span k of a line of identical simply supported spans (two_span: beam k of
two spans) finds it at rest, and the spans behind the train no longer act on it. So the state
that repeats, sampled at the front magnet's entry into a span, is the loop's (each part's
``LOOP_STATE``, the loop-state protocol: docs/control-laws.md, "The repetitive state"): the
vehicle (y_p, y_s (, theta), v_p, v_s (, omega)), the mean accelerometer's memory (the
velocities one sample earlier), the realised forces of the last substep, the actuator
models' states (the electro-hydraulic actuator's force, the ER damper's field force), the
modal states of the B beams behind the front magnet's that the train still loads (B =
ceil(train length / beam length), 0 for one magnet: ``beam_back1`` the nearest; after one
span time the same names are the beams one further back, the map's shift), and the laws'
internal states (the lag-lead filter's last input and output, the complementary
estimator's estimates, the skyhook's integrated body velocity, the trapezoidal rule's last
sample and, semi-active, its last magnet-position estimate; a plug-in law's own). The
one-span map z -> F(z) runs the real loop's objects (deep copies of the run's plant and
controllers, taken at the measured span's entry: the same kernel, the same laws, the same
order: sample, both answers, advance) over one span time L / v (two_span: 2 L / v).

* Linear loops (passive, lag-lead, skyhook without clipping, linear plug-ins; ideal
  actuators): F is affine, F(z) = A z + b. A is built by finite differences about the run's
  own state at the entry (what its lead-in reached), one run per state plus one; the fixed
  point is one solve, (I - A) z* = b, and one more run gives the residual (method ``linear
  solve``).
* Nonlinear loops (the clipped semi-active skyhook; actuator models: the electro-hydraulic
  actuator's force limit and end stop, the ER damper's clipping to dissipation; a plug-in
  whose ``linear`` is False): F is not affine; the fixed point is found by shooting,
  iterating z <- F(z) from the lead-in's state until the residual is below
  ``SHOOTING_TOLERANCE`` (method ``shooting``; at most ``MAX_SHOOTING`` runs). The report's
  ``law`` names what made it nonlinear.

Residual: |F(z*) - z*| / |z*| with each state in units of its own scale (1 mm, 1 cm/s, the
filter's answer to 1 mm; the objects' ``loop_scales``); ``vehicle_residual`` (lead-in) and
``lead_in_vehicle_distance`` (exact) of y_p, y_s, v_p, v_s alone: with a partial period a
uniformly sampled lead-in's memory states (the velocities one sample earlier, the laws'
last inputs) are those of a sample T before the entry, not delta before it as in the
phase-locked loop, so only the vehicle part measures how far it is from repeating.

Sampling phase. The map is taken with a sample at the span entry. When L / v is n whole
periods plus a fraction delta, the span's last, partial period is stepped exactly over
delta (the plant's ``advance_partial``, the last command held) and the next span's first
sample is at its entry: the phase-locked loop, in which every span is sampled alike. The
run itself samples on its uniform grid: it starts the measured span from z* (its entry is on
a sample, maglev_bringup.steady_option.place_entry) and steps whole periods through it, so
with delta > 0 the measured span is the phase-locked loop's exactly only up to its last
partial period (the exit state differs by that period's resampling; the span's maxima do
not depend on it). With a passive design (no forces from the laws) sampling plays no part
and both are the same continuous loop. The summary says n, delta and the method.

Scope: any loop of the numeric path on a crossing whose parts carry the protocol: the 2-DOF
on floats (maglev_sim.plant_flexible) and the general maglev_sim.plant.Plant (M x N
consists, pitch, actuator models), the project's laws, plug-in laws that implement it. The
measured unit must have the train's B beams before it (maglev_bringup.steady_option
refuses a shorter line). Refused with the reason: sensor noise (it differs from span to
span), sensor bias or delay (the sensor model's state is not held), faults (they happen at
their own times), a part without the protocol (a plug-in law's state is its own).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import time
from typing import Any, Sequence

import numpy as np

from maglev_bringup.steady_option import measured_too_early, measured_unit
from maglev_sim.parameters import ParameterError

SHOOTING_TOLERANCE = 1e-10   # residual at which shooting stops
MAX_SHOOTING = 2000          # one-span runs shooting may take
#: the loop-state protocol (docs/control-laws.md, "The repetitive state"): a law's, and the plant's
LAW_PROTOCOL = ("LOOP_STATE", "loop_scales", "loop_state", "set_loop_state", "linear")
PLANT_PROTOCOL = LAW_PROTOCOL + ("advance_partial",)


def _noise_or_faults(sensors: Any, faults: Any, why_prefix: str) -> None:
    """ParameterError for what has no repeating state (noise, faults) or a state not held (the sensor
    model's bias and delay line)."""
    expected = "expected ideal sensors and no faults, or steady 'lead-in SECONDS'"
    if faults:
        raise ParameterError(f"{why_prefix}: the run has faults, which happen at their own times, not once a span: "
                             f"the loop has no state that repeats span after span; {expected}")
    if sensors is None or sensors.ideal:
        return
    noisy = [f.name for f in dataclasses.fields(sensors) if f.name.endswith("_noise") and getattr(sensors, f.name)]
    if noisy:
        raise ParameterError(f"{why_prefix}: sensor noise ({', '.join(noisy)}) differs from span to span, so no "
                             f"state of the loop repeats; {expected}")
    raise ParameterError(f"{why_prefix}: the sensor model's bias and delay line are not part of the loop state "
                         f"(not built); {expected}")


def holder(part: Any) -> Any:
    """What holds ``part``'s loop state: itself, or the plug-in law a PluginController wraps when
    only the law has the protocol (the wrapper's own state is none)."""
    if all(hasattr(part, m) for m in LAW_PROTOCOL):
        return part
    law = getattr(part, "law", None)
    return law if law is not None and all(hasattr(law, m) for m in LAW_PROTOCOL) else part


def check_parts(plant: Any, controllers: Sequence[Any], why_prefix: str) -> None:
    """ParameterError naming the part of (plant, primary, secondary) without the loop-state
    protocol (LOOP_STATE, loop_scales, loop_state, set_loop_state, linear; the plant also
    advance_partial). A plug-in law takes part if its class has the protocol
    (docs/control-laws.md, "The repetitive state")."""
    if not all(hasattr(plant, name) for name in PLANT_PROTOCOL):
        raise ParameterError(f"{why_prefix}: the plant ({type(plant).__name__}) does not expose its loop state: "
                             "expected a crossing of flexible spans, or steady 'lead-in SECONDS'")
    for name, c in zip(("primary", "secondary"), controllers):
        if not all(hasattr(holder(c), m) for m in LAW_PROTOCOL):
            law = getattr(c, "law", c)
            raise ParameterError(f"{why_prefix}: the {name} law ({type(law).__name__}) does not expose its "
                                 f"internal state (a plug-in law's state is its own): expected the project's laws, a "
                                 f"plug-in with the loop-state protocol ({', '.join(LAW_PROTOCOL)}; "
                                 "docs/control-laws.md), or steady 'lead-in SECONDS'")


def _nonlinear_parts(parts: Sequence[Any]) -> list[str]:
    """What makes the one-span map not affine, by name."""
    plant, primary, secondary = (holder(p) for p in parts)
    why = []
    if not getattr(plant.primary, "ideal", True):
        why.append("electro-hydraulic primary actuator: force limit, end stop")
    if not getattr(plant.secondary, "ideal", True):
        why.append("ER-fluid damper: clipped to dissipation, force limit")
    if not primary.linear:
        why.append(f"primary law {type(primary).__name__}")
    if not secondary.linear:
        semi = getattr(getattr(secondary, "config", None), "semi_active", False)
        why.append("semi-active skyhook" if semi else f"secondary law {type(secondary).__name__}")
    return why


class SpanMap:
    """z -> F(z): the loop over one span (two_span: beam) time from the entry state z.

    Args:
        plant, primary, secondary: the run's objects at the measured span's entry (copied,
            never changed).
        unit_time: L / v (two_span: 2 L / v) [s].
        accelerometer: the loop's accelerometer model ('mean').
    """

    def __init__(self, plant: Any, primary: Any, secondary: Any, unit_time: float,
                 accelerometer: str = "mean") -> None:
        self._parts = (plant, primary, secondary)
        self._base = copy.deepcopy(self._parts)
        period = plant.period
        n = int(math.floor(unit_time / period + 1e-9))
        rest = unit_time - n * period
        self.steps = n
        self.partial = rest if rest > 1e-9 * period else 0.0   # [s] the span's last, partial period
        self.accelerometer = accelerometer
        holders = [holder(p) for p in self._parts]
        self.sizes = [len(p.LOOP_STATE) for p in holders]
        self.names = [f"{tag}.{name}" for tag, p in zip(("plant", "primary", "secondary"), holders)
                      for name in p.LOOP_STATE]
        self.scales = np.array([s for p in holders for s in p.loop_scales()], dtype=float)
        self.linear = all(bool(p.linear) for p in holders)
        self.vehicle = slice(0, int(getattr(plant, "loop_vehicle_states", 4)))   # the vehicle's own states
        self.runs = 0

    @staticmethod
    def state_of(parts: Sequence[Any]) -> np.ndarray:
        """The loop state of (plant, primary, secondary), concatenated."""
        return np.array([x for p in parts for x in holder(p).loop_state()], dtype=float)

    def set_state(self, parts: Sequence[Any], z: np.ndarray) -> None:
        """Put ``z`` into (plant, primary, secondary)."""
        i = 0
        for p, size in zip(parts, self.sizes):
            holder(p).set_loop_state(z[i:i + size])
            i += size

    def __call__(self, z: np.ndarray) -> np.ndarray:
        plant, primary, secondary = parts = copy.deepcopy(self._base)
        self.set_state(parts, np.asarray(z, dtype=float))
        sense, p_answer, s_answer, advance = plant.sense, primary.answer, secondary.answer, plant.advance
        acc = self.accelerometer
        fp = fs = [0.0]
        for _ in range(self.steps):
            sample = sense(acc)
            fp, fs = p_answer(sample), s_answer(sample)
            advance(fp, fs)
        if self.partial:
            sample = sense(acc)                     # the last sample of the span, its command held over delta
            fp, fs = p_answer(sample), s_answer(sample)
            plant.advance_partial(fp, fs, self.partial)
        self.runs += 1
        return self.state_of(parts)

    def residual(self, z: np.ndarray, fz: np.ndarray, states: slice = slice(None)) -> float:
        """|F(z) - z| / |z| in the states' scales (``states``: of those only)."""
        zs = (np.asarray(z) / self.scales)[states]
        return float(np.linalg.norm((np.asarray(fz) / self.scales)[states] - zs) / (np.linalg.norm(zs) or 1.0))

    def linear_solve(self, z0: np.ndarray) -> dict[str, Any]:
        """The fixed point of the affine map by one solve (A by finite differences about z0)."""
        f0 = self(z0)
        a = np.column_stack([(self(z0 + s * e) - f0) / s for s, e in zip(self.scales, np.eye(z0.size))])
        # in the states' scales. An eigenvalue 1 of A is a quantity the loop conserves (the skyhook
        # integrator's offset from the body velocity: v and the integrated mean accelerometer move
        # together), so the fixed points form a family; the one a lead-in reaches keeps the run's
        # value of it: the conserved quantities (left eigenvectors w, w^T z) are held at z0's
        scale = self.scales
        a_s = a * scale[None, :] / scale[:, None]
        z0_s, b_s = z0 / scale, (f0 - a @ z0) / scale
        lam, left = np.linalg.eig(a_s.T)
        keep = np.abs(lam - 1.0) < 1e-8
        w = np.real(left[:, keep]).T                            # k x n
        m = np.vstack([np.eye(z0.size) - a_s, w])
        rhs = np.concatenate([b_s, w @ z0_s])
        z = np.linalg.lstsq(m, rhs, rcond=None)[0] * scale
        self.conserved = int(keep.sum())
        fz = self(z)
        eig = np.abs(np.linalg.eigvals(a))
        return {"method": "linear solve", "state": z, "residual": self.residual(z, fz), "iterations": 1,
                "map": a, "spectral_radius": float(np.max(eig)), "conserved": self.conserved,
                "contraction": float(np.max(eig[np.abs(eig - 1.0) > 1e-9], initial=0.0))}

    def shoot(self, z0: np.ndarray, tolerance: float = SHOOTING_TOLERANCE,
              max_runs: int = MAX_SHOOTING) -> dict[str, Any]:
        """The fixed point by iterating z <- F(z) from z0 until |F(z) - z| / |z| < tolerance.
        Raises RuntimeError when it does not get there within ``max_runs`` crossings."""
        z, fz = z0, self(z0)
        res = self.residual(z, fz)
        while res >= tolerance:
            if self.runs >= max_runs:
                raise RuntimeError(f"steady exact: shooting did not converge: residual {res:.3g} after {self.runs} "
                                   f"one-span runs (tolerance {tolerance:g}): the span map does not contract")
            z, fz = fz, self(fz)
            res = self.residual(z, fz)
        return {"method": "shooting", "state": z, "residual": res, "iterations": self.runs - 1, "map": None,
                "spectral_radius": None, "conserved": None, "contraction": None}


class SteadyStart:
    """What ``steady`` does to one numeric run (maglev_numeric.simulate): at the measured
    unit's entry step, with 'exact', the loop state is replaced by the fixed point; with
    'lead-in', the map's residual at that entry is measured (when the loop has one).
    ``report`` is what summary.json records under ``steady``.

    Raises ParameterError (exact on a loop without a one-span map here; an entry off the
    sampling grid)."""

    def __init__(self, steady: Any, plant: Any, controllers: dict[str, Any], accelerometer: str,
                 sensors: Any = None, faults: Any = None) -> None:
        beam = plant.beam
        self.steady = steady
        self.plant, self.controllers, self.accelerometer = plant, controllers, accelerometer
        self.unit_time = beam.beam_length / beam.speed
        self.unit = measured_unit(beam.n_spans, beam.config.kind)
        if self.unit < 0:
            raise ParameterError(f"steady = {steady.mode!r} on {beam.n_spans} span(s): the measured span is the "
                                 "last but one: expected at least two spans (two_span: beams)")
        self.entry_time = beam.config.entry_time + self.unit * self.unit_time
        k = self.entry_time / plant.period
        self.entry_step = int(round(k))
        parts = (controllers["primary"], controllers["secondary"])
        self.supported, why_not = True, ""
        self.behind = beam.units_behind()   # beams behind the front magnet's that the train loads
        try:
            _noise_or_faults(sensors, faults, f"steady = {steady.mode!r}")
            check_parts(plant, parts, f"steady = {steady.mode!r}")
            if self.unit < self.behind:
                raise ParameterError(measured_too_early(steady.mode, self.unit, self.behind, beam.config.kind))
        except ParameterError as err:
            if steady.mode == "exact":
                raise
            self.supported, why_not = False, str(err)
        if abs(k - self.entry_step) > 1e-6:
            raise ParameterError(f"steady = {steady.mode!r}: the measured span's entry t = {self.entry_time:.9g} s "
                                 f"is not on a sample (step {k:.6f}): expected start_time placed by the run config")
        self.report: dict[str, Any] = {"mode": steady.mode, "measured_unit": self.unit,
                                       "unit": "beam" if beam.config.kind == "two_span" else "span",
                                       "entry_time_s": self.entry_time, "entry_step": self.entry_step}
        if steady.mode == "lead-in":
            self.report["lead_in_s"] = steady.seconds
        self.report["beams_behind"] = self.behind
        if not self.supported:
            self.report["residual"] = None
            self.report["why_no_residual"] = f"no one-span map for this loop: {why_not}"

    def apply(self) -> bool:
        """At the entry step, before its sample goes out: the fixed point (exact) or the lead-in's
        residual (lead-in). True if the loop's state was replaced (the sample must be taken again)."""
        if not self.supported:
            return False
        plant = self.plant
        parts = (plant, self.controllers["primary"], self.controllers["secondary"])
        q = plant.beam.q[self.unit]
        # at rest to round-off (a magnet at the support kicks it by ~1e-36 through phi'(0))
        if np.max(np.abs(q), initial=0.0) > 1e-18 or np.max(np.abs(plant.beam.qd[self.unit]), initial=0.0) > 1e-18:
            raise RuntimeError("steady: the measured beam moved before the vehicle entered it: the repetitive state "
                               "at its entry assumes it at rest")
        span_map = SpanMap(*parts, self.unit_time, self.accelerometer)
        z0 = span_map.state_of(parts)
        r = self.report
        r.update(state_names=span_map.names, span_steps=span_map.steps, partial_period_s=span_map.partial,
                 lead_in_state=z0.tolist())
        vehicle = span_map.vehicle   # y_p, y_s, v_p, v_s (the consist's)
        if self.steady.mode == "lead-in":
            f0 = span_map(z0)
            r.update(method="lead-in", residual=span_map.residual(z0, f0),
                     vehicle_residual=span_map.residual(z0, f0, vehicle), map_runs=span_map.runs)
            return False
        t0 = time.perf_counter()
        out = span_map.linear_solve(z0) if span_map.linear else span_map.shoot(z0)
        r["solve_time_s"] = time.perf_counter() - t0
        z = out["state"]
        span_map.set_state(parts, z)
        zs, z0s = z / span_map.scales, z0 / span_map.scales
        nonlinear = _nonlinear_parts(parts)
        r.update(method=out["method"], law="linear" if span_map.linear else "nonlinear: " + "; ".join(nonlinear),
                 residual=out["residual"], iterations=out["iterations"], map_runs=span_map.runs,
                 tolerance=None if span_map.linear else SHOOTING_TOLERANCE,
                 spectral_radius=out["spectral_radius"], contraction=out["contraction"],
                 conserved_quantities=out["conserved"], state=z.tolist(), scales=span_map.scales.tolist(),
                 map_matrix=None if out["map"] is None else out["map"].tolist(),
                 lead_in_distance=float(np.linalg.norm(z0s - zs) / (np.linalg.norm(zs) or 1.0)),
                 lead_in_vehicle_distance=float(np.linalg.norm((z0s - zs)[vehicle]) / (np.linalg.norm(zs[vehicle])
                                                                                       or 1.0)))
        return True

"""The sampled closed loop of a 2-DOF step run, computed independently of the project's loop
(tests/test_external_controller.py, tests/test_plugin_laws.py).

The vehicle's continuous matrices come from maglev_sim.vehicle (the plant's model); they are
discretised here with scipy (ZOH over one control period, as the plant holds the forces
and the guideway input over each period) and closed with a primary law given as a function
of the sensor sample, with the lockstep timing (the force computed from the sample of step
k acts over [t_k, t_k+1]), ideal actuators and sensors, and the skyhook secondary as the
project's controller runs it (f_s = -c_sky v_s, v_s the integrated mean body accelerometer:
the velocity at t_k).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.signal

from maglev_sim.parameters import VehicleParameters
from maglev_sim.vehicle import OUTPUT_NAMES, vehicle_matrices

#: the primary law: (step, {gap, y_i, y_p, v_p, y_s, v_s} of the sample [m, m/s]) -> f_p [N]
PrimaryLaw = Callable[[int, dict[str, float]], float]


def sampled_step_response(vehicle: VehicleParameters, primary: PrimaryLaw, skyhook_damping: float, period: float,
                          n_steps: int, amplitude: float, start_time: float, substeps: int = 10
                          ) -> dict[str, np.ndarray]:
    """y_p, y_s [m] after each of ``n_steps`` steps (what /maglev/state records), and of each
    step's sample the air-gap deviation ``gap`` [m] and f_p [N]."""
    m = vehicle_matrices(vehicle)
    ad, bd, _, _, _ = scipy.signal.cont2discrete((m.a, m.b, m.c, m.d), period, method="zoh")
    rows = {name: OUTPUT_NAMES.index(name) for name in ("y_p", "y_s", "v_p", "v_s")}
    h = period / substeps
    x = np.zeros(m.a.shape[0])
    out = {"y_p": [], "y_s": [], "gap": [], "f_p": []}
    for k in range(n_steps):
        y_sample = amplitude if k * period - start_time >= 0.0 else 0.0     # the sample at t_k
        held = [k * period + (s + 0.5) * h - start_time >= 0.0 for s in range(substeps)]
        assert all(held) or not any(held), "the step must fall on a period boundary"
        y_held = amplitude if held[0] else 0.0                              # y_i over [t_k, t_k+1]
        y = {name: float(m.c[r] @ x + m.d[r, 0] * y_sample) for name, r in rows.items()}
        y.update(gap=y["y_p"] - y_sample, y_i=y_sample)
        f_p = primary(k, y)
        f_s = -skyhook_damping * y["v_s"]
        x = ad @ x + bd @ np.array([y_held, f_p, f_s])
        out["y_p"].append(x[0])
        out["y_s"].append(x[1])
        out["gap"].append(y["gap"])
        out["f_p"].append(f_p)
    return {name: np.asarray(v) for name, v in out.items()}

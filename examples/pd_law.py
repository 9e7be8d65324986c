"""A PD law for the primary as a plug-in: the project runs it in its controller node, the
numeric path and sweeps (docs/control-laws.md). Plain numpy: no ROS and no project import.

Per magnet j, on the sample of step k (SI units):

    f_j = -(kp * (air_gap_j - nominal_air_gap) + kd * v_j)       [N], up positive on the magnet
    v_j = v_j + T * magnet_acceleration_j                          [m/s], the magnet's velocity

The proportional part stiffens the air gap (the force pushes the magnet back towards the
nominal gap, so the magnet follows the guideway); the derivative part damps the magnet's
velocity, integrated from its accelerometer (the project's accelerometer reports the mean
acceleration over the last period, so the sum is the velocity itself). Both are signals a
linear model can name, so the law also supplies its model (``linear_model``) and the report
draws it beside the recording.

    python3 scripts/dev.py run --scenario step --primary-law examples.pd_law:PDLaw \\
        --primary-law-param kp=2e8 --primary-law-param kd=2e6
"""
from __future__ import annotations

import numpy as np


class PDLaw:
    """f = -(kp * air-gap deviation + kd * magnet velocity), per magnet."""

    PARAMETERS = {
        "kp": (2.0e8, "proportional gain on the air-gap deviation [N/m], per magnet"),
        "kd": (2.0e6, "derivative gain on the magnet velocity [N s/m], per magnet"),
    }

    def __init__(self, context, params: dict) -> None:
        if context.channel != "primary":
            raise ValueError(f"PDLaw is a primary law (a force per magnet), not a {context.channel} one")
        self.period = context.control_period        # T [s]
        self.gap0 = context.nominal_air_gap          # [m]
        self.n = context.n_magnets
        self.kp, self.kd = params["kp"], params["kd"]
        self.velocity = np.zeros(self.n)

    def reset(self) -> None:
        """At rest: the integrated velocity is zero."""
        self.velocity = np.zeros(self.n)

    def update(self, sample) -> np.ndarray:
        """Force per magnet [N] for one sensor sample."""
        self.velocity = self.velocity + self.period * sample.magnet_acceleration
        return -(self.kp * (sample.air_gap - self.gap0) + self.kd * self.velocity)

    def linear_model(self):
        """Per magnet, no states: f = D [gap, v_p] (maglev_control.law_models.MODEL_INPUTS)."""
        return (np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[-self.kp, -self.kd]], ["gap", "v_p"])

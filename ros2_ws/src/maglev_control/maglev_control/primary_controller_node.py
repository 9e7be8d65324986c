"""Primary controller node: lag-lead law on the estimated magnet position (Section 3.5).

Subscribes /maglev/sensors, publishes /maglev/primary/command (force per magnet [N]).
The law and its parameters: maglev_control.controller_setup (shared with the numeric loop).
"""
from __future__ import annotations

import numpy as np

from maglev_sim import topics

from .controller_node_base import ControllerNode, controller_main
from .controller_setup import make_primary, primary_parameter_spec


class PrimaryControllerNode(ControllerNode):
    command_topic = topics.PRIMARY_COMMAND

    def __init__(self, **node_kwargs) -> None:
        super().__init__(topics.NODE_NAMES["primary"], primary_parameter_spec(), **node_kwargs)
        if self.p["law"]:
            self.get_logger().info(f"primary plug-in law {self.p['law']} {self.p['law_params']}, "
                                   f"T={self.p['control_period']} s, {self.p['n_magnets']} magnet(s)")
            return
        self.get_logger().info(f"primary lag-lead: K={self.p['gain']:.3g} N/m per magnet, a={self.p['zero']}, "
                               f"b={self.p['pole']}, T={self.p['control_period']} s, {self.p['estimator']}, "
                               f"{self.p['n_magnets']} magnet(s)")

    def make_controller(self):
        return make_primary(self.p)

    def compute(self, msg) -> np.ndarray:
        return self.controller.answer(msg)


def main(args: list[str] | None = None) -> int:
    return controller_main(PrimaryControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

"""Secondary controller node: skyhook on the body's absolute velocity (Section 3.6).

Subscribes /maglev/sensors, publishes /maglev/secondary/command (force per secondary link
[N], +force on the car body, reaction on the magnet/bogie of that link). The law and its
parameters: maglev_control.controller_setup (shared with the numeric loop).
"""
from __future__ import annotations

import numpy as np

from maglev_sim import topics

from .controller_node_base import ControllerNode, controller_main
from .controller_setup import make_secondary, secondary_parameter_spec


class SecondaryControllerNode(ControllerNode):
    command_topic = topics.SECONDARY_COMMAND

    def __init__(self, **node_kwargs) -> None:
        super().__init__(topics.NODE_NAMES["secondary"], secondary_parameter_spec(), **node_kwargs)
        if self.p["law"]:
            self.get_logger().info(f"secondary plug-in law {self.p['law']} {self.p['law_params']}, "
                                   f"T={self.p['control_period']} s, {self.p['n_magnets']} link(s)")
            return
        self.get_logger().info(f"secondary skyhook: c_sky={self.p['skyhook_damping']:.3g} N s/m per car, "
                               f"semi_active={self.p['semi_active']}, T={self.p['control_period']} s, "
                               f"{self.p['n_cars']} car(s), {self.p['n_magnets']} link(s)")

    def make_controller(self):
        return make_secondary(self.p)

    def compute(self, msg) -> np.ndarray:
        return self.controller.answer(msg)


def main(args: list[str] | None = None) -> int:
    return controller_main(SecondaryControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())

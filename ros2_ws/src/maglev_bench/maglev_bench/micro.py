"""The micro table: the cost per call [us], in this process and without DDS traffic, of each
piece a lockstep step is made of (the plant's physics, building, serialising and publishing
the messages, deserialising the commands, the laws). What limits the lockstep rate."""
from __future__ import annotations

import os
import time
from typing import Any, Callable


def micro_costs(n: int = 3000) -> dict[str, float]:
    """Per-call cost [us] of the pieces one lockstep step is made of (no DDS traffic)."""
    import numpy as np
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock

    from maglev_control.controllers import (PrimaryController, PrimaryControllerConfig, SecondaryController,
                                            SecondaryControllerConfig)
    from maglev_msgs.msg import ActuatorCommand, LoopStatus, PlantState, SuspensionSensors
    from maglev_sim.guideway_inputs import GuidewayInput, ScenarioConfig
    from maglev_sim.parameters import load_study_parameters
    from maglev_sim.plant import Plant
    from maglev_sim.plant_node import _stamp

    def per_call(f: Callable[[], Any], count: int = n) -> float:
        for _ in range(50):
            f()
        t = time.perf_counter()
        for _ in range(count):
            f()
        return (time.perf_counter() - t) / count * 1e6

    study = load_study_parameters()
    guide = GuidewayInput(ScenarioConfig(kind="step"), 100.0, np.zeros(1))
    zero = np.zeros(1)
    res: dict[str, float] = {}
    for sub in (10, 1):
        plant = Plant(study.vehicle, guide, 1.0e-3, sub)
        res[f"plant_advance_substeps_{sub}"] = per_call(lambda: plant.advance(zero, zero), min(n, 2000))
    plant = Plant(study.vehicle, guide, 1.0e-3, 10)
    res["plant_sense"] = per_call(plant.sense)
    res["plant_truth"] = per_call(plant.truth)

    def build_sensors() -> SuspensionSensors:
        m = SuspensionSensors(step=1)
        m.header.stamp = _stamp(1.234)
        m.air_gap = [0.01]
        m.magnet_acceleration = [0.0]
        m.body_acceleration = [0.0]
        m.guideway_deflection = [0.0]
        return m

    def build_state() -> PlantState:
        m = PlantState(step=1)
        m.header.stamp = _stamp(1.234)
        for f in ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                  "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                  "secondary_force_command", "secondary_force"):
            setattr(m, f, [0.0])
        return m

    sensors, state = build_sensors(), build_state()
    status, clock = LoopStatus(step=1), Clock(clock=_stamp(1.0))
    cmd = ActuatorCommand(step=1, force=[1.0])
    res["build_SuspensionSensors"] = per_call(build_sensors)
    res["build_PlantState"] = per_call(build_state)
    for name, msg in (("SuspensionSensors", sensors), ("PlantState", state), ("LoopStatus", status),
                      ("Clock", clock), ("ActuatorCommand", cmd)):
        raw = serialize_message(msg)
        res[f"serialize_{name}"] = per_call(lambda: serialize_message(msg))
        res[f"deserialize_{name}"] = per_call(lambda: deserialize_message(raw, type(msg)))
    law_p = study.primary_control
    pc = PrimaryController(PrimaryControllerConfig(law=law_p, control_period=1.0e-3, nominal_air_gap=0.010))
    res["primary_law_update"] = per_call(lambda: pc.update(sensors.air_gap, sensors.magnet_acceleration,
                                                            sensors.guideway_deflection))
    try:
        sc = SecondaryController(SecondaryControllerConfig(law=study.secondary_control, control_period=1.0e-3))
        res["secondary_law_update"] = per_call(lambda: sc.update(sensors.body_acceleration, sensors.air_gap,
                                                                  sensors.guideway_deflection))
    except TypeError:  # signature changed: skip rather than fail the benchmark
        pass
    # publish with no subscriber (serialisation + rmw write), in a private domain context
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("BENCH_MICRO_DOMAIN", "169")))
    try:
        node = rclpy.create_node("bench_micro", context=ctx)
        for name, msg in (("SuspensionSensors", sensors), ("PlantState", state), ("Clock", clock)):
            pub = node.create_publisher(type(msg), f"/bench_micro/{name}", 1000)
            res[f"publish_no_subscriber_{name}"] = per_call(lambda: pub.publish(msg))
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return {k: round(v, 2) for k, v in res.items()}

"""The micro table: the cost per call [us], in this process and without DDS traffic, of each
piece a lockstep step is made of (the plant's physics, building, serialising and publishing
the messages, deserialising the commands, the laws). What limits the lockstep rate."""
from __future__ import annotations

import os
import time
from typing import Any, Callable

from .loop_runs import MeasurementError

#: the ground-truth fields of a PlantState (one value each for the 2-DOF vehicle)
STATE_FIELDS = ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                "secondary_force_command", "secondary_force")


def per_call(f: Callable[[], Any], count: int) -> float:
    """Mean wall time of one call of ``f`` [us] over ``count`` calls, after 50 warm-up calls."""
    for _ in range(50):
        f()
    t = time.perf_counter()
    for _ in range(count):
        f()
    return (time.perf_counter() - t) / count * 1e6


def micro_costs(n: int = 3000) -> dict[str, float]:
    """Per-call cost [us] of the pieces one lockstep step is made of (no DDS traffic).

    Raises MeasurementError naming the piece that could not be measured."""
    try:
        from maglev_sim.parameters import load_study_parameters
        study = load_study_parameters()
    except Exception as err:  # noqa: BLE001 - named and raised: the table cannot be made
        raise MeasurementError(f"micro table, the study's parameters: {type(err).__name__}: {err}") from err
    res: dict[str, float] = {}
    for what, measure in (("the plant", lambda: _plant_costs(study, n)),
                          ("the messages", lambda: _message_costs(n)),
                          ("the laws", lambda: _law_costs(study, n)),
                          ("publishing", lambda: _publish_costs(n))):
        try:
            res.update(measure())
        except Exception as err:  # noqa: BLE001 - named and raised: the table cannot be made
            raise MeasurementError(f"micro table, {what}: {type(err).__name__}: {err}") from err
    return {k: round(v, 2) for k, v in res.items()}


def _plant_costs(study, n: int) -> dict[str, float]:
    """Plant.advance with 10 and 1 substeps, Plant.sense, Plant.truth (2-DOF, step input)."""
    import numpy as np

    from maglev_sim.guideway_inputs import GuidewayInput, ScenarioConfig
    from maglev_sim.plant import Plant

    guide = GuidewayInput(ScenarioConfig(kind="step"), 100.0, np.zeros(1))
    zero = np.zeros(1)
    res: dict[str, float] = {}
    for sub in (10, 1):
        plant = Plant(study.vehicle, guide, 1.0e-3, sub)
        res[f"plant_advance_substeps_{sub}"] = per_call(lambda: plant.advance(zero, zero), min(n, 2000))
    plant = Plant(study.vehicle, guide, 1.0e-3, 10)
    res["plant_sense"] = per_call(plant.sense, n)
    res["plant_truth"] = per_call(plant.truth, n)
    return res


def build_sensors():
    """A SuspensionSensors of the 2-DOF vehicle, stamped as the plant stamps it."""
    from maglev_msgs.msg import SuspensionSensors
    from maglev_sim.plant_node import set_stamp

    m = SuspensionSensors(step=1)
    set_stamp(m.header.stamp, 1.234)
    m.air_gap = [0.01]
    m.magnet_acceleration = [0.0]
    m.body_acceleration = [0.0]
    m.guideway_deflection = [0.0]
    return m


def build_state():
    """A PlantState of the 2-DOF vehicle, stamped as the plant stamps it."""
    from maglev_msgs.msg import PlantState
    from maglev_sim.plant_node import set_stamp

    m = PlantState(step=1)
    set_stamp(m.header.stamp, 1.234)
    for f in STATE_FIELDS:
        setattr(m, f, [0.0])
    return m


def _messages() -> dict[str, Any]:
    """One message of each type a lockstep step sends, by type name."""
    from maglev_msgs.msg import ActuatorCommand, LoopStatus
    from maglev_sim.plant_node import set_stamp
    from rosgraph_msgs.msg import Clock

    clock = Clock()
    set_stamp(clock.clock, 1.0)
    return {"SuspensionSensors": build_sensors(), "PlantState": build_state(), "LoopStatus": LoopStatus(step=1),
            "Clock": clock, "ActuatorCommand": ActuatorCommand(step=1, force=[1.0])}


def _message_costs(n: int) -> dict[str, float]:
    """Building the sensor sample and the state; rclpy's serialisation and deserialisation
    of each message type."""
    from rclpy.serialization import deserialize_message, serialize_message

    res = {"build_SuspensionSensors": per_call(build_sensors, n), "build_PlantState": per_call(build_state, n)}
    for name, msg in _messages().items():
        raw = serialize_message(msg)
        res[f"serialize_{name}"] = per_call(lambda: serialize_message(msg), n)
        res[f"deserialize_{name}"] = per_call(lambda: deserialize_message(raw, type(msg)), n)
    return res


def _law_costs(study, n: int) -> dict[str, float]:
    """One update of the primary (lag-lead) and the secondary (skyhook) law."""
    from maglev_control.controllers import (PrimaryController, PrimaryControllerConfig, SecondaryController,
                                            SecondaryControllerConfig)

    sensors = build_sensors()
    pc = PrimaryController(PrimaryControllerConfig(law=study.primary_control, control_period=1.0e-3,
                                                   nominal_air_gap=0.010))
    sc = SecondaryController(SecondaryControllerConfig(law=study.secondary_control, control_period=1.0e-3))
    return {"primary_law_update": per_call(lambda: pc.update(sensors.air_gap, sensors.magnet_acceleration,
                                                             sensors.guideway_deflection), n),
            "secondary_law_update": per_call(lambda: sc.update(sensors.body_acceleration, sensors.air_gap,
                                                               sensors.guideway_deflection), n)}


def _publish_costs(n: int) -> dict[str, float]:
    """Publishing with no subscriber (serialisation + rmw write), in a private domain context."""
    import rclpy

    msgs = _messages()
    res: dict[str, float] = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("BENCH_MICRO_DOMAIN", "169")))
    try:
        node = rclpy.create_node("bench_micro", context=ctx)
        for name in ("SuspensionSensors", "PlantState", "Clock"):
            msg = msgs[name]
            pub = node.create_publisher(type(msg), f"/bench_micro/{name}", 1000)
            res[f"publish_no_subscriber_{name}"] = per_call(lambda: pub.publish(msg), n)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return res

"""The micro table: the cost per call [us], in this process and without DDS traffic, of each
piece a lockstep step is made of (the plant's physics, building, serialising and publishing
the messages, deserialising the commands, the laws). What limits the lockstep rate."""
from __future__ import annotations

import os
import time
from typing import Any, Callable

from .loop_runs import MeasurementError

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
    """Plant.advance with 10 and 1 substeps, Plant.sense, Plant.truth (2-DOF, step input), and
    the 2-DOF plant on floats the loop uses (maglev_sim.plant_scalar)."""
    import numpy as np

    from maglev_sim.guideway_inputs import GuidewayInput, ScenarioConfig
    from maglev_sim.plant import Plant
    from maglev_sim.plant_scalar import ScalarPlant

    guide = GuidewayInput(ScenarioConfig(kind="step"), 100.0, np.zeros(1))
    zero = np.zeros(1)
    res: dict[str, float] = {}
    for sub in (10, 1):
        plant = Plant(study.vehicle, guide, 1.0e-3, sub)
        res[f"plant_advance_substeps_{sub}"] = per_call(lambda: plant.advance(zero, zero), min(n, 2000))
    plant = Plant(study.vehicle, guide, 1.0e-3, 10)
    res["plant_sense"] = per_call(plant.sense, n)
    res["plant_truth"] = per_call(plant.truth, n)
    scalar = ScalarPlant(study.vehicle, guide, 1.0e-3, 10)
    res["scalar_plant_advance"] = per_call(lambda: scalar.advance([0.0], [0.0]), min(n, 2000))
    res["scalar_plant_sense"] = per_call(scalar.sense, n)
    res["scalar_plant_truth"] = per_call(scalar.truth, n)
    return res


def build_sensors():
    """A SuspensionSensors message object of the 2-DOF vehicle, stamped as the plant stamps it."""
    from maglev_msgs.msg import SuspensionSensors
    from maglev_sim.step_batch import stamp_parts

    m = SuspensionSensors(step=1)
    m.header.stamp.sec, m.header.stamp.nanosec = stamp_parts(1.234)
    m.air_gap = [0.01]
    m.magnet_acceleration = [0.0]
    m.body_acceleration = [0.0]
    m.guideway_deflection = [0.0]
    return m


def _messages() -> dict[str, Any]:
    """One rclpy message object of each per-step type, by type name (rclpy's own serialiser, for reference)."""
    from maglev_msgs.msg import ActuatorCommand
    from maglev_sim.step_batch import stamp_parts
    from rosgraph_msgs.msg import Clock

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = stamp_parts(1.0)
    return {"SuspensionSensors": build_sensors(), "Clock": clock,
            "ActuatorCommand": ActuatorCommand(step=1, force=[1.0])}


def _message_costs(n: int) -> dict[str, float]:
    """The project's serializer (maglev_sim.loop_messages: what the plant and the controllers
    publish) beside rclpy's, and the raw reads of the two hot messages (maglev_sim.cdr_wire)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from maglev_sim.cdr_wire import read_command, read_sensors
    from maglev_sim.loop_messages import LoopMessages

    m = LoopMessages()
    res = {"encode_SuspensionSensors": per_call(lambda: m.sensors(1, 1.234, [0.01], [0.0], [0.0], [0.0]), n),
           "encode_ActuatorCommand": per_call(lambda: m.command(1, 1, 234_000_000, [1.0], "maglev_primary_controller"),
                                              n),
           "encode_Clock": per_call(lambda: m.clock(1.0), n)}
    for name, msg in _messages().items():
        raw = serialize_message(msg)
        res[f"rclpy_serialize_{name}"] = per_call(lambda: serialize_message(msg), n)
        res[f"rclpy_deserialize_{name}"] = per_call(lambda: deserialize_message(raw, type(msg)), n)
    sample = m.sensors(1, 1.234, [0.01], [0.0], [0.0], [0.0])
    command = m.command(1, 1, 234_000_000, [1.0], "maglev_primary_controller")
    res["read_sensors_raw"] = per_call(lambda: read_sensors(sample), n)
    res["read_command_raw"] = per_call(lambda: read_command(command), n)
    return res


def _law_costs(study, n: int) -> dict[str, float]:
    """One answer of the primary (lag-lead) and the secondary (skyhook) law as the loop builds
    them (maglev_control.controller_setup: on floats for the 2-DOF vehicle)."""
    from maglev_control.controller_setup import make_primary, make_secondary
    from maglev_sim.plant import SensorSample

    sample = SensorSample(1, 0.001, [0.01], [0.0], [0.0], [0.0])
    pc, sc = make_primary({}), make_secondary({})
    return {"primary_law_answer": per_call(lambda: pc.answer(sample), n),
            "secondary_law_answer": per_call(lambda: sc.answer(sample), n)}


def _publish_costs(n: int) -> dict[str, float]:
    """Publishing with no subscriber (rmw write), in a private domain context: the encoded
    bytes the plant publishes, and an rclpy message object for reference."""
    import rclpy

    from maglev_sim.loop_messages import LoopMessages

    m = LoopMessages()
    raw = {"SuspensionSensors": m.sensors(1, 1.234, [0.01], [0.0], [0.0], [0.0]), "Clock": m.clock(1.0)}
    msgs = _messages()
    res: dict[str, float] = {}
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(os.environ.get("BENCH_MICRO_DOMAIN", "169")))
    try:
        node = rclpy.create_node("bench_micro", context=ctx)
        for name in ("SuspensionSensors", "Clock"):
            msg = msgs[name]
            pub = node.create_publisher(type(msg), f"/bench_micro/{name}", 1000)
            res[f"publish_bytes_no_subscriber_{name}"] = per_call(lambda: pub.publish(raw[name]), n)
            res[f"publish_object_no_subscriber_{name}"] = per_call(lambda: pub.publish(msg), n)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return res

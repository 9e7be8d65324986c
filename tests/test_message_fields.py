"""The field lists the code keeps (widths, typecodes, status codes) against the .msg definitions.

The loop's tables add what a definition does not say (which arrays are per magnet, per car
or per link; a batch's typecodes); their names, order and types must be the definition's.
"""
from __future__ import annotations

from maglev_sim import command_gate, loop, topics
from maglev_sim.cdr_encode import message_fields
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.sensors import CHANNELS
from maglev_sim.step_batch import STATE_ARRAYS, STATUS_FIELDS, TYPECODES

STORE = maglev_typestore()
CODE_OF = {"float64": "d", "uint8": "B", "bool": "?", "uint64": "Q", "int32": "i", "uint32": "I"}


def fields(typename: str) -> list:
    return [f for f in message_fields(STORE, typename) if not f.path.startswith("header.")]


def constants(typename: str) -> dict[str, int]:
    return {name: value for name, _, value in STORE.fielddefs[typename][0]}


def test_state_arrays_are_the_plant_state_arrays_in_order() -> None:
    arrays = [f.path for f in fields("maglev_msgs/msg/PlantState") if f.kind == "sequence" and f.code == "d"]
    assert [name for name, _ in STATE_ARRAYS] == arrays[:len(STATE_ARRAYS)]
    assert arrays[len(STATE_ARRAYS):] == ["beam_deflection", "midspan_deflection"]   # the flexible guideway's


def test_the_state_batch_carries_every_state_array() -> None:
    batch = {f.path: f for f in fields("maglev_msgs/msg/PlantStateBatch")}
    for name, _ in STATE_ARRAYS:
        assert batch[name].kind == "sequence" and batch[name].code == "d"
    for name in ("step", "stamp_sec", "stamp_nanosec", "loaded_span_count", "loaded_spans"):
        assert batch[name].code == TYPECODES[name]


def test_status_fields_are_the_loop_status_fields_with_their_types() -> None:
    per_step = [(f.path, f.code) for f in fields("maglev_msgs/msg/LoopStatus") if f.path != "step"]
    assert list(STATUS_FIELDS) == per_step
    batch = {f.path: f.code for f in fields("maglev_msgs/msg/LoopStatusBatch")}
    assert list(batch) == ["step", "stamp_sec", "stamp_nanosec", *[n for n, _ in STATUS_FIELDS]]
    for name, code in batch.items():
        assert TYPECODES.get(name, "d") == code, name


def test_sensor_channels_are_the_sample_arrays() -> None:
    arrays = [f.path for f in fields("maglev_msgs/msg/SuspensionSensors") if f.kind == "sequence"]
    assert list(CHANNELS) == arrays


def test_status_and_level_codes_are_the_message_constants() -> None:
    status = constants("maglev_msgs/msg/LoopStatus")
    assert (command_gate.STATUS_OK, command_gate.STATUS_LATE, command_gate.STATUS_REJECTED,
            command_gate.STATUS_FALLBACK) == (status["COMMAND_OK"], status["COMMAND_LATE"],
                                              status["COMMAND_REJECTED"], status["COMMAND_FALLBACK"])
    levels = constants("maglev_msgs/msg/RunEvent")
    assert (loop.INFO, loop.WARN, loop.ERROR) == (levels["INFO"], levels["WARN"], levels["ERROR"])


def test_every_topic_type_is_a_registered_message() -> None:
    for typename in topics.ENCODED_TOPIC_TYPES.values():
        assert message_fields(STORE, typename)
    assert set(topics.READABLE_TOPIC_TYPES) - set(topics.ENCODED_TOPIC_TYPES) == {topics.DIAGNOSTICS}
    assert topics.TOPIC_TYPES[topics.DIAGNOSTICS] in STORE.fielddefs   # rclpy serialises it; the bag's schema
    assert set(topics.COMMAND_TOPICS.values()) == {topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND}

"""The project's one serializer (maglev_sim.cdr_encode / loop_messages) against rosbags' and rclpy's.

For every message type of a run, random field values are encoded by MessageEncoder and by
rosbags' serialize_cdr (an independent implementation): the bytes must be equal, and
rclpy's deserialise must read the encoder's bytes back to the same values.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from maglev_sim.cdr_encode import EncodeError, MessageEncoder, message_fields
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.topics import ENCODED_TOPIC_TYPES

STORE = maglev_typestore()
NUMPY = {"d": np.float64, "B": np.uint8, "?": np.bool_, "Q": np.uint64, "i": np.int32, "I": np.uint32, "f": np.float32}


def random_values(typename: str, rng: np.random.Generator, length: int) -> dict:
    out = {}
    for f in message_fields(STORE, typename):
        if f.kind == "string":
            out[f.path] = "".join(rng.choice(list("abcxyz_é"), size=int(rng.integers(0, 9))))
        elif f.kind == "scalar":
            out[f.path] = (bool(rng.integers(0, 2)) if f.code == "?" else float(rng.normal()) if f.code in "df"
                           else int(rng.integers(0, 200)))
        else:
            n = f.count if f.kind == "array" else int(rng.integers(0, length))
            dtype = NUMPY[f.code]
            out[f.path] = (rng.normal(size=n).astype(dtype) if dtype in (np.float64, np.float32)
                           else rng.integers(0, 2 if dtype is np.bool_ else 200, size=n).astype(dtype))
    return out


def rosbags_message(typename: str, values: dict):
    """The rosbags message object of flat ``values`` (nested messages built from the dotted paths)."""
    def build(tname: str, prefix: str):
        kwargs = {}
        for name, (ntype, detail) in STORE.fielddefs[tname][1]:
            kwargs[name] = build(detail, f"{prefix}{name}.") if ntype == 2 else values[prefix + name]
        return STORE.types[tname](**kwargs)
    return build(typename, "")


@pytest.mark.parametrize("typename", sorted(set(ENCODED_TOPIC_TYPES.values())))
@pytest.mark.parametrize("length", [3, 40])   # short sequences go into the struct as values, long as bytes
def test_bytes_equal_rosbags_serialisation(typename: str, length: int) -> None:
    rng = np.random.default_rng(zlib.crc32(f"{typename}{length}".encode()))
    encoder = MessageEncoder(STORE, typename)
    for _ in range(20):
        values = random_values(typename, rng, length)
        ours = encoder.encode(values)
        theirs = bytes(STORE.serialize_cdr(rosbags_message(typename, values), typename))
        assert ours == theirs


def test_rclpy_reads_the_encoded_sample_back() -> None:
    from rclpy.serialization import deserialize_message
    from maglev_msgs.msg import SuspensionSensors

    data = LoopMessages(STORE).sensors(12, 0.012, [0.0101], [1.5, -2.0], [0.25], np.arange(3.0))
    msg = deserialize_message(data, SuspensionSensors)
    assert msg.step == 12 and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 12_000_000)
    assert list(msg.air_gap) == [0.0101] and list(msg.magnet_acceleration) == [1.5, -2.0]
    assert list(msg.body_acceleration) == [0.25] and list(msg.guideway_deflection) == [0.0, 1.0, 2.0]


def test_a_missing_field_or_a_bad_value_names_the_message_and_field() -> None:
    encoder = MessageEncoder(STORE, "maglev_msgs/msg/ActuatorCommand")
    good = {"header.stamp.sec": 0, "header.stamp.nanosec": 0, "header.frame_id": "", "step": 1, "force": [1.0]}
    with pytest.raises(EncodeError, match="ActuatorCommand: no value for field 'force'"):
        encoder.encode({k: v for k, v in good.items() if k != "force"})
    with pytest.raises(EncodeError, match="ActuatorCommand: a value does not fit"):
        encoder.encode({**good, "step": -1})   # uint64

"""maglev_sim.cdr_wire against two independent serialisers: rclpy's (the C typesupport the
graph uses) and rosbags' (also big endian); and the errors for bytes that are no message."""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
from maglev_sim.cdr_wire import WireFormatError, read_command, read_sensors
from maglev_sim.msg_types import maglev_typestore

SENSOR_FIELDS = ("air_gap", "magnet_acceleration", "body_acceleration", "guideway_deflection")


def _sensors(step: int, frame: str, n: int, m: int) -> SuspensionSensors:
    rng = np.random.default_rng(step + n)
    msg = SuspensionSensors(step=step)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_678_901
    msg.header.frame_id = frame
    msg.air_gap = rng.standard_normal(n).tolist()
    msg.magnet_acceleration = rng.standard_normal(n).tolist()
    msg.body_acceleration = rng.standard_normal(m).tolist()
    msg.guideway_deflection = (rng.standard_normal(n) * 1e-300).tolist()   # subnormal-ish values survive
    return msg


@pytest.mark.parametrize("frame", ["", "a", "abc", "abcd", "maglev_primary_controller"])
@pytest.mark.parametrize("n", [0, 1, 2, 7, 32])
def test_commands_read_as_rclpy_wrote_them(frame: str, n: int) -> None:
    force = [float(x) for x in np.linspace(-3e5, 1e5, n)] + ([float("nan")] if n == 7 else [])
    msg = ActuatorCommand(step=2**40 + n, force=force)
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = -3, 999_999_999
    cmd = read_command(serialize_message(msg))
    assert (cmd.step, cmd.sec, cmd.nanosec) == (2**40 + n, -3, 999_999_999)
    assert cmd.force.dtype == np.float64 and cmd.force.flags.writeable
    np.testing.assert_array_equal(cmd.force, np.asarray(force))   # NaN equal to NaN, bit for bit


@pytest.mark.parametrize("frame", ["", "car0", "abcdefg"])
@pytest.mark.parametrize("n,m", [(1, 1), (8, 1), (32, 4), (0, 0)])
def test_sensor_samples_read_as_rclpy_wrote_them(frame: str, n: int, m: int) -> None:
    msg = _sensors(5 + n, frame, n, m)
    got = read_sensors(serialize_message(msg))
    assert (got.step, got.sec, got.nanosec) == (5 + n, 12, 345_678_901)
    for f in SENSOR_FIELDS:
        assert got.__getattribute__(f).tobytes() == np.asarray(getattr(msg, f), dtype="<f8").tobytes(), f


@pytest.mark.parametrize("little_endian", [True, False])
def test_rosbags_cdr_in_either_byte_order(little_endian: bool) -> None:
    store = maglev_typestore()
    T = store.types
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=7, nanosec=8), frame_id="xy")
    values = {f: np.arange(k, dtype=np.float64) * 0.5 - 1 for f, k in zip(SENSOR_FIELDS, (3, 3, 2, 3))}
    data = store.serialize_cdr(T["maglev_msgs/msg/SuspensionSensors"](header=hdr, step=99, **values),
                               "maglev_msgs/msg/SuspensionSensors", little_endian=little_endian)
    got = read_sensors(bytes(data))
    assert (got.step, got.sec, got.nanosec) == (99, 7, 8)
    for f in SENSOR_FIELDS:
        np.testing.assert_array_equal(getattr(got, f), values[f])
    cmd = store.serialize_cdr(T["maglev_msgs/msg/ActuatorCommand"](header=hdr, step=4, force=values["air_gap"]),
                              "maglev_msgs/msg/ActuatorCommand", little_endian=little_endian)
    c = read_command(bytes(cmd))
    assert c.step == 4 and c.force.tolist() == values["air_gap"].tolist()


def test_bytes_that_are_no_message_are_named() -> None:
    good = serialize_message(ActuatorCommand(step=3, force=[1.0, 2.0]))
    cases = {
        b"": "shorter than a header",
        b"\x00\x03\x00\x00" + good[4:]: "encapsulation 0003",
        good[:-8]: "force has 2 values",
        good + b"\x00" * 12: "12 bytes after the last field",
        good[:12] + (10_000).to_bytes(4, "little") + good[16:]: "frame_id length 10000",
    }
    for data, text in cases.items():
        with pytest.raises(WireFormatError, match=text):
            read_command(data)
    sensors = serialize_message(_sensors(1, "", 1, 1))
    with pytest.raises(WireFormatError, match="SuspensionSensors: .*guideway_deflection"):
        read_sensors(sensors[:-8])
    with pytest.raises(WireFormatError, match="SuspensionSensors"):
        read_sensors(good)   # a command is not a sensor sample: its bytes end too early

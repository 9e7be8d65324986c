"""Read the loop's two hot messages straight from their CDR bytes (no rclpy, no message objects).

Each lockstep step, the controllers take a ``SuspensionSensors`` sample and the plant two
``ActuatorCommand``s. rclpy's deserialisation builds a Python message object, its Header
and Time, and array.array fields for every one of them: 13-16 us per message measured here,
against ~1 us for reading the few fields the loop needs out of the bytes (issue 12). The
nodes therefore subscribe with ``raw=True`` and read with :func:`read_command` /
:func:`read_sensors`; the values are the float64 bytes on the wire, so the results are
bit-identical to the deserialised message's.

The layout is the OMG CDR of both messages (XCDR1 as Fast DDS writes it): a 4-byte
encapsulation header (``00 01``: little endian, ``00 00``: big endian), then the fields
in order, each aligned to its size relative to the byte after the header; a sequence is
a uint32 count (aligned 4) and its elements (8-byte elements aligned 8):

    std_msgs/Header header   int32 sec, uint32 nanosec, string frame_id (uint32 length incl. NUL, bytes)
    uint64 step
    float64[] ...            ActuatorCommand: force; SuspensionSensors: air_gap,
                             magnet_acceleration, body_acceleration, guideway_deflection;
                             BodyPitchSensors: pitch_rate, body_acceleration_centre, _front, _rear

Anything else (another encapsulation, a count that runs past the end, more bytes after
the last field than serialisers pad) raises :class:`WireFormatError` naming the message.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

_ENCAPSULATION = {b"\x00\x01": "<", b"\x00\x00": ">"}   # CDR_LE, CDR_BE
_HEAD = {e: struct.Struct(e + "iII") for e in "<>"}         # sec, nanosec, frame_id length
_U32 = {e: struct.Struct(e + "I") for e in "<>"}
_U64 = {e: struct.Struct(e + "Q") for e in "<>"}
_F8 = {"<": np.dtype("<f8"), ">": np.dtype(">f8")}


class WireFormatError(ValueError):
    """The bytes are not a CDR message of the expected type (the text says what is wrong)."""


@dataclass(slots=True)
class WireCommand:
    """An ActuatorCommand as the plant uses it."""

    step: int
    sec: int
    nanosec: int
    force: np.ndarray        # [N] float64 (a copy of the message's values)


@dataclass(slots=True)
class WireSensors:
    """A SuspensionSensors sample with the attributes the controllers read (as the message)."""

    step: int
    sec: int
    nanosec: int
    air_gap: np.ndarray               # [m]
    magnet_acceleration: np.ndarray   # [m/s^2]
    body_acceleration: np.ndarray     # [m/s^2]
    guideway_deflection: np.ndarray   # [m]
    # a run with pitch: the BodyPitchSensors of the same step (``with_pitch``; None without)
    pitch_rate: np.ndarray | None = None                # [rad/s] per car
    body_acceleration_front: np.ndarray | None = None   # [m/s^2] per car
    body_acceleration_rear: np.ndarray | None = None    # [m/s^2] per car

    def with_pitch(self, p: "WirePitchSensors") -> "WireSensors":
        """This sample with the gyro and end accelerometers of ``p`` (the same step)."""
        self.pitch_rate, self.body_acceleration_front, self.body_acceleration_rear = (
            p.pitch_rate, p.body_acceleration_front, p.body_acceleration_rear)
        return self


@dataclass(slots=True)
class WirePitchSensors:
    """A BodyPitchSensors sample (a run with pitch): each car's gyro and body accelerometers."""

    step: int
    sec: int
    nanosec: int
    pitch_rate: np.ndarray                 # [rad/s]
    body_acceleration_centre: np.ndarray   # [m/s^2]
    body_acceleration_front: np.ndarray    # [m/s^2]
    body_acceleration_rear: np.ndarray     # [m/s^2]


def _header_and_step(data: bytes, what: str) -> tuple[str, int, int, int, int]:
    """(byte order, sec, nanosec, step, offset after step) of a Header + uint64 step."""
    if len(data) < 24:
        raise WireFormatError(f"{what}: {len(data)} bytes, shorter than a header and a step (24)")
    e = _ENCAPSULATION.get(bytes(data[:2]))
    if e is None:
        raise WireFormatError(f"{what}: encapsulation {bytes(data[:4]).hex()}, expected CDR "
                              "(00 01 little endian or 00 00 big endian)")
    sec, nanosec, n = _HEAD[e].unpack_from(data, 4)
    pos = 16 + n                            # frame_id: n bytes including its NUL
    pos += -(pos - 4) % 8                   # the uint64 aligns to 8 (relative to byte 4)
    if n < 1 or pos + 8 > len(data):
        raise WireFormatError(f"{what}: frame_id length {n} does not fit {len(data)} bytes")
    (step,) = _U64[e].unpack_from(data, pos)
    return e, sec, nanosec, step, pos + 8


def _float64_sequence(data: bytes, pos: int, e: str, what: str, name: str) -> tuple[np.ndarray, int]:
    pos += -(pos - 4) % 4
    if pos + 4 > len(data):
        raise WireFormatError(f"{what}: ends before the length of {name}")
    (count,) = _U32[e].unpack_from(data, pos)
    pos += 4
    if count:
        pos += -(pos - 4) % 8
    end = pos + 8 * count
    if end > len(data):
        raise WireFormatError(f"{what}: {name} has {count} values, more than the {len(data)} bytes hold")
    # a copy in native order: the loop keeps and may modify what it was given
    return np.frombuffer(data, dtype=_F8[e], count=count, offset=pos).astype(np.float64), end


def _check_end(data: bytes, end: int, what: str, sequences: int) -> None:
    # serialisers pad to a multiple of 8, and rclpy's buffer keeps Fast CDR's size estimate,
    # which counts 4 bytes of alignment for every empty sequence (measured)
    most = 7 + 4 * sequences
    if len(data) - end > most:
        raise WireFormatError(f"{what}: {len(data) - end} bytes after the last field, expected at most {most}")


def read_command(data: bytes) -> WireCommand:
    """The step, stamp and forces of an ActuatorCommand's CDR bytes. Raises WireFormatError."""
    what = "ActuatorCommand"
    e, sec, nanosec, step, pos = _header_and_step(data, what)
    force, end = _float64_sequence(data, pos, e, what, "force")
    _check_end(data, end, what, 1)
    return WireCommand(step, sec, nanosec, force)


def read_sensors(data: bytes) -> WireSensors:
    """The fields of a SuspensionSensors sample's CDR bytes. Raises WireFormatError."""
    what = "SuspensionSensors"
    e, sec, nanosec, step, pos = _header_and_step(data, what)
    gap, pos = _float64_sequence(data, pos, e, what, "air_gap")
    acc_p, pos = _float64_sequence(data, pos, e, what, "magnet_acceleration")
    acc_s, pos = _float64_sequence(data, pos, e, what, "body_acceleration")
    guide, pos = _float64_sequence(data, pos, e, what, "guideway_deflection")
    _check_end(data, pos, what, 4)
    return WireSensors(step, sec, nanosec, gap, acc_p, acc_s, guide)


def read_pitch_sensors(data: bytes) -> WirePitchSensors:
    """The fields of a BodyPitchSensors sample's CDR bytes. Raises WireFormatError."""
    what = "BodyPitchSensors"
    e, sec, nanosec, step, pos = _header_and_step(data, what)
    rate, pos = _float64_sequence(data, pos, e, what, "pitch_rate")
    centre, pos = _float64_sequence(data, pos, e, what, "body_acceleration_centre")
    front, pos = _float64_sequence(data, pos, e, what, "body_acceleration_front")
    rear, pos = _float64_sequence(data, pos, e, what, "body_acceleration_rear")
    _check_end(data, pos, what, 4)
    return WirePitchSensors(step, sec, nanosec, rate, centre, front, rear)

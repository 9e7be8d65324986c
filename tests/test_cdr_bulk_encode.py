"""The bulk encoder (maglev_sim.cdr_bulk_encode) against rosbags' serializer and the per-message encoder.

For every message type of a run, N messages with values that could go wrong (NaN of both
signs, infinities, -0.0, the largest and smallest doubles, negative numbers, the range ends
of every integer type, multi-magnet widths, empty sequences, strings with non-ASCII
characters, the flexible guideway's ragged loaded spans) are encoded in one bulk call; each
message's bytes must equal rosbags' serialize_cdr of the same values (an independent
implementation) and the per-message MessageEncoder's.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from maglev_sim.cdr_bulk_encode import BulkEncoder
from maglev_sim.cdr_encode import EncodeError, MessageEncoder, message_fields
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.topics import ENCODED_TOPIC_TYPES
from test_cdr_encode import rosbags_message

STORE = maglev_typestore()
NUMPY = {"d": np.float64, "B": np.uint8, "?": np.bool_, "Q": np.uint64, "i": np.int32, "I": np.uint32,
         "f": np.float32}
#: doubles a careless encoder mangles (sign of NaN and zero, subnormals, the range ends)
AWKWARD = np.array([np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, 1.7976931348623157e308, -1.7976931348623157e308,
                    5e-324, -5e-324, 2.2250738585072014e-308, -1.0, 1e-300, 123456789.123456789])


def _integers(code: str, rng: np.random.Generator, size: int | tuple) -> np.ndarray:
    info = np.iinfo(NUMPY[code])
    pool = np.array([info.min, info.max, 0, 1, info.max - 1, info.min + (1 if info.min else 0)], dtype=NUMPY[code])
    return rng.choice(pool, size=size)


def columns(typename: str, n: int, rng: np.random.Generator, width: int, ragged: bool) -> dict:
    """N messages' worth of awkward values, column by column (``ragged``: sequences of
    varying length as lists of rows)."""
    out: dict = {}
    for f in message_fields(STORE, typename):
        if f.kind == "string":
            out[f.path] = rng.choice(["", "car0", "maglev_plant", "δ-é"])
        elif f.kind == "scalar":
            if f.code in "df":
                out[f.path] = rng.choice(AWKWARD if f.code == "d" else AWKWARD[:6], size=n)
            elif f.code == "?":
                out[f.path] = rng.integers(0, 2, size=n).astype(bool)
            else:
                out[f.path] = _integers(f.code, rng, n)
        else:
            def row(k: int) -> np.ndarray:
                if f.code == "d":
                    return rng.choice(AWKWARD, size=k)
                if f.code == "?":
                    return rng.integers(0, 2, size=k).astype(bool)
                return _integers(f.code, rng, k)
            if f.kind == "array":
                out[f.path] = np.stack([row(f.count) for _ in range(n)])
            elif ragged:
                out[f.path] = [row(int(rng.integers(0, 2 * width + 1))) for _ in range(n)]
            else:
                out[f.path] = np.stack([row(width) for _ in range(n)]) if width else \
                    np.zeros((n, 0), dtype=NUMPY[f.code])
    return out


def row_values(cols: dict, i: int) -> dict:
    """Message i's values as the per-message encoder and rosbags take them."""
    return {k: v if isinstance(v, str) else v[i] for k, v in cols.items()}


@pytest.mark.parametrize("typename", sorted(set(ENCODED_TOPIC_TYPES.values())))
@pytest.mark.parametrize("width, ragged", [(1, False), (32, False), (0, False), (3, True)])
def test_bulk_bytes_equal_rosbags_and_the_per_message_encoder(typename: str, width: int, ragged: bool) -> None:
    rng = np.random.default_rng(zlib.crc32(f"{typename}{width}{ragged}".encode()))
    one = MessageEncoder(STORE, typename)
    bulk = BulkEncoder(one)
    n = 37
    cols = columns(typename, n, rng, width, ragged)
    got = bulk.encode(cols, n)
    assert len(got) == n
    for i, data in enumerate(got):
        values = row_values(cols, i)
        theirs = bytes(STORE.serialize_cdr(rosbags_message(typename, values), typename))
        assert data == theirs, (typename, i)
        assert data == one.encode(values), (typename, i)


def test_a_multi_magnet_plant_state_of_a_flexible_guideway() -> None:
    """4 x 8 magnets, 4 cars, loaded spans changing from row to row (0 to 3 spans): the
    rows in bulk equal the per-message PlantState of each, and rosbags reads them back."""
    rng = np.random.default_rng(7)
    m = LoopMessages(STORE)
    n, mag, cars = 50, 32, 4
    spans = [np.arange(k % 4, dtype=np.uint32) + k // 4 for k in range(n)]
    rows = {"header.stamp.sec": np.arange(n) // 7, "header.stamp.nanosec": (np.arange(n) * 142_857_143) % 10**9,
            "step": np.arange(n, dtype=np.uint64) + 2**40,
            "beam_deflection": -np.abs(rng.normal(size=(n, mag))) * 1e-2,
            "loaded_spans": spans, "midspan_deflection": [-rng.random(len(s)) * 0.05 for s in spans]}
    for name in ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                 "primary_force_command", "primary_force", "secondary_force_command", "secondary_force"):
        rows[name] = rng.normal(size=(n, mag)) * 1e5
    rows["secondary_displacement"] = rng.normal(size=(n, cars))
    rows["secondary_velocity"] = rng.normal(size=(n, cars))
    got = m.plant_states(rows)
    for i, data in enumerate(got):
        values = {k: v[i] for k, v in rows.items() if not k.startswith("header.") and k != "step"}
        assert data == m.plant_state(int(rows["step"][i]), int(rows["header.stamp.sec"][i]),
                                     int(rows["header.stamp.nanosec"][i]), values)
        msg = STORE.deserialize_cdr(data, "maglev_msgs/msg/PlantState")
        assert msg.loaded_spans.tolist() == spans[i].tolist() and msg.step == 2**40 + i
        np.testing.assert_array_equal(msg.primary_force, rows["primary_force"][i])


def test_constants_broadcast_and_every_message_has_its_own_bytes() -> None:
    enc = BulkEncoder(MessageEncoder(STORE, "maglev_msgs/msg/ActuatorCommand"))
    got = enc.encode({"header.stamp.sec": 3, "header.stamp.nanosec": np.arange(4), "header.frame_id": "ctl",
                      "step": np.arange(4) + 10, "force": np.full((4, 2), -1.5)}, 4)
    for i, data in enumerate(got):
        msg = STORE.deserialize_cdr(data, "maglev_msgs/msg/ActuatorCommand")
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id, msg.step) == (3, i, "ctl", 10 + i)
        assert msg.force.tolist() == [-1.5, -1.5]
    assert enc.encode({}, 0) == []


@pytest.mark.parametrize("change, match", [
    ({"step": np.array([1, -1])}, r"ActuatorCommand\.step: a value does not fit its field \(-1 outside"),
    ({"step": np.array([1, 2**64 - 1], dtype=np.uint64)}, None),     # the top of uint64 fits
    ({"step": np.array([1.0, 2.0])}, r"ActuatorCommand\.step: .*expected integers"),
    ({"header.stamp.sec": np.array([0, 2**31])}, r"header\.stamp\.sec: a value does not fit its field"),
    ({"header.stamp.nanosec": np.array([0, -1])}, r"header\.stamp\.nanosec: a value does not fit"),
    ({"force": np.zeros((2, 3, 1))}, r"ActuatorCommand\.force: an array of shape \(2, 3, 1\)"),
    ({"force": np.zeros((3, 1))}, r"ActuatorCommand\.force: an array of shape \(3, 1\), expected \(2, length\)"),
    ({"force": np.array([["a"], ["b"]])}, r"ActuatorCommand\.force: .*expected numbers"),
    ({"header.frame_id": ["a", "b"]}, r"header\.frame_id: a string field takes one str"),
    ({"step": np.arange(3)}, r"ActuatorCommand\.step: values of shape \(3,\), expected \(2,\)"),
])
def test_a_value_that_does_not_fit_names_the_message_and_field(change: dict, match: str | None) -> None:
    enc = BulkEncoder(MessageEncoder(STORE, "maglev_msgs/msg/ActuatorCommand"))
    good = {"header.stamp.sec": np.zeros(2, np.int64), "header.stamp.nanosec": np.zeros(2, np.int64),
            "header.frame_id": "", "step": np.arange(2), "force": np.ones((2, 1))}
    if match is None:
        enc.encode({**good, **change}, 2)
        return
    with pytest.raises(EncodeError, match=match):
        enc.encode({**good, **change}, 2)
    with pytest.raises(EncodeError, match="ActuatorCommand: no value for field 'force'"):
        enc.encode({k: v for k, v in good.items() if k != "force"}, 2)


def test_the_per_message_encoder_refuses_what_the_bulk_one_refuses() -> None:
    """The same out-of-range values fail both ways (the struct of MessageEncoder, the checks of BulkEncoder)."""
    one = MessageEncoder(STORE, "maglev_msgs/msg/LoopStatus")
    bulk = BulkEncoder(one)
    good = {"header.stamp.sec": 0, "header.stamp.nanosec": 0, "header.frame_id": "", "step": 1,
            "primary_status": 0, "secondary_status": 0, "primary_round_trip": 0.0, "secondary_round_trip": 0.0,
            "step_wall_time": 0.0, "deadline_missed": False}
    for field, bad in (("primary_status", 256), ("step", -1), ("header.stamp.sec", -2**31 - 1)):
        with pytest.raises(EncodeError):
            one.encode({**good, field: bad})
        with pytest.raises(EncodeError, match=field.replace(".", r"\.")):
            bulk.encode({**{k: np.array([v]) if not isinstance(v, str) else v for k, v in good.items()},
                         field: np.array([bad])}, 1)

"""CDR bytes of a message from its field values, laid out from the message definition (no rclpy).

The one serializer of the project: every message it writes (the plant node's and the
controllers' publications, the numeric path's bag, the synthetic bags of the tests) is
encoded here, from a mapping of the message's fields by dotted path (``header.stamp.sec``,
``header.frame_id``, ``step``, ``air_gap`` ... the names the bulk decoder gives back,
maglev_analysis.cdr_bulk). The fields, their order and types come from the .msg files
(maglev_sim.msg_types registers them in a rosbags typestore), so no field list is written
here.

The bytes are OMG CDR as Fast DDS and rosbags write it (XCDR1, little endian): a 4-byte
encapsulation header ``00 01 00 00``, then the fields in order, each aligned to its size
relative to the byte after the header; a sequence is a uint32 count (aligned 4) and its
elements, aligned to their size only when there are any; a string is a uint32 length
including its NUL, the UTF-8 bytes and the NUL. For one set of sequence and string
lengths the layout is fixed (:func:`layout`: every slot's offset, the one statement of
these rules; maglev_sim.cdr_bulk_encode lays N messages out with it): it is compiled once
into a single ``struct.Struct`` and cached, so encoding a message is one ``pack`` call (tests/test_cdr_encode.py holds the
bytes against rosbags' and rclpy's serialisers).
"""
from __future__ import annotations

import struct
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

#: ROS primitive -> (struct code, size [bytes])
PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("?", 1), "byte": ("B", 1), "char": ("B", 1), "uint8": ("B", 1), "int8": ("b", 1),
    "uint16": ("H", 2), "int16": ("h", 2), "uint32": ("I", 4), "int32": ("i", 4),
    "uint64": ("Q", 8), "int64": ("q", 8), "float32": ("f", 4), "float64": ("d", 8),
}
_LITTLE = {"?": np.dtype("?"), "B": np.dtype("u1"), "b": np.dtype("i1"), "H": np.dtype("<u2"),
           "h": np.dtype("<i2"), "I": np.dtype("<u4"), "i": np.dtype("<i4"), "Q": np.dtype("<u8"),
           "q": np.dtype("<i8"), "f": np.dtype("<f4"), "d": np.dtype("<f8")}
_BASE, _NAME, _ARRAY, _SEQUENCE = 1, 2, 3, 4   # rosbags.interfaces.Nodetype values
ENCAPSULATION = b"\x00\x01\x00\x00"             # CDR, little endian
_EXPAND_UP_TO = 16      # sequences up to this many elements go into the struct as values, longer as bytes
_CACHE_SIZE = 256


class EncodeError(ValueError):
    """A value does not fit its field (the text names the message and the field)."""


@dataclass(frozen=True)
class FieldDef:
    """One leaf field of a message: its dotted path, kind and element type."""

    path: str
    kind: str          # "scalar" | "array" (fixed length) | "sequence" | "string"
    code: str          # struct code of the element ("" for strings)
    size: int          # element size [bytes]
    count: int = 0     # fixed array length


def message_fields(typestore: Any, typename: str, prefix: str = "") -> list[FieldDef]:
    """The leaf fields of ``typename`` in wire order, nested messages flattened by dotted path.

    Raises:
        EncodeError: a type the project's messages do not use (arrays of strings or messages).
    """
    try:
        defs = typestore.fielddefs[typename][1]
    except KeyError:
        raise EncodeError(f"message type {typename!r} is not registered") from None
    out: list[FieldDef] = []
    for name, (ntype, detail) in defs:
        path = prefix + name
        if ntype == _NAME:
            out += message_fields(typestore, detail, path + ".")
        elif ntype == _BASE:
            out.append(_base_field(typename, path, detail[0]))
        elif ntype in (_ARRAY, _SEQUENCE):
            (etype, edetail), n = detail
            if etype != _BASE or edetail[0] not in PRIMITIVES:
                raise EncodeError(f"{typename}.{path}: sequences and arrays of {edetail} are not supported")
            code, size = PRIMITIVES[edetail[0]]
            out.append(FieldDef(path, "array" if ntype == _ARRAY else "sequence", code, size, n if ntype == _ARRAY
                                else 0))
        else:
            raise EncodeError(f"{typename}.{path}: node type {ntype} unknown")
    return out


def _base_field(typename: str, path: str, tname: str) -> FieldDef:
    if tname == "string":
        return FieldDef(path, "string", "", 1)
    if tname not in PRIMITIVES:
        raise EncodeError(f"{typename}.{path}: type {tname} is not supported")
    code, size = PRIMITIVES[tname]
    return FieldDef(path, "scalar", code, size)


@dataclass(frozen=True)
class Slot:
    """One piece of a message's CDR bytes at a fixed offset, for one set of lengths."""

    path: str          # the leaf field it belongs to
    how: str           # "value" | "elements" | "count" (a sequence's uint32) | "strlen" | "string" (bytes + NUL)
    offset: int        # [bytes] from the message's first byte (the encapsulation header included)
    code: str          # struct code of one element ("" for the bytes of a string)
    count: int         # elements (a scalar: 1; a string's bytes: its UTF-8 length + 1)
    nbytes: int        # [bytes] the slot's length


def layout(fields: list[FieldDef], lengths: Mapping[str, int]) -> tuple[tuple[Slot, ...], int]:
    """Where every byte of a message goes, for these sequence and string lengths (strings:
    UTF-8 bytes without the NUL): the slots in wire order and the message's size [bytes],
    encapsulation header included. The one statement of the CDR rules the project writes
    (the module docstring): MessageEncoder compiles it into a ``struct``, and
    maglev_sim.cdr_bulk_encode into a numpy structured dtype."""
    slots: list[Slot] = []
    pos = 0    # relative to the byte after the encapsulation header: CDR aligns from there

    def put(path: str, how: str, code: str, align: int, nbytes: int, count: int) -> None:
        nonlocal pos
        pos += -pos % align
        slots.append(Slot(path, how, pos + len(ENCAPSULATION), code, count, nbytes))
        pos += nbytes

    for f in fields:
        if f.kind == "scalar":
            put(f.path, "value", f.code, f.size, f.size, 1)
        elif f.kind == "string":
            n = lengths[f.path] + 1
            put(f.path, "strlen", "I", 4, 4, 1)
            put(f.path, "string", "", 1, n, n)
        else:
            n = f.count if f.kind == "array" else lengths[f.path]
            if f.kind == "sequence":
                put(f.path, "count", "I", 4, 4, 1)
            if n:   # an empty sequence aligns nothing after its count
                put(f.path, "elements", f.code, f.size, n * f.size, n)
    return tuple(slots), pos + len(ENCAPSULATION)


class MessageEncoder:
    """Encodes one message type; layouts compiled per set of lengths and cached.

    Args:
        typestore: a rosbags typestore with the type registered (maglev_sim.msg_types).
        typename: ``pkg/msg/Name``.
    """

    def __init__(self, typestore: Any, typename: str) -> None:
        self.typename = typename
        self.fields = message_fields(typestore, typename)
        self.paths = tuple(f.path for f in self.fields)
        self._variable = tuple(f for f in self.fields if f.kind in ("sequence", "string"))
        self._cache: OrderedDict[tuple[int, ...], tuple[struct.Struct, tuple]] = OrderedDict()

    def encode(self, values: Mapping[str, Any]) -> bytes:
        """CDR bytes of the message with ``values`` (every leaf path, see ``paths``).

        Raises:
            EncodeError: a missing field, or a value of the wrong kind or range.
        """
        try:
            strings = {f.path: values[f.path].encode("utf-8") for f in self._variable if f.kind == "string"}
            key = tuple(len(strings[f.path]) if f.kind == "string" else len(values[f.path]) for f in self._variable)
        except KeyError as err:
            raise EncodeError(f"{self.typename}: no value for field {err.args[0]!r}") from None
        except (AttributeError, TypeError) as err:
            raise EncodeError(f"{self.typename}: {err}") from None
        compiled = self._cache.get(key)
        if compiled is None:
            compiled = self._compile(key)
        packer, plan = compiled
        args: list[Any] = [ENCAPSULATION]
        for path, how in plan:
            if how == "value":
                args.append(values[path])
            elif how == "expand":
                v = values[path]
                args.extend(v.tolist() if isinstance(v, np.ndarray) else v)
            elif how == "count":
                args.append(len(values[path]))
            elif how == "strlen":
                args.append(len(strings[path]) + 1)
            elif how == "string":
                args.append(strings[path])
            else:   # a long sequence or array as its bytes; ``how`` is the element's struct code
                args.append(np.asarray(values[path], dtype=_LITTLE[how]).tobytes())
        try:
            return packer.pack(*args)
        except struct.error as err:
            raise EncodeError(f"{self.typename}: a value does not fit its field ({err})") from None

    def _compile(self, key: tuple[int, ...]) -> tuple[struct.Struct, tuple[tuple[str, str], ...]]:
        """The Struct and argument plan of the layout with these sequence / string lengths."""
        slots, _ = layout(self.fields, dict(zip((f.path for f in self._variable), key)))
        fmt = ["<4s"]
        plan: list[tuple[str, str]] = []
        pos = len(ENCAPSULATION)
        for s in slots:
            if s.offset > pos:
                fmt.append(f"{s.offset - pos}x")
            if s.how == "elements":
                if s.count <= _EXPAND_UP_TO:
                    fmt.append(f"{s.count}{s.code}")
                    plan.append((s.path, "expand"))
                else:   # as its bytes; the plan names the element's struct code
                    fmt.append(f"{s.nbytes}s")
                    plan.append((s.path, s.code))
            elif s.how == "string":
                fmt.append(f"{s.nbytes}s")   # 's' pads with the NUL
                plan.append((s.path, "string"))
            else:   # value, count, strlen
                fmt.append(s.code)
                plan.append((s.path, s.how))
            pos = s.offset + s.nbytes
        compiled = (struct.Struct("".join(fmt)), tuple(plan))
        self._cache[key] = compiled
        if len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)
        return compiled

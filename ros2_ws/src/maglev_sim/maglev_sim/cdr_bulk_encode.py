"""CDR bytes of many messages of one type at once, column by column with numpy (no rclpy).

Within a run the layout of a message type is fixed (the frame ids and the array lengths do
not change), so N messages of one type are one numpy structured array: a dtype with an
explicit offset for every field, from :func:`maglev_sim.cdr_encode.layout` (the same
statement of the CDR rules the per-message encoder compiles into a ``struct``: one owner),
filled column-wise from the run's arrays, turned into bytes once and cut into N messages.
The constant bytes (encapsulation header, sequence counts, string lengths and contents)
come from a template message written once per layout. The bulk decoder
(maglev_analysis.cdr_bulk) is the mirror image of this.

Columns are given by leaf path (``MessageEncoder.paths``): a scalar field as an array of N
values or one value for every message; a fixed array or a sequence as an (N, k) array, or,
when the length varies from message to message (the loaded spans of a flexible guideway),
as a list of N 1-D arrays: the messages are then grouped by their lengths and each group
is encoded in bulk; a string as one ``str`` (or N equal ones). Values are checked as the
``struct`` of the per-message encoder checks them: integers must be integers inside their
type's range, float32 values inside its range (NaN and infinities pass, as there).
tests/test_cdr_bulk_encode.py holds the bytes against rosbags' serializer and the
per-message encoder.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Any, Mapping

import numpy as np

from .cdr_encode import _LITTLE, ENCAPSULATION, EncodeError, MessageEncoder, Slot, layout

_CACHE_SIZE = 64
#: (lowest, highest) value of each integer struct code
_RANGE = {code: (int(np.iinfo(dt).min), int(np.iinfo(dt).max)) for code, dt in _LITTLE.items() if dt.kind in "iu"}


class BulkEncoder:
    """Encodes N messages of one type per call; layouts cached per set of lengths.

    Args:
        encoder: the per-message encoder of the type (its field list, from the typestore).
    """

    def __init__(self, encoder: MessageEncoder) -> None:
        self.typename = encoder.typename
        self.fields = encoder.fields
        self.paths = encoder.paths
        self._kinds = {f.path: f for f in self.fields}
        self._variable = tuple(f for f in self.fields if f.kind in ("sequence", "string"))
        self._cache: OrderedDict[tuple[int, ...], tuple[np.dtype, np.ndarray, tuple[Slot, ...]]] = OrderedDict()

    def encode(self, columns: Mapping[str, Any], n: int) -> list[bytes]:
        """The CDR bytes of ``n`` messages whose fields are ``columns`` (see the module docstring).

        Raises:
            EncodeError: a missing field, a column of the wrong shape, or a value that does
                not fit its field.
        """
        if n == 0:
            return []
        missing = [p for p in self.paths if p not in columns]
        if missing:
            raise EncodeError(f"{self.typename}: no value for field {missing[0]!r}")
        strings = {f.path: self._string(f.path, columns[f.path], n) for f in self._variable if f.kind == "string"}
        ragged = [f.path for f in self._variable
                  if f.kind == "sequence" and not isinstance(columns[f.path], np.ndarray)]
        if not ragged:
            return self._uniform(columns, strings, n, None)
        lengths = np.empty((n, len(ragged)), dtype=np.int64)
        for j, path in enumerate(ragged):
            rows = columns[path]
            if len(rows) != n:
                raise EncodeError(f"{self.typename}.{path}: {len(rows)} rows, expected {n}")
            lengths[:, j] = [len(r) for r in rows]
        if (lengths == lengths[0]).all():   # every row of one length after all: one layout
            return self._uniform(self._stacked(columns, ragged, None, lengths[0]), strings, n, None)
        keys, group = np.unique(lengths, axis=0, return_inverse=True)
        group = group.reshape(-1)
        out: list[bytes] = [b""] * n
        for g, key in enumerate(keys):
            idx = np.nonzero(group == g)[0]
            part = self._uniform(self._stacked(columns, ragged, idx, key), strings, len(idx), idx)
            for i, data in zip(idx.tolist(), part):
                out[i] = data
        return out

    # ------------------------------------------------------------------ helpers
    def _string(self, path: str, value: Any, n: int) -> bytes:
        if isinstance(value, str):
            return value.encode("utf-8")
        values = np.asarray(value, dtype=object).reshape(-1) if isinstance(value, (list, tuple, np.ndarray)) \
            else np.array([value], dtype=object)
        if len(values) != n or not isinstance(values[0], str) or not (values == values[0]).all():
            raise EncodeError(f"{self.typename}.{path}: a string field takes one str for every message of a bulk "
                              f"encode (or {n} equal ones)")
        return str(values[0]).encode("utf-8")

    def _stacked(self, columns: Mapping[str, Any], ragged: list[str], idx: np.ndarray | None,
                 key: np.ndarray) -> dict[str, Any]:
        """``columns`` restricted to rows ``idx`` (None: all), the ragged ones as 2-D arrays of
        the lengths in ``key`` (one group's)."""
        out: dict[str, Any] = {}
        for path, col in columns.items():
            if path in ragged:
                rows = col if idx is None else [col[i] for i in idx.tolist()]
                width = int(key[ragged.index(path)])
                out[path] = (np.asarray(rows).reshape(len(rows), width) if width   # checked as any column
                             else np.zeros((len(rows), 0), dtype=_LITTLE[self._kinds[path].code]))
            elif idx is not None and isinstance(col, np.ndarray) and col.ndim:
                out[path] = col[idx]
            else:
                out[path] = col
        return out

    def _layout(self, key: tuple[int, ...]) -> tuple[np.dtype, np.ndarray, tuple[Slot, ...]]:
        """(structured dtype of the data fields, template bytes, slots) of one set of lengths."""
        cached = self._cache.get(key)
        if cached is not None:
            return cached
        lengths = dict(zip((f.path for f in self._variable), key))
        slots, size = layout(self.fields, lengths)
        template = np.zeros(size, dtype=np.uint8)
        template[:len(ENCAPSULATION)] = np.frombuffer(ENCAPSULATION, np.uint8)
        names, formats, offsets = [], [], []
        for s in slots:
            if s.how in ("count", "strlen"):
                value = lengths[s.path] + (1 if s.how == "strlen" else 0)
                template[s.offset:s.offset + 4] = np.frombuffer(np.uint32(value).astype("<u4").tobytes(), np.uint8)
            elif s.how == "value":
                names.append(s.path)
                formats.append(_LITTLE[s.code])
                offsets.append(s.offset)
            elif s.how == "elements":
                names.append(s.path)
                formats.append((_LITTLE[s.code], (s.count,)))
                offsets.append(s.offset)
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": size})
        cached = (dtype, template, slots)
        self._cache[key] = cached
        if len(self._cache) > _CACHE_SIZE:
            self._cache.popitem(last=False)
        return cached

    def _uniform(self, columns: Mapping[str, Any], strings: dict[str, bytes], n: int,
                 idx: np.ndarray | None) -> list[bytes]:
        """``n`` messages of one layout (every sequence column an (n, k) array)."""
        key = []
        for f in self._variable:
            if f.kind == "string":
                key.append(len(strings[f.path]))
            else:
                col = columns[f.path]
                if col.ndim != 2 or col.shape[0] != n:
                    raise EncodeError(f"{self.typename}.{f.path}: an array of shape {col.shape}, expected "
                                      f"({n}, length) or a list of {n} rows")
                key.append(col.shape[1])
        dtype, template, slots = self._layout(tuple(key))
        size = template.size
        buf = np.empty((n, size), dtype=np.uint8)
        buf[:] = template
        for s in slots:
            if s.how == "string":
                buf[:, s.offset:s.offset + s.nbytes - 1] = np.frombuffer(strings[s.path], np.uint8)
        recs = buf.view(dtype).reshape(n)
        for s in slots:
            if s.how in ("value", "elements"):
                recs[s.path] = self._checked(s, columns[s.path], n)
        raw = buf.tobytes()
        return [raw[i:i + size] for i in range(0, n * size, size)]

    def _checked(self, s: Slot, value: Any, n: int) -> np.ndarray:
        """``value`` as the array a slot takes, or EncodeError naming the field."""
        where = f"{self.typename}.{s.path}"
        v = np.asarray(value)
        want = (n,) if s.how == "value" else (n, s.count)
        if s.how == "value" and v.ndim == 0:
            v = np.broadcast_to(v, want)
        if v.shape != want:
            raise EncodeError(f"{where}: values of shape {v.shape}, expected {want}")
        kind = v.dtype.kind
        target = _LITTLE[s.code]
        if target.kind in "iu":
            if kind not in "iub":
                raise EncodeError(f"{where}: a value does not fit its field (expected integers, got {v.dtype})")
            if v.size and kind != "b":
                low, high = _RANGE[s.code]
                lo, hi = v.min(), v.max()
                if lo < low or hi > high:
                    raise EncodeError(f"{where}: a value does not fit its field ({lo if lo < low else hi} "
                                      f"outside {low}..{high})")
        elif target.kind == "f":
            if kind not in "fiub":
                raise EncodeError(f"{where}: a value does not fit its field (expected numbers, got {v.dtype})")
            if target.itemsize == 4 and v.size:   # as struct's 'f': finite values that round to inf
                with np.errstate(over="ignore"):
                    overflow = np.isinf(v.astype(np.float32)) & ~np.isinf(v)
                if overflow.any():
                    raise EncodeError(f"{where}: a value does not fit its field (beyond float32)")
        elif kind not in "fiub":   # bool: any number, by its truth value (as struct's '?')
            raise EncodeError(f"{where}: a value does not fit its field (expected true/false, got {v.dtype})")
        return v


"""Record-level MCAP reader that tolerates files whose writer was killed.

The scan walks the top-level records of an MCAP file (spec: mcap.dev/spec) and collects
schemas, channels and the position of every complete Message record, without building a
Python object per message:

* chunks are decompressed (none / zstd / lz4) into one contiguous ``numpy.uint8`` buffer;
* message positions come from the chunk's MessageIndex records when the writer finished
  writing them (vectorised), otherwise from a record-by-record scan of the chunk;
* a file that ends inside a record (no footer, no summary, a chunk cut short) yields every
  message that was completely written, and ``McapScan.warnings`` says what was missing.

Positions are byte offsets into ``McapScan.data`` of the Message record's opcode; the
payload starts ``MESSAGE_PAYLOAD_OFFSET`` bytes later.
"""
from __future__ import annotations

import mmap
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import BagError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_DATA_END = 0x07, 0x0F
SUMMARY_OPS = {0x08, 0x0A, 0x0B, 0x0D, 0x0E}  # chunk/attachment/metadata index, statistics, offsets
#: opcode(1) + length(8) + channel_id(2) + sequence(4) + log_time(8) + publish_time(8)
MESSAGE_PAYLOAD_OFFSET = 31
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG_HEAD = struct.Struct("<BQHIQ")


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str


@dataclass
class McapScan:
    """Result of :func:`scan_mcap`; ``positions``/``log_times`` are per channel id."""

    path: Path
    data: np.ndarray
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    positions: dict[int, np.ndarray] = field(default_factory=dict)
    log_times: dict[int, np.ndarray] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    complete: bool = True
    profile: str = ""

    def payload_sizes(self, channel_id: int) -> np.ndarray:
        """Payload length [bytes] of every message of a channel."""
        pos = self.positions[channel_id]
        if len(pos) == 0:
            return np.zeros(0, dtype=np.int64)
        return (_u64_at(self.data, pos + 1) - (MESSAGE_PAYLOAD_OFFSET - 9)).astype(np.int64)

    def payload(self, channel_id: int, i: int) -> memoryview:
        """The CDR bytes of message ``i`` of a channel."""
        start = int(self.positions[channel_id][i])
        (length,) = _U64.unpack_from(self.data, start + 1)
        return memoryview(self.data)[start + MESSAGE_PAYLOAD_OFFSET: start + 9 + length]


def _u64_at(buf: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Little-endian uint64 read at arbitrary (unaligned) byte offsets of ``buf``."""
    view = np.ndarray(shape=(len(buf) - 7,), dtype="<u8", buffer=buf, strides=(1,))
    return view[offsets]


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4: pos + 4 + n]).decode("utf-8", errors="replace"), pos + 4 + n


def _decompress(compression: str, blob: bytes, size: int, partial: bool) -> bytes:
    """Decompress chunk records; with ``partial`` return whatever a cut stream yields."""
    if compression == "":
        return blob
    if compression == "zstd":
        try:
            from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
        except ImportError:
            from backports import zstd  # type: ignore[no-redef]
        if not partial:
            return zstd.decompress(blob)
        dec = zstd.ZstdDecompressor()
        try:
            return dec.decompress(blob, max_length=size)
        except zstd.ZstdError:
            return b""
    if compression == "lz4":
        import lz4.frame
        if not partial:
            return lz4.frame.decompress(blob)
        dec = lz4.frame.LZ4FrameDecompressor()
        try:
            return dec.decompress(blob)
        except RuntimeError:
            return b""
    raise BagError(f"unsupported MCAP chunk compression {compression!r}")


class _Builder:
    """Accumulates decompressed parts and message positions while scanning."""

    def __init__(self) -> None:
        self.parts: list[bytes | memoryview] = []
        self.size = 0
        self.pos: dict[int, list[np.ndarray]] = {}
        self.times: dict[int, list[np.ndarray]] = {}
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def add_part(self, blob: bytes | memoryview) -> int:
        base = self.size
        self.parts.append(blob)
        self.size += len(blob)
        return base

    def add_messages(self, channel_id: int, positions: np.ndarray, times: np.ndarray) -> None:
        self.pos.setdefault(channel_id, []).append(np.asarray(positions, dtype=np.int64))
        self.times.setdefault(channel_id, []).append(np.asarray(times, dtype=np.int64))

    def record(self, op: int, buf, start: int, end: int) -> None:
        """Schema and Channel records (top level or inside a chunk)."""
        p = start + 9
        if op == OP_SCHEMA:
            (sid,) = struct.unpack_from("<H", buf, p)
            name, p = _string(buf, p + 2)
            enc, p = _string(buf, p)
            (n,) = struct.unpack_from("<I", buf, p)
            if sid:
                self.schemas[sid] = Schema(sid, name, enc, bytes(buf[p + 4: p + 4 + n]))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, p)
            topic, p = _string(buf, p + 4)
            enc, p = _string(buf, p)
            self.channels[cid] = Channel(cid, sid, topic, enc)


def _scan_records(builder: _Builder, buf, base: int, start: int, end: int) -> tuple[int, int]:
    """Record-by-record scan of ``buf[start:end]`` (chunk contents); returns (messages, end of
    last complete record). ``base`` is where ``buf`` starts in the combined data buffer."""
    pos = start
    found: dict[int, tuple[list[int], list[int]]] = {}
    n = 0
    unpack = _MSG_HEAD.unpack_from
    rec = _REC.unpack_from
    while pos + 9 <= end:
        op, length = rec(buf, pos)
        stop = pos + 9 + length
        if stop > end:
            break
        if op == OP_MESSAGE:
            if length < 22:
                break
            _, _, cid, _, t = unpack(buf, pos)
            lst = found.setdefault(cid, ([], []))
            lst[0].append(base + pos)
            lst[1].append(t)
            n += 1
        elif op in (OP_SCHEMA, OP_CHANNEL):
            builder.record(op, buf, pos, stop)
        pos = stop
    for cid, (p, t) in found.items():
        builder.add_messages(cid, np.array(p, dtype=np.int64), np.array(t, dtype=np.int64))
    return n, pos


def scan_mcap(path: str | Path, window_ns: tuple[int, int] | None = None,
              whole_topics: frozenset[str] = frozenset()) -> McapScan:
    """Scan one MCAP file. Raises :class:`BagError` if it is not an MCAP file at all.

    Args:
        window_ns: only the messages with a log time in [start, end) [ns] (and those of
            ``whole_topics``, all of them): with the file's summary (a finished file) only the
            chunks that hold such messages are read and decompressed (:func:`_scan_window`),
            so ``McapScan.data`` holds the window, not the file; a file without a summary (its
            writer was killed) is scanned whole and then cut to the window.
        whole_topics: topics kept whole whatever the window (a run's events and config).
    """
    path = Path(path)
    try:
        fh = open(path, "rb")
    except OSError as exc:
        raise BagError(f"{path}: cannot open ({exc.strerror})") from None
    with fh:
        size = path.stat().st_size
        if size < len(MAGIC) or fh.read(len(MAGIC)) != MAGIC:
            fh.seek(0)
            head = fh.read(16)
            raise BagError(f"{path}: not an MCAP file (expected the MCAP magic "
                           f"{MAGIC!r} at the start, found {head!r})")
        mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    if window_ns is None:
        return _scan(path, memoryview(mm), size)
    scan = _scan_window(path, memoryview(mm), size, window_ns, whole_topics)
    if scan is None:   # no summary: the whole file, then its messages cut to the window
        scan = _scan(path, memoryview(mm), size)
        _cut(scan, window_ns, whole_topics)
    return scan


def _in_window(times: np.ndarray, window_ns: tuple[int, int]) -> np.ndarray:
    return (times >= window_ns[0]) & (times < window_ns[1])


def _cut(scan: McapScan, window_ns: tuple[int, int], whole_topics: frozenset[str]) -> None:
    """Keep the messages of ``scan`` in the window (and every message of ``whole_topics``)."""
    for cid in list(scan.positions):
        ch = scan.channels.get(cid)
        if ch is not None and ch.topic in whole_topics:
            continue
        keep = _in_window(scan.log_times[cid], window_ns)
        scan.positions[cid], scan.log_times[cid] = scan.positions[cid][keep], scan.log_times[cid][keep]


def _chunk_records(buf, pos: int) -> tuple[bytes | memoryview, str]:
    """The decompressed records of the Chunk record at byte ``pos`` of ``buf``, and its compression."""
    p = pos + 9
    _, _, usize, _ = struct.unpack_from("<QQQI", buf, p)
    comp, p = _string(buf, p + 28)
    (clen,) = _U64.unpack_from(buf, p)
    blob = bytes(buf[p + 8: p + 8 + clen]) if comp else buf[p + 8: p + 8 + clen]
    return _decompress(comp, blob, usize, partial=False), comp


def _index_at(buf, pos: int) -> np.ndarray:
    """The (log_time, offset) entries of the MessageIndex record at byte ``pos``."""
    (nbytes,) = struct.unpack_from("<I", buf, pos + 11)
    return np.frombuffer(buf[pos + 15: pos + 15 + nbytes], dtype="<u8").reshape(-1, 2)


def _scan_window(path: Path, buf: memoryview, size: int, window_ns: tuple[int, int],
                 whole_topics: frozenset[str]) -> McapScan | None:
    """The messages of a finished MCAP file in a log-time window, read through its summary
    (mcap's reader: schemas, channels, the chunk index with each chunk's time range and
    message-index offsets): a chunk whose time range meets the window is decompressed and its
    indexed messages in the window kept; of a chunk outside it only the messages of
    ``whole_topics`` are copied out (a few bytes), the chunk dropped. None when the file
    has no summary or chunk index (the caller scans it whole)."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, OSError, ValueError, struct.error, EOFError):
        return None
    if summary is None or (not summary.chunk_indexes and summary.statistics
                           and summary.statistics.message_count):
        return None
    b = _Builder()
    for sid, sc in summary.schemas.items():
        b.schemas[sid] = Schema(sid, sc.name, sc.encoding, bytes(sc.data))
    for cid, ch in summary.channels.items():
        b.channels[cid] = Channel(cid, ch.schema_id, ch.topic, ch.message_encoding)
    whole = {cid for cid, ch in b.channels.items() if ch.topic in whole_topics}
    lo, hi = window_ns
    warnings: list[str] = []
    for ci in summary.chunk_indexes:
        meets = ci.message_start_time < hi and ci.message_end_time >= lo
        wanted = set(ci.message_index_offsets) if meets else whole & set(ci.message_index_offsets)
        if not wanted:
            continue
        try:
            records, _ = _chunk_records(buf, ci.chunk_start_offset)
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors: the chunk is corrupt
            warnings.append(f"{path}: chunk at byte {ci.chunk_start_offset} cannot be decompressed "
                            f"({ci.compression}: {exc}): its messages are skipped, the rest of the file is read")
            continue
        picked: list[tuple[int, np.ndarray]] = []
        for cid in sorted(wanted):
            entries = _index_at(buf, ci.message_index_offsets[cid])
            entries = entries[_index_entries_valid(records, cid, entries)]
            if cid not in whole:
                entries = entries[_in_window(entries[:, 0].astype(np.int64), window_ns)]
            if len(entries):
                picked.append((cid, entries[np.argsort(entries[:, 1], kind="stable")]))
        if not picked:
            continue
        if meets:
            base = b.add_part(records)
            for cid, entries in picked:
                b.add_messages(cid, base + entries[:, 1].astype(np.int64), entries[:, 0].astype(np.int64))
            continue
        for cid, entries in picked:   # outside the window: copy out the few messages kept whole
            for t, off in entries.tolist():
                (length,) = _U64.unpack_from(records, off + 1)
                base = b.add_part(bytes(records[off: off + 9 + length]))
                b.add_messages(cid, np.array([base]), np.array([t]))
    data = np.empty(b.size + 8, dtype=np.uint8)
    data[-8:] = 0
    offset = 0
    for part in b.parts:
        data[offset: offset + len(part)] = np.frombuffer(part, dtype=np.uint8)
        offset += len(part)
    scan = McapScan(path=path, data=data, schemas=b.schemas, channels=b.channels, warnings=warnings,
                    complete=not warnings)
    for cid in b.pos:
        scan.positions[cid] = np.concatenate(b.pos[cid])
        scan.log_times[cid] = np.concatenate(b.times[cid])
    return scan


def time_span_ns(path: str | Path) -> tuple[int, int] | None:
    """(first, last) log time [ns] of an MCAP file's messages from its summary's statistics
    (no message is read); None without them (a file whose writer was killed) or without messages."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, OSError, ValueError, struct.error, EOFError):
        return None
    stats = summary.statistics if summary is not None else None
    if stats is None or not stats.message_count:
        return None
    return int(stats.message_start_time), int(stats.message_end_time)


def _scan(path: Path, buf: memoryview, size: int) -> McapScan:
    b = _Builder()
    warnings: list[str] = []
    pos = len(MAGIC)
    top_level_messages: list[tuple[int, int, int]] = []
    seen_footer = seen_data_end = seen_summary = False
    profile = ""
    n_chunks = 0
    truncated_at: str | None = None
    damaged = False                                        # a chunk (or part of one) was unreadable
    pending_index: list[tuple[int, int, np.ndarray]] = []  # (channel, base, entries) of last chunk
    last_chunk: tuple[int, bytes | memoryview, int] | None = None  # (base, records, file offset) awaiting index

    def finish_chunk(indexes_complete: bool) -> None:
        nonlocal last_chunk, pending_index, damaged
        if last_chunk is None:
            return
        base, records, chunk_pos = last_chunk
        if indexes_complete and pending_index:
            checked = [(cid, cbase, entries, _index_entries_valid(records, cid, entries))
                       for cid, cbase, entries in pending_index]
            n_bad = sum(int((~ok).sum()) for *_, ok in checked)
            n_good = sum(int(ok.sum()) for *_, ok in checked)
            if n_good or not n_bad:
                _scan_meta_only(b, records)
                for cid, cbase, entries, ok in checked:
                    entries = entries[ok]
                    order = np.argsort(entries[:, 1], kind="stable")
                    b.add_messages(cid, cbase + entries[order, 1].astype(np.int64),
                                   entries[order, 0].astype(np.int64))
                if n_bad:
                    damaged = True
                    warnings.append(f"{path}: chunk at byte {chunk_pos}: {n_bad} message record(s) do not match "
                                    f"the chunk's message index (corrupt bytes): skipped; its other {n_good} "
                                    f"message(s) are used")
                last_chunk, pending_index = None, []
                return
        _, stop = _scan_records(b, records, base, 0, len(records))
        if stop < len(records):
            damaged = True
            warnings.append(f"{path}: chunk at byte {chunk_pos}: a malformed record at offset {stop} of its "
                            f"{len(records)} bytes (corrupt data): the rest of this chunk is skipped")
        last_chunk, pending_index = None, []

    while True:
        if pos == size:
            break
        if pos + 9 > size:
            truncated_at = f"a record header at byte {pos}"
            break
        op, length = _REC.unpack_from(buf, pos)
        stop = pos + 9 + length
        if op != OP_MESSAGE_INDEX:
            finish_chunk(indexes_complete=True)
        if stop > size:
            truncated_at = f"a record (opcode 0x{op:02x}) at byte {pos}, of which {size - pos} of {9 + length} bytes were written"
            if op == OP_CHUNK:
                n_chunks += 1
                _partial_chunk(b, buf, pos, size, warnings, path)
            break
        if op == OP_HEADER:
            profile, _ = _string(buf, pos + 9)
        elif op == OP_CHUNK:
            n_chunks += 1
            p = pos + 9
            _, _, usize, _ = struct.unpack_from("<QQQI", buf, p)
            comp, p = _string(buf, p + 28)
            (clen,) = _U64.unpack_from(buf, p)
            try:
                records = _decompress(comp, bytes(buf[p + 8: p + 8 + clen]) if comp else buf[p + 8: p + 8 + clen],
                                      usize, partial=False)
            except BagError:
                raise
            except Exception as exc:  # noqa: BLE001 - zstd/lz4 errors: the chunk is corrupt
                damaged = True
                warnings.append(f"{path}: chunk at byte {pos} cannot be decompressed ({comp}: {exc}): its "
                                f"messages are skipped, the rest of the file is read")
            else:
                base = b.add_part(records)
                last_chunk = (base, records, pos)
        elif op == OP_MESSAGE_INDEX:
            if last_chunk is not None:
                (cid,) = struct.unpack_from("<H", buf, pos + 9)
                (nbytes,) = struct.unpack_from("<I", buf, pos + 11)
                entries = np.frombuffer(buf[pos + 15: pos + 15 + nbytes], dtype="<u8").reshape(-1, 2)
                pending_index.append((cid, last_chunk[0], entries))
        elif op == OP_MESSAGE:
            (cid,) = struct.unpack_from("<H", buf, pos + 9)
            (t,) = _U64.unpack_from(buf, pos + 15)
            top_level_messages.append((pos, cid, t))
        elif op in (OP_SCHEMA, OP_CHANNEL):
            b.record(op, buf, pos, stop)
        elif op == OP_DATA_END:
            seen_data_end = True
        elif op in SUMMARY_OPS:
            seen_summary = True
        elif op == OP_FOOTER:
            seen_footer = True
            pos = stop
            break
        pos = stop
    # a chunk at the very end whose message indexes may be incomplete: scan its records
    finish_chunk(indexes_complete=False)

    if top_level_messages:
        base = b.add_part(buf[: size])
        by_channel: dict[int, tuple[list[int], list[int]]] = {}
        for p, cid, t in top_level_messages:
            lst = by_channel.setdefault(cid, ([], []))
            lst[0].append(base + p)
            lst[1].append(t)
        for cid, (p, t) in by_channel.items():
            b.add_messages(cid, np.array(p), np.array(t))

    data = np.empty(b.size + 8, dtype=np.uint8)  # 8 spare bytes for unaligned u64 views
    data[-8:] = 0
    offset = 0
    for part in b.parts:
        n = len(part)
        data[offset: offset + n] = np.frombuffer(part, dtype=np.uint8)
        offset += n

    complete = truncated_at is None and seen_footer and not damaged
    if truncated_at is not None:
        warnings.insert(0, f"{path}: file ends inside {truncated_at} (the writer was killed or the "
                           f"copy is incomplete); every complete message before it is used")
    if not seen_footer:
        missing = [name for name, seen in (("data-end record", seen_data_end),
                                           ("summary section", seen_summary),
                                           ("footer", seen_footer)) if not seen]
        warnings.append(f"{path}: no {', '.join(missing)}: the writer did not finish the file")
    scan = McapScan(path=path, data=data, schemas=b.schemas, channels=b.channels,
                    warnings=warnings, complete=complete, profile=profile)
    for cid in b.pos:
        pos_all = np.concatenate(b.pos[cid])
        t_all = np.concatenate(b.times[cid])
        scan.positions[cid] = pos_all
        scan.log_times[cid] = t_all
    unknown = sorted(set(scan.positions) - set(scan.channels))
    if unknown:
        n_lost = sum(len(scan.positions.pop(c)) for c in unknown)
        for c in unknown:
            scan.log_times.pop(c)
        warnings.append(f"{path}: {n_lost} message(s) on channel id(s) {unknown} whose Channel "
                        f"record is missing were skipped")
    return scan


def _index_entries_valid(records, channel_id: int, entries: np.ndarray) -> np.ndarray:
    """Which MessageIndex entries (log_time, offset) of a chunk point at an intact Message
    record: its opcode, channel id and log time as the index says, its length inside the chunk."""
    rec = np.frombuffer(records, np.uint8)
    n = len(rec)
    offs = entries[:, 1].astype(np.int64)
    ok = (offs >= 0) & (offs + MESSAGE_PAYLOAD_OFFSET <= n)
    if not len(offs) or n < MESSAGE_PAYLOAD_OFFSET:
        return ok
    at = offs[ok]
    u64 = np.ndarray(shape=(n - 7,), dtype="<u8", buffer=rec, strides=(1,))
    u16 = np.ndarray(shape=(n - 1,), dtype="<u2", buffer=rec, strides=(1,))
    length = u64[at + 1].astype(np.int64)
    good = ((rec[at] == OP_MESSAGE) & (u16[at + 9] == channel_id) & (u64[at + 15] == entries[ok, 0])
            & (length >= MESSAGE_PAYLOAD_OFFSET - 9) & (length <= n - at - 9))
    ok[np.flatnonzero(ok)[~good]] = False
    return ok


def _scan_meta_only(b: _Builder, records) -> None:
    """Register Schema/Channel records of an indexed chunk (they precede its messages)."""
    pos, end = 0, len(records)
    while pos + 9 <= end:
        op, length = _REC.unpack_from(records, pos)
        if op == OP_MESSAGE:
            return  # rosbags and the C++ writer put schemas/channels before first use
        stop = pos + 9 + length
        if stop > end:
            return
        if op in (OP_SCHEMA, OP_CHANNEL):
            b.record(op, records, pos, stop)
        pos = stop


def _partial_chunk(b: _Builder, buf: memoryview, pos: int, size: int, warnings: list[str],
                   path: Path) -> None:
    """Recover the complete records of a chunk cut short by the end of the file."""
    p = pos + 9
    if p + 32 > size:
        return
    _, _, usize, _ = struct.unpack_from("<QQQI", buf, p)
    try:
        comp, p = _string(buf, p + 28)
    except struct.error:
        return
    if p + 8 > size:
        return
    records = _decompress(comp, bytes(buf[p + 8: size]), usize, partial=True)
    base = b.add_part(records)
    n, _ = _scan_records(b, records, base, 0, len(records))
    warnings.append(f"{path}: the last chunk was cut short: {len(records)} of {usize} bytes "
                    f"recovered, {n} complete message(s) in it")

"""Write a run to a rosbag2 bag with MCAP storage, safely, split like rosbag2 (no rclpy).

Layout: ``<dir>/metadata.yaml`` + ``<dir>/<dir>_0.mcap``, ``<dir>_1.mcap``, ... (rosbag2
version 9, CDR, ``ros2msg`` schemas with their dependencies, offered QoS per topic),
written through rosbags' MCAP storage writer, so rosbags, the mcap CLI, Foxglove and
``ros2 bag`` all read it. With ``max_bytes`` / ``max_duration`` the bag is split as
``ros2 bag record --max-bag-size / --max-bag-duration`` splits it: a file ends at the first
message at which its size (as written, message index included) has reached ``max_bytes``
or at which the bag's time has reached ``max_duration`` or more after the file's first
message (bag time: the simulation's; the bag's time is the latest log time written so far,
so a message that arrives late, older than ones already written, goes into the open file and
never ends it: a recorder that lags on one topic does not split the bag at every message of
the others), and that message starts the next file; every file is a complete MCAP file
(schemas, channels, summary) on its own. metadata.yaml, written on close, lists the files
(``relative_file_paths``, per file its time range and message count) and the message
count per topic of the whole bag.

Nothing is lost on a crash beyond one bound: rosbags closes an MCAP chunk at 1 MiB;
:class:`SafeBagWriter` also closes the open chunk and flushes the file every
``flush_period`` seconds, so a recorder killed with SIGKILL leaves closed files that are
whole and an open one whose complete chunks (everything up to the last flush) read back,
all named in order (``<dir>_<n>.mcap``) without metadata.yaml; the analysis reads such a
bag (see maglev_analysis.bag_reader).
"""
from __future__ import annotations

import os
import re
import shutil
import struct
import time
from collections import Counter
from dataclasses import dataclass, field
from io import StringIO
from pathlib import Path
from typing import Any, Sequence

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode
from rosbags.rosbag2.metadata import dump_qos_v9
from rosbags.rosbag2.storage_mcap import McapWriter
from ruamel.yaml import YAML

from . import topics

#: bytes an MCAP file spends on one message beside its payload: the Message record (opcode,
#: length, channel id, sequence, two times: 31 bytes) and its entry in the chunk's message
#: index (16 bytes)
MESSAGE_OVERHEAD = 47


class RecordingError(RuntimeError):
    """The bag cannot be written (path exists, unknown topic, internal API changed)."""


def split_file_name(bag_dir: str | Path, index: int) -> str:
    """The name of file ``index`` of a bag split in directory ``bag_dir``: ``<dir>_<index>.mcap``
    (rosbag2's)."""
    return f"{Path(bag_dir).name}_{index}.mcap"


def split_file_index(bag_dir: str | Path, file: str | Path) -> int | None:
    """``n`` for a file named ``<dir>_<n>.mcap`` in ``bag_dir``, else None."""
    m = re.fullmatch(re.escape(Path(bag_dir).name) + r"_(\d+)\.mcap", Path(file).name)
    return int(m.group(1)) if m else None
#: [s] between two checks of the free disk space during a run (shutil.disk_usage: ~10 us), by the
#: recorder's and the numeric path's disk guard
DISK_CHECK_PERIOD = 1.0


def free_disk_mb(path: str | Path) -> float:
    """Free space [MB, 10^6 bytes] for an unprivileged writer on the file system of ``path``
    (its nearest existing ancestor)."""
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return shutil.disk_usage(path).free / 1e6


def offered_qos(topic: str) -> Qos:
    """The QoS the project's publishers offer on ``topic`` (mirrors ros_common.qos_for)."""
    zero = QosTime(sec=0, nsec=0)
    if topic in topics.BEST_EFFORT_TOPICS:
        rel, dur, depth = QosReliability.BEST_EFFORT, QosDurability.VOLATILE, 1
    elif topic in topics.LATCHED_TOPICS:
        rel, dur, depth = QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, 1000
    else:
        rel, dur, depth = QosReliability.RELIABLE, QosDurability.VOLATILE, 1000
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=rel, durability=dur,
               deadline=zero, lifespan=zero, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=zero, avoid_ros_namespace_conventions=False)


def rename_to_rosbag2_layout(path: Path) -> None:
    """rosbags names the file ``<dir>.mcap``; rosbag2 names it ``<dir>_0.mcap``: rename it
    and its entry in metadata.yaml (after the writer closed)."""
    src = path / f"{path.name}.mcap"
    dst = path / f"{path.name}_0.mcap"
    meta = path / "metadata.yaml"
    if src.exists():
        src.rename(dst)
        if meta.exists():
            text = meta.read_text(encoding="utf-8")
            meta.write_text(text.replace(f"{path.name}.mcap", dst.name), encoding="utf-8")


def ros2msg_schema(msgtype: str, typestore: Any) -> str:
    """The ``ros2msg`` schema text of ``msgtype`` (the type and its dependencies) that the
    bag embeds: the same call rosbags' Writer makes for each connection, so the live
    Foxglove bridge advertises exactly the schema the bag carries."""
    msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    return msgdef


@dataclass
class BagFile:
    """One file of a bag: name, time range of its messages [ns] and their count."""

    name: str
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    messages: int = 0
    per_channel: Counter = field(default_factory=Counter)   # connection id -> messages in this file

    def info(self) -> dict[str, Any]:
        """Its entry in metadata.yaml's ``files`` (rosbag2's keys)."""
        start = self.start_ns if self.messages else 0
        return {"path": self.name, "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": max(0, self.end_ns - start) if self.messages else 0},
                "message_count": self.messages}


@dataclass
class _Split:
    """The bounds of one file (0: none)."""

    max_bytes: int = 0
    max_duration_ns: int = 0
    files: list[BagFile] = field(default_factory=list)
    latest_ns: int = -(2**63)    # the bag's time: the latest log time written so far [ns]
    opened_ns: int = 0           # the bag's time at the open file's first message [ns]


class SafeBagWriter:
    """rosbags' rosbag2/MCAP writing with a time-bounded flush, rosbag2's file names and splitting.

    Args:
        path: bag directory to create (must not exist).
        topic_types: topic -> message type name, e.g. ``topics.TOPIC_TYPES``.
        typestore: rosbags typestore that knows every type (maglev_sim.msg_types).
        flush_period: close the open chunk and flush at least this often [s].
        max_bytes: start a new file once the open one has this many bytes [B] (0: never).
        max_duration: start a new file for a message this long or longer after the open
            file's first [s] of bag time (0: never).
    """

    def __init__(self, path: str | Path, topic_types: dict[str, str], typestore: Any,
                 flush_period: float = 1.0, max_bytes: int = 0, max_duration: float = 0.0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already, not overwriting")
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 0:
            raise RecordingError(f"max_bytes = {max_bytes!r}: expected an integer >= 0 bytes (0: one file)")
        if not (isinstance(max_duration, (int, float)) and max_duration >= 0 and max_duration < float("inf")):
            raise RecordingError(f"max_duration = {max_duration!r}: expected a finite number >= 0 s (0: one file)")
        self.flush_period = flush_period
        self._split = _Split(int(max_bytes), int(round(max_duration * 1e9)))
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        storage = getattr(self._writer, "storage", None)
        if storage is None or not all(hasattr(storage, a) for a in ("close_chunk", "bio", "chunk", "path")) \
                or getattr(self._writer, "compression_mode", None) not in (CompressionMode.NONE,
                                                                          CompressionMode.STORAGE):
            self._writer.close()
            raise RecordingError("rosbags' MCAP writer has no close_chunk()/bio/chunk: time-bounded flushing "
                                 "and splitting need the rosbags version pinned in requirements/lock.txt")
        self._storage = storage
        self._closed_bytes = 0
        self._rename_open_file(0)
        self._conns = {}
        self._qos: dict[int, str] = {}
        for topic, msgtype in topic_types.items():
            qos = [offered_qos(topic)]
            conn = self._writer.add_connection(topic, msgtype, typestore=typestore, offered_qos_profiles=qos)
            self._conns[topic] = conn
            self._qos[conn.id] = _qos_text(qos)
        self._topic_of = {conn.id: topic for topic, conn in self._conns.items()}
        self.counts = {topic: 0 for topic in topic_types}
        self._last_flush = time.monotonic()
        self._closed = False
        self.flush()  # header, schemas and channels are on disk before the first message

    # ------------------------------------------------------------------ the files
    @property
    def files(self) -> list[BagFile]:
        """The bag's files so far, the open one last."""
        return self._split.files

    def size(self) -> int:
        """Bytes of the bag on disk and in the open chunk [B] (closed files and the open one)."""
        return self._closed_bytes + self._open_size()

    def _open_size(self) -> int:
        """The open file's bytes: written, in the open chunk, and the chunk's message index to come."""
        st = self._storage
        return st.bio.tell() + st.chunk.bio.tell() + 16 * sum(len(v) for v in st.chunk.msgs.values())

    def _may_be_full(self) -> bool:
        """Whether the open file may have reached max_bytes (a bound without counting the
        chunk's index entries: each is 16 bytes for a message record of 31 bytes or more)."""
        st = self._storage
        c = st.chunk.bio.tell()
        return st.bio.tell() + c + c * 16 // 31 >= self._split.max_bytes

    def _rename_open_file(self, index: int) -> None:
        """rosbags names its file ``<dir>.mcap``: give the open file rosbag2's ``<dir>_<index>.mcap``
        at once (the file handle stays open), so a killed recorder leaves rosbag2's names."""
        dst = self.path / split_file_name(self.path, index)
        os.rename(self._storage.path, dst)
        self._storage.path = dst
        self._split.files.append(BagFile(dst.name))

    def _next_file(self) -> None:
        """Close the open file whole (summary, rosbag2 metadata record) and open the next,
        with every schema and channel again (each file reads on its own)."""
        old = self._storage
        old.close(9, self._metadata_text(self.files[-1:]))
        self._closed_bytes += old.path.stat().st_size
        index = len(self.files)
        tmp = self.path / f".{self.path.name}_{index}"   # McapWriter opens <dir>/<dir.name>.mcap
        tmp.mkdir()
        new = McapWriter(tmp, self._writer.compression_mode)
        self._storage = self._writer.storage = new
        self._rename_open_file(index)
        tmp.rmdir()
        added: set[str] = set()
        for conn in self._writer.connections:
            if conn.msgtype not in added:
                new.add_msgtype(conn)
                added.add(conn.msgtype)
            new.add_connection(conn, self._qos[conn.id])
        self.flush()

    def _room(self, times: Sequence[int], data: Sequence[bytes | memoryview], start: int) -> int:
        """The end of ``times[start:end]``, the messages from ``start`` that go into the open file."""
        sp = self._split
        if not sp.max_bytes and not sp.max_duration_ns:
            return len(data)
        f = self.files[-1]
        n, size = f.messages, self._open_size()
        latest, t0 = sp.latest_ns, sp.opened_ns
        for i in range(start, len(data)):
            latest = max(latest, times[i])
            if n and ((sp.max_bytes and size >= sp.max_bytes)
                      or (sp.max_duration_ns and latest - t0 >= sp.max_duration_ns)):
                return i
            if not n:
                t0 = latest
            n += 1
            size += len(data[i]) + MESSAGE_OVERHEAD
        return len(data)

    # ------------------------------------------------------------------ writing
    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            raise RecordingError(f"topic {topic!r} was not registered; known: {sorted(self._conns)}")
        t = int(timestamp_ns)
        sp, f = self._split, self.files[-1]
        if t > sp.latest_ns:
            sp.latest_ns = t
        if not f.messages:
            sp.opened_ns = sp.latest_ns
        elif (sp.max_bytes or sp.max_duration_ns) and (
                (sp.max_duration_ns and sp.latest_ns - sp.opened_ns >= sp.max_duration_ns)
                or (sp.max_bytes and self._may_be_full() and self._open_size() >= sp.max_bytes)):   # _room, one message
            self._next_file()
            f = self.files[-1]
            sp.opened_ns = sp.latest_ns
        self._storage.write(conn, t, data)   # what Writer.write does around it, for one message
        w = self._writer
        w.counts[conn.id] += 1
        if t < w.min_timestamp:
            w.min_timestamp = t
        if t > w.max_timestamp:
            w.max_timestamp = t
        f.per_channel[conn.id] += 1
        f.messages += 1
        if t < f.start_ns:
            f.start_ns = t
        if t > f.end_ns:
            f.end_ns = t
        self.counts[topic] += 1
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def write_many(self, topic: str | Sequence[str], times: Sequence[int], data: Sequence[bytes]) -> None:
        """Many messages in the order given (``topic``: one for all, or one per message; log
        times [ns]): each through rosbags' MCAP storage writer, the bookkeeping (message
        counts, time ranges for metadata.yaml), the split and the flush checks once for a run
        of messages that go into one file."""
        if isinstance(topic, str):
            conn = self._conns.get(topic)
            if conn is None:
                raise RecordingError(f"topic {topic!r} was not registered; known: {sorted(self._conns)}")
            conns: Sequence[Any] = [conn] * len(data)
            self.counts[topic] += len(data)
        else:
            unknown = set(topic) - set(self._conns)
            if unknown:
                raise RecordingError(f"topic {sorted(unknown)[0]!r} was not registered; known: {sorted(self._conns)}")
            conns = [self._conns[t] for t in topic]
            for t, n in Counter(topic).items():
                self.counts[t] += n
        if not data:
            return
        self._write_range(conns, times, data)
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def _write_range(self, conns: Sequence[Any], times: Sequence[int], data: Sequence[bytes | memoryview]) -> None:
        """What Writer.write does around the storage's write, for many messages at once, each
        file's share in turn."""
        start, n = 0, len(data)
        while start < n:
            end = self._room(times, data, start)
            if end == start:
                self._next_file()
                continue
            sp, f = self._split, self.files[-1]
            if not f.messages:
                sp.opened_ns = max(sp.latest_ns, times[start])
            _store_messages(self._storage, conns, times, data, start, end)
            w = self._writer
            per_channel = Counter(c.id for c in conns[start:end])
            for conn_id, k in per_channel.items():
                w.counts[conn_id] += k
            f.per_channel.update(per_channel)
            lo, hi = min(times[start:end]), max(times[start:end])
            sp.latest_ns = max(sp.latest_ns, hi)
            w.min_timestamp, w.max_timestamp = min(w.min_timestamp, lo), max(w.max_timestamp, hi)
            f.start_ns, f.end_ns, f.messages = min(f.start_ns, lo), max(f.end_ns, hi), f.messages + end - start
            start = end

    def flush(self) -> None:
        """Close the open chunk (if it has data) and push it to the disk."""
        if self._storage.chunk.bio.tell():
            self._storage.close_chunk()
        self._storage.bio.flush()
        os.fsync(self._storage.bio.fileno())
        self._last_flush = time.monotonic()

    def flush_if_due(self) -> None:
        """Flush if unflushed data is older than ``flush_period`` (call this periodically:
        ``write`` alone flushes only when the next message comes, so a stream that paused
        would otherwise keep its last chunk in memory until then)."""
        if self._closed or not self._storage.chunk.bio.tell():
            return
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    # ------------------------------------------------------------------ metadata.yaml
    def _metadata(self, files: list[BagFile]) -> dict[str, Any]:
        """rosbag2's bag information for ``files`` (rosbags' Writer.close keys, one entry per file)."""
        w = self._writer
        n = sum(f.messages for f in files)
        start = min((f.start_ns for f in files if f.messages), default=0)
        end = max((f.end_ns for f in files if f.messages), default=0)
        counts = Counter()
        for f in files:
            counts.update(f.per_channel)
        return {
            "version": w.version, "storage_identifier": "mcap",
            "relative_file_paths": [f.name for f in files],
            "duration": {"nanoseconds": max(0, end - start)},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": n,
            "topics_with_message_count": [
                {"topic_metadata": {"name": c.topic, "type": c.msgtype,
                                    "serialization_format": c.ext.serialization_format,
                                    "offered_qos_profiles": dump_qos_v9(c.ext.offered_qos_profiles),
                                    "type_description_hash": c.digest},
                 "message_count": counts[c.id]}
                for c in w.connections],
            "compression_format": "", "compression_mode": "",
            "files": [f.info() for f in files],
            "custom_data": w.custom_data or None,
            "ros_distro": "rosbags",
        }

    def _metadata_text(self, files: list[BagFile]) -> str:
        return _yaml_text(self._metadata(files)).strip()

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Close the open file (MCAP summary) and write metadata.yaml listing every file."""
        if self._closed:
            return
        self._closed = True
        self._storage.close(9, self._metadata_text(self.files))
        self._writer.storage = None
        meta = self.path / "metadata.yaml"
        tmp = meta.with_suffix(".yaml.tmp")
        tmp.write_text(_yaml_text({"rosbag2_bagfile_information": self._metadata(self.files)}), encoding="utf-8")
        tmp.replace(meta)

    def __enter__(self) -> "SafeBagWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


#: a Message record's opcode, length, channel id, sequence, log and publish time (MCAP spec)
_MESSAGE_HEAD = struct.Struct("<BQHIQQ")
#: rosbags' McapWriter closes its pending chunk once it holds more than this [B]
_CHUNK_BYTES = 2**20


def _store_messages(storage: McapWriter, conns: Sequence[Any], times: Sequence[int],
                    data: Sequence[bytes | memoryview], start: int, end: int) -> None:
    """``storage.write(conns[i], times[i], data[i])`` for i in [start, end): what rosbags'
    McapWriter.write does (the same bytes, the same chunk index, time ranges and counts, the
    chunk closed past 1 MiB), in one loop with the record head packed at once: about 5x
    faster per message than calling it (the recorder's batch rows, the synthetic long runs)."""
    pack = _MESSAGE_HEAD.pack
    stats = storage.channel_stats
    lo, hi = storage.message_start_time, storage.message_end_time
    chunk = storage.chunk
    bio, msgs = chunk.bio, chunk.msgs
    c_lo, c_hi = chunk.message_start_time, chunk.message_end_time
    for i in range(start, end):
        t, d, cid = times[i], data[i], conns[i].id
        if t < lo:
            lo = t
        if t > hi:
            hi = t
        if t < c_lo:
            c_lo = t
        if t > c_hi:
            c_hi = t
        stats[cid] += 1
        msgs[cid].append((t, bio.tell()))
        bio.write(pack(0x05, 22 + len(d), cid, 0, t, t))
        bio.write(d)
        if bio.tell() > _CHUNK_BYTES:
            chunk.message_start_time, chunk.message_end_time = c_lo, c_hi
            storage.close_chunk()
            chunk = storage.chunk
            bio, msgs = chunk.bio, chunk.msgs
            c_lo, c_hi = chunk.message_start_time, chunk.message_end_time
    chunk.message_start_time, chunk.message_end_time = c_lo, c_hi
    storage.message_start_time, storage.message_end_time = lo, hi


def _yaml_text(data: Any) -> str:
    """YAML as rosbags writes metadata.yaml (ruamel, safe, block style)."""
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    out = StringIO()
    yaml.dump(data, out)
    return out.getvalue()


def _qos_text(profiles: list[Qos]) -> str:
    """The offered QoS as rosbags' Writer puts it in an MCAP channel's metadata."""
    return _yaml_text(dump_qos_v9(profiles)).strip()

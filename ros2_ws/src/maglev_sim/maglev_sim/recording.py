"""Write a run to a rosbag2 bag with MCAP storage, safely (no rclpy).

Layout: ``<dir>/metadata.yaml`` + ``<dir>/<dir>_0.mcap`` (rosbag2 version 9, CDR,
``ros2msg`` schemas with their dependencies, offered QoS per topic), written with
rosbags' Writer, so rosbags, the mcap CLI, Foxglove and ``ros2 bag`` all read it.

Nothing is lost on a crash beyond one bound: rosbags closes an MCAP chunk at 1 MiB;
:class:`SafeBagWriter` also closes the open chunk and flushes the file every
``flush_period`` seconds, so a recorder killed with SIGKILL leaves a file whose complete
chunks (everything up to the last flush) read back. metadata.yaml is written on close;
the analysis reads a bag without it (see maglev_analysis).
"""
from __future__ import annotations

import os
import time
from collections import Counter
from pathlib import Path
from typing import Any, Sequence

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionMode

from . import topics


class RecordingError(RuntimeError):
    """The bag cannot be written (path exists, unknown topic, internal API changed)."""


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


class SafeBagWriter:
    """rosbags Writer with a time-bounded flush and the ``_0.mcap`` file name of rosbag2.

    Args:
        path: bag directory to create (must not exist).
        topic_types: topic -> message type name, e.g. ``topics.TOPIC_TYPES``.
        typestore: rosbags typestore that knows every type (maglev_sim.msg_types).
        flush_period: close the open chunk and flush at least this often [s].
    """

    def __init__(self, path: str | Path, topic_types: dict[str, str], typestore: Any,
                 flush_period: float = 1.0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already, not overwriting")
        self.flush_period = flush_period
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        storage = getattr(self._writer, "storage", None)
        if storage is None or not hasattr(storage, "close_chunk") or not hasattr(storage, "bio"):
            self._writer.close()
            raise RecordingError("rosbags' MCAP writer has no close_chunk()/bio: time-bounded flushing "
                                 "needs the rosbags version pinned in requirements/lock.txt")
        self._storage = storage
        # write_many hands each message to the MCAP storage's own write and does the Writer's
        # per-message bookkeeping (message counts, first / last log time) once per call
        self._direct = (all(hasattr(self._writer, a) for a in ("counts", "min_timestamp", "max_timestamp"))
                        and hasattr(storage, "write")
                        and getattr(self._writer, "compression_mode", None) in (CompressionMode.NONE,
                                                                                 CompressionMode.STORAGE))
        self._conns = {}
        for topic, msgtype in topic_types.items():
            self._conns[topic] = self._writer.add_connection(
                topic, msgtype, typestore=typestore, offered_qos_profiles=[offered_qos(topic)])
        self.counts = {topic: 0 for topic in topic_types}
        self._last_flush = time.monotonic()
        self._closed = False
        self.flush()  # header, schemas and channels are on disk before the first message

    def write(self, topic: str, timestamp_ns: int, data: bytes | memoryview) -> None:
        conn = self._conns.get(topic)
        if conn is None:
            raise RecordingError(f"topic {topic!r} was not registered; known: {sorted(self._conns)}")
        self._writer.write(conn, int(timestamp_ns), data)
        self.counts[topic] += 1
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

    def write_many(self, topic: str | Sequence[str], times: Sequence[int], data: Sequence[bytes]) -> None:
        """Many messages in the order given (``topic``: one for all, or one per message; log
        times [ns]): each through rosbags' MCAP storage writer, the rosbag2 Writer's
        bookkeeping (message counts, time range for metadata.yaml) and the flush check once
        for all (Writer.write itself when the pinned rosbags lacks what that needs)."""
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
        if self._direct:   # what Writer.write does around the storage's write, for all at once
            write = self._storage.write
            for conn, t, d in zip(conns, times, data):
                write(conn, t, d)
            w = self._writer
            for conn_id, n in Counter(c.id for c in conns).items():
                w.counts[conn_id] += n
            w.min_timestamp = min(w.min_timestamp, min(times))
            w.max_timestamp = max(w.max_timestamp, max(times))
        else:
            write = self._writer.write
            for conn, t, d in zip(conns, times, data):
                write(conn, t, d)
        if time.monotonic() - self._last_flush >= self.flush_period:
            self.flush()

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

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml; rename to ``<dir>_0.mcap``."""
        if self._closed:
            return
        self._closed = True
        self._writer.close()
        rename_to_rosbag2_layout(self.path)

    def __enter__(self) -> "SafeBagWriter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

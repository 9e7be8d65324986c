"""A node's log file that cannot fill the disk in a long run: rotated by size (no rclpy).

``run_dir/logs/<node>.log`` is written through the standard library's
``logging.handlers.RotatingFileHandler``: past ``MAX_BYTES`` the file becomes
``<node>.log.1`` (the older ones ``.2`` ... up to ``BACKUPS``, the oldest dropped), so a
node that logs a line per step for an hour keeps its last ``(BACKUPS + 1) * MAX_BYTES``
(40 MB) and the run directory stays bounded. The orchestrator pumps each node's output
into it line by line; ``tail()`` reads the current file.
"""
from __future__ import annotations

import logging
import logging.handlers
from pathlib import Path

MAX_BYTES = 10 * 1024 * 1024   # one log file [bytes]
BACKUPS = 3                    # rotated files kept beside it


class RotatingLog:
    """File-like sink of log lines (``write``/``flush``/``close``), rotated by size."""

    def __init__(self, path: Path, append: bool = False, max_bytes: int = MAX_BYTES, backups: int = BACKUPS) -> None:
        self.path = Path(path)
        self._handler = logging.handlers.RotatingFileHandler(self.path, mode="a" if append else "w",
                                                             maxBytes=max_bytes, backupCount=backups,
                                                             encoding="utf-8")
        self._handler.setFormatter(logging.Formatter("%(message)s"))
        self._handler.terminator = ""          # the lines keep their own newline
        self.closed = False

    def write(self, text: str) -> None:
        if not self.closed:
            self._handler.emit(logging.makeLogRecord({"msg": text, "levelno": logging.INFO}))

    def flush(self) -> None:
        if not self.closed:
            self._handler.flush()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._handler.close()

"""The resume state of a sweep in its output directory OUT.

- ``OUT/points.jsonl`` (``ResultStore``): one JSON record per finished point, appended by
  the client alone the moment the point comes back (flushed and fsync'd), so a SIGKILL
  loses only the points in flight; on start a last line cut by a kill is truncated away
  and every key already recorded is skipped.
- ``OUT/arrays/<key>.npz`` (``save_arrays`` / ``load_arrays``): the arrays a point's own
  analysis returned, written, fsync'd and renamed into place before its record is
  appended, so a recorded point always has its file.
- ``OUT/.lock`` (``OutputLock``, filelock): one sweep writes a directory at a time.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .errors import SweepError

RESULTS_FILE = "points.jsonl"
ARRAYS_DIR = "arrays"
LOCK_FILE = ".lock"


class ResultStore:
    """Append-only JSON lines, one record per finished point; a cut last line is dropped."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def repair(self) -> int:
        """Cut a partial last line (a write killed half-way); returns the bytes removed."""
        if not self.path.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        keep = data.rfind(b"\n") + 1
        with open(self.path, "r+b") as f:
            f.truncate(keep)
        return len(data) - keep

    def load(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return out
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                out[rec["key"]] = rec        # a retried point: the last record counts
        return out

    def append(self, rec: dict[str, Any]) -> None:
        line = json.dumps(rec, default=str) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


class OutputLock:
    """One sweep writes an output directory at a time: filelock's FileLock on OUT/.lock, taken
    without waiting (a second sweep there is refused at once). On Unix it is an flock, which
    the system releases when the holding process ends however it ends (a SIGKILL'd sweep
    leaves no stale lock: the rerun resumes); no soft-lock fallback, for that reason. The
    file stays in place."""

    def __init__(self, out: Path) -> None:
        from filelock import FileLock, Timeout

        path = out / LOCK_FILE
        self._lock = FileLock(path, fallback_to_soft=False)
        try:
            self._lock.acquire(blocking=False)
        except Timeout:
            raise SweepError(f"{out}: another sweep is writing there (lock {path})") from None
        except OSError as err:     # e.g. a file system without flock
            raise SweepError(f"{out}: cannot lock {path}: {err}") from None

    def release(self) -> None:
        self._lock.release()


def save_arrays(out: Path, rec: dict[str, Any]) -> None:
    """Move a record's arrays into OUT/arrays/<key>.npz (written, fsync'd and renamed before
    the record is appended, so a recorded point always has its file); the record keeps the
    file's name under ``arrays``."""
    import numpy as np

    arrays = rec.get("arrays")
    if not isinstance(arrays, dict):
        return
    folder = out / ARRAYS_DIR
    folder.mkdir(exist_ok=True)
    path = folder / f"{rec['key']}.npz"
    tmp = folder / f".{rec['key']}.npz.tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    rec["arrays"] = f"{ARRAYS_DIR}/{path.name}"


def load_arrays(out: Path, rec: dict[str, Any]) -> dict[str, Any] | None:
    """The arrays a record's point stored (``save_arrays``), or None."""
    import numpy as np

    name = rec.get("arrays")
    if not isinstance(name, str) or not (Path(out) / name).exists():
        return None
    with np.load(Path(out) / name) as z:
        return {k: z[k] for k in z.files}

"""The progress of a sweep on a stream: done / failed / skipped, rate, elapsed, ETA."""
from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Plain-text progress lines: done / failed / skipped, rate, elapsed, ETA."""

    def __init__(self, total: int, skipped: int, stream: TextIO | None = None, min_interval: float = 1.0,
                 enabled: bool = True, invalid: int = 0) -> None:
        self.total, self.skipped, self.invalid = total, skipped, invalid
        self.todo = total - skipped - invalid
        self.done = self.failed = 0
        self.stream = stream or sys.stderr
        self.min_interval = min_interval
        self.enabled = enabled
        self.t0 = time.monotonic()
        self._last = 0.0

    def restart(self) -> None:
        """The points start now (after the cluster came up): rates and ETA count from here."""
        self.t0 = time.monotonic()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        now = time.monotonic()
        if now - self._last >= self.min_interval or self.done == self.todo:
            self._last = now
            self.emit()

    def line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.done / el if el > 0 and self.done else 0.0
        left = self.todo - self.done
        eta = _clock(left / rate) if rate > 0 else "?"
        n = self.skipped + self.invalid + self.done
        return (f"[sweep] {n}/{self.total} ({100 * n // max(self.total, 1)} %): {self.done - self.failed} done, "
                f"{self.failed} failed, " + (f"{self.invalid} invalid, " if self.invalid else "")
                + f"{self.skipped} skipped (already done) | {rate:.2f} points/s | "
                f"elapsed {_clock(el)} | ETA {eta}")

    def emit(self) -> None:
        if self.enabled:
            print(self.line(), file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"

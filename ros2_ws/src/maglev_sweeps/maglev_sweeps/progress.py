"""Progress bars of the long jobs (a sweep's points, the study's checks): tqdm on a stream.

On a terminal the bar redraws in place (at most every ``TTY_INTERVAL`` s). When the stream
is not a terminal (a log file, a pipe, CI) it stays one line: plain ASCII, redrawn with a
carriage return at most every ``LOG_INTERVAL`` s and ended with a newline when the job
ends, so a log keeps one line per bar, showing the last state.
"""
from __future__ import annotations

import os
import sys
from typing import TextIO

from tqdm import tqdm

TTY_INTERVAL = 0.5     # [s] between redraws on a terminal
LOG_INTERVAL = 30.0    # [s] between redraws of the one line in a log
LOG_COLUMNS = 120      # width of that line
LOG_ROWS = 20          # tqdm's screen height off a terminal (a reported 0 would hide the bar)


def _is_terminal(stream: TextIO) -> bool:
    """A terminal that says how wide it is (a pseudo-terminal of 0 columns is treated as a log)."""
    try:
        return bool(stream.isatty()) and os.get_terminal_size(stream.fileno()).columns > 0
    except (AttributeError, ValueError, OSError):    # no isatty / fileno, a closed stream, no size
        return False


def progress_bar(total: int, desc: str, *, stream: TextIO | None = None, enabled: bool = True, unit: str = "point",
                 initial: int = 0, postfix: str | None = None) -> tqdm:
    """A tqdm bar of ``total`` items on ``stream`` (default stderr), the rate averaged over
    the whole job (items done now / elapsed: ``initial`` items are already done and do
    not count in the rate), ``postfix`` after the numbers; ``enabled=False`` shows nothing."""
    stream = stream or sys.stderr
    tty = _is_terminal(stream)
    return tqdm(total=total, initial=initial, desc=desc, unit=unit, file=stream, disable=not enabled, leave=True,
                smoothing=0, mininterval=TTY_INTERVAL if tty else LOG_INTERVAL, ascii=None if tty else True,
                dynamic_ncols=tty, ncols=None if tty else LOG_COLUMNS, nrows=None if tty else LOG_ROWS,
                postfix=postfix)


class SweepProgress:
    """The bar of a sweep's points: how many are recorded (done, failed, skipped because
    already recorded, invalid) of the distinct points, points/s, elapsed, ETA. It starts
    when the points start (``start``, after the workers are up), so the rate and ETA count
    from there; a sweep with nothing to run shows no bar."""

    def __init__(self, total: int, skipped: int, stream: TextIO | None = None, enabled: bool = True,
                 invalid: int = 0, desc: str = "[sweep]") -> None:
        self.total, self.skipped, self.invalid = total, skipped, invalid
        self.done = self.failed = 0
        self.stream, self.enabled, self.desc = stream, enabled, desc
        self.bar: tqdm | None = None

    def start(self) -> None:
        """The points start now: rate and ETA count from here."""
        if self.bar is None:
            self.bar = progress_bar(self.total, self.desc, stream=self.stream, enabled=self.enabled,
                                    initial=self.skipped + self.invalid, postfix=self.counts())

    def update(self, failed: bool) -> None:
        """One more point recorded (failed or not)."""
        self.start()
        self.done += 1
        self.failed += int(failed)
        self.bar.set_postfix_str(self.counts(), refresh=False)
        self.bar.update(1)

    def counts(self) -> str:
        return (f"{self.done - self.failed} done, {self.failed} failed, "
                + (f"{self.invalid} invalid, " if self.invalid else "") + f"{self.skipped} skipped (already done)")

    def close(self) -> None:
        """End the bar (its last state stays on the stream, with a newline)."""
        if self.bar is not None:
            self.bar.close()

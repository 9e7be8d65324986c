"""Ctrl-C and SIGTERM for the project's long-running scripts (no rclpy).

Inside ``stop_on_signals()``, SIGINT and SIGTERM raise :class:`Interrupted` (a
KeyboardInterrupt that remembers its signal) in the main thread, so every ``except
KeyboardInterrupt`` / ``finally`` on the way out runs: the graph runner stops every node
it started (the plant writes its summary, the recorder closes the bag), a sweep writes its
table. The script then exits with ``exit_code(err)``: 130 after SIGINT, 143 after SIGTERM
(maglev_sim.exit_codes), with a one-line message and no traceback.
"""
from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator

from maglev_sim.exit_codes import ExitCode

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted by ``signum`` (SIGINT or SIGTERM)."""

    def __init__(self, signum: int = signal.SIGINT) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)


def exit_code(err: BaseException) -> ExitCode:
    """130 for SIGINT (and a plain KeyboardInterrupt), 143 for SIGTERM."""
    return ExitCode.TERMINATED if getattr(err, "signum", signal.SIGINT) == signal.SIGTERM else ExitCode.INTERRUPTED


def signal_name(err: BaseException) -> str:
    return signal.Signals(getattr(err, "signum", signal.SIGINT)).name


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise Interrupted while inside; the previous handlers come back after.
    A second signal while the first is being handled is ignored (the stop is under way)."""
    stopping = False

    def handler(signum: int, _frame) -> None:
        nonlocal stopping
        if stopping:
            return
        stopping = True
        raise Interrupted(signum)
    previous = {sig: signal.signal(sig, handler) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)

"""Ctrl-C and SIGTERM for the project's long-running scripts (no rclpy).

Inside ``stop_on_signals()``, SIGINT and SIGTERM raise :class:`Interrupted` (a
KeyboardInterrupt that remembers its signal) in the main thread, so every ``except
KeyboardInterrupt`` / ``finally`` on the way out runs: the graph runner stops every node
it started (the plant writes its summary, the recorder closes the bag), a sweep writes its
table. The script then exits with ``exit_code(err)``: 130 after SIGINT, 143 after SIGTERM
(maglev_sim.exit_codes), with a one-line message and no traceback.

Work that must not be cut in the middle (the numeric path writing its bag: an exception
inside the MCAP writer would leave a corrupt chunk) runs inside ``deferred_signals()``:
there a signal is only noted, and ``raise_if_signalled()`` (called between steps) raises
it where stopping is safe; at the end of the block a noted signal is raised.
"""
from __future__ import annotations

import signal
from contextlib import contextmanager
from typing import Iterator

from maglev_sim.exit_codes import ExitCode

SIGNALS = (signal.SIGINT, signal.SIGTERM)
_state = {"pending": None, "deferring": 0, "stopping": False}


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


def _handler(signum: int, _frame) -> None:
    if _state["stopping"]:             # a second signal while the first is handled: the stop is under way
        return
    if _state["deferring"]:
        _state["pending"] = signum
        return
    _state["stopping"] = True
    raise Interrupted(signum)


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """SIGINT and SIGTERM raise Interrupted while inside; the previous handlers come back after."""
    _state.update(pending=None, stopping=False)
    previous = {sig: signal.signal(sig, _handler) for sig in SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def raise_if_signalled() -> None:
    """Raise the signal noted inside ``deferred_signals()`` (a safe point: between two steps)."""
    signum = _state["pending"]
    if signum is not None:
        _state.update(pending=None, stopping=True)
        raise Interrupted(signum)


@contextmanager
def deferred_signals() -> Iterator[None]:
    """A signal inside is noted, not raised (``raise_if_signalled`` raises it at a safe
    point); one still noted at the end is raised there."""
    _state["deferring"] += 1
    try:
        yield
    finally:
        _state["deferring"] -= 1
    raise_if_signalled()

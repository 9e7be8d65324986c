"""The errors of a sweep (shared by the axes, the store and the execution)."""
from __future__ import annotations

from typing import Any


class SweepError(ValueError):
    """A bad sweep definition (axis, value, points file, output directory)."""


class SweepInterrupted(KeyboardInterrupt):
    """SIGINT / SIGTERM stopped a sweep after what finished was recorded and the outputs
    were written: ``signum`` is the signal, ``outcome`` the SweepOutcome of what was done."""

    def __init__(self, signum: int, outcome: Any = None) -> None:
        super().__init__(signum)
        self.signum = signum
        self.outcome = outcome

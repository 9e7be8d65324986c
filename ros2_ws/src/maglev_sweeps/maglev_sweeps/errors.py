"""The one error of a bad sweep (shared by the axes, the store and the execution)."""
from __future__ import annotations


class SweepError(ValueError):
    """A bad sweep definition (axis, value, points file, output directory)."""

"""``all_finite``: the loop's NaN/Inf check of short arrays (no rclpy).

Every step checks each sensor channel, each command and the plant state for NaN/Inf. For
the loop's arrays (1-64 values: one per magnet or car) ``np.isfinite(a).all()`` costs
~1.6 us (a ufunc and a reduction), the same test on the values as Python floats ~0.3 us
for one value and ~1.1 us for 32 (measured, issue 12); longer arrays go to numpy.
"""
from __future__ import annotations

import math

import numpy as np

_SHORT = 64


def all_finite(a: np.ndarray | list[float]) -> bool:
    """True if no element of the float array (or list of floats) ``a`` is NaN or +-Inf."""
    if type(a) is list:
        return all(map(math.isfinite, a))
    if a.size <= _SHORT:
        return all(map(math.isfinite, a.ravel().tolist()))
    return bool(np.isfinite(a).all())


def vector_min(a: np.ndarray | list[float]) -> float:
    """The smallest element of a float array or list (NaN if there is one)."""
    if type(a) is list:
        return a[0] if len(a) == 1 else float(np.min(a))
    return float(a.min())

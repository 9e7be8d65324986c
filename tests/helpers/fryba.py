"""The closed-form moving-force reference (Fryba): one undamped mode of a simply supported span
crossed by a constant force at v/v_c = alpha, its largest midspan deflection over the crossing
normalised by P L^3/48EI, and where it peaks (1.7429 at v/v_c 0.617)."""
from __future__ import annotations

import math

import numpy as np

THETA = np.linspace(0.0, math.pi, 200001)


def fryba(alpha: float) -> float:
    """max over the crossing of one undamped mode's midspan deflection / (P L^3/48EI)."""
    q = (np.sin(THETA) - alpha * np.sin(THETA / alpha)) / (1.0 - alpha ** 2)
    return float(np.abs(q).max() * 96.0 / math.pi ** 4)


def fryba_peak() -> tuple[float, float]:
    """(v/v_c, value) of the maximum, on a 1e-4 grid over 0.60-0.64."""
    a = np.linspace(0.60, 0.64, 401)
    v = np.array([fryba(x) for x in a])
    return float(a[v.argmax()]), float(v.max())

"""Streaming distributions in bounded memory (no rclpy): round trips, step times, latencies.

An hour at 1 kHz is 3.6 million values per statistic; keeping them costs about 100 bytes a
step. :class:`LogHistogram` keeps counts in logarithmic buckets instead: bucket i holds the
values in [LOW * R**i, LOW * R**(i + 1)) with R = 1.02, so a quantile reported as its
bucket's geometric midpoint is within sqrt(R) - 1 = 0.995 % of the exact order statistic
(the nearest-rank quantile: numpy's ``method="inverted_cdf"``); count, max and mean are
exact. Values go into a short list first (``add`` is a list append, about 0.1 us) and are
folded into the buckets ``FOLD`` at a time with numpy, so the memory is the buckets (about
1,700 counters for 1 ns .. 1,000 s) plus at most ``FOLD`` pending values, however long the
run. NaN and infinities are not values (skipped); zero and negatives count in a bucket of
their own, reported as 0.0.

Hand-written rather than ``hdrhistogram`` (HdrHistogram_py): its ``record_value`` measured
5.3 us per value here, five times the 1 us a step may spend on its statistics.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

RATIO = 1.02            # bucket width: quantiles within sqrt(RATIO) - 1 = 0.995 % (relative)
LOW = 1.0e-9            # [s] the lowest bucket's lower edge (1 ns)
HIGH = 1.0e3            # [s] values above fall in the top bucket (their max is still exact)
FOLD = 4096             # values pending before they go into the buckets
QUANTILE_ERROR = math.sqrt(RATIO) - 1.0
_N = int(math.ceil(math.log(HIGH / LOW) / math.log(RATIO))) + 1


class LogHistogram:
    """A distribution of positive values [s] (round trips, step times) in bounded memory."""

    __slots__ = ("pending", "_counts", "_nonpositive", "count", "total", "max")

    def __init__(self) -> None:
        self.pending: list[float] = []            # ``add`` is this list's append
        self._counts = np.zeros(_N, dtype=np.int64)
        self._nonpositive = 0
        self.count = 0
        self.total = 0.0
        self.max = -math.inf

    def add(self, value: float) -> None:
        """One value (NaN and +-inf are skipped when folded)."""
        self.pending.append(value)
        if len(self.pending) >= FOLD:
            self.fold()

    def fold(self) -> None:
        """Move the pending values into the buckets."""
        if not self.pending:
            return
        v = np.asarray(self.pending, dtype=float)
        self.pending.clear()
        v = v[np.isfinite(v)]
        if not v.size:
            return
        self.count += int(v.size)
        self.total += float(v.sum())
        self.max = max(self.max, float(v.max()))
        pos = v[v > 0.0]
        self._nonpositive += int(v.size - pos.size)
        idx = np.floor(np.log(np.maximum(pos, LOW) / LOW) / math.log(RATIO)).astype(np.int64)
        self._counts += np.bincount(np.minimum(idx, _N - 1), minlength=_N)

    def quantile(self, q: float) -> float:
        """The nearest-rank q-quantile (0 < q <= 1) within QUANTILE_ERROR; NaN when empty."""
        self.fold()
        if not self.count:
            return math.nan
        rank = max(1, math.ceil(q * self.count))
        if rank <= self._nonpositive:
            return 0.0
        i = int(np.searchsorted(np.cumsum(self._counts), rank - self._nonpositive))
        if i >= _N - 1:                    # the top bucket (values from HIGH up): its max
            return self.max
        return min(LOW * RATIO ** (i + 0.5), self.max)   # the bucket's geometric midpoint

    def summary(self) -> dict[str, Any]:
        """{count, p50, p90, p99, max, mean} (what summary.json holds), or {count: 0}."""
        self.fold()
        if not self.count:
            return {"count": 0}
        return {"count": self.count, "p50": self.quantile(0.50), "p90": self.quantile(0.90),
                "p99": self.quantile(0.99), "max": self.max, "mean": self.total / self.count}

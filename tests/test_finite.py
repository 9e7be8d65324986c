"""maglev_sim.finite.all_finite against numpy's np.isfinite(a).all() on both sides of its cut-over."""
from __future__ import annotations

import numpy as np
import pytest

from maglev_sim.finite import all_finite


@pytest.mark.parametrize("n", [0, 1, 2, 32, 64, 65, 1000])
def test_agrees_with_numpy_for_every_bad_value_and_position(n: int) -> None:
    rng = np.random.default_rng(n)
    a = rng.standard_normal(n) * 1e300
    assert all_finite(a) is True == bool(np.isfinite(a).all())
    for bad in (np.nan, np.inf, -np.inf):
        for i in {0, n // 2, n - 1} if n else set():
            b = a.copy()
            b[i] = bad
            assert all_finite(b) is False, (n, bad, i)
    assert all_finite(np.full(n, 1.7976931348623157e308)) is True   # the largest double is finite
    if n >= 4:
        m = a.reshape(2, -1) if n % 2 == 0 else a[: n - 1].reshape(2, -1)
        m[1, -1] = np.nan
        assert all_finite(m) is False

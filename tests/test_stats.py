"""The streaming distributions (maglev_sim.stats.LogHistogram) against numpy on the values
themselves: quantiles within the stated 1 %, count, max and mean exact, bounded memory."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from maglev_sim.stats import FOLD, QUANTILE_ERROR, LogHistogram

SAMPLES = {
    "lognormal round trips": lambda rng: rng.lognormal(math.log(60e-6), 0.6, 200_000),
    "uniform step times": lambda rng: rng.uniform(5e-6, 2e-3, 150_000),
    "bimodal with outliers": lambda rng: np.concatenate([rng.normal(40e-6, 3e-6, 100_000),
                                                         rng.normal(900e-6, 50e-6, 3_000),
                                                         rng.uniform(0.05, 2.0, 20)]),
    "few values": lambda rng: rng.uniform(1e-4, 1e-3, 7),
}


@pytest.mark.parametrize("name", SAMPLES)
def test_quantiles_within_one_percent_and_exact_count_max_mean(name: str) -> None:
    values = SAMPLES[name](np.random.default_rng(7))
    h = LogHistogram()
    for v in values:
        h.add(float(v))
    s = h.summary()
    assert QUANTILE_ERROR < 0.01
    assert s["count"] == values.size
    assert s["max"] == values.max()
    assert s["mean"] == pytest.approx(values.mean(), rel=1e-12)
    for q, key in ((0.5, "p50"), (0.9, "p90"), (0.99, "p99")):
        exact = float(np.percentile(values, 100 * q, method="inverted_cdf"))   # the nearest-rank order statistic
        assert abs(s[key] / exact - 1.0) <= QUANTILE_ERROR + 1e-12, (key, s[key], exact)


def test_nan_and_infinities_are_not_values_and_zero_counts_as_zero() -> None:
    h = LogHistogram()
    for v in (math.nan, math.inf, -math.inf, 0.0, 0.0, 1e-3, 2e-3):
        h.add(v)
    s = h.summary()
    assert s["count"] == 4 and s["max"] == 2e-3 and s["p50"] == 0.0
    assert abs(s["p99"] / 2e-3 - 1) <= QUANTILE_ERROR
    assert LogHistogram().summary() == {"count": 0}


def test_memory_stays_bounded_however_many_values() -> None:
    h = LogHistogram()
    rng = np.random.default_rng(1)
    for chunk in range(30):
        for v in rng.uniform(1e-5, 1e-3, 10_000):
            h.add(float(v))
        assert len(h.pending) < FOLD
    size = sys.getsizeof(h.pending) + h._counts.nbytes
    assert size < 100_000 and h.summary()["count"] == 300_000     # 300 k values, under 100 kB


def test_a_value_above_the_range_is_counted_and_its_max_exact() -> None:
    h = LogHistogram()
    for v in (1e-4, 1e-4, 5e4):
        h.add(v)
    s = h.summary()
    assert s["count"] == 3 and s["max"] == 5e4 and s["p99"] == 5e4


def test_the_summary_lists_the_first_events_and_counts_every_one(monkeypatch) -> None:
    """A long run of faults does not grow the kept event list: the first MAX_EVENTS_KEPT and
    run_finished are listed, every event is counted by code (and each is still published)."""
    import maglev_sim.loop as loop_module
    from maglev_bringup.graph_config import RunConfig
    from maglev_numeric.simulate import simulate

    cfg = RunConfig(scenario="step", duration=0.3, faults=[
        {"kind": "command_corrupt", "controller": "primary", "mode": "nan", "start": 100, "end": 150}])
    full = simulate(cfg).summary
    monkeypatch.setattr(loop_module, "MAX_EVENTS_KEPT", 5)
    cut = simulate(cfg).summary
    assert full["event_counts"]["command_rejected"] == 50 and full["events_not_kept"] == 0
    assert cut["event_counts"] == full["event_counts"]
    assert [e["code"] for e in cut["events"]] == [e["code"] for e in full["events"][:5]] + ["run_finished"]
    assert cut["events_not_kept"] == len(full["events"]) - 6

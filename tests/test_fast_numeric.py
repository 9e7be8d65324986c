"""The numeric loop's fast path (maglev_bringup.fast_numeric) against the general loop.

The fast path runs the 2-DOF steps on plain floats with the same operations in the same
order as the array code, so it must give the general path's result bit for bit: every
/maglev/state and sensor array, and the whole summary (events, counters, minimum gap)
apart from the wall-clock fields. The runs that leave the fast path part-way (an air gap
below the limit, touchdown, an unstable loop) check the hand-over. Separately, the float
update ``affine4`` is held against numpy's matrix product (an independent computation).
"""
from __future__ import annotations

import numpy as np
import pytest

from maglev_bringup import fast_numeric
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.simulate import simulate
from maglev_control.designs import DESIGN_NAMES
from maglev_sim.plant import affine4

SCENARIOS = {
    "step": dict(scenario="step", duration=0.6),
    "sine": dict(scenario="sine", frequency=3.0, duration=0.6, start_time=0.05),
    "bump": dict(scenario="bump", width=0.1, duration=0.6, start_time=0.05),
    "roughness": dict(scenario="roughness", duration=0.6, fade_in=0.1, start_time=0.0, seed=3, speed=80.0),
}
TIMING = ("wall_time", "steps_per_second")


@pytest.fixture
def reached(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The step at which each fast-path run handed over (or finished): proves it ran."""
    steps: list[int] = []
    run = fast_numeric.run

    def spy(*args, **kwargs):
        steps.append(run(*args, **kwargs))
        return steps[-1]

    monkeypatch.setattr(fast_numeric, "run", spy)
    return steps


def _both(cfg: RunConfig):
    fast_calls: list[tuple[int, int]] = []
    slow_calls: list[tuple[int, int]] = []
    fast = simulate(cfg, fast=True, progress=lambda k, n: fast_calls.append((k, n)))
    slow = simulate(cfg, fast=False, progress=lambda k, n: slow_calls.append((k, n)))
    assert fast_calls == slow_calls and len(slow_calls) >= 10
    return fast, slow


def _assert_identical(fast, slow) -> None:
    assert fast.exit_code == slow.exit_code
    assert fast.state.keys() == slow.state.keys() and fast.sensors.keys() == slow.sensors.keys()
    for name in slow.state:
        assert np.array_equal(fast.state[name], slow.state[name]), name
        assert fast.state[name].dtype == slow.state[name].dtype, name
    for name in slow.sensors:
        assert np.array_equal(fast.sensors[name], slow.sensors[name]), name
    a = {k: v for k, v in fast.summary.items() if k not in TIMING}
    b = {k: v for k, v in slow.summary.items() if k not in TIMING}
    assert a == b


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
@pytest.mark.parametrize("design", DESIGN_NAMES)
def test_fast_path_equals_the_general_loop_bit_for_bit(design: str, scenario: str, reached: list[int]) -> None:
    cfg = RunConfig(design=design, record=False, **SCENARIOS[scenario])
    fast, slow = _both(cfg)
    assert reached == [600]   # the fast path ran the whole run
    _assert_identical(fast, slow)
    assert fast.summary["steps"] == 600
    # not a trivial run: the body moves, and active designs apply forces
    assert np.max(np.abs(fast.state["secondary_displacement"])) > 0.0
    if design.startswith("active"):
        assert np.max(np.abs(fast.state["primary_force"])) > 0.0


@pytest.mark.parametrize("settings, codes, exit_code", [
    (dict(scenario="step", amplitude=0.0095), {"air_gap_violation"}, 0),                        # gap < limit
    (dict(scenario="step", amplitude=0.02, touchdown="continue"), {"air_gap_violation", "touchdown"}, 0),
    (dict(scenario="step", amplitude=0.02), {"touchdown"}, 6),                                  # stops the run
    (dict(scenario="step", primary_gain=1e11, allow_unstable=True), {"touchdown"}, 6),
    (dict(scenario="step", min_air_gap=0.0099), {"air_gap_violation"}, 0),
], ids=["violation", "touchdown-continue", "touchdown-stop", "unstable", "limit-near-nominal"])
def test_runs_that_leave_the_fast_path_hand_over_exactly(settings: dict, codes: set, exit_code: int,
                                                         reached: list[int]) -> None:
    cfg = RunConfig(duration=0.5, record=False, **settings)
    fast, slow = _both(cfg)
    assert reached and 0 < reached[0] < 500   # handed over part-way (and may have taken over again)
    _assert_identical(fast, slow)
    assert codes <= {e["code"] for e in fast.summary["events"]}
    assert fast.exit_code == exit_code


def test_after_the_first_violation_the_fast_path_takes_over_again_and_counts_the_rest(reached: list[int]) -> None:
    # 30 s of roughness at 200 m/s dips below the 2 mm limit now and then (a sweep's fast corner)
    cfg = RunConfig(scenario="roughness", duration=3.0, speed=200.0, seed=3, primary_gain=1.3e8, record=False)
    fast, slow = _both(cfg)
    _assert_identical(fast, slow)
    below = fast.summary["air_gap"]["steps_below_limit"]
    assert below > 1 and [e["code"] for e in fast.summary["events"]].count("air_gap_violation") == 1
    assert len(reached) >= 2 and reached[-1] == 3000   # handed over once, then ran to the end


def test_semi_active_and_other_discretisations_equal_the_general_loop(reached: list[int]) -> None:
    for extra in (dict(discretisation="zoh", semi_active=True), dict(discretisation="matched"),
                  dict(skyhook_damping=1.2e5, semi_active=True)):
        cfg = RunConfig(scenario="roughness", duration=0.4, seed=5, record=False, **extra)
        _assert_identical(*_both(cfg))
    assert reached == [400, 400, 400]


def test_runs_the_fast_path_does_not_take_still_run_and_match_their_own_general_runs(reached: list[int]) -> None:
    # two magnets, a fault schedule, sensor noise: the general path only (fast=True changes nothing)
    for extra in (dict(cars=1, magnets_per_car=2),
                  dict(faults=[{"kind": "command_drop", "controller": "primary", "start": 100, "end": 140}]),
                  dict(sensors={"air_gap_noise": 1e-5})):
        cfg = RunConfig(scenario="step", duration=0.3, record=False, **extra)
        _assert_identical(*_both(cfg))
    assert reached == []


def test_affine4_agrees_with_numpy_matrix_products_to_round_off() -> None:
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(200):
        phi = rng.standard_normal((4, 4))
        g = rng.standard_normal((4, 2)) * 1e-6
        x, u = rng.standard_normal(4), rng.standard_normal(4) * 1e-3
        f = rng.standard_normal(2) * 1e5
        ref = phi @ x + u + g @ f
        got = np.array(affine4(tuple(map(tuple, phi)), tuple(map(tuple, g)), x.tolist(), u.tolist(), f[0], f[1]))
        scale = np.abs(phi) @ np.abs(x) + np.abs(u) + np.abs(g) @ np.abs(f)
        worst = max(worst, float(np.max(np.abs(got - ref) / scale)))
    assert worst < 1e-15 * 8
    # and it is not the same expression by accident: a wrong coefficient is seen
    phi = np.eye(4)
    bad = affine4(tuple(map(tuple, phi)), ((0.0, 0.0),) * 4, [1.0, 2.0, 3.0, 4.0], [0.0] * 4, 0.0, 0.0)
    assert bad == [1.0, 2.0, 3.0, 4.0]

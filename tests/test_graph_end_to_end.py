"""End to end: the real node graph (separate processes, DDS on localhost, MCAP recorder).

With ideal actuators and sensors the lockstep graph's recorded y_p and y_s step responses
must match the model library's continuous-time responses for all four designs (overshoot
within 0.5 percentage points, 5 % settling time within 1 %), and two runs with the same
seed must record identical data. The default suite runs the step responses of all four
designs through the numeric path and the study's full design through the graph; the graph
runs of the other three are in the long set (``python3 scripts/dev.py test --long``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maglev_control.designs import DESIGN_NAMES, get_design, transfer_functions
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate
from maglev_analysis import read_bag
from maglev_sim.step_metrics import step_metrics, step_response_metrics
from state_compare import assert_state_identical

AMPLITUDE = 1.0e-3
START = 0.1


def _recorded_response(bag_dir, field: str) -> tuple[np.ndarray, np.ndarray]:
    state = read_bag(bag_dir).topic("/maglev/state")
    t = state.stamp
    y = state[field][:, 0]
    keep = t >= START
    return t[keep] - START, y[keep] / AMPLITUDE


def _step_config(design: str) -> RunConfig:
    duration = 3.6 if design in ("tr06_passive", "active_primary") else 2.0
    return RunConfig(design=design, scenario="step", duration=duration, amplitude=AMPLITUDE, start_time=START)


def _assert_step_response_is_the_models(design: str, bag_dir) -> None:
    g_p, g_s = transfer_functions(get_design(design))
    for out, field, g in (("y_p", "primary_displacement", g_p), ("y_s", "secondary_displacement", g_s)):
        model = step_response_metrics(g)
        t, y = _recorded_response(bag_dir, field)
        got = step_metrics(t, y, steady_state=model.steady_state)
        assert abs(got.overshoot - model.overshoot) <= 0.5, (design, out, got, model)
        assert got.settling_time == pytest.approx(model.settling_time, rel=0.01), (design, out, got, model)


@pytest.mark.parametrize("design", DESIGN_NAMES)
def test_numeric_step_response_matches_model(design: str, tmp_path) -> None:
    """The same runs and the same checks as the graph's below, through the numeric path (which
    records the graph's state bit for bit: the graph tests assert it, tests/test_parity.py too)."""
    cfg = _step_config(design)
    numeric = simulate(cfg, bag=tmp_path / "bag")
    assert numeric.summary["steps"] == round(cfg.duration * cfg.control_rate)
    _assert_step_response_is_the_models(design, tmp_path / "bag")


# The graph's step responses are 2-3.6 s of lockstep in one process per node: the full study
# design runs in the default suite, the other three designs in the long set (--long).
@pytest.mark.parametrize("design", [d if d == "active_primary_semiactive_secondary" else
                                    pytest.param(d, marks=pytest.mark.long) for d in DESIGN_NAMES])
def test_lockstep_step_response_matches_model(design: str, ros_domain: int, tmp_path) -> None:
    cfg = _step_config(design)
    result = run_graph(cfg, tmp_path / "run", domain_id=ros_domain, quiet=True)
    assert result.summary["steps"] == round(cfg.duration * cfg.control_rate)
    for channel in ("primary", "secondary"):
        counters = result.summary["commands"][channel]
        assert counters["accepted"] == result.summary["steps"], counters
        assert counters["fallback_steps"] == 0 and counters["rejected"] == 0
    _assert_step_response_is_the_models(design, result.bag_path)
    # the numeric path (no DDS) records the identical state (tests/test_parity.py for the rest)
    assert_state_identical(result.bag_path, simulate(cfg))


def test_same_seed_gives_identical_bags(ros_domain: int, tmp_path) -> None:
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="roughness", duration=0.5,
                    seed=7, fade_in=0.2, start_time=0.0)
    a = run_graph(cfg, tmp_path / "a", domain_id=ros_domain, quiet=True)
    b = run_graph(cfg, tmp_path / "b", domain_id=ros_domain, quiet=True)
    bag_a, bag_b = read_bag(a.bag_path), read_bag(b.bag_path)
    for topic in ("/maglev/sensors", "/maglev/state", "/maglev/primary/command", "/maglev/secondary/command"):
        ta, tb = bag_a.topic(topic), bag_b.topic(topic)
        assert len(ta) == len(tb) == 500
        for name, values in ta.fields.items():
            if name.startswith("header.frame_id"):
                continue
            np.testing.assert_array_equal(values, tb.fields[name], err_msg=f"{topic} {name}")
    # and a different seed gives a different guideway (the numeric path's: the seed's input is
    # the plant's, which the graph records bit for bit, tests/test_parity.py)
    ga = bag_a.topic("/maglev/sensors")["guideway_deflection"]
    np.testing.assert_array_equal(ga, simulate(cfg).sensors["guideway_deflection"])
    assert not np.array_equal(simulate(cfg.replace(seed=8)).sensors["guideway_deflection"], ga)


def test_single_process_graph_runs_the_same_loop(ros_domain: int, tmp_path) -> None:
    cfg = RunConfig(design="active_primary", scenario="step", duration=0.6, amplitude=AMPLITUDE, start_time=START)
    one = run_graph(cfg, tmp_path / "one", single_process=True, domain_id=ros_domain, quiet=True)
    many = run_graph(cfg, tmp_path / "many", single_process=False, domain_id=ros_domain, quiet=True)
    y_one = read_bag(one.bag_path).topic("/maglev/state")["primary_displacement"]
    y_many = read_bag(many.bag_path).topic("/maglev/state")["primary_displacement"]
    np.testing.assert_array_equal(y_one, y_many)
    assert one.summary["steps"] == 600


def test_realtime_mode_completes_and_counts(ros_domain: int, tmp_path) -> None:
    cfg = RunConfig(design="active_primary_semiactive_secondary", scenario="step", duration=1.0,
                    mode="realtime", control_rate=500.0, record=False)
    result = run_graph(cfg, tmp_path / "rt", domain_id=ros_domain, quiet=True)
    s = result.summary
    assert s["mode"] == "realtime" and s["steps"] == 500
    for channel in ("primary", "secondary"):
        c = s["commands"][channel]
        # every step is either answered in time or counted as late or fallback: nothing lost
        assert c["rejected"] == 0
        assert c["accepted"] + c["late"] + c["fallback_steps"] == 500, c
        assert c["accepted"] > 0
    assert s["round_trip_s"]["primary"]["count"] == s["commands"]["primary"]["accepted"]
    assert 0.0 <= s["deadline_miss_fraction"] <= 1.0


def test_a_controller_that_dies_gives_passive_fallback_and_the_run_completes(ros_domain: int, tmp_path) -> None:
    import os
    import signal
    import threading

    cfg = RunConfig(design="active_primary", scenario="step", duration=2.0, amplitude=AMPLITUDE, start_time=START)
    run_dir = tmp_path / "run"

    def kill_primary_when_running() -> None:
        import time
        deadline = time.monotonic() + 60
        log = run_dir / "logs" / "plant.log"
        while time.monotonic() < deadline:
            if log.exists() and "progress" in log.read_text(errors="replace"):
                for proc in Path("/proc").glob("[0-9]*"):
                    try:
                        args = (proc / "cmdline").read_bytes().decode(errors="replace")
                    except OSError:
                        continue
                    if "maglev_control.primary_controller_node" in args and str(run_dir) in args:
                        os.kill(int(proc.name), signal.SIGKILL)
                        return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_primary_when_running, daemon=True)
    killer.start()
    result = run_graph(cfg, run_dir, domain_id=ros_domain, quiet=True)
    killer.join(timeout=5)
    s = result.summary
    assert s["steps"] == 2000                      # the run completed
    c = s["commands"]["primary"]
    assert c["deaths"] >= 1 and c["fallback_steps"] > 0
    # lockstep: every step is either accepted or passive (late steps before the death count
    # as passive steps too)
    assert c["accepted"] + c["fallback_steps"] == 2000 and c["late"] <= c["fallback_steps"]
    codes = [e["code"] for e in s["events"]]
    assert "fallback_passive" in codes or "controller_lost" in codes
    # the other controller keeps the loop: it never dies, and every step is accounted for. A
    # SIGKILLed participant can stall Fast DDS's shared-memory transport of the others for a
    # moment (seen once: the secondary's command of the kill step came > 2 s late), which the
    # plant counts as a late, passive step like any other
    sec = s["commands"]["secondary"]
    assert sec["deaths"] == 0 and sec["accepted"] + sec["fallback_steps"] == 2000 and sec["accepted"] >= 1990
    # in the bag: LoopStatus says FALLBACK and the primary force is zero from then on
    status = read_bag(result.bag_path).topic("/maglev/loop_status")
    state = read_bag(result.bag_path).topic("/maglev/state")
    fallback = status["primary_status"][:, 0] == 3 if status["primary_status"].ndim > 1 else status["primary_status"] == 3
    assert fallback.sum() == c["fallback_steps"] - c["late"]
    first = int(np.argmax(fallback))
    assert np.all(state["primary_force"][first:, 0] == 0.0)

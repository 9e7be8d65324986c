"""The numeric path (maglev_bringup.simulate, no DDS) and the lockstep node graph run the
same loop: for each design and scenario their /maglev/state arrays must be identical.

Both build the plant, the sensors and the loop with maglev_sim.plant_setup from the same
resolved node parameters, and the controllers with maglev_control.controller_setup; the
graph only adds DDS between them, and CDR carries float64 exactly. So "identical" is the
expectation (bit for bit), not a tolerance. The step scenario is compared in
tests/test_graph_end_to_end.py (the same graph runs that check the model), the others here;
the default suite runs a covering subset of the design x scenario cross, --long the rest.
"""
from __future__ import annotations

import numpy as np
import pytest

from maglev_analysis import read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import run_graph
from maglev_numeric.simulate import simulate
from maglev_control.designs import DESIGN_NAMES
from state_compare import assert_state_identical

SCENARIOS = {
    "sine": dict(scenario="sine", frequency=3.0, duration=0.4, start_time=0.05),
    "bump": dict(scenario="bump", width=0.1, duration=0.4, start_time=0.05),
    "roughness": dict(scenario="roughness", duration=0.4, fade_in=0.1, start_time=0.0, seed=3),
}


# The default suite runs each design once and each scenario at least once (the designs are
# the controllers' code paths, the scenarios the plant's input; the pairing changes neither);
# the other eight pairs of the cross are in the long set (--long).
DEFAULT_PAIRS = {("tr06_passive", "sine"), ("passive_adjustment", "bump"), ("active_primary", "roughness"),
                 ("active_primary_semiactive_secondary", "sine")}
CASES = [pytest.param(d, s, marks=() if (d, s) in DEFAULT_PAIRS else pytest.mark.long)
         for d in DESIGN_NAMES for s in sorted(SCENARIOS)]


@pytest.mark.parametrize("design, scenario", CASES)
def test_graph_and_numeric_path_record_identical_state(design: str, scenario: str, ros_domain: int,
                                                       tmp_path) -> None:
    cfg = RunConfig(design=design, **SCENARIOS[scenario])
    graph = run_graph(cfg, tmp_path / "graph", single_process=True, domain_id=ros_domain, quiet=True)
    numeric = simulate(cfg)
    assert graph.summary["steps"] == numeric.summary["steps"] == 400
    assert_state_identical(graph.bag_path, numeric)
    # the comparison can fail: the runs are not trivial
    assert np.max(np.abs(numeric.state["secondary_displacement"])) > 0.0
    if design.startswith("active"):
        assert np.max(np.abs(numeric.state["primary_force"])) > 1.0


def test_the_default_pairs_cover_every_design_and_scenario() -> None:
    assert {d for d, _ in DEFAULT_PAIRS} == set(DESIGN_NAMES)
    assert {s for _, s in DEFAULT_PAIRS} == set(SCENARIOS)


# Two graph runs, each read by two tests: a 2 x 2 semi-active consist in one process and a
# 2 x 3 consist with inter-car springs in one process per node, both with state batches of 7
# steps (the default per-step bag layout).
CONSIST_2X2 = RunConfig(design="active_primary_semiactive_secondary", scenario="roughness", duration=0.3,
                        fade_in=0.1, start_time=0.0, cars=2, magnets_per_car=2, semi_active=True, batch_steps=7)
CONSIST_2X3 = CONSIST_2X2.replace(magnets_per_car=3, intercar_stiffness=2.0e5)


@pytest.fixture(scope="module")
def consist_runs(tmp_path_factory, module_domain: int) -> dict[bool, tuple]:
    """single_process -> (config, graph result, numeric result, numeric bag directory)."""
    base = tmp_path_factory.mktemp("parity")
    out = {}
    for single_process, cfg in ((True, CONSIST_2X2), (False, CONSIST_2X3)):
        name = "one" if single_process else "many"
        graph = run_graph(cfg, base / f"graph_{name}", single_process=single_process, domain_id=module_domain,
                          quiet=True)
        out[single_process] = (cfg, graph, simulate(cfg, bag=base / f"numeric_{name}"), base / f"numeric_{name}")
    return out


def test_the_single_process_bag_holds_every_sample_and_command(consist_runs) -> None:
    """--single-process with a 2 x 2 semi-active consist: the bag has every sample and every
    command, each decodable by the strict readers (no warning), with the numeric path's values."""
    _cfg, graph, numeric, _ = consist_runs[True]
    bag = read_bag(graph.bag_path)
    assert bag.warnings == [] and bag.complete
    sensors = bag.topic("/maglev/sensors")
    assert sensors["step"].tolist() == list(range(300)) and sensors.n_fallback == 0
    for name in ("air_gap", "magnet_acceleration", "body_acceleration", "guideway_deflection"):
        np.testing.assert_array_equal(sensors[name], numeric.sensors[name], err_msg=name)
    np.testing.assert_array_equal(sensors.log_time, np.arange(300) * 1_000_000)   # their stamps [ns]
    for topic, field in (("/maglev/primary/command", "primary_force_command"),
                         ("/maglev/secondary/command", "secondary_force_command")):
        cmd = bag.topic(topic)
        assert cmd["step"].tolist() == list(range(300))
        np.testing.assert_array_equal(cmd["force"], numeric.state[field], err_msg=topic)
    assert_state_identical(graph.bag_path, numeric)


def test_parity_holds_for_a_multicar_consist_with_separate_processes(consist_runs) -> None:
    _cfg, graph, numeric, _ = consist_runs[False]
    assert numeric.state["primary_displacement"].shape == (300, 6)
    assert numeric.state["secondary_displacement"].shape == (300, 2)
    assert_state_identical(graph.bag_path, numeric)


def test_numeric_bag_reads_like_a_graph_bag(tmp_path) -> None:
    cfg = RunConfig(design="active_primary", scenario="step", duration=0.3)
    numeric = simulate(cfg, bag=tmp_path / "bag")
    bag = read_bag(tmp_path / "bag")
    assert_state_identical(tmp_path / "bag", numeric)
    sensors = bag.topic("/maglev/sensors")
    np.testing.assert_array_equal(sensors["air_gap"], numeric.sensors["air_gap"])
    assert len(bag.topic("/maglev/primary/command")) == len(bag.topic("/maglev/loop_status")) == 300
    assert bag.run_config["n_magnets"] == 1 and bag.run_config["design"] == "active_primary"


def test_simulate_run_writes_a_run_directory_the_tools_read(tmp_path) -> None:
    from maglev_numeric.simulate import simulate_run
    import json
    import yaml

    cfg = RunConfig(design="active_primary", scenario="step", duration=0.2, cars=2, magnets_per_car=2)
    result = simulate_run(cfg, tmp_path / "run")
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    params = yaml.safe_load((tmp_path / "run" / "params.yaml").read_text())
    assert summary["steps"] == 200 and summary["runner"] == "simulate"
    assert params["maglev_plant"]["ros__parameters"]["consist"]["n_cars"] == 2
    bag = read_bag(tmp_path / "run")            # the run directory itself: its bag/ is read
    assert_state_identical(tmp_path / "run" / "bag", result)
    assert bag.topic("/maglev/state")["primary_displacement"].shape == (200, 4)


@pytest.mark.parametrize("single_process", [True, False])
def test_the_recorders_per_step_bag_is_the_numeric_paths_message_for_message(single_process: bool,
                                                                             consist_runs) -> None:
    """The default bag layout: the graph's recorder expands the plant's batches, the numeric
    path writes the rows in bulk from its arrays; /maglev/state, the samples and the commands
    are the same messages (bytes, log times) in both bags, and /maglev/loop_status the same
    steps, stamps and statuses (its round trips and cycle times are the graph's wall clock)."""
    from maglev_analysis.bag_reader import raw_messages

    cfg, graph, _numeric, numeric_bag = consist_runs[single_process]
    assert cfg.bag_layout == "per_step" and cfg.batch_steps == 7

    def by_topic(path):
        out: dict[str, list] = {}
        for m in raw_messages(path)[0]:
            out.setdefault(m.topic, []).append((m.log_time, m.data))
        return out
    g, n = by_topic(graph.bag_path), by_topic(numeric_bag)
    assert "/maglev/state_batch" not in g and "/maglev/loop_status_batch" not in g
    for topic in ("/maglev/state", "/maglev/sensors", "/maglev/primary/command", "/maglev/secondary/command"):
        assert len(g[topic]) == len(n[topic]) == 300, topic
        assert g[topic] == n[topic], f"{topic}: the graph's and the numeric path's messages differ"
    gs, ns = read_bag(graph.bag_path).topic("/maglev/loop_status"), read_bag(numeric_bag).topic(
        "/maglev/loop_status")
    np.testing.assert_array_equal(gs.log_time, ns.log_time)
    for name in ("step", "header.stamp.sec", "header.stamp.nanosec", "primary_status", "secondary_status"):
        np.testing.assert_array_equal(gs[name], ns[name], err_msg=name)
    assert np.isfinite(gs["step_wall_time"]).all() and np.isnan(ns["step_wall_time"]).all()

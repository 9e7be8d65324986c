"""An external controller in the loop: examples/external_pd_controller.py (rclpy and maglev_msgs
only) closes the primary loop of ``run_graph --external primary``, and the graph waits for
it, or stops with exit code 3 naming the topic when none comes (docs/controller-protocol.md).

The example's step response is held against the sampled closed loop computed here from the
plant's continuous matrices (tests/helpers/sampled_loop.py: ZOH, the one-period lockstep
timing, ideal actuators, the skyhook secondary as it ran) and the PD law written out from
its documented formula: equal within 1e-6 of the step amplitude.
"""
from __future__ import annotations

import ast
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from maglev_analysis import analyze_run, read_bag
from maglev_bringup.graph_config import RunConfig
from maglev_bringup.graph_runner import GraphRunError, run_graph
from maglev_sim import topics
from maglev_sim.parameters import ParameterError, load_study_parameters
from sampled_loop import sampled_step_response

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "external_pd_controller.py"
AMPLITUDE, START = 1.0e-3, 0.1
KP, KD = 2.0e8, 2.0e6          # the example's defaults (its docstring and parameters)


def _example_module():
    spec = importlib.util.spec_from_file_location("_external_pd_controller", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _start_example(domain: int, *params: str) -> subprocess.Popen:
    args = [a for p in ("exit_on_run_finished:=true", *params) for a in ("-p", p)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    return subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _pd_law(kp: float, kd: float, period: float):
    """The example's law from its documented formula: f = -(kp e + kd (e - e_prev) / T), e = gap deviation."""
    prev: list[float] = []

    def law(k: int, y: dict[str, float]) -> float:
        e = y["gap"]
        de = (e - prev[0]) / period if prev else 0.0
        prev[:] = [e]
        return -(kp * e + kd * de)
    return law


@pytest.mark.parametrize("single_process", [False, True], ids=["processes", "single_process"])
def test_the_example_closes_the_loop_and_rides_as_its_sampled_closed_loop(single_process: bool, ros_domain: int,
                                                                         tmp_path: Path) -> None:
    example = _start_example(ros_domain)
    cfg = RunConfig(scenario="step", duration=1.5, amplitude=AMPLITUDE, start_time=START, external=["primary"])
    try:
        result = run_graph(cfg, tmp_path / "run", single_process=single_process, domain_id=ros_domain, quiet=True)
        out, _ = example.communicate(timeout=60)   # it leaves on run_finished
    finally:
        if example.poll() is None:
            example.kill()
    assert example.returncode == 0, out
    s, n = result.summary, round(cfg.duration * cfg.control_rate)
    assert s["steps"] == n and s["exit_code"] == 0
    for channel in ("primary", "secondary"):   # lockstep, no fallback: every step answered in time
        c = s["commands"][channel]
        assert c["accepted"] == n and c["fallback_steps"] == c["late"] == c["rejected"] == c["deaths"] == 0, c
    bag = read_bag(result.bag_path)
    cmd, state = bag.topic(topics.PRIMARY_COMMAND), bag.topic("/maglev/state")
    assert cmd["step"].tolist() == list(range(n))                    # its commands are in the bag, one per step
    assert set(cmd.fields["header.frame_id"]) == {"external_pd_controller"}
    np.testing.assert_array_equal(cmd["force"][:, 0], state["primary_force_command"][:, 0])
    # the run config carries the protocol (the bag's /maglev/run_config, and params.yaml for the plant)
    assert bag.run_config["controller_protocol"] == topics.CONTROLLER_PROTOCOL
    assert bag.run_config["controllers"]["primary"]["kind"] == "external"
    params = yaml.safe_load((tmp_path / "run" / "params.yaml").read_text())
    assert topics.NODE_NAMES["primary"] not in params
    assert topics.CONTROLLER_PROTOCOL in params[topics.NODE_NAMES["plant"]]["ros__parameters"]["run_config"]

    study = load_study_parameters()
    model = sampled_step_response(study.vehicle, _pd_law(KP, KD, cfg.control_period),
                                  study.secondary_control.skyhook_damping, cfg.control_period, n, AMPLITUDE, START)
    for name, field in (("y_p", "primary_displacement"), ("y_s", "secondary_displacement")):
        err = np.max(np.abs(state[field][:, 0] - model[name])) / AMPLITUDE
        assert err <= 1e-6, (name, err)
    assert np.max(state["primary_displacement"]) > 0.9 * AMPLITUDE     # the response is not trivial ...
    wrong = sampled_step_response(study.vehicle, _pd_law(KP, 0.0, cfg.control_period),
                                  study.secondary_control.skyhook_damping, cfg.control_period, n, AMPLITUDE, START)
    assert np.max(np.abs(state["primary_displacement"][:, 0] - wrong["y_p"])) / AMPLITUDE > 1e-3   # ... nor its model
    # the report: the recording with loop health, and no model
    analysis = analyze_run(result.bag_path)
    assert any("no model is known" in note and "external" in note for note in analysis.notes)
    assert analysis.step is not None and analysis.step.channels["y_p"].predicted is None
    assert analysis.numbers["loop_health"]


def test_no_external_controller_stops_with_exit_3_naming_the_topic(ros_domain: int, tmp_path: Path, capsys) -> None:
    spec = importlib.util.spec_from_file_location("_run_graph", ROOT / "scripts" / "run_graph.py")
    run_graph_script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(run_graph_script)
    code = run_graph_script.main(["--external", "primary", "--external-timeout", "2", "--scenario", "step",
                                  "--duration", "0.1", "--domain-id", str(ros_domain), "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 3, err
    assert "no external primary controller appeared" in err and topics.PRIMARY_COMMAND in err, err
    assert "Traceback" not in err


def test_a_publisher_with_the_wrong_qos_is_named(ros_domain: int, tmp_path: Path) -> None:
    """A best-effort command publisher never matches the plant's reliable reader: the message says so."""
    code = ("import rclpy, time\nfrom rclpy.qos import QoSProfile, ReliabilityPolicy\n"
            "from maglev_msgs.msg import ActuatorCommand\nrclpy.init()\nn = rclpy.create_node('best_effort')\n"
            f"n.create_publisher(ActuatorCommand, '{topics.PRIMARY_COMMAND}', "
            "QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))\n"
            "while rclpy.ok():\n    rclpy.spin_once(n, timeout_sec=0.1)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ, ROS_DOMAIN_ID=str(ros_domain)))
    try:
        cfg = RunConfig(scenario="step", duration=0.1, external=["primary"], external_timeout=4.0)
        with pytest.raises(GraphRunError) as err:
            run_graph(cfg, tmp_path / "run", domain_id=ros_domain, quiet=True)
    finally:
        proc.kill()
        proc.wait()
    assert err.value.exit_code == 3
    assert "does not match" in str(err.value) and "RELIABLE" in str(err.value), str(err.value)


def test_the_example_speaks_the_protocol_with_nothing_of_the_project() -> None:
    """Its topic names, QoS and protocol version are the project's; it imports rclpy, the ROS
    messages and the standard library only."""
    from maglev_sim.ros_common import qos_for

    ex = _example_module()
    assert ex.PROTOCOL == topics.CONTROLLER_PROTOCOL
    assert (ex.SENSORS, ex.COMMAND, ex.RUN_CONFIG, ex.EVENTS) == (topics.SENSORS, topics.PRIMARY_COMMAND,
                                                                  topics.RUN_CONFIG, topics.EVENTS)
    for qos, topic in ((ex.DATA_QOS, topics.SENSORS), (ex.DATA_QOS, topics.PRIMARY_COMMAND),
                       (ex.LATCHED_QOS, topics.RUN_CONFIG), (ex.LATCHED_QOS, topics.EVENTS)):
        ours = qos_for(topic)
        assert (qos.reliability, qos.durability, qos.history) == (ours.reliability, ours.durability, ours.history)
    imported = set()
    for node in ast.walk(ast.parse(EXAMPLE.read_text())):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add(node.module.split(".")[0])
    assert imported <= {"__future__", "json", "math", "os", "sys", "rclpy", "std_msgs", "maglev_msgs"}, imported


@pytest.mark.parametrize("values, expected", [
    ({"external": ["primary"]}, ["primary"]),
    ({"external": "primary,secondary"}, ["primary", "secondary"]),
    ({"external": []}, []),
])
def test_external_in_the_run_config(values: dict, expected: list) -> None:
    assert RunConfig.from_mapping(values).external == expected


@pytest.mark.parametrize("values, words", [
    ({"external": ["tertiary"]}, ["external", "'tertiary' is not a controller", "expected some of primary, secondary"]),
    ({"external": ["primary", "primary"]}, ["primary given twice"]),
    ({"external": ["primary"], "primary_law": "examples/pd_law.py:PDLaw"}, ["either an external node", "expected one"]),
    ({"external_timeout": 0.0}, ["external_timeout", "expected a value > 0"]),
])
def test_bad_external_settings_are_refused(values: dict, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        RunConfig.from_mapping(values)
    assert all(w in str(err.value) for w in words), str(err.value)


def test_the_flag_forms_and_what_needs_the_graph(tmp_path: Path, capsys) -> None:
    """--external a,b and repeated; the numeric path and a restart of an external node are refused (exit 2)."""
    import argparse

    from maglev_bringup.cli import add_run_arguments, configs_from_args

    p = argparse.ArgumentParser()
    add_run_arguments(p)
    for argv in (["--external", "primary,secondary"], ["--external", "primary", "--external", "secondary"]):
        assert configs_from_args(p.parse_args(argv + ["--scenario", "step"]))[0].external == ["primary", "secondary"]
    yml = tmp_path / "run.yaml"
    yml.write_text("external: [secondary]\nscenario: step\n")
    assert configs_from_args(p.parse_args(["--config", str(yml)]))[0].external == ["secondary"]

    def script(name: str, argv: list[str]) -> tuple[int, str]:
        spec = importlib.util.spec_from_file_location(f"_s_{name}", ROOT / "scripts" / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        code = module.main(argv + ["--out", str(tmp_path / "out")])
        return code, capsys.readouterr().err
    code, err = script("simulate", ["--external", "primary", "--scenario", "step"])
    assert code == 2 and "no DDS graph for an external controller" in err and "--primary-law" in err, err
    faults = tmp_path / "faults.yaml"
    faults.write_text("- {kind: controller_restart, controller: primary, start: 10, end: 20}\n")
    code, err = script("run_graph", ["--external", "primary", "--scenario", "step", "--faults", str(faults)])
    assert code == 2 and "cannot kill and restart a process it did not start" in err, err
    assert not (tmp_path / "out").exists()

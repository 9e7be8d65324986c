"""The bad-input catalogue of docs/bad-input.md, tested row by row.

Every input a user (or a misbehaving node) can hand the simulator, and what it gets: a
clear error naming the input and what was expected, exit code 2 for bad input, and
nothing already recorded lost. The run-parameter rows are generated from RunConfig's own
declarations (``maglev_sim.run_params.Param``, the fields' metadata), so a new parameter is
in the catalogue (and tested) the moment it is declared; ``python tests/test_bad_input.py``
prints those rows for the doc.

Real inputs throughout: YAML files, command lines (in-process ``main(argv)`` of the
scripts, and a few child processes for the real exit code), ROS parameter files given to
node processes, real messages through DDS to real nodes, real bag files, and for a full
or read-only disk a small tmpfs (skipped, with the reason, where mount is refused).
"""
from __future__ import annotations

import dataclasses
import hashlib
import math
import re
import struct
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest
import yaml

from maglev_bringup.scenario_runs import claim_run_root
from maglev_bringup.graph_config import RunConfig, loop_poles, node_parameters, read_yaml_mapping
from maglev_sim.parameters import ParameterError
from script_runner import run_script

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "bad-input.md"
NAN, INF = float("nan"), float("inf")


# ------------------------------------------------------------------ helpers
@contextmanager
def tmpfs(path: Path, size: str, read_only: bool = False) -> Iterator[Path]:
    """A small tmpfs at ``path`` (a full disk in a few MB); skips the test if mount is refused."""
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if read_only else "")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({(r.stderr or r.stdout).strip() or r.returncode}): "
                    "a full or read-only disk needs root and mount")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def _digest(directory: Path) -> dict[str, str]:
    return {str(f.relative_to(directory)): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in sorted(directory.rglob("*")) if f.is_file()}


# ------------------------------------------------ run parameters, from RunConfig's declarations
KIND_NAMES = {float: "number", int: "integer", bool: "true/false", str: "string", dict: "mapping", list: "list"}


def bad_values(f: dataclasses.Field) -> list[tuple[str, Any]]:
    """(label, value) pairs each of which the declaration of ``f`` must refuse."""
    m = f.metadata
    kind, low, excl = m["kind"], m["minimum"], m["exclusive"]
    out: list[tuple[str, Any]] = []
    if kind is float:
        out += [("text", "fast"), ("bool", True), ("list", [1.0]), ("nan", NAN), ("+inf", INF), ("-inf", -INF)]
        if low is not None:
            out += [("below minimum", low - 1.0)] + ([("at exclusive minimum", low)] if excl else [])
    elif kind is int:
        out += [("text", "many"), ("fraction", 1.5), ("bool", True), ("nan", NAN)]
        if low is not None:
            out += [("below minimum", low - 1)]
    elif kind is bool:
        out += [("text", "yes"), ("integer", 1)]
    elif kind is str:
        out += [("integer", 3)] + ([("not a choice", "bogus")] if m["choices"] else [])
    elif kind is dict:
        out += [("text", "abc"), ("list", [1])]
    elif kind is list:
        out += [("text", "abc"), ("number", 1.0)]
    if m["choices"] is not None and kind is not str:
        out += [("not a choice", "bogus")]
    if f.default is not None:                 # null only stands for "the default" where the default is None
        out += [("null", None)]
    return out


#: nested sections and lists whose contents are checked too (unknown keys named with the nearest)
NESTED_BAD = {
    "primary_actuator": [({"bandwith_hz": 50.0}, "did you mean 'bandwidth_hz'"),
                         ({"bandwidth_hz": -1.0}, "primary_actuator.bandwidth_hz"),
                         ({"model": "magic"}, "primary_actuator.model")],
    "secondary_actuator": [({"max_forse": 1.0}, "did you mean 'max_force'"),
                           ({"time_constant": NAN}, "secondary_actuator.time_constant")],
    "sensors": [({"air_gap_nosie": 1e-6}, "did you mean 'air_gap_noise'"),
                ({"delay_steps": -1}, "sensors.delay_steps"), ({"air_gap_noise": INF}, "sensors.air_gap_noise")],
    "vehicle_parameters": [({"primery_mass": 1.0}, "did you mean 'primary_mass'"),
                           ({"primary_mass": 0.0}, "primary_mass")],
    "magnet_positions": [([1.0, 2.0], "magnet_positions has 2"), ([NAN], "magnet_positions"),
                         (["front"], "magnet_positions")],
}


def _case_id(f: dataclasses.Field, label: str) -> str:
    return f"{f.name}-{label.replace(' ', '_')}"


RUN_PARAM_CASES = [pytest.param(f, value, id=_case_id(f, label))
                   for f in RunConfig.fields_declared() for label, value in bad_values(f)]


@pytest.mark.parametrize("field, value", RUN_PARAM_CASES)
def test_run_parameter_refused_naming_it_and_the_expectation(field: dataclasses.Field, value: Any) -> None:
    """Each field, each kind of bad value (wrong type, NaN, +-Inf, below its minimum, not one of
    its choices, null): refused by RunConfig (the YAML path: from_mapping) naming it."""
    with pytest.raises(ParameterError) as err:
        RunConfig.from_mapping({field.name: value})
    text = str(err.value)
    assert field.name in text and "expected" in text, text


@pytest.mark.parametrize("name, value, words", [
    pytest.param(name, value, words, id=f"{name}-{i}")
    for name, cases in NESTED_BAD.items() for i, (value, words) in enumerate(cases)])
def test_nested_settings_refused_with_the_nearest_key(name: str, value: Any, words: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(words)):
        RunConfig.from_mapping({name: value})


def test_every_declared_parameter_has_bad_values_and_a_row_in_the_doc() -> None:
    doc = DOC.read_text(encoding="utf-8")
    for f in RunConfig.fields_declared():
        assert bad_values(f), f.name
        assert f"| `{f.name}` |" in doc, f"docs/bad-input.md has no row for run parameter {f.name!r}"


@pytest.mark.parametrize("changes, words", [
    ({"min_air_gap": 0.012}, ["min_air_gap", "nominal_air_gap", "expected less"]),
    ({"duration": 4e-4}, ["duration", "at least one control period"]),
    ({"scenario": "crossing"}, ["crossing", "rigid", "expected"]),
    ({"guideway": "two_span", "spans": 3}, ["spans = 3", "expected an even number"]),
    ({"design": "passive_adjustment", "vehicle": "table1"}, ["passive_adjustment", "expected vehicle = table2"]),
])
def test_inconsistent_settings_refused(changes: dict, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        RunConfig(**changes)
    assert all(w in str(err.value) for w in words), str(err.value)


CLI_CASES = [
    (["--control-rate", "0"], ["control_rate", "expected a value > 0"]),
    (["--control-rate", "fast"], ["--control-rate", "expected a number [Hz]"]),
    (["--primary-gain", "nan"], ["primary_gain", "expected a finite number"]),
    (["--duration", "inf"], ["duration", "expected a finite number"]),
    (["--speed=-inf"], ["speed", "expected a finite number"]),
    (["--substeps", "1.5"], ["--substeps", "expected an integer"]),
    (["--seed", "-1"], ["seed", "expected a value >= 0"]),
    (["--cars", "0"], ["cars", "expected a value >= 1"]),
    (["--design", "bogus"], ["--design", "invalid choice", "tr06_passive"]),
    (["--sensor-noise", "nan"], ["sensors.", "expected a finite number"]),
    (["--scenario", "ramp"], ["scenario", "ramp", "expected one of"]),
    (["--scenario", ","], ["--scenario", "expected at least one scenario"]),
    (["--primary-gain", "1e12"], ["primary_gain", "unstable", "|z|", "allow_unstable"]),
]


@pytest.mark.parametrize("argv, words", CLI_CASES, ids=[" ".join(a) for a, _ in CLI_CASES])
def test_cli_flags_refused_with_exit_2(argv: list[str], words: list[str], capsys, tmp_path: Path) -> None:
    code, err = run_script("simulate", argv + ["--out", str(tmp_path)], capsys)
    assert code == 2, err
    assert all(w in err for w in words), err
    assert "Traceback" not in err and not any(tmp_path.iterdir())   # refused before anything is written


def test_cli_bad_input_exit_code_2_in_a_real_process(tmp_path: Path) -> None:
    """The real exit code and stderr (no traceback) of a child process."""
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "simulate.py"), "--primary-gain", "nan",
                        "--out", str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "primary_gain = nan: expected a finite number" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not any(tmp_path.iterdir())


def test_run_graph_refuses_like_simulate(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("design: [active_primary\n")
    code, err = run_script("run_graph", ["--config", str(bad), "--out", str(tmp_path / "runs")], capsys)
    assert code == 2 and "bad.yaml: not valid YAML (line 2" in err, err
    code, err = run_script("run_graph", ["--primary-gain", "1e12", "--out", str(tmp_path / "runs")], capsys)
    assert code == 2 and "the closed loop is unstable" in err, err
    assert not (tmp_path / "runs").exists()


def test_a_flag_can_correct_what_the_file_sets(tmp_path: Path) -> None:
    """The file and the flags are checked together: --allow-unstable for a file's gain, a
    flag's rate for a file's unstable one; a bad value from the file names the file."""
    import argparse

    from maglev_bringup.cli import add_run_arguments, configs_from_args

    p = argparse.ArgumentParser()
    add_run_arguments(p)
    cfg = tmp_path / "run.yaml"
    cfg.write_text("primary_gain: 1.0e12\nscenario: step\n")
    with pytest.raises(ParameterError, match="unstable"):
        configs_from_args(p.parse_args(["--config", str(cfg)]))
    assert configs_from_args(p.parse_args(["--config", str(cfg), "--allow-unstable"]))[0].allow_unstable
    cfg.write_text("mode: realtime\ncontrol_rate: 50\nscenario: step\n")
    assert configs_from_args(p.parse_args(["--config", str(cfg), "--control-rate", "1000"]))[0].control_rate == 1000
    cfg.write_text("seed: -3\nscenario: step\n")
    with pytest.raises(ParameterError, match=r"run\.yaml: seed = -3: expected a value >= 0"):
        configs_from_args(p.parse_args(["--config", str(cfg)]))
    with pytest.raises(ParameterError, match=r"^seed = -4"):          # the flag's value: no file named
        configs_from_args(p.parse_args(["--config", str(cfg), "--seed", "-4"]))


# ------------------------------------------------------------------ non-physical vehicles
@pytest.mark.parametrize("changes, words", [
    ({"primary_mass": 0.0}, "primary_mass = 0.0: expected a finite value > 0"),
    ({"primary_mass": -3.2e4}, "primary_mass = -32000.0: expected a finite value > 0"),
    ({"secondary_mass": 0.0}, "secondary_mass = 0.0: expected a finite value > 0"),
    ({"secondary_mass": -1.0}, "secondary_mass"),
    ({"primary_stiffness": -6.18e7}, "primary_stiffness = -61800000.0: expected a finite value > 0"),
    ({"secondary_stiffness": 0.0}, "secondary_stiffness = 0.0: expected a finite value > 0"),
    ({"primary_damping": -1.0}, "primary_damping = -1.0: expected a finite value >= 0"),
    ({"secondary_damping": -8.8e4}, "secondary_damping = -88000.0: expected a finite value >= 0"),
    ({"primary_mass": NAN}, "primary_mass = nan"),
    ({"secondary_stiffness": INF}, "secondary_stiffness = inf"),
    ({"primary_mass": "heavy"}, "primary_mass = 'heavy': expected a number"),
])
@pytest.mark.parametrize("vehicle", ["table2", "table1"])
def test_non_physical_vehicle_refused(changes: dict, words: str, vehicle: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(words)):
        RunConfig(vehicle=vehicle, vehicle_parameters=changes)


def test_non_physical_vehicle_from_yaml_exit_2(tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "run.yaml"
    cfg.write_text("vehicle_parameters:\n  primary_mass: -1.0\n")
    code, err = run_script("simulate", ["--config", str(cfg), "--out", str(tmp_path / "runs")], capsys)
    assert code == 2 and "primary_mass = -1.0: expected a finite value > 0" in err, err


# ------------------------------------------------------------------ unstable design or gain
@pytest.mark.parametrize("changes, words", [
    ({"primary_gain": 1e12}, ["primary_gain = 1e+12 N/m", "|z| = 11.4", "primary_gain below about"]),
    ({"skyhook_damping": 1e8}, ["skyhook_damping = 1e+08 N s/m", "sampled-data pole", "skyhook_damping below"]),
    ({"mode": "realtime", "control_rate": 50.0}, ["control_rate = 50 Hz, mode = 'realtime'", "10.1"]),
    ({"primary_gain": 3e9, "sensors": {"delay_steps": 3}}, ["sensors.delay_steps = 3", "primary_gain"]),
    ({"primary_gain": 2e10, "integrator": "trapezoidal"}, ["primary_gain = 2e+10"]),
])
def test_unstable_loop_refused_up_front_with_its_poles(changes: dict, words: list[str]) -> None:
    with pytest.raises(ParameterError) as err:
        RunConfig(**changes)
    text = str(err.value)
    assert "the closed loop is unstable" in text and "allow_unstable: true" in text, text
    assert all(w in text for w in words), text
    cfg = RunConfig(**changes, allow_unstable=True)          # the override: accepted as asked
    assert not loop_poles(cfg).stable


@pytest.mark.parametrize("design", ["tr06_passive", "passive_adjustment", "active_primary",
                                    "active_primary_semiactive_secondary"])
@pytest.mark.parametrize("rate, mode", [(100.0, "lockstep"), (1000.0, "lockstep"), (5000.0, "lockstep"),
                                        (200.0, "realtime"), (1000.0, "realtime")])
def test_the_study_designs_pass_the_check(design: str, rate: float, mode: str) -> None:
    assert loop_poles(RunConfig(design=design, control_rate=rate, mode=mode)).stable


def test_the_check_agrees_with_the_loop_itself() -> None:
    """Below the boundary the check finds (about 9.8e9 N/m at 1 kHz) the numeric loop stays
    bounded; above it, run with allow_unstable, it grows period by period."""
    from maglev_numeric.simulate import simulate

    def y_p(gain: float) -> np.ndarray:
        cfg = RunConfig(primary_gain=gain, duration=0.6, allow_unstable=True)
        with np.errstate(all="ignore"):
            state = simulate(cfg).state["primary_displacement"]
        return np.abs(np.asarray(state, float).reshape(len(state), -1)[:, 0])

    assert loop_poles(RunConfig(primary_gain=8e9)).stable
    stable = y_p(8e9)
    assert np.max(stable[-100:]) < 2e-3          # settles on the 1 mm step
    with pytest.raises(ParameterError):
        RunConfig(primary_gain=1.3e10)
    grown = y_p(1.3e10)
    assert np.nanmax(grown) > 5e-3 or not np.isfinite(grown).all()   # 5x the step: diverging


def test_allow_unstable_is_a_flag(capsys) -> None:
    from maglev_bringup.cli import add_run_arguments, configs_from_args
    import argparse

    p = argparse.ArgumentParser()
    add_run_arguments(p)
    with pytest.raises(ParameterError, match="unstable"):
        configs_from_args(p.parse_args(["--primary-gain", "1e12", "--scenario", "step"]))
    (cfg,) = configs_from_args(p.parse_args(["--primary-gain", "1e12", "--scenario", "step", "--allow-unstable"]))
    assert cfg.allow_unstable and cfg.primary_gain == 1e12


# ------------------------------------------------------------------ M x N consist
@pytest.mark.parametrize("changes, words", [
    ({"magnets_per_car": 4, "magnet_positions": [1.0, 2.0, 3.0]}, "magnet_positions has 3 value(s) but "
                                                                   "magnets_per_car = 4"),
    ({"magnets_per_car": 2, "magnet_positions": [1.0, 30.0]}, "expected values in [0, car_length = 25.0]"),
    ({"magnets_per_car": 2, "magnet_positions": [-1.0, 3.0]}, "expected values in [0, car_length"),
    ({"cars": 2, "magnets_per_car": 2, "magnet_positions": [1.0, INF]}, "magnet_positions"),
    ({"car_length": 0.0}, "car_length = 0.0: expected a value > 0.0"),
])
def test_consist_arrays_that_disagree_are_refused(changes: dict, words: str) -> None:
    with pytest.raises(ParameterError, match=re.escape(words)):
        RunConfig(**changes)


# ------------------------------------------------------------------ YAML run configs
@pytest.mark.parametrize("text, words", [
    ("design: [active_primary\n", ["not valid YAML (line 2, column 1)"]),
    ("design: tr06_passive\n  duration: 3\n", ["not valid YAML (line 2"]),
    ("durration: 3\n", ["unknown key 'durration'", "did you mean 'duration'"]),
    ("primary_actuator:\n  modle: electrohydraulic\n", ["primary_actuator: unknown key 'modle'",
                                                         "did you mean 'model'"]),
    ("duration: 3\nseed: 1\nduration: 4\n", ["key 'duration' appears twice (lines 1 and 3)"]),
    ("- design: tr06_passive\n", ["expected a YAML mapping of run settings", "got list"]),
    ("just text\n", ["expected a YAML mapping of run settings", "got str"]),
    ("duration: 3s\n", ["duration = '3s': expected a number [s]"]),
    ("seed:\n", ["seed = null: expected an integer"]),
    ("primary_gain: .nan\n", ["primary_gain = nan: expected a finite number"]),
])
def test_malformed_yaml_and_unknown_keys_exit_2(text: str, words: list[str], tmp_path: Path, capsys) -> None:
    cfg = tmp_path / "run.yaml"
    cfg.write_text(text, encoding="utf-8")
    code, err = run_script("simulate", ["--config", str(cfg), "--out", str(tmp_path / "runs")], capsys)
    assert code == 2, err
    assert "run.yaml" in err and all(w in err for w in words), err
    assert not (tmp_path / "runs").exists()


def test_unreadable_config_files(tmp_path: Path) -> None:
    binary = tmp_path / "run.yaml"
    binary.write_bytes(b"\xff\xfe\x00design")
    with pytest.raises(ParameterError, match=r"run\.yaml: not a text file .*expected a YAML mapping"):
        read_yaml_mapping(binary)
    with pytest.raises(ParameterError, match=r"missing\.yaml: cannot read the run config: No such file"):
        read_yaml_mapping(tmp_path / "missing.yaml")
    with pytest.raises(ParameterError, match="cannot read the run config: Is a directory"):
        read_yaml_mapping(tmp_path)


def test_yaml_numbers_as_people_write_them(tmp_path: Path) -> None:
    """``1e-3`` (YAML 1.1 would read a string), ``5`` for a float; an empty file is the defaults."""
    cfg = tmp_path / "run.yaml"
    cfg.write_text("duration: 5e-1\nprimary_gain: 2.7E+8\nspeed: 80\n")
    c = RunConfig.load(cfg)
    assert (c.duration, c.primary_gain, c.speed) == (0.5, 2.7e8, 80.0)
    cfg.write_text("")
    assert RunConfig.load(cfg) == RunConfig()


# ------------------------------------------------------------------ ROS parameter files
def test_node_parameter_files_name_only_declared_parameters(ros_domain: int) -> None:
    """What node_parameters() writes (params.yaml) is declared by every node: the nodes'
    refusal of undeclared names below never fires on a run's own parameter file."""
    from maglev_bringup.graph_config import NODE_NAMES
    from maglev_control.primary_controller_node import PrimaryControllerNode
    from maglev_control.secondary_controller_node import SecondaryControllerNode
    from maglev_sim.plant_node import PlantNode
    from node_harness import RosSession

    def flat(d: dict, prefix: str = "") -> Iterator[str]:
        for k, v in d.items():
            yield from flat(v, f"{prefix}{k}.") if isinstance(v, dict) else [prefix + k]

    with RosSession():
        declared = {}
        for key, cls in (("plant", PlantNode), ("primary", PrimaryControllerNode),
                         ("secondary", SecondaryControllerNode)):
            node = cls()
            declared[key] = set(node._parameters)
            node.destroy_node()
    for cfg in (RunConfig(), RunConfig(cars=2, magnets_per_car=3, vehicle="table1", mode="realtime"),
                RunConfig(guideway="single_span", scenario="crossing", spans=1)):
        params = node_parameters(cfg, bag_path="/x/bag", summary_path="/x/s.json")
        for key in declared:
            names = set(flat(params[NODE_NAMES[key]]["ros__parameters"]))
            assert names <= declared[key], (key, sorted(names - declared[key]))
        assert set(params[NODE_NAMES["recorder"]]["ros__parameters"]) <= {"bag_path", "executor", "flush_period",
                                                                           "drain_timeout", "exit_on_run_finished",
                                                                           "bag_layout", "max_bag_size",
                                                                           "max_bag_duration", "min_free_disk_mb"}


def test_undeclared_ros_parameter_stops_the_node_with_exit_2(ros_domain: int, tmp_path: Path) -> None:
    """rclpy ignores a parameter a node does not declare; ours refuse it, naming the nearest."""
    from maglev_bringup.graph_config import NODE_NAMES
    from node_harness import node_command, run_all

    params = node_parameters(RunConfig(duration=0.01), bag_path=str(tmp_path / "bag"), expect_recorder=False)
    params[NODE_NAMES["plant"]]["ros__parameters"]["duraton"] = 5.0           # a typo in a parameter file
    params_file = tmp_path / "params.yaml"
    params_file.write_text(yaml.safe_dump(params))
    cases = {
        "plant params file": ([sys.executable, "-m", "maglev_sim.plant_node", "--ros-args", "--params-file",
                               str(params_file)], ["'duraton'", "did you mean 'duration'", "maglev_plant"]),
        "primary -p": (node_command("maglev_control.primary_controller_node", {"gian": 1.0}),
                       ["'gian'", "did you mean 'gain'"]),
    }
    results = run_all({k: cmd for k, (cmd, _) in cases.items()}, timeout=60)
    for key, (_, words) in cases.items():
        r = results[key]
        assert r.returncode == 2, (key, r.returncode, r.stderr[-2000:])
        assert all(w in r.stderr for w in words) and "invalid parameter" in r.stderr, (key, r.stderr[-2000:])


def test_undeclared_ros_parameter_refused_by_every_node(ros_domain: int, tmp_path: Path) -> None:
    """The same check in-process for the other nodes (the exit-code path is shown above)."""
    from maglev_control.secondary_controller_node import SecondaryControllerNode
    from maglev_sim.recorder_node import RecorderNode
    from node_harness import parameter_error

    assert "did you mean 'skyhook_damping'" in parameter_error(SecondaryControllerNode, {"skyhook_dampng": 1.0})
    text = parameter_error(RecorderNode, {"bag_path": str(tmp_path / "b"), "flush_perod": 0.5})
    assert "did you mean 'flush_period'" in text, text
    assert not (tmp_path / "b").exists()          # refused before the bag was created


# ------------------------------------------------------------------ messages through real nodes
def test_duplicate_and_past_commands_never_change_a_step(ros_domain: int, tmp_path: Path) -> None:
    """Through a real plant node: a command repeated for the same step, and commands for
    steps already done (from the past), are counted stale or taken once; the forces applied
    are those of the valid commands only. (Wrong length, NaN/Inf and future steps:
    tests/test_plant_node.py::test_malformed_commands_are_rejected_counted_and_the_run_goes_on.)"""
    import json

    from maglev_sim import topics
    from maglev_sim.plant_node import PlantNode
    from node_harness import FakeControllers, RosSession, zero_answer

    P, S = topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND

    def answer(msg):
        k = int(msg.step)
        if k == 10:
            return [(P, k, [0.0]), (P, k, [0.0]), (S, k, [0.0]), (S, k, [0.0])]     # sent twice
        if k == 20:
            return [(P, k - 3, [7.0e3]), (S, k - 20, [7.0e3]), (P, k, [0.0]), (S, k, [0.0])]   # from the past
        return zero_answer(msg)

    n = 40
    params = {"required_sensor_subscribers": 1, "required_subscribers_all_topics": 0, "startup_timeout": 20.0,
              "summary_path": str(tmp_path / "summary.json"), "executor": "single", "duration": n * 1e-3,
              "command_timeout": 0.5}
    with RosSession(params) as s:
        plant = PlantNode()
        probe = FakeControllers(answer)
        states = probe.listen_rows(topics.STATE)
        s.add(probe)
        s.add(plant)
        assert s.spin_until(plant.done.done, timeout=30.0)
        assert plant.done.result() == 0
        s.spin_until(lambda: len(states) >= n, timeout=10.0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["steps"] == n and summary["exit_code"] == 0
    for name in ("primary", "secondary"):
        c = summary["commands"][name]
        assert c["accepted"] == n and c["rejected"] == 0 and c["fallback_steps"] == 0, (name, c)
        assert c["stale"] >= 1, (name, c)            # the command from the past (and a late duplicate)
    assert all(list(m.primary_force) == [0.0] and list(m.secondary_force) == [0.0] for m in states)


def test_duplicate_and_past_sensor_samples_are_answered_once(ros_domain: int) -> None:
    """Through a real primary controller node: a sensor sample repeated, or one from the past,
    gets no second answer and does not advance the filter. (Wrong length, NaN/Inf samples:
    tests/test_primary_controller_node.py::test_unusable_samples_get_no_command_but_an_event.)"""
    from maglev_control.controller_setup import make_primary
    from maglev_control.primary_controller_node import PrimaryControllerNode
    from maglev_msgs.msg import ActuatorCommand, SuspensionSensors
    from maglev_sim import topics
    from node_harness import Probe, RosSession, sensors

    g0, T = 0.010, 1e-3
    gap = {k: g0 + (1e-3 if k >= 2 else 0.0) for k in range(6)}
    order = [0, 1, 2, 2, 1, 3, 3, 4, 5]          # duplicates of 2 and 3, step 1 again (past)
    with RosSession() as s:
        node = s.add(PrimaryControllerNode())
        probe = s.add(Probe())
        pub = probe.publisher(topics.SENSORS, SuspensionSensors)
        cmds = probe.listen(topics.PRIMARY_COMMAND, ActuatorCommand)
        assert s.spin_until(lambda: probe.matched(pubs=[topics.SENSORS], subs=[topics.PRIMARY_COMMAND])
                            and node.pub.get_subscription_count() >= 1, timeout=20.0)
        for k in order:
            pub.publish(sensors(k, k * T, [gap[k]], [0.0], [0.0], [0.0]))
        assert s.spin_until(lambda: len(cmds) >= 6, timeout=20.0)
        s.spin_for(0.2)
    assert [c.step for c in cmds] == [0, 1, 2, 3, 4, 5]
    ref = make_primary({})
    want = [ref.answer(sensors(k, k * T, [gap[k]], [0.0], [0.0], [0.0]))[0] for k in range(6)]
    np.testing.assert_allclose([c.force[0] for c in cmds], want, rtol=1e-12)


def test_a_conflicting_duplicate_command_does_not_replace_the_first() -> None:
    from maglev_sim.command_gate import CommandChannel

    ch = CommandChannel("primary", n=1)
    assert ch.offer(5, [1.0], 5, 0.0) is None
    ch.offer(5, [9.0], 5, 0.0)
    force, *_ = ch.take(5)
    assert list(force) == [1.0] and ch.counters.duplicates == 1


# ------------------------------------------------------------------ bag files
def _synthetic_bag(directory: Path, compress: bool, n: int = 3000) -> Path:
    from maglev_analysis.bag_writer import default_run_config, write_synthetic_run

    rng = np.random.default_rng(5)
    signals = {k: rng.standard_normal(n) for k in ("y_i", "v_i", "y_p", "v_p", "y_s", "v_s", "a_p", "a_s",
                                                     "f_p", "f_s")}
    return write_synthetic_run(directory, default_run_config(), np.arange(n) * 1e-3, signals, compress=compress)


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of every top-level Chunk record."""
    pos, out = 8, []
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            out.append((pos, length))
        pos += 9 + length
    return out


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd"])
def test_corrupt_chunk_keeps_every_other_message(tmp_path: Path, compress: bool) -> None:
    from maglev_analysis import read_bag

    mcap = next(_synthetic_bag(tmp_path / "bag", compress).glob("*.mcap"))
    data = mcap.read_bytes()
    full = read_bag(mcap)
    (p0, l0), (p1, _) = _chunks(data)[:2]
    bad = bytearray(data)
    if compress:        # the chunk's compressed stream no longer decompresses
        (n,) = struct.unpack_from("<I", bad, p0 + 9 + 28)
        start = p0 + 9 + 32 + n + 8
        bad[start: start + 16] = b"\xff" * 16
    else:               # 4 KiB of zeros across message records in the middle of the chunk
        mid = p0 + 9 + l0 // 2
        bad[mid: mid + 4096] = bytes(4096)
    f = tmp_path / "corrupt.mcap"
    f.write_bytes(bytes(bad))
    bag = read_bag(f)
    assert not bag.complete
    assert any("chunk at byte 43" in w and str(f) in w for w in bag.warnings), bag.warnings
    sensors, ref = bag.topics["/maglev/sensors"], full.topics["/maglev/sensors"]
    assert 0 < len(sensors) < len(ref)
    # what is kept is exactly what was written: a subset of the steps, values intact
    keep = np.isin(ref["step"], sensors["step"])
    assert keep.sum() == len(sensors)
    np.testing.assert_array_equal(sensors["air_gap"], ref["air_gap"][keep])
    if compress:        # the first chunk is lost as a whole, every later one is complete: a suffix
        assert np.array_equal(sensors["step"], ref["step"][-len(sensors):])
    else:               # only the records the zeros hit are lost
        assert len(sensors) >= len(ref) - 30


def test_bag_of_another_message_type_exit_2(tmp_path: Path, capsys) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from maglev_analysis import BagError, read_bag
    from maglev_analysis.bag_reader import raw_messages

    store = get_typestore(Stores.ROS2_HUMBLE)
    bag = tmp_path / "other_type"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/maglev/sensors", "std_msgs/msg/String", typestore=store)
        for i in range(5):
            w.write(c, i, store.serialize_cdr(store.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
    words = "topic /maglev/sensors has type std_msgs/msg/String, expected maglev_msgs/msg/SuspensionSensors"
    with pytest.raises(BagError, match=re.escape(words)):
        read_bag(bag)
    with pytest.raises(BagError, match=re.escape(words)):      # replay never republishes foreign bytes
        raw_messages(bag)
    code, err = run_script("analyze_bag", [str(bag), "--out", str(tmp_path / "a")], capsys)
    assert code == 2 and words in err, err
    code, err = run_script("replay_bag", [str(bag), "--fast"], capsys)
    assert code == 2 and words in err, err


@pytest.mark.parametrize("name, make, words", [
    ("empty.mcap", lambda p: p.write_bytes(b""), "not an MCAP file (expected the MCAP magic"),
    ("magic_only.mcap", lambda p: p.write_bytes(b"\x89MCAP0\r\n"), "cut short after 8 bytes"),
    ("notes.mcap", lambda p: p.write_text("hello\n"), "not an MCAP file"),
    ("empty_dir", lambda p: p.mkdir(), "no .mcap file in the directory"),
    ("empty_meta", lambda p: (p.mkdir(), (p / "metadata.yaml").write_text("")), "not a rosbag2 metadata file"),
    ("missing", lambda p: None, "no such file or directory"),
])
@pytest.mark.parametrize("script", ["analyze_bag", "replay_bag", "view_bag"])
def test_empty_and_foreign_bags_exit_2(tmp_path: Path, capsys, name: str, make, words: str, script: str) -> None:
    target = tmp_path / name
    make(target)
    extra = {"replay_bag": ["--fast"], "view_bag": ["--port", "0"]}.get(script, [])
    if script == "view_bag" and name == "magic_only.mcap":
        words = "no CDR messages in this bag"     # its reader scans records; nothing to serve
    code, err = run_script(script, [str(target)] + extra, capsys)
    assert code == 2 and name in err and words in err and "Traceback" not in err, err


# ------------------------------------------------------------------ output directory and disk
def _simulate_argv(out: Path, duration: float = 0.05) -> list[str]:
    return ["--scenario", "step", "--duration", str(duration), "--no-report", "--out", str(out)]


def test_output_directory_not_writable_at_start_exit_2(tmp_path: Path, capsys) -> None:
    afile = tmp_path / "a_file"
    afile.write_text("x")
    code, err = run_script("simulate", _simulate_argv(afile), capsys)
    assert code == 2 and f"--out {afile}" in err and "expected a writable directory" in err, err
    with tmpfs(tmp_path / "ro", "1m", read_only=True) as ro:
        code, err = run_script("simulate", _simulate_argv(ro / "runs"), capsys)
    assert code == 2 and "Read-only file system" in err and "expected a writable directory" in err, err


def test_full_disk_at_start_exit_2(tmp_path: Path, capsys) -> None:
    with tmpfs(tmp_path / "full", "256k") as full:
        with open(full / "filler", "wb") as fh:
            try:
                while True:
                    fh.write(b"\0" * 65536)
                    fh.flush()
            except OSError:
                pass
        code, err = run_script("simulate", _simulate_argv(full), capsys)
        leftovers = [p.name for p in full.iterdir()]
    assert code == 2 and "No space left on device" in err and "expected a writable directory with free space" in err
    assert leftovers == ["filler"]               # no half-made run directory left behind


def test_full_disk_mid_run_stops_and_keeps_the_bag_readable(tmp_path: Path, capsys) -> None:
    from maglev_analysis import read_bag

    with tmpfs(tmp_path / "small", "1536k") as small:   # the disk guard off: a disk that fills anyway
        code, err = run_script("simulate", [*_simulate_argv(small, duration=4.0), "--min-free-disk-mb", "0"], capsys)
        assert code == 1, err
        assert "run failed: cannot write" in err and "No space left on device" in err, err
        (run_dir,) = small.glob("*/step")
        bag = read_bag(run_dir / "bag")
    assert not bag.complete and bag.warnings
    steps = bag.topics["/maglev/sensors"]["step"]
    assert len(steps) > 100 and np.array_equal(steps, np.arange(len(steps)))    # a complete prefix


def test_full_disk_in_the_recorder_node_stops_it_and_keeps_the_bag(ros_domain: int, tmp_path: Path) -> None:
    """The graph's recorder on a full disk: a clear message, exit 1 (run_graph then stops the run,
    'node recorder exited with code 1 during the run'), everything it flushed stays readable."""
    from maglev_analysis import read_bag
    from maglev_msgs.msg import SuspensionSensors
    from maglev_sim import topics
    from node_harness import NodeProcess, Probe, RosSession, sensors

    with tmpfs(tmp_path / "small", "1m") as small:
        bag_path = small / "bag"
        with NodeProcess("maglev_sim.recorder_node", {"bag_path": str(bag_path), "flush_period": 0.2},
                         tmp_path) as rec:
            with RosSession() as s:
                probe = s.add(Probe())
                pub = probe.publisher(topics.SENSORS, SuspensionSensors)
                assert s.spin_until(lambda: pub.get_subscription_count() >= 1, timeout=20.0)
                big = [0.01] * 5000                  # 120 kB a message: the 1 MB disk fills in a few
                k, t0 = 0, time.monotonic()
                while rec.poll() is None and time.monotonic() - t0 < 20.0:
                    pub.publish(sensors(k, k * 1e-3, big, big, [0.0], big))
                    k += 1
                    s.spin_for(0.01)
            code = rec.wait(timeout=20.0)
            err = rec.stderr()
        bag = read_bag(bag_path)
    assert code == 1, err[-2000:]
    assert f"cannot write {bag_path}" in err and "No space left on device" in err, err[-2000:]
    steps = bag.topics["/maglev/sensors"]["step"]
    assert len(steps) >= 1 and np.array_equal(steps, np.arange(len(steps))) and not bag.complete


def test_a_second_run_into_the_same_output_directory_overwrites_nothing(tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs"
    assert run_script("simulate", _simulate_argv(out), capsys)[0] == 0
    (first,) = out.iterdir()
    before = _digest(first)
    assert run_script("simulate", _simulate_argv(out), capsys)[0] == 0
    assert len(list(out.iterdir())) == 2 and _digest(first) == before


def test_run_directories_are_claimed_exclusively(tmp_path: Path) -> None:
    """Eight runs started in the same second by different threads get eight directories."""
    got: list[Path] = []
    threads = [threading.Thread(target=lambda: got.append(claim_run_root(tmp_path, "20260101-000000-x")))
               for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(got)) == 8 and all(p.is_dir() for p in got)


def test_simulate_run_into_a_used_run_directory_refuses_before_writing(tmp_path: Path) -> None:
    from maglev_numeric.simulate import simulate_run

    run_dir = tmp_path / "run"
    simulate_run(RunConfig(duration=0.01), run_dir)
    before = _digest(run_dir)
    with pytest.raises(Exception, match="holds an earlier run already: not overwriting"):
        simulate_run(RunConfig(duration=0.02, design="tr06_passive"), run_dir)
    assert _digest(run_dir) == before


# ------------------------------------------------------------------ the doc's references
def test_every_test_the_doc_names_exists() -> None:
    doc = DOC.read_text(encoding="utf-8")
    refs = set(re.findall(r"(tests/test_\w+\.py)::(\w+)", doc))
    assert len(refs) > 20
    for path, name in refs:
        text = (ROOT / path).read_text(encoding="utf-8")
        assert re.search(rf"^def {name}\(", text, re.M), f"{path}::{name} named in docs/bad-input.md is missing"


# ------------------------------------------------------------------ the generated rows
def run_parameter_rows() -> list[str]:
    """The doc's run-parameter rows, from the declarations (``python tests/test_bad_input.py``)."""
    rows = []
    for f in RunConfig.fields_declared():
        m = f.metadata
        rng = ""
        if m["minimum"] is not None:
            rng = f", {'>' if m['exclusive'] else '>='} {m['minimum']:g}"
        if m["choices"] is not None:
            rng = f", one of {', '.join(map(str, m['choices']))}"
        unit = f" [{m['unit']}]" if m["unit"] else ""
        cases = dict(bad_values(f))
        values = ", ".join(_show(v) for v in cases.values())
        label = next(k for k in ("not a choice", "at exclusive minimum", "below minimum", "nan", *cases) if k in cases)
        try:
            RunConfig.from_mapping({f.name: cases[label]})
            example = ""
        except ParameterError as err:
            example = str(err).replace("|", "\\|")
        rows.append(f"| `{f.name}` | {KIND_NAMES.get(m['kind'], m['kind'].__name__)}{unit}{rng}; tried: {values} | "
                    f"refused: ParameterError, exit 2, e.g. `{example}` | "
                    f"tests/test_bad_input.py::test_run_parameter_refused_naming_it_and_the_expectation |")
    return rows


def _show(v: Any) -> str:
    if isinstance(v, float) and not math.isfinite(v):
        return "NaN" if math.isnan(v) else ("+Inf" if v > 0 else "-Inf")
    if v is None:
        return "null"
    return f"`{v!r}`".replace("|", "\\|")


if __name__ == "__main__":
    print("\n".join(run_parameter_rows()))

"""Issue 19's run-input defects, each held by a test: refused up front (exit 2, the message
naming the input and what was expected, nothing written), or handled as documented.

Real inputs: command lines through the scripts' ``main(argv)`` in this process, real YAML
files; the real-time check times the real plant.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from maglev_bringup.graph_config import RunConfig
from maglev_bringup.run_checks import check_memory, check_realtime_fits, estimate_memory
from maglev_sim.parameters import ParameterError
from script_runner import run_script as run






def refused(name: str, argv: list[str], capsys, tmp_path: Path, *words: str) -> str:
    out = tmp_path / "runs"
    code, err = run(name, [*argv, "--out", str(out)], capsys)
    assert code == 2, err
    assert not out.exists(), "nothing may be written before a refusal"
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    return err


# ------------------------------------------------------------------ 3: what a run must hold in memory
@pytest.mark.parametrize("argv, words", [
    (["--duration", "1e308"], ["inf steps", "expected a run of at most"]),
    (["--duration", "1e9"], ["would hold about", "TiB", "available"]),
    (["--control-rate", "1e12"], ["would hold about", "available"]),
    (["--scenario", "crossing", "--guideway", "single_span", "--speed", "1e-6"], ["would hold about"]),
    (["--scenario", "roughness", "--duration", "1e7"], ["the roughness profile"]),
])
@pytest.mark.parametrize("script", ["simulate", "run_graph"])
def test_runs_that_cannot_fit_in_memory_are_refused_before_anything_is_written(
        script: str, argv: list[str], words: list[str], capsys, tmp_path: Path) -> None:
    if "--scenario" not in argv:
        argv = [*argv, "--scenario", "step"]
    if script == "run_graph" and "the roughness profile" not in words and "inf steps" not in words:
        # the graph keeps nothing per step in memory (bounded histograms): what cannot fit is its bag
        words = ["would write about", "to its bag", "free on the disk of"]
    refused(script, argv, capsys, tmp_path, *words)


def test_the_bag_estimate_grows_with_the_steps_and_the_consist() -> None:
    from maglev_bringup.run_checks import check_disk, estimate_recording
    one = estimate_recording(RunConfig(scenario="step", duration=10.0))
    assert one == pytest.approx(10_000 * (8.0 * 20 + 300.0))       # 1 x 1: 20 values a step
    assert estimate_recording(RunConfig(scenario="step", duration=10.0, record=False)) == 0.0
    big = estimate_recording(RunConfig(scenario="step", duration=10.0, cars=2, magnets_per_car=4))
    assert big == pytest.approx(10_000 * (8.0 * (13 * 8 + 6 + 4) + 300.0))
    check_disk(RunConfig(scenario="step", duration=10.0), Path("."), free=1e9)
    with pytest.raises(ParameterError, match="would write about"):
        check_disk(RunConfig(scenario="step", duration=3600.0), Path("."), free=1e9)


def test_the_estimate_grows_with_the_steps_and_a_long_bounded_run_is_not_refused() -> None:
    hour = RunConfig(scenario="step", duration=3600.0)
    assert estimate_memory(hour, "graph").total == 0.0       # the graph keeps nothing per step (histograms)
    check_memory(hour, "graph", available=100e6)
    rough = RunConfig(scenario="roughness", duration=3600.0)   # the profile: t, y, dy per 0.1 ms and FFT work
    delays = rough.consist().magnet_offsets.max() / rough.vehicle_speed()
    assert estimate_memory(rough, "graph").total == pytest.approx(72.0 * (3600.0 + 1e-3 + delays) / 1e-4)
    check_memory(rough, "graph", available=8e9)              # an hour at 1 kHz fits a machine with 8 GB free
    with pytest.raises(ParameterError, match="the roughness profile"):
        check_memory(rough, "graph", available=1e9)
    numeric = estimate_memory(RunConfig(scenario="step", duration=10.0), "simulate").total
    assert numeric == pytest.approx(8.0 * (11 + 3 + 4) * 10_000)   # the state and sensor arrays of 10,000 steps


# ------------------------------------------------------------------ 4: the limit curve, checked up front
@pytest.mark.parametrize("scenario", ["step", "roughness"])
def test_a_missing_or_bad_limit_curve_is_refused_before_the_run(scenario: str, capsys, tmp_path: Path) -> None:
    refused("simulate", ["--scenario", scenario, "--limit-curve", str(tmp_path / "nope.yaml")], capsys, tmp_path,
            "--limit-curve", "nope.yaml", "cannot read it")
    bad = tmp_path / "bad.csv"
    bad.write_text("frequency_hz, psd\n1.0, 1e-3\nfast, 2\n")
    refused("simulate", ["--scenario", scenario, "--limit-curve", str(bad)], capsys, tmp_path,
            "bad.csv", "not a limit curve")


# ------------------------------------------------------------------ 5: an alias bomb, and long values
def test_a_yaml_alias_bomb_is_refused_without_expanding_it(capsys, tmp_path: Path) -> None:
    lines = ["a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for prev, name in zip("abcdefgh", "bcdefghi"):
        lines.append(f"{name}: &{name} [" + ", ".join([f"*{prev}"] * 9) + "]")
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("\n".join(lines[:-1]) + "\nfaults: [" + ", ".join(["*h"] * 9) + "]\n")
    err = refused("simulate", ["--config", str(bomb)], capsys, tmp_path, "bomb.yaml", "expands to more than")
    assert len(err) < 2000


def test_the_value_in_a_message_is_shortened(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "long.yaml"
    cfg.write_text("amplitude: [" + ", ".join(str(i) for i in range(5000)) + "]\n")
    err = refused("simulate", ["--config", str(cfg)], capsys, tmp_path, "long.yaml", "amplitude = [0, 1, 2",
                  "...]", "expected a number")
    assert len(err) < 500


# ------------------------------------------------------------------ 7: real time that cannot keep up
def test_real_time_faster_than_the_plant_is_refused_with_its_measured_cycle(capsys, tmp_path: Path) -> None:
    """1 MHz: half a period is 0.5 us, less than any Python plant step takes on any machine."""
    err = refused("run_graph", ["--mode", "realtime", "--control-rate", "1000000", "--scenario", "step",
                                "--duration", "0.01"], capsys, tmp_path, "p99", "half the period of 1 us",
                  "--allow-overrun")
    assert "the plant's cycle took" in err


def test_allow_overrun_lets_it_run_and_a_rate_the_plant_keeps_passes() -> None:
    check_realtime_fits(RunConfig(mode="realtime", control_rate=1e6, duration=0.01, allow_overrun=True))
    check_realtime_fits(RunConfig(mode="realtime", control_rate=200.0, duration=1.0))   # 5 ms: the step fits


# ------------------------------------------------------------------ 8, 9: --out and --scenario
def test_an_empty_out_is_refused_and_writes_nothing_here(capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, err = run("simulate", ["--scenario", "step", "--out", ""], capsys)
    assert code == 2 and "--out" in err and "expected a directory path" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("text, words", [("step,step", ["given twice"]), ("", ["expected at least one scenario"]),
                                         ("step,rougness", ["'rougness' is not a scenario", "roughness"]),
                                         (" , ", ["expected at least one scenario"])])
def test_scenario_lists_are_checked_before_the_first_run(text: str, words: list[str], capsys, tmp_path: Path) -> None:
    refused("simulate", ["--scenario", text], capsys, tmp_path, "--scenario", *words)


# ------------------------------------------------------------------ 12: fault files read as run configs
def test_a_faults_file_reads_numbers_as_the_run_config_does(tmp_path: Path) -> None:
    from maglev_bringup.yaml_input import read_yaml_list_or_key

    f = tmp_path / "f.yaml"
    f.write_text("faults:\n  - {kind: sensor_bias, channel: air_gap, value: 1e-4, start: 10}\n")
    (fault,) = read_yaml_list_or_key(f, "faults")
    assert fault["value"] == 1e-4 and isinstance(fault["value"], float)


@pytest.mark.parametrize("where", ["--faults", "--config"])
def test_a_fault_after_the_run_is_refused_naming_its_file(where: str, capsys, tmp_path: Path) -> None:
    f = tmp_path / "late.yaml"
    f.write_text("faults:\n  - {kind: sensor_bias, channel: air_gap, value: 1e-4, start_time: 5.0}\n")
    refused("simulate", ["--scenario", "step", "--duration", "2", where, str(f)], capsys, tmp_path,
            "late.yaml", "faults[0] (sensor_bias): starts at step 5000", "expected a start within the run")


# ------------------------------------------------------------------ 13, 16: settings the runner cannot honour
def test_a_restart_fault_in_one_process_is_refused_before_anything_is_written(capsys, tmp_path: Path) -> None:
    f = tmp_path / "restart.yaml"
    f.write_text("faults:\n  - {kind: controller_restart, controller: primary, start: 100, end: 200}\n")
    refused("run_graph", ["--single-process", "--mode", "realtime", "--scenario", "step", "--duration", "0.5",
                          "--faults", str(f), "--allow-overrun"], capsys, tmp_path,
            "controller_restart", "not --single-process")


@pytest.mark.parametrize("argv, words", [(["--mode", "realtime"], ["no wall clock", "run_graph.py --mode realtime"]),
                                         (["--realtime-priority", "50"], ["starts no processes to schedule"]),
                                         (["--foxglove"], ["has no DDS graph"])])
def test_simulate_refuses_the_flags_it_cannot_honour(argv: list[str], words: list[str], capsys,
                                                    tmp_path: Path) -> None:
    refused("simulate", [*argv, "--scenario", "step"], capsys, tmp_path, *words)


# ------------------------------------------------------------------ docs: an error from the file names the file
def test_an_error_about_a_nested_value_from_the_file_names_the_file(capsys, tmp_path: Path) -> None:
    cfg = tmp_path / "vehicle.yaml"
    cfg.write_text("vehicle_parameters:\n  primary_mass: [1, 2]\n")
    refused("simulate", ["--config", str(cfg), "--scenario", "step"], capsys, tmp_path,
            "vehicle.yaml: vehicle_parameters.primary_mass = [1, 2]: expected a number")


# ------------------------------------------------------------------ 17: what the numeric path says of itself
def test_a_numeric_run_does_not_say_the_graph_connected(tmp_path: Path) -> None:
    from maglev_numeric.simulate import simulate

    r = simulate(RunConfig(scenario="step", duration=0.05))
    started = [e for e in r.summary["events"] if e["code"] == "run_started"]
    assert started and "graph" not in started[0]["detail"] and "numeric path" in started[0]["detail"]
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    assert json.dumps(r.summary["exit_code"]) == "0"

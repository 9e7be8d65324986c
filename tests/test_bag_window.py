"""Windowed reading of a long bag (issue 23): read_bag's ``window``, analyze_run's default
window for a long bag, ``analyze_bag.py --window``.

The bag is a synthetic 40 s run at 1 kHz (maglev_analysis.bag_writer.write_long_run: white
body acceleration, every per-step topic) split every 10 s of bag time into 4 files. A
window's messages are checked step for step against the steps the window holds, its body
acceleration against the noise the writer was given, its Welch PSD and r.m.s. against
scipy.signal.welch / numpy on the whole bag's samples cut to the window with numpy.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from maglev_analysis import BagError, analyze_run, read_bag
from maglev_analysis import run_analysis
from maglev_analysis.bag_reader import WHOLE_TOPICS, parse_window
from maglev_analysis.bag_writer import (default_run_config, long_run_body_acceleration, write_long_run,
                                        write_synthetic_run)
from maglev_analysis.mcap_scan import scan_mcap
from maglev_analysis.report_writer import write_report
from maglev_sim import topics
from maglev_sim.constants import STANDARD_GRAVITY

ROOT = Path(__file__).resolve().parent.parent
DURATION, FS, SPLIT, BLOCK, SEED = 40.0, 1000.0, 10.0, 10_000, 3
PER_STEP = (topics.SENSORS, topics.STATE, topics.LOOP_STATUS, topics.PRIMARY_COMMAND, topics.SECONDARY_COMMAND)


def roughness_config() -> dict:
    """A roughness run from t = 0 without fade-in: the stationary part starts at 3 s."""
    config = default_run_config()
    config["scenario"] = {**config["scenario"], "kind": "roughness", "start_time": 0.0, "fade_in": 0.0}
    config["duration"] = DURATION
    return config


@pytest.fixture(scope="module")
def long_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_long_run(tmp_path_factory.mktemp("window") / "bag", roughness_config(), DURATION, seed=SEED,
                          max_bag_duration=SPLIT, block_steps=BLOCK)


def written_noise() -> np.ndarray:
    """The body acceleration write_long_run was given, step by step."""
    n = int(DURATION * FS)
    return np.concatenate([long_run_body_acceleration(SEED, b, min(BLOCK, n - k0))
                           for b, k0 in enumerate(range(0, n, BLOCK))])


def test_the_window_holds_exactly_the_steps_in_start_end_across_the_split_files(long_bag: Path) -> None:
    assert sorted(p.name for p in long_bag.glob("*.mcap")) == [f"bag_{i}.mcap" for i in range(4)]
    bag = read_bag(long_bag, window=(12.5, 27.0))     # files 1 and 2
    for topic in PER_STEP:
        data = bag.topics[topic]
        assert data["step"].tolist() == list(range(12_500, 27_000)), topic   # [12.5 s, 27 s): 27.0 itself left out
        assert data.log_time[0] == 12_500_000_000 and data.log_time[-1] == 26_999_000_000, topic
    np.testing.assert_array_equal(bag.topics[topics.SENSORS]["body_acceleration"][:, 0],
                                  written_noise()[12_500:27_000])
    # the run's config and its events whole, whatever the window
    assert [str(c) for c in bag.topics[topics.EVENTS]["code"]] == ["run_started", "run_finished"]
    assert bag.run_config["scenario"]["kind"] == "roughness"
    assert bag.window == {"start_s": 12.5, "end_s": 27.0, "bag_start_s": 0.0, "bag_end_s": 39.999}
    assert not bag.warnings and bag.complete


def test_a_window_reads_only_the_chunks_that_meet_it(long_bag: Path) -> None:
    """A file outside the window gives its events and config only: its chunks are not decompressed."""
    first = long_bag / "bag_0.mcap"
    whole = scan_mcap(first)
    outside = scan_mcap(first, window_ns=(25_000_000_000, 30_000_000_000), whole_topics=WHOLE_TOPICS)
    inside = scan_mcap(first, window_ns=(4_000_000_000, 5_000_000_000), whole_topics=WHOLE_TOPICS)
    assert outside.data.nbytes < 2_000 < whole.data.nbytes / 1000
    kept = {outside.channels[c].topic: len(p) for c, p in outside.positions.items() if len(p)}
    assert kept == {topics.RUN_CONFIG: 1, topics.EVENTS: 1}
    # a 1 s window of a 10 s file: its chunks (1 MiB each, about 1.5 s of steps) and no more
    assert inside.data.nbytes < 0.35 * whole.data.nbytes
    sensors = next(c for c, ch in inside.channels.items() if ch.topic == topics.SENSORS)
    assert inside.log_times[sensors].tolist() == [k * 1_000_000 for k in range(4000, 5000)]


def test_a_batched_bag_is_cut_to_the_window_row_by_row(tmp_path: Path) -> None:
    """A batch's log time is its last row's: the rows of the batches the window cuts are kept or
    dropped one by one."""
    t = np.arange(3000) / FS
    bag = write_synthetic_run(tmp_path / "batched", default_run_config(duration=3.0), t, {"a_s": np.sin(t)},
                              batch_steps=50)
    got = read_bag(bag, window=(1.0205, 2.0105))
    for topic in (topics.STATE, topics.LOOP_STATUS, topics.SENSORS):
        assert got.topics[topic]["step"].tolist() == list(range(1021, 2011)), topic


def test_the_window_psd_and_rms_equal_scipy_and_numpy_on_the_whole_bag_cut_to_it(long_bag: Path) -> None:
    result = analyze_run(long_bag, window=(10.0, 35.0))
    entry = result.numbers["body_acceleration"]
    whole = read_bag(long_bag).topics[topics.SENSORS]
    keep = (whole.stamp >= 10.0) & (whole.stamp < 35.0)
    x = whole["body_acceleration"][keep, 0]
    assert len(x) == 25_000 and entry["record_s"] == pytest.approx(25.0, rel=1e-9)
    # 25,000 samples at 1 kHz: 0.1 Hz would leave fewer than 8 segments, so the largest power of
    # two with 8 half-overlapping ones, 4096 (0.244 Hz: below half the TR06 body mode)
    assert entry["nperseg"] == 4096
    f, p = signal.welch(x, fs=FS, window="hann", nperseg=4096, noverlap=2048, detrend="linear")
    np.testing.assert_allclose(entry["f_hz"], f, rtol=1e-10)
    np.testing.assert_allclose(entry["psd_g2_hz"], p / STANDARD_GRAVITY**2, rtol=1e-10)
    assert entry["rms_m_s2"] == pytest.approx(float(np.std(x)), rel=1e-12)
    assert entry["rms_m_s2"] == pytest.approx(1.0, abs=0.02)          # the writer's unit-variance noise
    assert result.numbers["bag"]["window"] == {"start_s": 10.0, "end_s": 35.0, "bag_start_s": 0.0,
                                               "bag_end_s": 39.999, "chosen": "given"}
    # the loop-health counts are the window's: 25,000 steps, every one answered
    health = result.numbers["loop_health"]["actuators"]["primary"]
    assert health["status_counts"]["ok"] == 25_000 and health["commands"]["missing"] == 0


def test_a_long_bag_is_analysed_in_the_default_window_the_report_names(long_bag: Path, tmp_path: Path,
                                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(run_analysis, "LONG_BAG_S", 30.0)        # the 40 s bag counts as long
    monkeypatch.setattr(run_analysis, "DEFAULT_WINDOW_S", 20.0)
    result = analyze_run(long_bag)
    window = result.numbers["bag"]["window"]
    assert (window["start_s"], window["end_s"]) == (0.0, 20.0)
    assert "longer than 30 s" in window["chosen"]
    assert result.bag.topics[topics.SENSORS]["step"].tolist() == list(range(20_000))
    report = write_report(result, tmp_path / "report").read_text(encoding="utf-8")
    assert "analysed window: log time 0 s to 20 s" in report and "its first 20 s" in report
    monkeypatch.setattr(run_analysis, "LONG_BAG_S", 600.0)
    assert analyze_run(long_bag).numbers["bag"]["window"] is None      # 40 s: read whole


def test_a_window_outside_the_bag_is_refused_naming_its_span(long_bag: Path) -> None:
    with pytest.raises(BagError, match=r"window \[50, 60\) s is outside the bag .*0 s to 39\.999 s"):
        read_bag(long_bag, window=(50.0, 60.0))
    with pytest.raises(BagError, match="outside the bag"):
        read_bag(long_bag, window=(-10.0, 0.0))                   # [-10, 0): ends before the first message
    assert read_bag(long_bag, window=(-10.0, 0.0005)).topics[topics.SENSORS]["step"].tolist() == [0]


@pytest.mark.parametrize("text, expected", [("600:900", (600.0, 900.0)), ("600:", (600.0, math.inf)),
                                            (":60", (-math.inf, 60.0)), ("all", None), (" 1.5:2 ", (1.5, 2.0))])
def test_parse_window(text: str, expected) -> None:
    assert parse_window(text) == expected


@pytest.mark.parametrize("text, match", [("600", "expected START:END"), ("a:b", "expected START:END"),
                                         ("9:3", "START 9 s is not before END 3 s"), ("nan:3", "expected START:END"),
                                         ("5:5", "not before")])
def test_parse_window_refuses_naming_what_is_expected(text: str, match: str) -> None:
    with pytest.raises(BagError, match=match):
        parse_window(text)


def _analyze_bag():
    spec = importlib.util.spec_from_file_location("analyze_bag", ROOT / "scripts" / "analyze_bag.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_analyze_bag_window_flag(long_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    tool = _analyze_bag()
    assert tool.main([str(long_bag), "--out", str(tmp_path / "out"), "--window", "30:"]) == 0
    out = capsys.readouterr().out
    assert "analysed window 30 s to end of 0-39.999 s (--window)" in out
    report = (tmp_path / "out" / "report.md").read_text(encoding="utf-8")
    assert "analysed window: log time 30 s to the end of the bag" in report
    assert tool.main([str(long_bag), "--out", str(tmp_path / "refused"), "--window", "41:50"]) == 2
    err = capsys.readouterr().err
    assert "window [41, 50) s is outside the bag" in err and "0 s to 39.999 s" in err
    assert not (tmp_path / "refused").exists()
    assert tool.main([str(long_bag), "--out", str(tmp_path / "bad"), "--window", "x"]) == 2
    assert "expected START:END" in capsys.readouterr().err

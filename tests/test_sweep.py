"""Parameter sweeps (maglev_sweeps, scripts/sweep.py) on dask.distributed.

Checked: axes and points parse as documented; a sweep's metrics equal single runs of its
points (a gain and a speed axis, step and roughness); a LocalCluster of 2 workers gives
the table of 1 worker; a point that raises, an invalid one and a diverging one are recorded
as failed and the sweep goes on, on a scheduler and a worker started as separate
processes (`dask scheduler` / `dask worker` on 127.0.0.1); a sweep killed with SIGKILL
mid-run and resumed gives the table of an unbroken one; the metrics equal the bag
analysis of the same run (--keep-bags); --verify runs a point through the ROS 2 graph and
finds no difference. Short runs (0.3-3.8 s simulated) keep the file fast.
"""
from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import maglev_sweeps as sw
from maglev_bringup.graph_config import RunConfig
from maglev_numeric.simulate import simulate
from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path
from maglev_sweeps.metrics import METRICS, point_metrics

ROOT = Path(__file__).resolve().parent.parent
STEP = {"scenario": "step", "duration": 0.5}
ROUGH = {"scenario": "roughness", "duration": 3.8, "fade_in": 0.1, "start_time": 0.0}   # PSD from t = 3.1 s
EXAMPLE = {"example": True}


def _comparable(rows: list[dict]) -> list[dict]:
    """The table without the columns that depend on the machine (wall time, worker)."""
    return [{k: v for k, v in r.items() if k not in sw.TIMING_COLUMNS} for r in rows]


def _same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def _assert_tables_equal(a: list[dict], b: list[dict]) -> None:
    a, b = _comparable(a), _comparable(b)
    assert [r["key"] for r in a] == [r["key"] for r in b]
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        bad = {k: (ra[k], rb[k]) for k in ra if not _same(ra[k], rb[k])}
        assert not bad, f"point {ra['point']}: {bad}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _sweep_cmd(*args: str) -> list[str]:
    return [sys.executable, str(ROOT / "scripts" / "sweep.py"), *args]


def _sweep_script():
    """scripts/sweep.py as a module (its main(argv) is the CLI)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("sweep_cli", ROOT / "scripts" / "sweep.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------------------- parsing
def test_axes_ranges_lists_and_nested_keys() -> None:
    assert sw.parse_axis("speed=20:200:10").values == tuple(float(v) for v in range(20, 201, 10))
    assert sw.parse_axis("fade_in=0.1:0.3:0.1").values == (0.1, 0.2, 0.3)      # decimal steps, end included
    assert sw.parse_axis("cars=1,2,4:6:1").values == (1, 2, 4, 5, 6)
    assert sw.parse_axis("primary-gain=1.3e8,2.7e8,1.3e8").values == (1.3e8, 2.7e8)   # '-' for '_', deduplicated
    assert sw.parse_axis("primary_actuator.model=ideal,electrohydraulic").values == ("ideal", "electrohydraulic")
    assert sw.parse_axis("vehicle_parameters.secondary_damping=4e4,8e4").values == (4e4, 8e4)
    assert sw.parse_axis("speed=none,50").values == (None, 50.0)
    assert sw.parse_axis("semi_active=true,false").values == (True, False)
    for bad, words in (("sped=1,2", "did you mean 'speed'"), ("cars=1:2:0.5", "integer"),
                       ("design=a:b:c", "range"), ("primary_actuator=ideal", "sweep one of its keys"),
                       ("speed", "NAME=VALUES"), ("cars=two", "not a int"), ("speed.x=1", "not a mapping")):
        with pytest.raises(sw.SweepError, match=words):
            sw.parse_axis(bad)


def test_points_csv_keys_and_invalid_points(tmp_path: Path) -> None:
    csv = tmp_path / "points.csv"
    csv.write_text("# a comment\nspeed,primary_actuator.model,cars\n50,ideal,1\n,electrohydraulic,2\n"
                   "80,ideal,0\n", encoding="utf-8")
    names, rows = sw.read_points_csv(csv)
    assert names == ["speed", "primary_actuator.model", "cars"]
    assert rows[1] == {"primary_actuator.model": "electrohydraulic", "cars": 2}      # empty cell: the base value
    points = sw.build_points({"scenario": "step", "duration": None}, [sw.Axis("seed", (0, 1))], rows)
    assert len(points) == 6
    ok = [p for p in points if p.config is not None]
    assert len(ok) == 4 and len({p.key for p in ok}) == 4
    assert ok[0].config["duration"] == 3.0 and ok[0].config["primary_actuator"] == {"model": "ideal"}
    bad = [p for p in points if p.config is None]
    assert len(bad) == 2 and all("cars" in p.error for p in bad)
    # the key is the resolved config's: the same run reached two ways has one key
    b = sw.build_points({"scenario": "step", "duration": 3.0, "seed": 0, "speed": 50.0,
                         "primary_actuator": {"model": "ideal"}, "cars": 1}, ())[0]
    assert b.key == ok[0].key


# ---------------------------------------------------------- sweep = single runs, 2 = 1
def _gain_and_speed_points() -> list[sw.Point]:
    # K = 1e11 N/m makes the loop unstable: run anyway where the config can allow it, so that it
    # diverges on the worker (otherwise RunConfig refuses it: an invalid point)
    unstable = {"primary_gain": 1e11}
    if "allow_unstable" in {f.name for f in RunConfig.fields_declared()}:
        unstable["allow_unstable"] = True
    rows = [{**STEP, "primary_gain": k} for k in (1.3e8, 3.7e8)] + [{**STEP, **unstable}]
    rows += [{**ROUGH, "speed": v} for v in (60.0, 140.0)]
    return sw.build_points({}, (), rows)


def test_sweep_equals_single_runs_and_two_workers_equal_one(tmp_path: Path) -> None:
    points = _gain_and_speed_points()
    one = sw.run_sweep(points, tmp_path / "w1", workers=1, limit_curve=EXAMPLE, progress=False, figures="none")
    two = sw.run_sweep(points, tmp_path / "w2", workers=2, limit_curve=EXAMPLE, progress=False,
                       figures=["a_w_m_s2", "step_y_s_overshoot"])
    assert "LocalCluster, 2 worker" in two.backend and len({r["worker"] for r in two.rows if r["worker"]}) == 2
    assert "scheduler tcp://127.0.0.1:" in two.backend and "dashboard http://127.0.0.1:" in two.backend
    _assert_tables_equal(one.rows, two.rows)
    _assert_tables_equal(sw.read_table(two.files["parquet"]), two.rows)       # Parquet round trip
    assert [r["status"] for r in two.rows] == ["ok", "ok", "failed", "ok", "ok"]
    assert any(w in two.rows[2]["error"] for w in ("unstable", "diverged", "touchdown")), two.rows[2]["error"]
    # every ok row equals a single run of its config in this process
    limit = LimitCurve.load(example_limit_curve_path())
    for p, row in zip(points, two.rows):
        if row["status"] != "ok":
            continue
        cfg = RunConfig.from_mapping(p.config)
        single = point_metrics(cfg, simulate(cfg), limit=limit)
        assert {k: row[k] for k in METRICS} == single
    step, rough = two.rows[0], two.rows[3]
    assert step["step_y_s_overshoot"] > 0 and step["step_y_p_settling_time"] > 0 and step["a_w_m_s2"] is None
    assert rough["a_w_m_s2"] > 0 and rough["body_band_rms_g"] > 0 and rough["comfort"] and rough["step_y_s_overshoot"] is None
    assert two.rows[4]["a_w_m_s2"] != rough["a_w_m_s2"]                        # the speed axis matters
    # outputs: CSV with the same columns, figures, the summary names the failure
    header = (tmp_path / "w2" / "results.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert header == list(two.rows[0])
    assert {p.name for p in (tmp_path / "w2").glob("fig_*.png")} == {"fig_a_w_m_s2.png", "fig_step_y_s_overshoot.png"}
    summary = (tmp_path / "w2" / "summary.md").read_text(encoding="utf-8")
    assert "## Failed points" in summary and "1 failed" in summary


# ------------------------------------------------ failures on a separate scheduler/worker
@pytest.fixture
def dask_processes(tmp_path: Path):
    """`dask scheduler` and one `dask worker` as separate processes on 127.0.0.1."""
    port = _free_port()
    dask = str(Path(sys.executable).parent / "dask")
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    log = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)]
    procs.append(subprocess.Popen([dask, "worker", addr, "--nworkers", "1", "--nthreads", "1", "--host", "127.0.0.1",
                                   "--no-dashboard", "--death-timeout", "60", "--local-directory", str(tmp_path)],
                                  stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True))
    try:
        yield addr
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=3)
            except subprocess.TimeoutExpired:   # a nanny waiting for its worker: end the group we started
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
        log.close()


def test_failing_points_are_recorded_not_fatal_on_a_separate_scheduler_and_worker(tmp_path: Path,
                                                                                   dask_processes: str) -> None:
    rows = [dict(STEP), {**STEP, "seed": 1}, {**STEP, "cars": 0}, {**STEP, "primary_gain": 3.7e8}]
    points = sw.build_points({}, (), rows)
    # point 1 raises on the worker: its config there is one the worker's RunConfig refuses (as with
    # a worker running other code than the client); point 2 is invalid here and never sent
    points[1].config = {**points[1].config, "magnets_per_car": "two"}
    out = sw.run_sweep(points, tmp_path / "ext", scheduler=dask_processes, progress=False, figures="none")
    assert out.backend == f"Dask scheduler {dask_processes}"
    status = [r["status"] for r in out.rows]
    assert status == ["ok", "failed", "failed", "ok"]
    assert out.rows[1]["error"].startswith("ParameterError") and "magnets_per_car" in out.rows[1]["error"]
    assert out.rows[2]["error"].startswith("invalid run config") and out.rows[2]["worker"] is None
    assert out.rows[1]["worker"] and out.rows[1]["worker"].split(":")[-1] != str(os.getpid())   # ran elsewhere
    local = sw.run_sweep(points, tmp_path / "local", workers=0, progress=False, figures="none")
    _assert_tables_equal(out.rows, local.rows)
    # a rerun skips every recorded point, failed ones included, unless asked to retry them
    again = sw.run_sweep(points, tmp_path / "local", workers=0, progress=False, figures="none")
    assert again.ran == 0 and again.skipped == 4
    retry = sw.run_sweep(points, tmp_path / "local", workers=0, progress=False, figures="none", retry_failed=True)
    assert retry.ran == 1 and retry.skipped == 2     # the raising point re-run, the invalid one re-recorded


# ------------------------------------------------------------------ SIGKILL and resume
def test_sigkill_mid_sweep_then_resume_gives_the_table_of_an_unbroken_sweep(tmp_path: Path, capfd) -> None:
    args = ["--scenario", "step", "--duration", "2", "--grid", "primary_gain=1.5e8:3.25e8:0.25e8",
            "--figures", "none"]
    n_points = 8
    killed = tmp_path / "killed"
    proc = subprocess.Popen(_sweep_cmd(*args, "--out", str(killed), "--workers", "1"), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, start_new_session=True)
    store = killed / sw.RESULTS_FILE
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if store.exists() and store.read_text(encoding="utf-8").count("\n") >= 2:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stdout.read().decode()
        os.killpg(proc.pid, signal.SIGKILL)          # the sweep, its cluster and its workers
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    done_before = store.read_text(encoding="utf-8").count("\n")
    assert 2 <= done_before < n_points, "the kill came too late to be mid-sweep"
    # the same command again finishes it (here in this process, without a cluster: the resume
    # is the store's, whichever executes the points), and an unbroken sweep for comparison
    cli = _sweep_script()
    assert cli.main([*args, "--out", str(killed), "--workers", "0"]) == 0
    assert f"{done_before} already in" in capfd.readouterr().err
    assert cli.main([*args, "--out", str(tmp_path / "unbroken"), "--workers", "0", "--quiet"]) == 0
    a = sw.read_table(killed / "results.parquet")
    b = sw.read_table(tmp_path / "unbroken" / "results.parquet")
    assert len(a) == n_points and all(r["status"] == "ok" for r in a)
    _assert_tables_equal(a, b)
    assert sw.ResultStore(store).load().keys() == {r["key"] for r in a}


def test_a_record_cut_by_a_kill_is_dropped(tmp_path: Path) -> None:
    store = sw.ResultStore(tmp_path / sw.RESULTS_FILE)
    store.append({"key": "a", "status": "ok"})
    with open(store.path, "a", encoding="utf-8") as f:
        f.write('{"key": "b", "sta')                  # the write a SIGKILL interrupted
    assert store.repair() > 0
    store.append({"key": "c", "status": "ok"})
    assert list(store.load()) == ["a", "c"]


def test_a_second_sweep_on_the_same_directory_is_refused(tmp_path: Path) -> None:
    from maglev_sweeps.store import OutputLock

    points = sw.build_points({}, (), [dict(STEP)])
    held = OutputLock(tmp_path)                       # another sweep writing there
    try:
        with pytest.raises(sw.SweepError, match="another sweep is writing there"):
            sw.run_sweep(points, tmp_path, workers=0, progress=False, figures="none")
        assert not (tmp_path / sw.RESULTS_FILE).exists()
    finally:
        held.release()
    out = sw.run_sweep(points, tmp_path, workers=0, progress=False, figures="none")   # free again
    assert out.ran == 1 and (tmp_path / ".lock").exists()


# ------------------------------------------------------------- the bag and the graph
def test_metrics_equal_the_bag_analysis_of_the_kept_run(tmp_path: Path) -> None:
    from maglev_analysis import analyze_run

    points = sw.build_points({}, (), [{"scenario": "step", "duration": 1.0, "cars": 2, "magnets_per_car": 2},
                                      dict(ROUGH)])
    out = sw.run_sweep(points, tmp_path, workers=0, keep_bags=True, limit_curve=EXAMPLE, progress=False,
                       figures="none")
    step, rough = out.rows
    a = analyze_run(tmp_path / "runs" / step["key"]).numbers["step_response"]
    for name in ("y_p", "air_gap", "y_s"):
        spread = a["summary"][name]
        assert step[f"step_{name}_overshoot"] == pytest.approx(spread["overshoot"]["max"], rel=1e-9, abs=1e-12)
        assert step[f"step_{name}_settling_time"] == pytest.approx(spread["settling_time"]["max"], rel=1e-6)
    b = analyze_run(tmp_path / "runs" / rough["key"], limit_curve=example_limit_curve_path()).numbers
    body = b["body_acceleration"]
    assert rough["a_w_m_s2"] == pytest.approx(body["ride_comfort"]["a_w"], rel=1e-9)
    assert rough["body_band_rms_g"] == pytest.approx(body["band_rms"]["measured_g"], rel=1e-9)
    assert rough["limit_passes"] == body["ride_comfort"]["limit"]["passes"]
    assert rough["comfort"] == " / ".join(body["ride_comfort"]["comfort"])


def test_verify_runs_a_point_through_the_graph_without_difference(tmp_path: Path, ros_domain: int) -> None:
    points = sw.build_points({"scenario": "roughness", "duration": 0.3, "fade_in": 0.1, "start_time": 0.0},
                             [sw.Axis("speed", (60.0, 120.0))])
    out = sw.run_sweep(points, tmp_path, workers=0, progress=False, figures="none")
    v = sw.verify_points(out, 1, seed=1, single_process=True, domain_base=ros_domain)
    (entry,) = v["points"]
    assert v["passed"] and entry["steps"] == 300, entry.get("error")
    assert v["max_abs_difference"] == 0.0 and set(entry["differences"]) == set(sw.STATE_FIELDS)
    assert (tmp_path / "verify.json").exists()

"""Bad input to the bag tools and the sweep (issue 19), tested row by row of docs/bad-input.md.

The bag tools (analyze_bag.py, replay_bag.py, view_bag.py, unbatch_bag.py) on real run
directories written by simulate.py: an --out that is a file or holds another bag's report,
a directory holding two copies of a bag, a run directory given to each tool, a copy written
inside the bag it copies. The sweep (scripts/sweep.py): a points CSV with a column given
twice or a bad cell (named by file:line), a misspelt nested axis, --foxglove, and SIGINT /
SIGTERM sent to a real sweep's process group (client, cluster and workers) once its first
point is recorded. Each refusal: exit 2, one line naming the input and what was expected, no
traceback, nothing written.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from maglev_analysis import BagError, read_bag
from maglev_analysis.bag_reader import raw_messages
from maglev_sim import topics
from maglev_sim.exit_codes import ExitCode
from script_runner import load_script, run_script

ROOT = Path(__file__).resolve().parent.parent
STEPS = 200          # a run of 0.2 s at 1 kHz


# ------------------------------------------------------------------ helpers
def _digest(path: Path) -> dict[str, str]:
    """Every file under ``path`` (or the file itself) and its sha256."""
    files = [path] if path.is_file() else sorted(f for f in path.rglob("*") if f.is_file())
    return {str(f.relative_to(path.parent)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


def _refused(code: int, err: str, *words: str) -> None:
    """Exit 2, one error line holding ``words``, no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == ExitCode.BAD_INPUT, err
    assert "Traceback" not in err, err
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, err)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> tuple[Path, Path]:
    """Two run directories of different runs (gains), each with bag/ (metadata.yaml, bag_0.mcap)."""
    root = tmp_path_factory.mktemp("runs")
    made = []
    for name, gain in (("a", "2.7e8"), ("b", "3.7e8")):
        code = load_script("simulate").main(["--scenario", "step", "--duration", "0.2", "--no-report",
                                          "--primary-gain", gain, "--out", str(root / name)])
        assert code == 0
        (run,) = (root / name).glob("*/step")
        made.append(run)
    return made[0], made[1]


@pytest.fixture
def run_a(runs, tmp_path: Path) -> Path:
    """A fresh copy of run a (tests write next to it)."""
    dst = tmp_path / "run_a"
    shutil.copytree(runs[0], dst)
    return dst


# ============================================================ one resolver for every tool
def test_every_bag_tool_takes_a_run_directory_a_bag_directory_and_an_mcap(run_a: Path, tmp_path: Path,
                                                                         capsys) -> None:
    from maglev_analysis.bag_reader import resolve_bag     # the one resolver the tools share

    forms = {"run": run_a, "bagdir": run_a / "bag", "mcap": run_a / "bag" / "bag_0.mcap"}
    assert {k: resolve_bag(p) for k, p in forms.items()} == {"run": run_a / "bag", "bagdir": run_a / "bag",
                                                             "mcap": forms["mcap"]}
    assert resolve_bag(run_a / "bag" / "metadata.yaml") == run_a / "bag"
    for name, path in forms.items():
        code, err = run_script("analyze_bag", [str(path), "--out", str(tmp_path / f"report_{name}")], capsys)
        assert code == 0, (name, err)
        code, err = run_script("unbatch_bag", [str(path), str(tmp_path / f"per_step_{name}")], capsys)
        assert code == 0, (name, err)
        assert len(read_bag(tmp_path / f"per_step_{name}").topics[topics.STATE]) == STEPS
        code, err = run_script("view_bag", [str(path), "--port", "0", "--rate", "100"], capsys)
        assert code == 0 and "view_bag: sent" in err, (name, err)


def test_replay_bag_plays_a_run_directory(run_a: Path, ros_domain: int, capsys) -> None:
    """replay_bag.py RUN_DIR (it used to say 'no .mcap file in the directory'): the run's
    recorded /maglev/run_config arrives, byte for byte, at a listener."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from maglev_sim.ros_common import qos_for

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("tool_input_listener", context=context)
    got: list[bytes] = []
    arrived = threading.Event()

    def on_message(m) -> None:
        got.append(bytes(m))
        arrived.set()
    node.create_subscription(String, topics.RUN_CONFIG, on_message, qos_for(topics.RUN_CONFIG), raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        code, err = run_script("replay_bag", [str(run_a), "--fast", "--topics", topics.RUN_CONFIG,
                                              "--domain-id", str(ros_domain)], capsys)
        assert code == 0, err
        arrived.wait()           # the condition; the test's timeout is the bound
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert got == [m.data for m in raw_messages(run_a / "bag", [topics.RUN_CONFIG])[0]]


# ============================================================ duplicate steps in a directory
def test_two_copies_of_a_bag_in_one_directory_are_refused_naming_both(run_a: Path, tmp_path: Path,
                                                                      capsys) -> None:
    twice = tmp_path / "twice"
    twice.mkdir()
    shutil.copy(run_a / "bag" / "bag_0.mcap", twice / "bag_0.mcap")
    shutil.copy(run_a / "bag" / "bag_0.mcap", twice / "copy_of_bag_0.mcap")
    words = ("bag_0.mcap and copy_of_bag_0.mcap hold the same", "/maglev/sensors", "two copies of one recording",
             "no metadata.yaml")
    with pytest.raises(BagError) as exc:
        read_bag(twice)
    assert all(w in str(exc.value) for w in words), exc.value
    with pytest.raises(BagError, match="two copies of one recording"):
        raw_messages(twice)
    out = tmp_path / "report"
    code, err = run_script("analyze_bag", [str(twice), "--out", str(out)], capsys)
    _refused(code, err, *words)
    assert not out.exists()
    code, err = run_script("unbatch_bag", [str(twice), str(tmp_path / "per_step")], capsys)
    _refused(code, err, *words)
    assert not (tmp_path / "per_step").exists()
    code, err = run_script("view_bag", [str(twice), "--port", "0"], capsys)
    _refused(code, err, *words)


def test_metadata_listing_two_copies_is_refused(run_a: Path, capsys) -> None:
    bag = run_a / "bag"
    shutil.copy(bag / "bag_0.mcap", bag / "bag_1.mcap")
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("  relative_file_paths:\n  - bag_0.mcap\n",
                                             "  relative_file_paths:\n  - bag_0.mcap\n  - bag_1.mcap\n"))
    with pytest.raises(BagError, match="bag_0.mcap and bag_1.mcap hold the same .* metadata.yaml lists both"):
        read_bag(bag)


def test_a_file_not_listed_in_metadata_is_not_part_of_the_bag(run_a: Path) -> None:
    bag = run_a / "bag"
    shutil.copy(bag / "bag_0.mcap", bag / "bag_0 (copy).mcap")
    b = read_bag(run_a)
    assert len(b.topics[topics.SENSORS]) == STEPS               # each step once
    assert len(b.topics[topics.STATE]) == STEPS
    assert [f.name for f in b.files] == ["bag_0.mcap"]
    assert any("bag_0 (copy).mcap not listed in metadata.yaml: not part of this bag" in w for w in b.warnings)


def test_a_bag_split_in_two_files_is_still_one_bag(run_a: Path, tmp_path: Path) -> None:
    """Two files with the two halves of a recording (no message in both) read as one bag."""
    from maglev_analysis.bag_writer import RunBagWriter

    msgs, _ = raw_messages(run_a)
    half = msgs[len(msgs) // 2].log_time
    split = tmp_path / "split"
    split.mkdir()
    for i, part in enumerate(([m for m in msgs if m.log_time < half], [m for m in msgs if m.log_time >= half])):
        with RunBagWriter(tmp_path / f"part{i}", topics=sorted({m.topic for m in msgs})) as w:
            for m in part:
                w.write_raw(m.topic, m.data, m.log_time)
        shutil.move(next((tmp_path / f"part{i}").glob("*.mcap")), split / f"part_{i}.mcap")
    b = read_bag(split)
    assert len(b.files) == 2
    assert len(b.topics[topics.SENSORS]) == STEPS and len(b.topics[topics.STATE]) == STEPS


# ============================================================ analyze_bag.py --out
def test_analyze_bag_out_is_a_file_exit_2(run_a: Path, tmp_path: Path, capsys) -> None:
    afile = tmp_path / "a_file"
    afile.write_text("x\n")
    before = _digest(tmp_path)
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(afile)], capsys)
    _refused(code, err, f"--out {afile}", "a file, expected a directory")
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(afile / "report")], capsys)
    _refused(code, err, f"--out {afile / 'report'}", f"{afile} is a file")
    assert _digest(tmp_path) == before          # nothing written


def test_analyze_bag_refuses_another_bags_report_unless_force(runs, run_a: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "report"
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(out)], capsys)
    assert code == 0, err
    marker = json.loads((out / "analysed_bag.json").read_text(encoding="utf-8"))
    assert Path(marker["bag"]) == (run_a / "bag").resolve()
    # this bag's own report again: written again
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(out)], capsys)
    assert code == 0, err
    # ... also when the run directory and its report move together (the marker's relative path)
    moved = tmp_path / "moved"
    moved.mkdir()
    shutil.move(run_a, moved / "run_a")
    shutil.move(out, moved / "report")
    code, err = run_script("analyze_bag", [str(moved / "run_a"), "--out", str(moved / "report")], capsys)
    assert code == 0, err
    out = moved / "report"
    # another bag into it: refused, the report unchanged byte for byte
    other = runs[1]
    before = _digest(out)
    code, err = run_script("analyze_bag", [str(other), "--out", str(out)], capsys)
    _refused(code, err, f"--out {out}", "holds the report of another bag", str((moved / "run_a" / "bag").resolve()),
             "--force")
    assert _digest(out) == before
    # --force writes it there, and the marker names the new bag
    code, err = run_script("analyze_bag", [str(other), "--out", str(out), "--force"], capsys)
    assert code == 0, err
    assert Path(json.loads((out / "analysed_bag.json").read_text())["bag"]) == (other / "bag").resolve()


def test_analyze_bag_refuses_a_directory_of_other_files(run_a: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "notes"
    out.mkdir()
    (out / "report.md").write_text("my own notes\n")
    before = _digest(out)
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(out)], capsys)
    _refused(code, err, f"--out {out}", "holds no report of this bag", "analysed_bag.json")
    assert _digest(out) == before
    # an empty directory is fine
    empty = tmp_path / "empty"
    empty.mkdir()
    code, err = run_script("analyze_bag", [str(run_a), "--out", str(empty)], capsys)
    assert code == 0 and (empty / "report.md").exists(), err


def test_analyze_bag_rewrites_the_runs_own_report_in_its_default_place(tmp_path: Path, capsys) -> None:
    """simulate.py writes <run>/analysis (no marker): the run's own report, rewritten."""
    code, err = run_script("simulate", ["--scenario", "step", "--duration", "0.2", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    (run,) = tmp_path.glob("*/step")
    assert (run / "analysis" / "report.md").exists() and not (run / "analysis" / "analysed_bag.json").exists()
    code, err = run_script("analyze_bag", [str(run)], capsys)
    assert code == 0, err
    code, err = run_script("analyze_bag", [str(run), "--out", str(run / "analysis")], capsys)
    assert code == 0, err


# ============================================================ unbatch_bag.py into its source
def test_unbatch_refuses_a_destination_inside_the_source(run_a: Path, tmp_path: Path, capsys) -> None:
    bag = run_a / "bag"
    before = _digest(run_a)
    cases = [
        ([str(bag), str(bag / "inner")], f"OUT_DIR {bag / 'inner'} lies inside the source {bag}"),
        ([str(bag), str(bag)], f"OUT_DIR {bag} is the source"),
        ([str(run_a), str(bag / "inner")], f"lies inside the source"),
        ([str(run_a), str(run_a / "per_step")], f"OUT_DIR {run_a / 'per_step'} lies inside the source {run_a}"),
        ([str(bag / "bag_0.mcap"), str(bag / "inner")], f"lies inside the source {bag}"),
        ([str(bag), str(bag / "x" / ".." / "inner")], "lies inside the source"),
    ]
    for argv, words in cases:
        code, err = run_script("unbatch_bag", argv, capsys)
        _refused(code, err, words, "expected a new directory outside the bag it copies")
    link = tmp_path / "link_into_bag"
    link.symlink_to(bag, target_is_directory=True)
    code, err = run_script("unbatch_bag", [str(bag), str(link / "inner")], capsys)
    _refused(code, err, "lies inside the source")
    assert _digest(run_a) == before              # nothing written into the source
    code, err = run_script("unbatch_bag", [str(bag), str(tmp_path / "per_step")], capsys)
    assert code == 0, err


# ============================================================ sweep input
def _sweep_refused(argv: list[str], out: Path, capsys, *words: str) -> None:
    code, err = run_script("sweep", [*argv, "--out", str(out), "--workers", "0", "--quiet"], capsys)
    _refused(code, err, *words)
    assert not out.exists(), "a refused sweep wrote its output directory"


def test_points_csv_with_a_column_twice_is_refused_naming_it(tmp_path: Path, capsys) -> None:
    csv = tmp_path / "points.csv"
    csv.write_text("# speeds\nspeed,cars,speed\n50,1,60\n", encoding="utf-8")
    _sweep_refused(["--scenario", "step", "--points", str(csv)], tmp_path / "out", capsys,
                   f"--points {csv}:2: column 'speed' is given twice (columns 1 and 3)")
    csv.write_text("primary-gain,primary_gain\n2.7e8,3.7e8\n", encoding="utf-8")     # one axis, two spellings
    _sweep_refused(["--scenario", "step", "--points", str(csv)], tmp_path / "out", capsys,
                   f"--points {csv}:1: column 'primary_gain' is given twice")


def test_points_csv_errors_name_the_file_and_line(tmp_path: Path, capsys) -> None:
    csv = tmp_path / "points.csv"
    csv.write_text("# a sweep\n\nspeed,cars\n50,1\n# skipped\n60,two\n", encoding="utf-8")
    _sweep_refused(["--scenario", "step", "--points", str(csv)], tmp_path / "out", capsys,
                   f"--points {csv}:6: axis 'cars': 'two' is not a int")
    csv.write_text("speed,cars\n50,1\n60,2,3\n", encoding="utf-8")
    _sweep_refused(["--scenario", "step", "--points", str(csv)], tmp_path / "out", capsys,
                   f"--points {csv}:3: 3 cell(s), the header ({csv}:1) has 2")
    csv.write_text("speed,sped\n50,1\n", encoding="utf-8")
    _sweep_refused(["--scenario", "step", "--points", str(csv)], tmp_path / "out", capsys,
                   f"--points {csv}:1: column 2: axis 'sped': not a run parameter (did you mean 'speed'?)")


@pytest.mark.parametrize("axis, words", [
    ("primary_actuator.modle=ideal", "'primary_actuator' has no key 'modle' (did you mean 'model'?)"),
    ("secondary_actuator.max_forse=4e4", "'secondary_actuator' has no key 'max_forse' (did you mean 'max_force'?)"),
    ("sensors.air_gap_nois=1e-6", "'sensors' has no key 'air_gap_nois' (did you mean 'air_gap_noise'?)"),
    ("vehicle_parameters.secondary_dampin=4e4",
     "'vehicle_parameters' has no key 'secondary_dampin' (did you mean 'secondary_damping'?)"),
])
def test_a_misspelt_nested_axis_is_refused_before_anything_runs(axis: str, words: str, tmp_path: Path,
                                                                 capsys) -> None:
    _sweep_refused(["--scenario", "step", "--duration", "0.1", "--grid", axis], tmp_path / "grid", capsys, words)
    csv = tmp_path / "points.csv"
    csv.write_text(axis.replace("=", "\n") + "\n", encoding="utf-8")
    _sweep_refused(["--scenario", "step", "--duration", "0.1", "--points", str(csv)], tmp_path / "csv", capsys,
                   f"--points {csv}:1: column 1", words)


def test_sweep_refuses_foxglove(tmp_path: Path, capsys) -> None:
    base = ["--scenario", "step", "--duration", "0.1", "--grid", "primary_gain=2.7e8,3.7e8"]
    _sweep_refused([*base, "--foxglove"], tmp_path / "flag", capsys, "--foxglove", "a sweep has none",
                   "numeric loop without DDS")
    yaml_file = tmp_path / "base.yaml"
    yaml_file.write_text("foxglove: true\n", encoding="utf-8")
    _sweep_refused([*base, "--config", str(yaml_file)], tmp_path / "yaml", capsys, "foxglove = true")
    _sweep_refused(["--scenario", "step", "--duration", "0.1", "--grid", "foxglove=true,false"], tmp_path / "axis",
                   capsys, "axis foxglove = true", "no live graph")


# ============================================================ SIGINT / SIGTERM mid-sweep
SWEEP_ARGS = ["--scenario", "roughness", "--duration", "5", "--grid", "speed=20:300:10", "--figures", "none"]
N_POINTS = 29


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a zombie has exited; nothing reaps orphans
    in some containers)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _group_members(pgid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                out.append(int(d.name))
    return out


@pytest.mark.parametrize("sig, workers", [(signal.SIGINT, 2), (signal.SIGTERM, 2), (signal.SIGTERM, 0)],
                         ids=["sigint-2-workers", "sigterm-2-workers", "sigterm-in-process"])
def test_a_signal_mid_sweep_writes_what_is_done_and_stops_every_worker(sig: int, workers: int, tmp_path: Path,
                                                                       capsys) -> None:
    out = tmp_path / "sweep"
    store = out / "points.jsonl"
    # the environment this test runs in is scripts/dev.py's (venv, ros2_ws, OPENBLAS_NUM_THREADS)
    proc = subprocess.Popen([sys.executable, str(ROOT / "scripts" / "sweep.py"), *SWEEP_ARGS, "--out", str(out),
                             "--workers", str(workers)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=dict(os.environ), start_new_session=True)
    try:
        while proc.poll() is None and not (store.exists() and store.read_text(encoding="utf-8").count("\n") >= 1):
            time.sleep(0.02)             # the condition: the first point is recorded
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, sig)         # as a terminal's Ctrl-C: client, cluster and workers alike
        stdout, stderr = proc.communicate()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    err = stderr.decode()
    assert proc.returncode == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    records = [json.loads(ln) for ln in store.read_text(encoding="utf-8").splitlines()]
    assert 1 <= len(records) < N_POINTS, "the signal came too late to be mid-sweep"
    # the table and the summary of the points done so far, marked interrupted
    import maglev_sweeps as sw
    table = sw.read_table(out / "results.parquet")
    assert sorted(r["key"] for r in table) == sorted(r["key"] for r in records)
    assert (out / "results.csv").read_text(encoding="utf-8").count("\n") == len(records) + 1
    summary = (out / "summary.md").read_text(encoding="utf-8")
    name = signal.Signals(sig).name
    assert f"**Interrupted** by {name}: {len(records)} of {N_POINTS} point(s) done" in summary, summary
    assert f"interrupted ({name})" in err
    # no worker (nor any other process of the sweep's group) is left
    worker_pids = {int(r["worker"].rsplit(":", 1)[1]) for r in records}
    if workers:
        assert proc.pid not in worker_pids and not any(_alive(p) for p in worker_pids)
    while _group_members(proc.pid):      # e.g. multiprocessing's resource tracker, ending on its own
        time.sleep(0.02)
    # the rest is resumable: the same sweep again runs only the points not recorded
    code, err = run_script("sweep", [*SWEEP_ARGS, "--out", str(out), "--workers", "0"], capsys)
    assert code == 0, err
    assert f"{len(records)} already in" in err and f"{N_POINTS - len(records)} to run" in err
    assert len(sw.read_table(out / "results.parquet")) == N_POINTS
    assert "Interrupted" not in (out / "summary.md").read_text(encoding="utf-8")

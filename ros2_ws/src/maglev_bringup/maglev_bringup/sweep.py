"""Parameter sweeps of the numeric loop on dask.distributed: resumable, with a tidy table,
figures and a Markdown summary (docs/sweeps.md).

A sweep is a base run (a mapping of ``RunConfig`` fields, as the YAML ``--config``) and
axes: any RunConfig field (``speed``, ``primary_gain``, ``cars``, ...) or a key inside a
mapping field (``primary_actuator.model``, ``vehicle_parameters.secondary_damping``,
``sensors.air_gap_noise``), each with a list of values (``parse_axis``: ``a:b:step``
ranges, inclusive, and comma lists), or an explicit list of points (``read_points_csv``).
Every point is resolved to a full RunConfig (``RunConfig.from_mapping(...).as_dict()``,
defaults such as the scenario's duration filled in) and keyed by a hash of that resolved
config (``config_key``).

Execution: each point runs ``run_point(config, key, options)`` on a Dask worker: the
worker rebuilds the RunConfig from the plain dict it is sent, runs
``maglev_bringup.simulate.simulate`` (numeric loop, no ROS) and returns one small dict of
scalars (``sweep_metrics.point_metrics``); no arrays travel. A LocalCluster (one worker
process per core, one thread each, everything on 127.0.0.1) unless ``scheduler`` names an
existing cluster; ``workers=0`` runs the points in this process without Dask.

Resume: the client appends each record to ``OUT/points.jsonl`` (flushed and fsync'd) the
moment it comes back, so a SIGKILL loses only the points in flight; a rerun loads the file,
skips every key already there (``retry_failed`` re-runs the failed ones) and runs the rest.
A point that raises or diverges is recorded as failed with its error; the sweep goes on.

Outputs under OUT: ``results.parquet`` and ``results.csv`` (one row per point in sweep
order: point, key, every axis, status, error, every metric of ``sweep_metrics.METRICS``,
wall time, worker), ``fig_<metric>.png``, ``summary.md``, ``sweep.json`` (the definition),
``verify.json`` when ``verify_points`` ran.
"""
from __future__ import annotations

import difflib
import hashlib
import itertools
import json
import math
import os
import random
import socket
import sys
import time
import traceback
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TextIO

from maglev_sim.parameters import ParameterError

from .graph_config import RunConfig
from .sweep_metrics import HEADLINE, METRICS

SWEEP_FORMAT = "maglev_sweep/2"      # part of every key: bump it when a metric's definition changes
#                                     (2: guideway_amplification against the influence-line static maximum)
RESULTS_FILE = "points.jsonl"
TABLE_STEM = "results"
TIMING_COLUMNS = ("wall_time_s", "worker")
STRING_METRICS = ("comfort", "sperling")
BOOL_METRICS = ("limit_passes",)
INT_METRICS = ("air_gap_steps_below_limit", "worst_car", "loop_steps", "loop_fallback_steps", "loop_rejected",
               "loop_late", "loop_deaths", "loop_exit_code")
PACKAGES = ("maglev_sim", "maglev_control", "maglev_analysis", "maglev_bringup")


class SweepError(ValueError):
    """A bad sweep definition (axis, value, points file, output directory)."""


# ------------------------------------------------------------------------------ axes
@dataclass(frozen=True)
class Axis:
    """One swept parameter: a RunConfig field or 'field.key' of a mapping field."""

    name: str
    values: tuple


def _kinds() -> dict[str, type]:
    return {f.name: f.metadata["kind"] for f in RunConfig.fields_declared()}


def check_axis_name(name: str) -> str:
    """The canonical axis name ('-' read as '_'); raises SweepError naming the nearest field."""
    name = name.strip().replace("-", "_")
    kinds = _kinds()
    top, _, sub = name.partition(".")
    if top not in kinds:
        hint = difflib.get_close_matches(top, list(kinds), n=1)
        raise SweepError(f"axis {name!r}: not a run parameter" + (f" (did you mean {hint[0]!r}?)" if hint else "")
                         + f"; valid: {', '.join(kinds)}")
    if sub and kinds[top] is not dict:
        raise SweepError(f"axis {name!r}: {top!r} is not a mapping, so it has no key {sub!r}")
    if not sub and kinds[top] is dict:
        raise SweepError(f"axis {name!r}: {top!r} is a mapping: sweep one of its keys, e.g. {top}.KEY")
    return name


def parse_value(name: str, text: str) -> Any:
    """One value of axis ``name`` from text, typed by the field's declaration ('none' is the
    field's default for fields whose default is resolved later)."""
    import yaml

    text = text.strip()
    top, _, sub = name.partition(".")
    kind = _kinds()[top]
    if text.lower() in ("none", "null", "default"):
        return None
    try:
        if sub:
            return _scalar(text)
        if kind is list:
            return yaml.safe_load(text)
        if kind is float:
            return float(text)
        if kind is int:
            return int(text)
        if kind is bool:
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
    except (ValueError, yaml.YAMLError):
        raise SweepError(f"axis {name!r}: {text!r} is not a {kind.__name__}") from None
    return text


def _scalar(text: str) -> Any:
    """A value inside a mapping field: int, float (also '4e4'), true/false, or the text."""
    import yaml

    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    if text.startswith(("[", "{")):
        return yaml.safe_load(text)
    return text


def frange(name: str, start: str, stop: str, step: str) -> list:
    """start, start + step, ... up to and including stop (decimal arithmetic: 0.1:0.3:0.1 is 3 values)."""
    kind = _kinds()[name.partition(".")[0]]
    try:
        a, b, s = Decimal(start), Decimal(stop), Decimal(step)
    except InvalidOperation:
        raise SweepError(f"axis {name!r}: range {start}:{stop}:{step}: expected numbers") from None
    if s == 0 or (b - a) * s < 0:
        raise SweepError(f"axis {name!r}: range {start}:{stop}:{step} is empty or endless")
    n = int((b - a) / s + Decimal("1e-9")) + 1
    if n > 100_000:
        raise SweepError(f"axis {name!r}: range {start}:{stop}:{step} has {n} values (limit 100000)")
    values = [a + i * s for i in range(n)]
    if kind is int:
        if any(v != v.to_integral_value() for v in values):
            raise SweepError(f"axis {name!r} is an integer: range {start}:{stop}:{step} is not")
        return [int(v) for v in values]
    if kind not in (float,) and name.count(".") == 0:
        raise SweepError(f"axis {name!r} is a {kind.__name__}: a range needs a number")
    return [float(v) for v in values]


def parse_axis(spec: str) -> Axis:
    """'name=v1,v2,a:b:step,...' -> Axis (items may mix values and inclusive ranges)."""
    if "=" not in spec:
        raise SweepError(f"--grid {spec!r}: expected NAME=VALUES (e.g. speed=20:200:10 or cars=1,2,4)")
    raw_name, _, raw = spec.partition("=")
    name = check_axis_name(raw_name)
    values: list = []
    for item in (x for x in raw.split(",") if x.strip()):
        parts = item.split(":")
        if len(parts) == 3 and not item.strip().startswith(("[", "{")):
            values.extend(frange(name, *parts))
        elif len(parts) == 1 or item.strip().startswith(("[", "{")):
            values.append(parse_value(name, item))
        else:
            raise SweepError(f"axis {name!r}: {item!r}: expected a value or a range START:STOP:STEP")
    if not values:
        raise SweepError(f"axis {name!r}: no values")
    seen: list = []
    for v in values:
        if v not in seen:
            seen.append(v)
    return Axis(name, tuple(seen))


def read_points_csv(path: str | Path) -> tuple[list[str], list[dict[str, Any]]]:
    """(axis names, one {axis: value} per row) of a CSV whose header names the axes; an
    empty cell keeps the base value."""
    import csv

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise SweepError(f"--points {path}: {err.strerror}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.reader(lines)
    try:
        header = next(reader)
    except StopIteration:
        raise SweepError(f"--points {path}: empty") from None
    names = [check_axis_name(h) for h in header]
    rows = []
    for i, cells in enumerate(reader, 2):
        if len(cells) != len(names):
            raise SweepError(f"--points {path}: row {i} has {len(cells)} cells, the header {len(names)}")
        rows.append({n: parse_value(n, c) for n, c in zip(names, cells) if c.strip()})
    if not rows:
        raise SweepError(f"--points {path}: no rows")
    return names, rows


def set_value(mapping: dict[str, Any], name: str, value: Any) -> None:
    """mapping[name] = value; 'field.key' sets a key inside a mapping field (copied)."""
    top, _, sub = name.partition(".")
    if sub:
        inner = dict(mapping.get(top) or {})
        inner[sub] = value
        mapping[top] = inner
    else:
        mapping[top] = value


# ---------------------------------------------------------------------------- points
@dataclass
class Point:
    """One point: its axis values, its resolved config (None: invalid) and its key."""

    index: int
    values: dict[str, Any]
    config: dict[str, Any] | None
    key: str
    error: str | None = None
    #: per-point analysis run on the worker after the metrics: {"fn": "module:function", "args": {...}}
    #: (plain data; part of the key). ``fn(cfg, result, args)`` returns a JSON-able dict (the
    #: record's ``extra``); a numpy array under its ``"_arrays"`` key is stored by the client
    #: in OUT/arrays/<key>.npz.
    extra: dict[str, Any] | None = None


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def config_key(resolved: dict[str, Any], extra: dict[str, Any] | None = None) -> str:
    """The point's key: 16 hex digits of sha256(format + resolved config [+ the point's
    worker-side analysis, when it has one])."""
    text = f"{SWEEP_FORMAT}\n{_canonical(resolved)}" + (f"\n{_canonical(extra)}" if extra else "")
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def config_point(index: int, cfg: RunConfig, values: dict[str, Any] | None = None,
                 extra: dict[str, Any] | None = None) -> Point:
    """A point of an already built RunConfig (the study scripts plan their runs as configs);
    ``values`` are its table columns, ``extra`` its worker-side analysis (see Point)."""
    resolved = RunConfig.from_mapping(cfg.as_dict(), where="sweep point").as_dict()
    return Point(index, dict(values or {}), resolved, config_key(resolved, extra), extra=extra)


def resolve(base: dict[str, Any], values: dict[str, Any]) -> dict[str, Any]:
    """The full RunConfig (as a dict) of base + values. Raises ParameterError."""
    mapping = json.loads(json.dumps(base))     # deep copy of plain data
    for name, v in values.items():
        set_value(mapping, name, v)
    return RunConfig.from_mapping(mapping, where="sweep point").as_dict()


def build_points(base: dict[str, Any], axes: Sequence[Axis] = (), rows: Sequence[dict[str, Any]] | None = None
                 ) -> list[Point]:
    """Points of a sweep: every row of ``rows`` (or one empty row) times the grid of ``axes``."""
    grid = [dict(zip([a.name for a in axes], combo)) for combo in itertools.product(*[a.values for a in axes])]
    points: list[Point] = []
    for row in (rows or [{}]):
        for g in grid:
            values = {**row, **g}
            try:
                cfg = resolve(base, values)
            except (ParameterError, TypeError, ValueError) as err:
                bad = {"invalid": True, "base": base, "values": values}
                points.append(Point(len(points), values, None, "x" + config_key(bad)[1:],
                                    f"invalid run config: {err}"))
                continue
            points.append(Point(len(points), values, cfg, config_key(cfg)))
    return points


# ------------------------------------------------------------------------ the worker
def code_fingerprint() -> str:
    """12 hex digits over the source of the maglev packages and the study file (to tell
    whether the client and the workers run the same code)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        import importlib

        h = hashlib.sha256()
        for pkg in PACKAGES:
            root = Path(importlib.import_module(pkg).__file__).resolve().parent
            for f in sorted(root.rglob("*")):
                if f.suffix in (".py", ".yaml", ".csv") and "__pycache__" not in f.parts:
                    h.update(f"{pkg}/{f.relative_to(root)}\n".encode())
                    h.update(f.read_bytes())
        _FINGERPRINT = h.hexdigest()[:12]
    return _FINGERPRINT


_FINGERPRINT: str | None = None


def _limit_curve(spec: dict[str, Any] | None):
    if not spec:
        return None
    from maglev_sim.ride_comfort import LimitCurve, example_limit_curve_path

    if spec.get("example"):
        return LimitCurve.load(example_limit_curve_path())
    return LimitCurve(spec["name"], spec["frequency_hz"], spec["limit_g2_per_hz"], spec.get("source", ""))


def run_point(config: dict[str, Any], key: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run one point (on a worker): the numeric loop and its metrics. Never raises.

    Args:
        config: the resolved RunConfig as a dict (plain data).
        key: the point's key (names its run directory with ``options['bag_dir']``).
        options: ``bag_dir`` (keep a run directory with the bag per point, a path the
            worker can write), ``limit_curve`` ({'example': True} or the curve's points).
    Returns:
        {key, status 'ok' | 'failed', error, metrics, wall_time_s, worker, code}.
    """
    import numpy as np

    from maglev_numeric.simulate import simulate, simulate_run
    from .sweep_metrics import instability, point_metrics

    options = options or {}
    t0 = time.monotonic()
    rec: dict[str, Any] = {"key": key, "status": "ok", "error": None, "metrics": {},
                           "worker": f"{socket.gethostname()}:{os.getpid()}"}
    try:
        rec["code"] = code_fingerprint()
        cfg = RunConfig.from_mapping(config, where="sweep point")
        with np.errstate(over="ignore", invalid="ignore"):   # a diverging point is reported below
            if options.get("bag_dir"):
                import shutil
                run_dir = Path(options["bag_dir"]) / key
                shutil.rmtree(run_dir, ignore_errors=True)    # a run cut short by a kill
                result = simulate_run(cfg.replace(record=True), run_dir)
            else:
                result = simulate(cfg)
            why = instability(cfg, result)
            try:
                rec["metrics"] = point_metrics(cfg, result, limit=_limit_curve(options.get("limit_curve")))
            except (ValueError, FloatingPointError) as err:
                if why is None:
                    raise
                rec["metrics_error"] = f"{type(err).__name__}: {err}"
            if options.get("extra") and why is None and not result.exit_code:
                import importlib

                mod, _, fn = options["extra"]["fn"].partition(":")
                extra = getattr(importlib.import_module(mod), fn)(cfg, result, options["extra"].get("args") or {})
                arrays = extra.pop("_arrays", None)
                rec["extra"] = extra
                if arrays:
                    rec["arrays"] = {k: np.asarray(v) for k, v in arrays.items()}
        if why is not None:
            rec["status"], rec["error"] = "failed", why
        elif result.exit_code:
            rec["status"], rec["error"] = "failed", _exit_reason(result)
    except Exception as err:  # noqa: BLE001 - a failing point is a result, not the end of the sweep
        rec["status"] = "failed"
        rec["error"] = f"{type(err).__name__}: {err}"
        rec["traceback"] = "".join(traceback.format_exception(err)[-4:])
    rec["wall_time_s"] = time.monotonic() - t0
    return rec


ARRAYS_DIR = "arrays"


def save_arrays(out: Path, rec: dict[str, Any]) -> None:
    """Move a record's arrays into OUT/arrays/<key>.npz (written, fsync'd and renamed before
    the record is appended, so a recorded point always has its file); the record keeps the
    file's name under ``arrays``."""
    import numpy as np

    arrays = rec.get("arrays")
    if not isinstance(arrays, dict):
        return
    folder = out / ARRAYS_DIR
    folder.mkdir(exist_ok=True)
    path = folder / f"{rec['key']}.npz"
    tmp = folder / f".{rec['key']}.npz.tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    rec["arrays"] = f"{ARRAYS_DIR}/{path.name}"


def load_arrays(out: Path, rec: dict[str, Any]) -> dict[str, Any] | None:
    """The arrays a record's point stored (``save_arrays``), or None."""
    import numpy as np

    name = rec.get("arrays")
    if not isinstance(name, str) or not (Path(out) / name).exists():
        return None
    with np.load(Path(out) / name) as z:
        return {k: z[k] for k in z.files}


def _exit_reason(result) -> str:
    """'the loop stopped: <exit code name> (code N)' with the last error event when there is one."""
    from maglev_sim import loop

    code = int(result.exit_code)
    names = [n[5:].lower().replace("_", " ") for n in dir(loop) if n.startswith("EXIT_") and getattr(loop, n) == code]
    text = f"the loop stopped: {names[0] if names else 'exit code'} (code {code})"
    events = [e for e in (result.summary.get("events") or []) if isinstance(e, dict) and e.get("level", 0) >= 2
              and e.get("code") != "run_finished"]
    if events:   # the first error is the cause
        text += f": {events[0].get('code')}: {events[0].get('detail')}"
    return text


def probe_worker() -> dict[str, Any]:
    """What a worker runs before the sweep: can it import the project, which code. It imports
    what a point needs, so that the first point does not pay for the imports."""
    try:
        import maglev_analysis.spectra  # noqa: F401
        import maglev_bringup.simulate  # noqa: F401
        import maglev_bringup.sweep_metrics  # noqa: F401
        import maglev_sim.ride_comfort  # noqa: F401

        return {"ok": True, "code": code_fingerprint(), "python": sys.version.split()[0],
                "host": socket.gethostname(), "pid": os.getpid()}
    except Exception as err:  # noqa: BLE001
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "host": socket.gethostname()}


# ------------------------------------------------------------------------ the store
class ResultStore:
    """Append-only JSON lines, one record per finished point; a cut last line is dropped."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)

    def repair(self) -> int:
        """Cut a partial last line (a write killed half-way); returns the bytes removed."""
        if not self.path.exists():
            return 0
        data = self.path.read_bytes()
        if not data or data.endswith(b"\n"):
            return 0
        keep = data.rfind(b"\n") + 1
        with open(self.path, "r+b") as f:
            f.truncate(keep)
        return len(data) - keep

    def load(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        if not self.path.exists():
            return out
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "key" in rec:
                out[rec["key"]] = rec        # a retried point: the last record counts
        return out

    def append(self, rec: dict[str, Any]) -> None:
        line = json.dumps(rec, default=str) + "\n"
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(line)
            f.flush()
            os.fsync(f.fileno())


# ------------------------------------------------------------------------- progress
class Progress:
    """Plain-text progress lines: done / failed / skipped, rate, elapsed, ETA."""

    def __init__(self, total: int, skipped: int, stream: TextIO | None = None, min_interval: float = 1.0,
                 enabled: bool = True, invalid: int = 0) -> None:
        self.total, self.skipped, self.invalid = total, skipped, invalid
        self.todo = total - skipped - invalid
        self.done = self.failed = 0
        self.stream = stream or sys.stderr
        self.min_interval = min_interval
        self.enabled = enabled
        self.t0 = time.monotonic()
        self._last = 0.0

    def restart(self) -> None:
        """The points start now (after the cluster came up): rates and ETA count from here."""
        self.t0 = time.monotonic()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        now = time.monotonic()
        if now - self._last >= self.min_interval or self.done == self.todo:
            self._last = now
            self.emit()

    def line(self) -> str:
        el = time.monotonic() - self.t0
        rate = self.done / el if el > 0 and self.done else 0.0
        left = self.todo - self.done
        eta = _clock(left / rate) if rate > 0 else "?"
        n = self.skipped + self.invalid + self.done
        return (f"[sweep] {n}/{self.total} ({100 * n // max(self.total, 1)} %): {self.done - self.failed} done, "
                f"{self.failed} failed, " + (f"{self.invalid} invalid, " if self.invalid else "")
                + f"{self.skipped} skipped (already done) | {rate:.2f} points/s | "
                f"elapsed {_clock(el)} | ETA {eta}")

    def emit(self) -> None:
        if self.enabled:
            print(self.line(), file=self.stream, flush=True)


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


# ------------------------------------------------------------------------ execution
@dataclass
class SweepOutcome:
    """What a sweep run did; ``rows`` is the table (sweep order, finished points only)."""

    out: Path
    points: list[Point]
    records: dict[str, dict[str, Any]]
    rows: list[dict[str, Any]]
    ran: int
    skipped: int
    elapsed: float
    backend: str
    interrupted: bool = False
    files: dict[str, Path] = field(default_factory=dict)
    verify: dict[str, Any] | None = None

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] != "ok"]


class _Lock:
    """One sweep writes an output directory at a time (flock on OUT/.lock)."""

    def __init__(self, out: Path) -> None:
        import fcntl

        self._f = open(out / ".lock", "w")
        try:
            fcntl.flock(self._f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._f.close()
            raise SweepError(f"{out}: another sweep is writing there (lock {out / '.lock'})") from None

    def release(self) -> None:
        self._f.close()


def local_cluster(workers: int | None = None, quiet: bool = True):
    """A LocalCluster for sweeps: one process per worker, one thread each, all on 127.0.0.1."""
    import logging

    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address="127.0.0.1:0", worker_dashboard_address=None,
                        silence_logs=logging.ERROR if quiet else logging.WARNING, env=env,
                        death_timeout=30)


def run_sweep(points: Sequence[Point], out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              keep_bags: bool = False, retry_failed: bool = False, limit_curve: dict[str, Any] | None = None,
              progress: bool = True, stream: TextIO | None = None, axes: Sequence[Axis] = (),
              base: dict[str, Any] | None = None, figures: str | Sequence[str] = "headline",
              on_record: Callable[[Point, dict[str, Any]], None] | None = None) -> SweepOutcome:
    """Run the points not yet in OUT/points.jsonl, then write the table, figures and summary.

    Args:
        workers: LocalCluster workers (default: one per core); 0 runs in this process.
        scheduler: address of an existing Dask scheduler (then ``workers`` is ignored).
        keep_bags: write a run directory with the bag per point under OUT/runs/<key>/.
        retry_failed: run points recorded as failed again.
        limit_curve: {'example': True} (the shipped example curve), the curve's points, or None.
        figures: 'headline', 'all', 'none' or metric names.
    Raises:
        KeyboardInterrupt: after recording what finished and writing the outputs.
        SweepError: the output directory is in use, or the workers cannot run the project.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    stream = stream or sys.stderr
    lock = _Lock(out)
    store = ResultStore(out / RESULTS_FILE)
    t0 = time.monotonic()
    interrupted = False
    backend = "in-process"
    ran = 0
    try:
        cut = store.repair()
        if cut and progress:
            print(f"[sweep] dropped a partial last record ({cut} bytes) of {store.path}", file=stream)
        records = store.load()
        (out / "sweep.json").write_text(json.dumps(
            {"format": SWEEP_FORMAT, "base": base, "axes": [{"name": a.name, "values": list(a.values)} for a in axes],
             "points": [{"point": p.index, "key": p.key, "values": p.values} for p in points]},
            indent=1, default=str), encoding="utf-8")
        todo: list[Point] = []
        seen: set[str] = set()
        invalid = 0
        for p in points:
            if p.key in seen:
                continue
            seen.add(p.key)
            rec = records.get(p.key)
            if rec is not None and isinstance(rec.get("arrays"), str) and not (out / rec["arrays"]).exists():
                rec = None          # its arrays file is gone: run it again
            if rec is not None and not (retry_failed and rec.get("status") != "ok"):
                continue
            if p.config is None:   # invalid: recorded at once, nothing to run
                rec = {"key": p.key, "status": "failed", "error": p.error, "metrics": {}, "wall_time_s": 0.0,
                       "worker": None}
                store.append(rec)
                records[p.key] = rec
                invalid += 1
                continue
            todo.append(p)
        skipped = len(seen) - len(todo) - invalid
        bar = Progress(len(seen), skipped, stream=stream, enabled=progress, invalid=invalid)
        options = {"bag_dir": str((out / "runs").resolve()) if keep_bags else None, "limit_curve": limit_curve}

        def finished(p: Point, rec: dict[str, Any]) -> None:
            nonlocal ran
            save_arrays(out, rec)
            store.append(rec)
            records[p.key] = rec
            ran += 1
            bar.update(rec["status"] != "ok")
            if on_record:
                on_record(p, rec)

        if progress:
            print(f"[sweep] {len(points)} point(s), {len(seen)} distinct, {skipped} already in {store.path}, "
                  + (f"{invalid} invalid (recorded as failed), " if invalid else "") + f"{len(todo)} to run",
                  file=stream, flush=True)
        try:
            if todo and workers == 0 and scheduler is None:
                for p in todo:
                    finished(p, run_point(p.config, p.key, _point_options(options, p)))
            elif todo:
                backend = _run_on_dask(todo, options, finished, workers, scheduler, stream, progress, bar.restart)
        except KeyboardInterrupt:
            interrupted = True
        outcome = SweepOutcome(out, list(points), records, table_rows(points, records, axes), ran, skipped,
                               time.monotonic() - t0, backend, interrupted)
        outcome.files = write_outputs(outcome, axes, base, figures, limit_curve)
    finally:
        lock.release()
    if interrupted:
        if progress:
            print(f"[sweep] interrupted: {len(outcome.rows)} of {len(seen)} point(s) recorded in {store.path}; "
                  f"run the same command again to finish", file=stream, flush=True)
        raise KeyboardInterrupt
    return outcome


def _run_on_dask(todo: list[Point], options: dict[str, Any], finished, workers: int | None, scheduler: str | None,
                 stream: TextIO, progress: bool, ready: Callable[[], None]) -> str:
    from distributed import Client, as_completed

    cluster = None
    t0 = time.monotonic()
    if scheduler:
        client = Client(scheduler, timeout="30s")
        backend = f"Dask scheduler {scheduler}"
    else:
        cluster = local_cluster(workers)
        client = Client(cluster)
        backend = (f"LocalCluster, {len(cluster.workers)} worker(s) x 1 thread, scheduler {cluster.scheduler_address}, "
                   f"dashboard {cluster.dashboard_link}")
    futures: dict[Any, Point] = {}
    try:
        client.wait_for_workers(1, timeout=120)
        probes = client.run(probe_worker)
        bad = {w: r for w, r in probes.items() if not r.get("ok")}
        if bad:
            raise SweepError("worker(s) cannot run the project: " + "; ".join(f"{w}: {r['error']}"
                                                                              for w, r in bad.items())
                             + " (docs/sweeps.md: what workers need installed)")
        mine = code_fingerprint()
        other = sorted({r["code"] for r in probes.values()} - {mine})
        if other and progress:
            print(f"[sweep] WARNING: worker code {', '.join(other)} differs from this client's {mine}: "
                  f"the points run the workers' code", file=stream, flush=True)
        threads = sum(client.nthreads().values()) or 1
        if progress:
            dash = getattr(cluster, "dashboard_link", None) if cluster is not None else None
            print(f"[sweep] {backend}: {len(probes)} worker(s), {threads} thread(s), ready in "
                  f"{time.monotonic() - t0:.1f} s" + (f"; dashboard {dash}" if dash and _has_bokeh() else ""),
                  file=stream, flush=True)
        pending = iter(todo)
        ac = as_completed()
        ready()

        def submit() -> bool:
            p = next(pending, None)
            if p is None:
                return False
            f = client.submit(run_point, p.config, p.key, _point_options(options, p), pure=False,
                              key=f"maglev-point-{p.key}-{os.urandom(3).hex()}")
            futures[f] = p
            ac.add(f)
            return True

        for _ in range(2 * threads):   # a small window: queued points are not "in flight"
            if not submit():
                break
        for f in ac:
            p = futures.pop(f)
            try:
                rec = f.result()
            except Exception as err:  # noqa: BLE001 - e.g. KilledWorker: the worker process died
                rec = {"key": p.key, "status": "failed", "error": f"{type(err).__name__}: {err}", "metrics": {},
                       "wall_time_s": None, "worker": None}
            f.release()
            finished(p, rec)
            submit()
    finally:
        for f in list(futures):
            f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
    return backend


def _point_options(options: dict[str, Any], p: Point) -> dict[str, Any]:
    return {**options, "extra": p.extra} if p.extra else options


def _has_bokeh() -> bool:
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None


# --------------------------------------------------------------------------- the table
def table_rows(points: Sequence[Point], records: dict[str, dict[str, Any]], axes: Sequence[Axis] = ()
               ) -> list[dict[str, Any]]:
    """One row per finished point, in sweep order: point, key, axes, status, error, metrics, timing."""
    names = axis_names(points, axes)
    rows = []
    for p in points:
        rec = records.get(p.key)
        if rec is None:
            continue
        row: dict[str, Any] = {"point": p.index, "key": p.key}
        row.update({n: _plain(p.values.get(n)) for n in names})
        row["status"] = rec.get("status")
        row["error"] = rec.get("error")
        m = rec.get("metrics") or {}
        row.update({k: m.get(k) for k in METRICS})
        row["wall_time_s"] = rec.get("wall_time_s")
        row["worker"] = rec.get("worker")
        rows.append(row)
    return rows


def axis_names(points: Sequence[Point], axes: Sequence[Axis]) -> list[str]:
    names = [a.name for a in axes]
    for p in points:
        names.extend(n for n in p.values if n not in names)
    return names


def _plain(v: Any) -> Any:
    return v if v is None or isinstance(v, (bool, int, float, str)) else json.dumps(v)


def _arrow_table(rows: list[dict[str, Any]], columns: list[str]):
    import pyarrow as pa

    arrays, fields = [], []
    for c in columns:
        vals = [r.get(c) for r in rows]
        present = [v for v in vals if v is not None]
        if c in STRING_METRICS or c in ("key", "status", "error", "worker"):
            typ = pa.string()
        elif c in BOOL_METRICS:
            typ = pa.bool_()
        elif c in INT_METRICS or c == "point":
            typ = pa.int64()
        elif c in METRICS or c == "wall_time_s":
            typ = pa.float64()
        elif present and all(isinstance(v, bool) for v in present):
            typ = pa.bool_()
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            typ = pa.int64()
        elif present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            typ = pa.float64()
            vals = [None if v is None else float(v) for v in vals]
        else:
            typ = pa.string()
            vals = [None if v is None else str(v) for v in vals]
        arrays.append(pa.array(vals, type=typ))
        fields.append(pa.field(c, typ))
    return pa.Table.from_arrays(arrays, schema=pa.schema(fields))


def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)     # shortest round-trip form; inf / nan as such
    return str(v)


def write_table(rows: list[dict[str, Any]], out: Path) -> dict[str, Path]:
    """results.parquet and results.csv (the same columns)."""
    import csv

    import pyarrow.parquet as pq

    columns = list(rows[0]) if rows else ["point", "key", "status", "error", *METRICS, *TIMING_COLUMNS]
    parquet, csv_path = out / f"{TABLE_STEM}.parquet", out / f"{TABLE_STEM}.csv"
    pq.write_table(_arrow_table(rows, columns), parquet)
    with open(csv_path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([_csv_cell(r.get(c)) for c in columns])
    return {"parquet": parquet, "csv": csv_path}


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results.parquet."""
    import pyarrow.parquet as pq
    return pq.read_table(path).to_pylist()


# -------------------------------------------------------------------------- figures
def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _finite(v: Any) -> float:
    return float(v) if _is_number(v) and math.isfinite(v) else math.nan


def figure_metrics(rows: list[dict[str, Any]], which: str | Sequence[str]) -> list[str]:
    """The metrics to draw: numeric, finite somewhere, of 'headline', 'all', 'none' or a list."""
    if which == "none":
        return []
    names = list(HEADLINE) if which == "headline" else list(METRICS) if which == "all" else list(which)
    ok = [r for r in rows if r["status"] == "ok"]
    out = []
    for m in names:
        vals = {_finite(r.get(m)) for r in ok} - {math.nan}
        vals = {v for v in vals if math.isfinite(v)}
        if m in METRICS and vals and (which != "all" or len(vals) > 1 or len(ok) == 1):
            out.append(m)     # 'all' leaves out metrics that are the same at every point
    return out


def write_figures(rows: list[dict[str, Any]], axis_names: list[str], out: Path, metrics: list[str]) -> list[Path]:
    """fig_<metric>.png: a line over one varying axis, a heat map over two (lines per
    combination of the others beyond two; a scatter when two axes do not form a grid)."""
    if not metrics or not rows:
        return []
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = [r for r in rows if r["status"] == "ok"]
    varying = [n for n in axis_names if len({_canonical(r.get(n)) for r in rows}) > 1]
    paths = []
    for m in metrics:
        unit, meaning = METRICS[m]
        label = f"{m} [{unit}]" if unit else m
        fig, ax = plt.subplots(figsize=(7, 4.5))
        if not varying:
            ax.bar([0], [_finite(ok[0].get(m)) if ok else math.nan])
            ax.set_xticks([0], ["the point"])
            ax.set_ylabel(label)
        elif len(varying) == 1 or len(varying) > 2:
            _lines(ax, ok, varying[0], varying[1:], m)
            ax.set_ylabel(label)
        else:
            _heat(fig, ax, rows, varying[0], varying[1], m, label)
        failed = len(rows) - len(ok)
        ax.set_title(f"{meaning}" + (f"  ({failed} failed point(s): {'x' if len(varying) == 2 else 'not shown'})"
                                      if failed else ""), fontsize=9)
        fig.tight_layout()
        path = out / f"fig_{m}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def _axis_positions(values: list) -> tuple[list[float], list[str] | None]:
    """Numeric axis: the values; otherwise category positions and their labels."""
    if all(_is_number(v) for v in values):
        return [float(v) for v in values], None
    cats = []
    for v in values:
        if _canonical(v) not in [_canonical(c) for c in cats]:
            cats.append(v)
    return [float([_canonical(c) for c in cats].index(_canonical(v))) for v in values], [str(c) for c in cats]


def _lines(ax, ok: list[dict[str, Any]], x_name: str, others: list[str], metric: str, max_lines: int = 12) -> None:
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in ok:
        groups.setdefault(_canonical([r.get(o) for o in others]), []).append(r)
    for i, (g, rs) in enumerate(groups.items()):
        if i == max_lines:
            ax.text(0.01, 0.01, f"first {max_lines} of {len(groups)} combinations", transform=ax.transAxes,
                    fontsize=8)
            break
        xs, cats = _axis_positions([r.get(x_name) for r in rs])
        order = sorted(range(len(xs)), key=lambda k: xs[k])
        label = ", ".join(f"{o}={rs[0].get(o)}" for o in others) or None
        ax.plot([xs[k] for k in order], [_finite(rs[k].get(metric)) for k in order], "o-", ms=4, label=label)
        if cats:
            ax.set_xticks(range(len(cats)), cats)
    ax.set_xlabel(x_name)
    ax.grid(True, alpha=0.3)
    if others:
        ax.legend(fontsize=7)


def _heat(fig, ax, rows: list[dict[str, Any]], x_name: str, y_name: str, metric: str, label: str) -> None:
    """Cells of the x, y grid coloured by the metric; a failed point is an 'x'."""
    import numpy as np

    ok = [r for r in rows if r["status"] == "ok"]

    xs = sorted({_canonical(r.get(x_name)): r.get(x_name) for r in rows}.values(), key=_sort_key)
    ys = sorted({_canonical(r.get(y_name)): r.get(y_name) for r in rows}.values(), key=_sort_key)
    grid = np.full((len(ys), len(xs)), np.nan)
    cx = [_canonical(v) for v in xs]
    cy = [_canonical(v) for v in ys]
    for r in ok:
        grid[cy.index(_canonical(r.get(y_name))), cx.index(_canonical(r.get(x_name)))] = _finite(r.get(metric))
    mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, np.ma.masked_invalid(grid),
                         shading="flat", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label=label)
    step_x = max(1, len(xs) // 12)
    step_y = max(1, len(ys) // 12)
    ax.set_xticks(range(0, len(xs), step_x), [f"{v:.4g}" if _is_number(v) else str(v) for v in xs[::step_x]],
                  rotation=45 if len(xs) > 6 else 0, fontsize=8)
    ax.set_yticks(range(0, len(ys), step_y), [f"{v:.4g}" if _is_number(v) else str(v) for v in ys[::step_y]],
                  fontsize=8)
    ax.set_xlabel(x_name)
    ax.set_ylabel(y_name)
    for r in rows:
        if r["status"] != "ok":
            ax.plot(cx.index(_canonical(r.get(x_name))), cy.index(_canonical(r.get(y_name))), "x", color="r", ms=8)
    if grid.size <= 64 and np.isfinite(grid).any():
        lo, hi = np.nanmin(grid), np.nanmax(grid)
        for (i, j), v in np.ndenumerate(grid):
            if np.isfinite(v):
                light = hi > lo and (v - lo) / (hi - lo) > 0.6
                ax.text(j, i, f"{v:.3g}", ha="center", va="center", fontsize=7, color="k" if light else "w")


def _sort_key(v: Any) -> tuple:
    return (0, float(v), "") if _is_number(v) else (1, 0.0, str(v))


# -------------------------------------------------------------------------- summary
def write_outputs(outcome: SweepOutcome, axes: Sequence[Axis], base: dict[str, Any] | None,
                  figures: str | Sequence[str], limit_curve: dict[str, Any] | None) -> dict[str, Path]:
    out = outcome.out
    files = write_table(outcome.rows, out)
    names = axis_names(outcome.points, axes)
    figs = write_figures(outcome.rows, names, out, figure_metrics(outcome.rows, figures))
    files["summary"] = write_summary(outcome, names, base, figs, limit_curve)
    for p in figs:
        files[p.stem] = p
    return files


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return "not settled" if v == math.inf else f"{v:.4g}"
    return str(v)


def write_summary(outcome: SweepOutcome, axis_names: list[str], base: dict[str, Any] | None, figures: list[Path],
                  limit_curve: dict[str, Any] | None) -> Path:
    rows = outcome.rows
    distinct = len({p.key for p in outcome.points})
    ok = [r for r in rows if r["status"] == "ok"]
    lines = [f"# Sweep `{outcome.out}`", ""]
    defaults = RunConfig().as_dict()
    changed = {k: v for k, v in (base or {}).items() if k in defaults and v != defaults[k] and k != "duration"
               and k not in axis_names}
    lines.append(f"- base run: {', '.join(f'{k} = {v}' for k, v in changed.items()) or 'the defaults'}")
    for n in axis_names:
        vals = []
        for p in outcome.points:
            v = p.values.get(n)
            if v not in vals:
                vals.append(v)
        shown = ", ".join(_fmt(v) for v in vals[:12]) + (f", ... ({len(vals)} values)" if len(vals) > 12 else "")
        lines.append(f"- axis `{n}`: {shown}")
    pending = distinct - len({r['key'] for r in rows})
    lines.append(f"- points: {len(outcome.points)} ({distinct} distinct configs): {len(ok)} ok, "
                 f"{len(rows) - len(ok)} failed" + (f", {pending} not run yet" if pending else ""))
    lines.append(f"- this run: {outcome.ran} point(s) in {outcome.elapsed:.1f} s on {outcome.backend}, "
                 f"{outcome.skipped} skipped (already in {RESULTS_FILE})"
                 + (" — interrupted" if outcome.interrupted else ""))
    codes = sorted({str(outcome.records[r['key']].get('code')) for r in rows if outcome.records[r['key']].get('code')})
    if codes:
        lines.append(f"- code: {', '.join(codes)}" + (" (points from different code versions!)" if len(codes) > 1
                                                       else ""))
    if limit_curve:
        lines.append("- limit curve: " + ("the shipped EXAMPLE curve (maglev_sim/config/example_psd_limit.yaml), "
                                          "not a standard" if limit_curve.get("example") else
                                          f"{limit_curve.get('name')} ({limit_curve.get('source')})"))
    lines.append("- table: `results.parquet`, `results.csv` (one row per point; metric units in docs/sweeps.md)")
    failed = [r for r in rows if r["status"] != "ok"]
    if failed:
        lines += ["", "## Failed points", "", "| point | " + " | ".join(axis_names) + " | error |",
                  "|---|" + "---|" * len(axis_names) + "---|"]
        for r in failed[:50]:
            err = str(r["error"]).replace("|", "/").replace("\n", " ")
            lines.append(f"| {r['point']} | " + " | ".join(_fmt(r.get(n)) for n in axis_names) + f" | {err[:300]} |")
        if len(failed) > 50:
            lines.append(f"| ... | {len(failed) - 50} more in the table |")
    shown = [m for m in METRICS if any(_is_number(r.get(m)) for r in ok)]
    if shown:
        lines += ["", "## Metrics over the ok points", "", "| metric | unit | min | at | max | at |",
                  "|---|---|---|---|---|---|"]
        for m in shown:
            vals = [(r[m], r) for r in ok if _is_number(r.get(m)) and not math.isnan(r[m])]
            if not vals:
                continue
            lo = min(vals, key=lambda x: x[0])
            hi = max(vals, key=lambda x: x[0])
            at = lambda r: ", ".join(f"{n}={_fmt(r.get(n))}" for n in axis_names) or f"point {r['point']}"  # noqa: E731
            lines.append(f"| {m} | {METRICS[m][0]} | {_fmt(lo[0])} | {at(lo[1])} | {_fmt(hi[0])} | {at(hi[1])} |")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    if outcome.verify:
        v = outcome.verify
        lines += ["", "## Verify: the ROS 2 graph in lockstep against the numeric path", "",
                  f"{len(v['points'])} random point(s) (seed {v['seed']}), "
                  f"{'one process' if v['single_process'] else 'one process per node'}: largest |difference| "
                  f"of the /maglev/state arrays {v['max_abs_difference']:.3g} -> "
                  f"{'PASS (identical)' if v['max_abs_difference'] == 0 else 'PASS (round-off)' if v['passed'] else 'FAIL'}",
                  "", "| point | key | steps | max abs diff | worst field | graph wall time [s] |",
                  "|---|---|---|---|---|---|"]
        for e in v["points"]:
            lines.append(f"| {e['point']} | {e['key']} | {e.get('steps')} | {_fmt(e.get('max_abs_difference'))} | "
                         f"{e.get('worst_field') or e.get('error', '')} | {_fmt(e.get('graph_wall_time_s'))} |")
    if rows and len(rows) <= 60:
        cols = ["point", *axis_names, "status", *[m for m in HEADLINE if m in shown]]
        lines += ["", "## Table (headline metrics)", "", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for r in rows:
            lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    path = outcome.out / "summary.md"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- verify
STATE_FIELDS = ("guideway_displacement", "guideway_velocity", "primary_displacement", "primary_velocity",
                "secondary_displacement", "secondary_velocity", "primary_force_command", "primary_force",
                "secondary_force_command", "secondary_force")


def verify_points(outcome: SweepOutcome, n: int, seed: int = 0, single_process: bool = False,
                  domain_base: int | None = None, stream: TextIO | None = None, tolerance: float = 1e-12
                  ) -> dict[str, Any]:
    """Re-run ``n`` random ok points through the ROS 2 graph in lockstep (run_graph) and
    compare every /maglev/state array (and the flexible guideway's beam and midspan
    deflections) with a numeric run of the same config. Writes OUT/verify.json.

    Passes when the largest |difference| is at most ``tolerance`` times the field's largest
    |value| (the expectation is 0: the graph carries float64 exactly).
    """
    import numpy as np

    from maglev_analysis import read_bag

    from .graph_runner import run_graph
    from maglev_numeric.simulate import simulate

    stream = stream or sys.stderr
    ok = [p for p in outcome.points if p.config is not None and outcome.records.get(p.key, {}).get("status") == "ok"]
    uniq = list({p.key: p for p in ok}.values())
    chosen = sorted(random.Random(seed).sample(uniq, min(n, len(uniq))), key=lambda p: p.index)
    first = 150 + os.getpid() % 40        # default: 150..230, clear of the tests' 20..119
    entries = []
    for i, p in enumerate(chosen):
        cfg = RunConfig.from_mapping(p.config).replace(mode="lockstep", record=True)
        run_dir = outcome.out / "verify" / p.key
        import shutil
        shutil.rmtree(run_dir, ignore_errors=True)
        domain = domain_base + i if domain_base is not None else 150 + (first - 150 + i) % 81   # one per graph
        e: dict[str, Any] = {"point": p.index, "key": p.key, "values": p.values, "domain_id": domain}
        print(f"[sweep] verify {i + 1}/{len(chosen)}: point {p.index} ({p.values}) through the graph "
              f"(ROS_DOMAIN_ID {domain})", file=stream, flush=True)
        t0 = time.monotonic()
        try:
            graph = run_graph(cfg, run_dir, single_process=single_process, domain_id=domain, quiet=True)
            e["graph_wall_time_s"] = time.monotonic() - t0
            numeric = simulate(cfg)
            bag = read_bag(graph.bag_path)
            state = bag.topic("/maglev/state")
            e["steps"] = len(state)
            diffs: dict[str, float] = {}
            if len(state) != len(numeric.state["step"]) or not np.array_equal(state["step"], numeric.state["step"]):
                raise RuntimeError(f"the graph recorded {len(state)} states, the numeric path "
                                   f"{len(numeric.state['step'])}")
            pairs = [(f, state[f], numeric.state[f]) for f in STATE_FIELDS]
            if cfg.guideway != "rigid":
                pairs.append(("beam_deflection", state["beam_deflection"], numeric.state["beam_deflection"]))
                gw = bag.topic("/maglev/guideway")
                if gw is not None and len(gw) == len(state):
                    pairs.append(("midspan_deflection_all", gw["midspan_deflection"],
                                  numeric.state["midspan_deflection_all"]))
            worst_rel = 0.0
            for name, a, b in pairs:
                a = np.asarray(a, dtype=float).reshape(len(a), -1)
                b = np.asarray(b, dtype=float).reshape(len(b), -1)
                d = float(np.max(np.abs(a - b))) if a.size else 0.0
                diffs[name] = d
                scale = float(np.max(np.abs(b))) if b.size else 0.0
                worst_rel = max(worst_rel, d / scale if scale > 0 else d)
            e["differences"] = diffs
            e["max_abs_difference"] = max(diffs.values())
            e["worst_field"] = max(diffs, key=diffs.get)
            e["max_rel_difference"] = worst_rel
            e["passed"] = worst_rel <= tolerance
        except Exception as err:  # noqa: BLE001 - reported in the summary
            e["error"] = f"{type(err).__name__}: {err}"[:2000]
            e["passed"] = False
            e["max_abs_difference"] = math.nan
        entries.append(e)
    result = {"points": entries, "seed": seed, "single_process": single_process, "tolerance_rel": tolerance,
              "max_abs_difference": max((e["max_abs_difference"] for e in entries), default=0.0),
              "passed": all(e["passed"] for e in entries)}
    (outcome.out / "verify.json").write_text(json.dumps(result, indent=1, default=str), encoding="utf-8")
    outcome.verify = result
    return result


# ------------------------------------------------------------------------ the CLIs
def add_execution_arguments(parser, default_out: Path, what: str = "output directory", shown: str | None = None
                            ) -> None:
    """The execution flags every sweep-driven script shares (scripts/sweep.py,
    scripts/guideway_study.py, scripts/design.py): --out (reused: a rerun skips the points
    already recorded there), --workers, --scheduler, --retry-failed."""
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"{what} (default {shown or default_out}); rerun with the same --out to resume: points "
                             f"already recorded there are skipped")
    parser.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core; 0: in this process)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--retry-failed", action="store_true", help="run points recorded as failed again")


# ------------------------------------------------------------------------ one call
def sweep(base: dict[str, Any] | None = None, axes: dict[str, Iterable] | Sequence[Axis] = (),
          out: str | Path = "out/sweep", points_rows: Sequence[dict[str, Any]] | None = None, **kwargs: Any
          ) -> SweepOutcome:
    """Python API: ``sweep({'scenario': 'step'}, {'primary_gain': [1.3e8, 2.7e8]}, 'out/k')``.

    ``axes`` maps axis names to values (or is a list of Axis); ``kwargs`` go to run_sweep.
    """
    base = dict(base or {})
    if isinstance(axes, dict):
        axes = [Axis(check_axis_name(k), tuple(v)) for k, v in axes.items()]
    points = build_points(base, axes, points_rows)
    return run_sweep(points, out, axes=axes, base=base, **kwargs)


def base_mapping(cfg: RunConfig, explicit_duration: bool) -> dict[str, Any]:
    """A base run as a mapping for the points: the config's fields, with the duration left
    to each point (its scenario's, or the crossing's at its speed) unless it was given."""
    d = cfg.as_dict()
    if not explicit_duration:
        d["duration"] = None
    return d

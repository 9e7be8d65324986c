"""Running a sweep: the points not yet in the store, on Dask or in this process.

``run_sweep(points, out, ...)`` loads OUT's store (``maglev_sweeps.store``), records the
invalid points at once, runs the rest through a window of twice the worker threads (so only
that many are queued or running: what a SIGKILL of the client loses), appends each record
the moment it comes back, and writes the table, figures and summary from the store and the
point list in sweep order (so a resumed sweep writes the table of an unbroken one).
Ctrl-C / SIGTERM cancel the futures, close the cluster, write the outputs of what finished
and re-raise KeyboardInterrupt.

Where the points run: a LocalCluster (``local_cluster``: one worker process per core, one
thread each, scheduler, workers and dashboard on 127.0.0.1 only), an existing cluster
(``scheduler``), or this process (``workers=0``). Before the first point every worker runs
``maglev_sweeps.worker.probe_worker``: a worker that cannot import the project stops the
sweep with its error, one whose code fingerprint differs gives a warning.
"""
from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence, TextIO

from maglev_control.plugins import law_sources

from .axes import Axis, check_axis_name
from .errors import SweepError
from .points import SWEEP_FORMAT, Point, build_points
from .progress import SweepProgress
from .store import RESULTS_FILE, OutputLock, ResultStore, save_arrays
from .summary import write_outputs
from .table import table_rows
from .worker import code_fingerprint, probe_worker, run_point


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
    lock = OutputLock(out)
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
        _write_definition(out, points, axes, base)
        todo, distinct, invalid = _plan(points, records, store, out, retry_failed)
        skipped = distinct - len(todo) - invalid
        bar = SweepProgress(distinct, skipped, stream=stream, enabled=progress, invalid=invalid)
        options = {"bag_dir": str((out / "runs").resolve()) if keep_bags else None, "limit_curve": limit_curve,
                   "plugins": law_sources(p.config for p in todo)}   # plug-in laws' source: workers need no file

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
            print(f"[sweep] {len(points)} point(s), {distinct} distinct, {skipped} already in {store.path}, "
                  + (f"{invalid} invalid (recorded as failed), " if invalid else "") + f"{len(todo)} to run",
                  file=stream, flush=True)
        try:
            if todo and workers == 0 and scheduler is None:
                bar.start()
                for p in todo:
                    finished(p, run_point(p.config, p.key, _point_options(options, p)))
            elif todo:
                backend = _run_on_dask(todo, options, finished, workers, scheduler, stream, progress, bar.start)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            bar.close()
        outcome = SweepOutcome(out, list(points), records, table_rows(points, records, axes), ran, skipped,
                               time.monotonic() - t0, backend, interrupted)
        outcome.files = write_outputs(outcome, axes, base, figures, limit_curve)
    finally:
        lock.release()
    if interrupted:
        if progress:
            print(f"[sweep] interrupted: {len(outcome.rows)} of {distinct} point(s) recorded in {store.path}; "
                  f"run the same command again to finish", file=stream, flush=True)
        raise KeyboardInterrupt
    return outcome


def _write_definition(out: Path, points: Sequence[Point], axes: Sequence[Axis], base: dict[str, Any] | None) -> None:
    """OUT/sweep.json: the format, the base run, the axes, every point with its key."""
    (out / "sweep.json").write_text(json.dumps(
        {"format": SWEEP_FORMAT, "base": base, "axes": [{"name": a.name, "values": list(a.values)} for a in axes],
         "points": [{"point": p.index, "key": p.key, "values": p.values} for p in points]},
        indent=1, default=str), encoding="utf-8")


def _plan(points: Sequence[Point], records: dict[str, dict[str, Any]], store: ResultStore, out: Path,
          retry_failed: bool) -> tuple[list[Point], int, int]:
    """(the points to run, the number of distinct keys, the invalid ones): a key already
    recorded is skipped (unless failed and ``retry_failed``, or its arrays file is gone); an
    invalid point is recorded as failed at once (``records`` and the store get it)."""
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
    return todo, len(seen), invalid


def _run_on_dask(todo: list[Point], options: dict[str, Any], finished, workers: int | None, scheduler: str | None,
                 stream: TextIO, progress: bool, ready: Callable[[], None]) -> str:
    """The points on a Dask cluster (started here unless ``scheduler``); returns the backend's description."""
    from distributed import Client

    t0 = time.monotonic()
    cluster = None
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
        threads = _probe_workers(client, cluster, backend, t0, stream, progress)
        ready()
        _submit_window(client, todo, options, finished, futures, 2 * threads)
    finally:
        for f in list(futures):
            f.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
    return backend


def _probe_workers(client, cluster, backend: str, t0: float, stream: TextIO, progress: bool) -> int:
    """Every worker runs probe_worker (raises SweepError if one cannot run the project, warns
    when one runs other code); returns the cluster's threads."""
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
    return threads


def _submit_window(client, todo: list[Point], options: dict[str, Any], finished, futures: dict[Any, Point],
                   window: int) -> None:
    """Submit the points through a window of ``window`` futures (queued points are not "in
    flight"), hand each record to ``finished`` as it completes. A future that raises (e.g.
    KilledWorker: the worker process died) is the point's failed record."""
    from distributed import as_completed

    pending = iter(todo)
    ac = as_completed()

    def submit() -> bool:
        p = next(pending, None)
        if p is None:
            return False
        f = client.submit(run_point, p.config, p.key, _point_options(options, p), pure=False,
                          key=f"maglev-point-{p.key}-{os.urandom(3).hex()}")
        futures[f] = p
        ac.add(f)
        return True

    for _ in range(window):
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


def _point_options(options: dict[str, Any], p: Point) -> dict[str, Any]:
    return {**options, "extra": p.extra} if p.extra else options


def _has_bokeh() -> bool:
    import importlib.util
    return importlib.util.find_spec("bokeh") is not None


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

"""Running a sweep: the points not yet in the store, on Dask or in this process.

``run_sweep(points, out, ...)`` loads OUT's store (``maglev_sweeps.store``), records the
invalid points at once, runs the rest through a window of twice the worker threads (so only
that many are queued or running: what a SIGKILL of the client loses), appends each record
the moment it comes back, and writes the table, figures and summary from the store and the
point list in sweep order (so a resumed sweep writes the table of an unbroken one).
SIGINT (Ctrl-C) and SIGTERM (``StopSignals``, installed while a sweep runs in the main
thread): the first one stops the submitting, cancels the points in flight, writes the table,
figures and summary of what finished (marked interrupted; the rest runs on the same command
again), shuts the cluster down and raises ``SweepInterrupted`` naming the signal; a second
one is ignored while that happens. The LocalCluster's worker processes are started with both
signals blocked (``local_cluster``): a Ctrl-C reaches the terminal's whole process group, and
the client alone decides what the workers do, so no worker dies mid-point or prints a
traceback; the cluster's shutdown stops them.

Where the points run: a LocalCluster (``local_cluster``: one worker process per core, one
thread each, scheduler, workers and dashboard on 127.0.0.1 only), an existing cluster
(``scheduler``), or this process (``workers=0``). Before the first point every worker runs
``maglev_sweeps.worker.probe_worker``: a worker that cannot import the project stops the
sweep with its error, one whose code fingerprint differs gives a warning.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence, TextIO

from maglev_control.plugins import law_sources

from .axes import Axis, check_axis_name
from .errors import SweepError, SweepInterrupted
from .points import SWEEP_FORMAT, Point, build_points
from .progress import SweepProgress
from .refine import Refine, run_refinement
from .store import RESULTS_FILE, OutputLock, ResultStore, save_arrays
from .summary import write_outputs
from .table import table_rows
from .worker import code_fingerprint, probe_worker, run_point, run_points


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
    #: the signal that interrupted the sweep (signal.SIGINT / SIGTERM), if one did
    signum: int | None = None
    verify: dict[str, Any] | None = None
    #: --refine: the specification and each curve's result (maglev_sweeps.refine)
    refine: dict[str, Any] | None = None

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] != "ok"]


#: points of one structure per task: at least this many (fewer run one by one) ...
MIN_LANES = 4
#: ... and at most this many (a task cancelled by Ctrl-C loses at most these)
MAX_LANES = 64
#: the config keys that put two points in one ensemble task (the worker checks the rest:
#: maglev_numeric.ensemble.Lane.structure)
STRUCTURE_KEYS = ("duration", "control_rate", "cars", "magnets_per_car", "guideway", "coupling", "mode")

#: the signals a sweep stops on
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: run_sweep's ``extend``: (run one point, the records by key, parallel, stopped) -> the points asked for
Extend = Callable[[Callable[[Point], dict[str, Any]], dict[str, dict[str, Any]], bool, Callable[[], bool]],
                  Sequence[Point]]

#: [s] how often the client looks at the stop flag while it waits for points
POLL_INTERVAL = 0.05


class StopSignals:
    """SIGINT / SIGTERM while a sweep runs: the first one is recorded (``signum``) and the
    sweep's loops stop at their next look; a second one is ignored (the first is being
    handled: the outputs are being written, the cluster shut down). The handler only sets a
    flag, so it never lands inside Dask's code; only while a point runs in this process
    (``workers=0``, ``interruptible``) does it raise KeyboardInterrupt, to stop that point at
    once (it is not recorded: the rerun runs it). Installed only from the main thread (where
    Python runs signal handlers); elsewhere a sweep keeps the caller's handlers."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._interruptible = False

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def _handle(self, signum: int, frame: Any) -> None:
        if self.signum is not None:
            return
        self.signum = signum
        if self._interruptible:
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def installed(self) -> Iterator["StopSignals"]:
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        old = {s: signal.signal(s, self._handle) for s in STOP_SIGNALS}
        try:
            yield self
        finally:
            for s, handler in old.items():
                signal.signal(s, handler)

    @contextlib.contextmanager
    def interruptible(self) -> Iterator[None]:
        """A point runs in this process: the first signal raises KeyboardInterrupt in it."""
        if self.requested:
            raise KeyboardInterrupt
        self._interruptible = True
        try:
            yield
        finally:
            self._interruptible = False


@contextlib.contextmanager
def stop_signals_blocked() -> Iterator[None]:
    """SIGINT and SIGTERM blocked in this thread meanwhile. A thread started and a process
    spawned meanwhile inherit the blocked mask (POSIX: across fork and exec), so a
    LocalCluster made here has its IO-loop thread and its worker processes deaf to the
    signals of the process group (the workers are stopped by the cluster's shutdown, through
    the nanny's stop queue, or SIGKILL); a signal sent to this process meanwhile stays
    pending and is handled when the block ends (not lost).

    multiprocessing's resource tracker is started first: starting it unblocks both signals
    in the thread that starts it (``resource_tracker.ensure_running`` blocks, spawns, then
    unblocks rather than restoring the mask), which would be the cluster's IO-loop thread."""
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    old = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def local_cluster(workers: int | None = None, quiet: bool = True):
    """A LocalCluster for sweeps: one process per worker, one thread each, all on 127.0.0.1;
    its worker processes do not take SIGINT / SIGTERM from the process group
    (``stop_signals_blocked``): the client shuts them down."""
    import logging

    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    env = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
    with stop_signals_blocked():
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0", worker_dashboard_address=None,
                            silence_logs=logging.ERROR if quiet else logging.WARNING, env=env,
                            death_timeout=30)


def run_sweep(points: Sequence[Point], out: str | Path, *, workers: int | None = None, scheduler: str | None = None,
              keep_bags: bool = False, retry_failed: bool = False, limit_curve: dict[str, Any] | None = None,
              progress: bool = True, stream: TextIO | None = None, axes: Sequence[Axis] = (),
              base: dict[str, Any] | None = None, figures: str | Sequence[str] = "headline",
              on_record: Callable[[Point, dict[str, Any]], None] | None = None,
              refine: Refine | None = None, extend: Extend | None = None) -> SweepOutcome:
    """Run the points not yet in OUT/points.jsonl, then write the table, figures and summary.

    Args:
        workers: LocalCluster workers (default: one per core); 0 runs in this process.
        scheduler: address of an existing Dask scheduler (then ``workers`` is ignored).
        keep_bags: write a run directory with the bag per point under OUT/runs/<key>/.
        retry_failed: run points recorded as failed again.
        limit_curve: {'example': True} (the shipped example curve), the curve's points, or None.
        figures: 'headline', 'all', 'none' or metric names.
        refine: after the grid, refine each curve's extremum along one axis (maglev_sweeps.refine);
            the added points join the table, each curve's result OUT/refine.json and summary.md.
        extend: after the grid (and ``refine``), ``extend(run, records, parallel, stopped)`` may
            ask for more points as results come back (the study's refinement:
            maglev_studies.guideway.refine): ``run(point)`` runs one point on the sweep's Dask
            client (or in this process) and records it like the grid's; ``records`` the
            sweep's records by key (a point found there need not run); ``parallel``: run may be
            called from several threads at once; ``stopped()``: a signal asked the sweep to
            stop. Returns the points it asked for (they join the table).
    Raises:
        SweepInterrupted (a KeyboardInterrupt): SIGINT / SIGTERM (or Ctrl-C) stopped the
            sweep, after recording what finished and writing the outputs; ``signum`` and
            ``outcome`` say which signal and what was written.
        SweepError: the output directory is in use, or the workers cannot run the project.
    """
    stop = StopSignals()
    with stop.installed():
        outcome = _run_sweep(points, Path(out), stop, workers=workers, scheduler=scheduler, keep_bags=keep_bags,
                             retry_failed=retry_failed, limit_curve=limit_curve, progress=progress,
                             stream=stream or sys.stderr, axes=axes, base=base, figures=figures, on_record=on_record,
                             refine=refine, extend=extend)
    if outcome.interrupted or stop.requested:
        raise SweepInterrupted(outcome.signum or stop.signum or signal.SIGINT, outcome)
    return outcome


def _run_sweep(points: Sequence[Point], out: Path, stop: StopSignals, *, workers: int | None, scheduler: str | None,
               keep_bags: bool, retry_failed: bool, limit_curve: dict[str, Any] | None, progress: bool,
               stream: TextIO, axes: Sequence[Axis], base: dict[str, Any] | None, figures: str | Sequence[str],
               on_record: Callable[[Point, dict[str, Any]], None] | None, refine: Refine | None = None,
               extend: Extend | None = None) -> SweepOutcome:
    """run_sweep's body, with the stop flag ``stop`` (set by the first signal) looked at
    between points; the cluster (if one is started) is shut down after the outputs are written."""
    out.mkdir(parents=True, exist_ok=True)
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

        guard = threading.Lock()      # the refinement's curves record from their own threads

        def finished(p: Point, rec: dict[str, Any], counted: bool = True) -> None:
            nonlocal ran
            with guard:
                save_arrays(out, rec)
                store.append(rec)
                records[p.key] = rec
                ran += 1
                if counted:
                    bar.update(rec["status"] != "ok")
                if on_record:
                    on_record(p, rec)
        added: list[Point] = []
        refined: list[dict[str, Any]] = []

        if progress:
            print(f"[sweep] {len(points)} point(s), {distinct} distinct, {skipped} already in {store.path}, "
                  + (f"{invalid} invalid (recorded as failed), " if invalid else "") + f"{len(todo)} to run",
                  file=stream, flush=True)
        with contextlib.ExitStack() as cluster_scope:     # closed after the outputs are written
            try:
                if workers == 0 and scheduler is None:
                    if todo:
                        bar.start()
                    for task in tasks(todo, 1):
                        if stop.requested:
                            break
                        with stop.interruptible():
                            recs = _run_task(task, options)
                        for p, rec in zip(task, recs):
                            finished(p, rec)

                    def run_more(p: Point) -> dict[str, Any]:
                        with stop.interruptible():
                            rec = _run_task([p], options)[0]
                        finished(p, rec, counted=False)
                        return rec
                    parallel = False
                elif (todo or refine is not None or extend is not None) and not stop.requested:
                    client, cluster, backend = cluster_scope.enter_context(_dask_client(workers, scheduler))
                    if not stop.requested:
                        threads = _probe_workers(client, cluster, backend, t0, stream, progress)
                        bar.start()
                        _submit_window(client, tasks(todo, threads), options, finished, 2 * threads, stop)

                    def run_more(p: Point) -> dict[str, Any]:
                        f = client.submit(run_point, p.config, p.key, _point_options(options, p), pure=False,
                                          key=f"maglev-refine-{p.key}-{os.urandom(3).hex()}")
                        try:
                            rec = f.result()
                        except Exception as err:  # noqa: BLE001 - e.g. KilledWorker
                            rec = {"key": p.key, "status": "failed", "error": f"{type(err).__name__}: {err}",
                                   "metrics": {}, "wall_time_s": None, "worker": None}
                        finished(p, rec, counted=False)
                        return rec
                    parallel = True
                if refine is not None and not stop.requested:
                    def run_refined(p: Point) -> dict[str, Any]:
                        rec = run_more(p)
                        _refine_line(p, rec, refine, stream, progress)
                        return rec
                    added, refined = run_refinement(list(points), records, refine, base or {}, run_refined, parallel,
                                                    lambda: stop.requested)
                if extend is not None and not stop.requested:
                    added = added + list(extend(run_more, records, parallel, lambda: stop.requested))
            except KeyboardInterrupt:     # a point in this process stopped, or a Ctrl-C without our handler
                interrupted = True
            finally:
                bar.close()
            interrupted = interrupted or stop.requested
            every = list(points) + _new_keys(points, added)
            outcome = SweepOutcome(out, every, records, table_rows(every, records, axes), ran, skipped,
                                   time.monotonic() - t0, backend, interrupted,
                                   signum=stop.signum or (signal.SIGINT if interrupted else None))
            if refine is not None:
                outcome.refine = {"metric": refine.metric, "sense": refine.sense, "axis": refine.axis,
                                  "tolerance": refine.tol, "max_points_per_curve": refine.max_points,
                                  "limits": list(refine.limits) if refine.limits is not None else None,
                                  "method": "bounded Brent (scipy.optimize.minimize_scalar) inside the coarse "
                                            "best's bracket" + ("; a best at the grid's edge first followed beyond "
                                                                "it in grid steps up to the limits"
                                                                if refine.limits is not None else ""),
                                  "curves": refined}
                (out / "refine.json").write_text(json.dumps(outcome.refine, indent=1, default=str), encoding="utf-8")
            outcome.files = write_outputs(outcome, axes, base, figures, limit_curve)
            if interrupted and progress:
                left = distinct - len(outcome.rows)
                print(f"[sweep] interrupted ({signal.Signals(outcome.signum).name}): {len(outcome.rows)} of {distinct} "
                      f"point(s) recorded in {store.path}, the table and {outcome.files['summary'].name} written; run "
                      f"the same command again to run the other {left}"
                      + ("; shutting the cluster down" if backend != "in-process" else ""), file=stream, flush=True)
    finally:
        lock.release()
    return outcome


def _new_keys(points: Sequence[Point], added: Sequence[Point]) -> list[Point]:
    """The refinement's points not in the grid (one per key, renumbered after the grid's)."""
    seen = {p.key for p in points}
    out: list[Point] = []
    for p in added:
        if p.key not in seen:
            seen.add(p.key)
            p.index = len(points) + len(out)
            out.append(p)
    return out


def _refine_line(p: Point, rec: dict[str, Any], spec: Refine, stream: TextIO, progress: bool) -> None:
    if progress:
        y = (rec.get("metrics") or {}).get(spec.metric)
        print(f"[sweep] refine {spec.metric}:{spec.sense} {p.values} -> "
              + (f"{y:.6g}" if isinstance(y, (int, float)) else str(rec.get("status"))), file=stream, flush=True)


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


@contextlib.contextmanager
def _dask_client(workers: int | None, scheduler: str | None) -> Iterator[tuple[Any, Any, str]]:
    """(client, the LocalCluster started here or None, the backend's description); on exit
    the client is closed and the cluster shut down (its workers stopped and joined)."""
    from distributed import Client

    cluster = client = None
    try:
        if scheduler:
            client = Client(scheduler, timeout="30s")
            backend = f"Dask scheduler {scheduler}"
        else:
            cluster = local_cluster(workers)
            client = Client(cluster)
            backend = (f"LocalCluster, {len(cluster.workers)} worker(s) x 1 thread, scheduler "
                       f"{cluster.scheduler_address}, dashboard {cluster.dashboard_link}")
        yield client, cluster, backend
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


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


def tasks(todo: Sequence[Point], threads: int) -> list[list[Point]]:
    """The points as tasks: those of one structure (``STRUCTURE_KEYS``) in tasks of
    MIN_LANES..MAX_LANES points (about two per thread, so every worker gets work), run as
    the lanes of an ensemble (``worker.run_points``); a point with a worker-side analysis,
    or one of too few of its structure, is a task of its own. In sweep order within a task."""
    groups: dict[tuple, list[Point]] = {}
    out: list[list[Point]] = []
    for p in todo:
        if p.extra or p.config is None:
            out.append([p])
        else:
            groups.setdefault(tuple(repr(p.config.get(k)) for k in STRUCTURE_KEYS), []).append(p)
    for group in groups.values():
        size = min(MAX_LANES, max(MIN_LANES, -(-len(group) // (2 * max(1, threads)))))
        if len(group) < MIN_LANES:
            out += [[p] for p in group]
            continue
        out += [group[i:i + size] for i in range(0, len(group), size)]
    return out


def _run_task(task: list[Point], options: dict[str, Any]) -> list[dict[str, Any]]:
    if len(task) == 1:
        return [run_point(task[0].config, task[0].key, _point_options(options, task[0]))]
    return run_points([(p.config, p.key) for p in task], options)


def _submit_window(client, todo: list[list[Point]], options: dict[str, Any], finished, window: int,
                   stop: StopSignals | None = None) -> None:
    """Submit the tasks (lists of points, ``tasks``) through a window of ``window`` futures
    (queued tasks are not "in flight"), hand each point's record to ``finished`` as its task
    completes. A future that raises (e.g. KilledWorker: the worker process died) gives each
    of its points a failed record. When ``stop`` is requested nothing more is submitted and
    the futures in flight are cancelled (their points are not recorded: the rerun runs them)."""
    from distributed import as_completed

    pending = iter(todo)
    futures: dict[Any, list[Point]] = {}
    ac = as_completed()

    def submit() -> bool:
        task = next(pending, None)
        if task is None:
            return False
        if len(task) == 1:
            p = task[0]
            f = client.submit(run_point, p.config, p.key, _point_options(options, p), pure=False,
                              key=f"maglev-point-{p.key}-{os.urandom(3).hex()}")
        else:
            f = client.submit(run_points, [(p.config, p.key) for p in task], options, pure=False,
                              key=f"maglev-points-{task[0].key}-{len(task)}-{os.urandom(3).hex()}")
        futures[f] = task
        ac.add(f)
        return True

    try:
        for _ in range(window):
            if not submit():
                break
        while futures:
            batch = ac.next_batch(block=False)
            for f in batch:                  # what finished is recorded, also once a stop is asked for
                task = futures.pop(f)
                try:
                    result = f.result()
                    recs = [result] if len(task) == 1 else result
                except Exception as err:  # noqa: BLE001 - e.g. KilledWorker: the worker process died
                    recs = [{"key": p.key, "status": "failed", "error": f"{type(err).__name__}: {err}",
                             "metrics": {}, "wall_time_s": None, "worker": None} for p in task]
                f.release()
                for p, rec in zip(task, recs):
                    finished(p, rec)
                if not (stop and stop.requested):
                    submit()
            if stop and stop.requested:
                break
            if not batch:
                time.sleep(POLL_INTERVAL)
    finally:
        if futures:
            client.cancel(list(futures))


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

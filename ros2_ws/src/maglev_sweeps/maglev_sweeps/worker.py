"""What runs on a Dask worker: one point (``run_point``), several (``run_points``) and the
probe before the first point (``probe_worker``).

The task a worker gets is ``run_point(config_dict, key, options)`` or ``run_points([(config_dict,
key), ...], options)``: a reference to this module's function, the resolved configs as plain
data and the options. The worker rebuilds each ``RunConfig``, runs the numeric loop
(``maglev_numeric.simulate``, no ROS; the points of one structure of a ``run_points`` task as
the lanes of one ensemble, ``maglev_numeric.ensemble``, which gives each its single run's
numbers), checks for divergence, computes the metrics (``maglev_sweeps.metrics``) and returns
a record of scalars (a few kB) per point; no arrays, plant or controller objects are pickled,
nothing imports rclpy. A point that raises, stops early or diverges is a failed record, never
an exception.
"""
from __future__ import annotations

import hashlib
import os
import socket
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from maglev_bringup.graph_config import RunConfig
from maglev_control.plugins import install_sources

#: the project's Python packages whose source the code fingerprint covers. They are located,
#: not imported (maglev_studies depends on this package, not the other way round); the studies'
#: worker-side analyses (Point.extra) run on the workers, so their code counts too.
PACKAGES = ("maglev_sim", "maglev_control", "maglev_analysis", "maglev_bringup", "maglev_numeric", "maglev_sweeps",
            "maglev_studies")

_FINGERPRINT: str | None = None


def code_fingerprint() -> str:
    """12 hex digits over the source of the maglev packages and the study file (to tell
    whether the client and the workers run the same code)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        import importlib.util

        h = hashlib.sha256()
        for pkg in PACKAGES:
            spec = importlib.util.find_spec(pkg)
            if spec is None or spec.origin is None:
                h.update(f"{pkg}: missing\n".encode())
                continue
            root = Path(spec.origin).resolve().parent
            for f in sorted(root.rglob("*")):
                if f.suffix in (".py", ".yaml", ".csv") and "__pycache__" not in f.parts:
                    h.update(f"{pkg}/{f.relative_to(root)}\n".encode())
                    h.update(f.read_bytes())
        _FINGERPRINT = h.hexdigest()[:12]
    return _FINGERPRINT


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
            worker can write), ``limit_curve`` ({'example': True} or the curve's points),
            ``extra`` (the point's worker-side analysis, Point.extra), ``plugins`` (the
            source of the plug-in laws the points use: maglev_control.plugins.law_sources).
    Returns:
        {key, status 'ok' | 'failed', error, metrics, wall_time_s, worker, code}.
    """
    import numpy as np

    from maglev_numeric.simulate import simulate, simulate_run

    options = options or {}
    t0 = time.monotonic()
    rec = _new_record(key)
    try:
        install_sources(options.get("plugins"))   # plug-in laws importable here without their files
        cfg = RunConfig.from_mapping(config, where="sweep point")
        with np.errstate(over="ignore", invalid="ignore"):   # a diverging point is reported below
            if options.get("bag_dir"):
                import shutil
                run_dir = Path(options["bag_dir"]) / key
                shutil.rmtree(run_dir, ignore_errors=True)    # a run cut short by a kill
                result = simulate_run(cfg.replace(record=True), run_dir)
            else:
                result = simulate(cfg)
            _judge(cfg, result, options, rec)
    except Exception as err:  # noqa: BLE001 - a failing point is a result, not the end of the sweep
        _failed(rec, err)
    rec["wall_time_s"] = time.monotonic() - t0
    return rec


def run_points(items: list[tuple[dict[str, Any], str]], options: dict[str, Any] | None = None
               ) -> list[dict[str, Any]]:
    """Run several points (on a worker), those of one structure as the lanes of an ensemble
    (maglev_numeric.ensemble: each lane's numbers are its single run's); the records of
    ``run_point``, in the order given. Never raises. Points with a bag or a worker-side
    analysis run one by one."""
    import numpy as np

    from maglev_numeric.ensemble import simulate_ensemble

    options = options or {}
    if options.get("bag_dir") or options.get("extra") or len(items) == 1 or options.get("plugins"):
        return [run_point(config, key, options) for config, key in items]   # (a plug-in law is no lane)
    t0 = time.monotonic()
    records = [_new_record(key) for _, key in items]
    cfgs: list[tuple[int, RunConfig]] = []
    for i, (config, _) in enumerate(items):
        try:
            cfgs.append((i, RunConfig.from_mapping(config, where="sweep point")))
        except Exception as err:  # noqa: BLE001
            _failed(records[i], err)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            results = simulate_ensemble([cfg for _, cfg in cfgs])
    except Exception:  # noqa: BLE001 - one point's error must not cost the others: each alone
        return [records[i] if records[i]["status"] == "failed" else run_point(items[i][0], items[i][1], options)
                for i in range(len(items))]
    wall = (time.monotonic() - t0) / max(1, len(items))
    for (i, cfg), result in zip(cfgs, results):
        rec = records[i]
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                _judge(cfg, result, options, rec)
        except Exception as err:  # noqa: BLE001
            _failed(rec, err)
        rec["wall_time_s"] = wall
        if "ensemble" in result.summary:
            rec["ensemble_lanes"] = result.summary["ensemble"]["lanes"]
    return records


def _new_record(key: str) -> dict[str, Any]:
    return {"key": key, "status": "ok", "error": None, "metrics": {}, "worker": f"{socket.gethostname()}:{os.getpid()}",
            "code": code_fingerprint()}


def _failed(rec: dict[str, Any], err: BaseException) -> None:
    rec["status"] = "failed"
    rec["error"] = f"{type(err).__name__}: {err}"
    rec["traceback"] = "".join(traceback.format_exception(err)[-4:])


def _judge(cfg: RunConfig, result, options: dict[str, Any], rec: dict[str, Any]) -> None:
    """The point's metrics, its worker-side analysis and its status from its numeric run."""
    from .metrics import instability, point_metrics

    why = instability(cfg, result)
    try:
        rec["metrics"] = point_metrics(cfg, result, limit=_limit_curve(options.get("limit_curve")))
    except (ValueError, FloatingPointError) as err:
        if why is None:
            raise
        rec["metrics_error"] = f"{type(err).__name__}: {err}"
    if options.get("extra") and why is None and not result.exit_code:
        _run_extra(options["extra"], cfg, result, rec)
    if why is not None:
        rec["status"], rec["error"] = "failed", why
    elif result.exit_code:
        rec["status"], rec["error"] = "failed", _exit_reason(result)


def _run_extra(extra: dict[str, Any], cfg: RunConfig, result, rec: dict[str, Any]) -> None:
    """The point's own analysis ``extra['fn']`` ('module:function') into ``rec['extra']``; the
    arrays it returns under '_arrays' into ``rec['arrays']`` (the client stores them)."""
    import importlib

    import numpy as np

    mod, _, fn = extra["fn"].partition(":")
    out = getattr(importlib.import_module(mod), fn)(cfg, result, extra.get("args") or {})
    arrays = out.pop("_arrays", None)
    rec["extra"] = out
    if arrays:
        rec["arrays"] = {k: np.asarray(v) for k, v in arrays.items()}


def _exit_reason(result) -> str:
    """'the loop stopped: <exit code name> (code N)' with the last error event when there is one."""
    from maglev_sim.exit_codes import ExitCode

    code = int(result.exit_code)
    name = ExitCode(code).name.lower().replace("_", " ") if code in ExitCode._value2member_map_ else "exit code"
    text = f"the loop stopped: {name} (code {code})"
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
        import maglev_numeric.simulate  # noqa: F401
        import maglev_sim.ride_comfort  # noqa: F401
        import maglev_sweeps.metrics  # noqa: F401

        return {"ok": True, "code": code_fingerprint(), "python": sys.version.split()[0],
                "host": socket.gethostname(), "pid": os.getpid()}
    except Exception as err:  # noqa: BLE001
        return {"ok": False, "error": f"{type(err).__name__}: {err}", "host": socket.gethostname()}

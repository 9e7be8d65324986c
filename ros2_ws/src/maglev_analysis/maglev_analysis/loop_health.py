"""Loop health of a recorded run: command round trips, late/rejected/fallback steps, events.

Round trip = sensor publish -> command arrival [s] as the plant measured it
(``LoopStatus.*_round_trip``; NaN when no command came). Status codes are LoopStatus's
COMMAND_OK/LATE/REJECTED/FALLBACK. Missing commands are sensor steps that no
ActuatorCommand on that actuator's topic answers.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from maglev_sim.topics import EVENTS, LOOP_STATUS, PRIMARY_COMMAND, SECONDARY_COMMAND, SENSORS

from .bag_reader import Bag

STATUS_NAMES = {0: "ok", 1: "late", 2: "rejected", 3: "fallback"}
PERCENTILES = (50, 90, 99)
MAX_LISTED = 20
COMMAND_TOPICS = {"primary": PRIMARY_COMMAND, "secondary": SECONDARY_COMMAND}


def latency_stats(x: np.ndarray) -> dict[str, Any]:
    """count, count_nan, mean, p50/p90/p99, max [s] of round-trip samples (NaN excluded)."""
    x = np.asarray(x, dtype=float)
    finite = x[np.isfinite(x)]
    out: dict[str, Any] = {"count": int(finite.size), "count_nan": int(x.size - finite.size)}
    if finite.size:
        out["mean"] = float(finite.mean())
        for p, v in zip(PERCENTILES, np.percentile(finite, PERCENTILES)):
            out[f"p{p}"] = float(v)
        out["max"] = float(finite.max())
    else:
        out.update({"mean": None, **{f"p{p}": None for p in PERCENTILES}, "max": None})
    return out


def _runs(times: np.ndarray, mask: np.ndarray) -> list[list[float]]:
    """[start, end] times [s] of consecutive runs where mask is True (at most MAX_LISTED)."""
    if not mask.any():
        return []
    m = mask.astype(np.int8)
    edges = np.diff(np.concatenate([[0], m, [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0] - 1
    return [[float(times[a]), float(times[b])] for a, b in zip(starts[:MAX_LISTED], ends[:MAX_LISTED])]


def loop_health(bag: Bag) -> dict[str, Any]:
    """Every loop-health number of a run (JSON-ready)."""
    out: dict[str, Any] = {"actuators": {}, "events": [], "notes": []}
    status = bag.topic(LOOP_STATUS)
    sensors = bag.topic(SENSORS)
    for act in ("primary", "secondary"):
        entry: dict[str, Any] = {}
        if status is not None and len(status):
            t = status.stamp
            entry["round_trip_s"] = latency_stats(status[f"{act}_round_trip"])
            codes = status[f"{act}_status"].astype(int)
            counts = {name: int(np.sum(codes == c)) for c, name in STATUS_NAMES.items()}
            other = int(np.sum(~np.isin(codes, list(STATUS_NAMES))))
            if other:
                counts["unknown"] = other
            entry["status_counts"] = counts
            entry["status_intervals_s"] = {name: _runs(t, codes == c) for c, name in STATUS_NAMES.items()
                                           if c != 0 and counts[name]}
        cmd = bag.topic(COMMAND_TOPICS[act])
        if sensors is not None and len(sensors):
            answered = cmd["step"] if cmd is not None and len(cmd) else np.zeros(0, np.uint64)
            missing = ~np.isin(sensors["step"], answered)
            entry["commands"] = {"sensor_steps": int(len(sensors)), "answered": int((~missing).sum()),
                                 "missing": int(missing.sum()),
                                 "missing_intervals_s": _runs(sensors.stamp, missing)}
        out["actuators"][act] = entry
    if status is not None and len(status):
        out["deadline_missed"] = int(np.sum(status["deadline_missed"]))
        out["step_wall_time_s"] = latency_stats(status["step_wall_time"])
        steps = status["step"].astype(np.int64)
        out["loop_status_steps_skipped"] = int(np.sum(np.clip(np.diff(np.sort(steps)) - 1, 0, None))) \
            if steps.size > 1 else 0
    else:
        out["notes"].append(f"no {LOOP_STATUS} messages: latency and command statuses unknown")
    events = bag.topic(EVENTS)
    if events is not None:
        levels = {0: "INFO", 1: "WARN", 2: "ERROR"}
        for k in range(len(events)):
            out["events"].append({
                "time_s": float(events.stamp[k]), "step": int(events["step"][k]),
                "level": levels.get(int(events["level"][k]), str(int(events["level"][k]))),
                "source": str(events["source"][k]), "code": str(events["code"][k]),
                "detail": str(events["detail"][k])})
    return out

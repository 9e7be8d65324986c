"""The points of a sweep and their keys.

Every point is resolved to a full RunConfig (``RunConfig.from_mapping(base + values)
.as_dict()``: every value checked as a run checks it, defaults such as the scenario's
duration filled in) and keyed by ``config_key``: 16 hex digits of a sha256 over
``SWEEP_FORMAT`` and the canonical JSON of the resolved config (and of the point's
worker-side analysis, when it has one). Two axis paths to the same config share a key.
An invalid combination is a point without a config (recorded as failed, never sent).
"""
from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass
from typing import Any, Sequence

from maglev_bringup.graph_config import RunConfig
from maglev_sim.parameters import ParameterError

from .axes import Axis, set_value

SWEEP_FORMAT = "maglev_sweep/2"      # part of every key: bump it when a metric's definition changes
#                                     (2: guideway_amplification against the influence-line static maximum)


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


def canonical_json(obj: Any) -> str:
    """Sorted, compact JSON (anything else as its str): what keys hash and values compare by."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def config_key(resolved: dict[str, Any], extra: dict[str, Any] | None = None) -> str:
    """The point's key: 16 hex digits of sha256(format + resolved config [+ the point's
    worker-side analysis, when it has one] [+ its plug-in laws' identities: module and source
    hash, so an edited law's results are never reused])."""
    from maglev_control.plugins import law_identities

    laws = law_identities(resolved)
    text = (f"{SWEEP_FORMAT}\n{canonical_json(resolved)}" + (f"\n{canonical_json(extra)}" if extra else "")
            + (f"\n{canonical_json(laws)}" if laws else ""))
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


def base_mapping(cfg: RunConfig, explicit_duration: bool) -> dict[str, Any]:
    """A base run as a mapping for the points: the config's fields, with the duration left
    to each point (its scenario's, or the crossing's at its speed) unless it was given."""
    d = cfg.as_dict()
    if not explicit_duration:
        d["duration"] = None
    return d

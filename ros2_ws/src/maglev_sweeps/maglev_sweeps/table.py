"""The sweep's table: one row per finished point in sweep order, as Parquet and CSV.

Columns: point, key, every axis, status, error, every metric of ``maglev_sweeps.metrics.METRICS``
(units in docs/sweeps.md), wall time, worker. ``results.parquet`` is typed column by column
(Arrow: the metrics float64 / int64 / bool / string as declared, axis columns by their
values); ``results.csv`` has the same columns, floats in their shortest round-trip form.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

from .axes import Axis
from .metrics import METRICS
from .points import Point

TABLE_STEM = "results"
TIMING_COLUMNS = ("wall_time_s", "worker")
STRING_METRICS = ("comfort", "sperling")
BOOL_METRICS = ("limit_passes",)
INT_METRICS = ("air_gap_steps_below_limit", "worst_car", "loop_steps", "loop_fallback_steps", "loop_rejected",
               "loop_late", "loop_deaths", "loop_exit_code")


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
    """The table's axis columns: the axes', then any other value name of the points."""
    names = [a.name for a in axes]
    for p in points:
        names.extend(n for n in p.values if n not in names)
    return names


def _plain(v: Any) -> Any:
    return v if v is None or isinstance(v, (bool, int, float, str)) else json.dumps(v)


def _column_type(c: str, vals: list):
    """(Arrow type, values) of column ``c``: declared for the known columns, else by its values."""
    import pyarrow as pa

    present = [v for v in vals if v is not None]
    if c in STRING_METRICS or c in ("key", "status", "error", "worker"):
        return pa.string(), vals
    if c in BOOL_METRICS:
        return pa.bool_(), vals
    if c in INT_METRICS or c == "point":
        return pa.int64(), vals
    if c in METRICS or c == "wall_time_s":
        return pa.float64(), vals
    if present and all(isinstance(v, bool) for v in present):
        return pa.bool_(), vals
    if present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64(), vals
    if present and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64(), [None if v is None else float(v) for v in vals]
    return pa.string(), [None if v is None else str(v) for v in vals]


def _arrow_table(rows: list[dict[str, Any]], columns: list[str]):
    import pyarrow as pa

    arrays, fields = [], []
    for c in columns:
        typ, vals = _column_type(c, [r.get(c) for r in rows])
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

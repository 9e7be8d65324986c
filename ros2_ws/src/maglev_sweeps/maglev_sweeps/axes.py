"""Sweep axes and points files: ``--grid NAME=VALUES`` and ``--points FILE.csv``.

An axis is any ``RunConfig`` field (``speed``, ``primary_gain``, ``cars``, ...) or a key
inside a mapping field (``primary_actuator.model``, ``vehicle_parameters.secondary_damping``,
``sensors.air_gap_noise``), each with a list of values typed by the field's declaration:
``parse_axis`` reads comma lists and inclusive ``START:STOP:STEP`` ranges (decimal
arithmetic), ``read_points_csv`` an explicit list of points (docs/sweeps.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

from maglev_sim.actuators import PrimaryActuatorConfig, SecondaryActuatorConfig
from maglev_sim.parameters import VehicleParameters, did_you_mean
from maglev_sim.sensors import SensorConfig
from maglev_bringup.graph_config import RunConfig

from .errors import SweepError


@dataclass(frozen=True)
class Axis:
    """One swept parameter: a RunConfig field or 'field.key' of a mapping field."""

    name: str
    values: tuple


#: the keys of each mapping field, from the dataclass the run config checks the section with
#: (maglev_sim.run_params: ``check_section`` for the actuators and sensors, VehicleParameters for
#: ``vehicle_parameters``), so a misspelt nested axis is refused before any point is built
SECTIONS: dict[str, type] = {"primary_actuator": PrimaryActuatorConfig, "secondary_actuator": SecondaryActuatorConfig,
                             "sensors": SensorConfig, "vehicle_parameters": VehicleParameters}


def _kinds() -> dict[str, type]:
    return {f.name: f.metadata["kind"] for f in RunConfig.fields_declared()}


def section_keys(field: str) -> list[str] | None:
    """The keys a mapping field takes (None: a mapping whose keys are not declared)."""
    import dataclasses

    cls = SECTIONS.get(field)
    return [f.name for f in dataclasses.fields(cls)] if cls is not None else None


def check_axis_name(name: str) -> str:
    """The canonical axis name ('-' read as '_'); raises SweepError naming the nearest field
    (or, for ``FIELD.KEY``, the nearest key of that section)."""
    name = name.strip().replace("-", "_")
    kinds = _kinds()
    top, _, sub = name.partition(".")
    if top not in kinds:
        raise SweepError(f"axis {name!r}: not a run parameter" + did_you_mean(top, list(kinds))
                         + f"; valid: {', '.join(kinds)}")
    if sub and kinds[top] is not dict:
        raise SweepError(f"axis {name!r}: {top!r} is not a mapping, so it has no key {sub!r}")
    if not sub and kinds[top] is dict:
        raise SweepError(f"axis {name!r}: {top!r} is a mapping: sweep one of its keys, e.g. {top}.KEY")
    keys = section_keys(top) if sub else None
    if keys is not None and sub not in keys:
        raise SweepError(f"axis {name!r}: {top!r} has no key {sub!r}" + did_you_mean(sub, keys)
                         + f"; valid: {', '.join(keys)}")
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
    empty cell keeps the base value; blank lines and ``#`` lines are skipped. Every error
    names the file and its line (``FILE:LINE``), the header's included."""
    import csv

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise SweepError(f"--points {path}: {err.strerror}") from None
    except UnicodeDecodeError as err:
        raise SweepError(f"--points {path}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    lines = [(n, ln) for n, ln in enumerate(text.splitlines(), 1) if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise SweepError(f"--points {path}: empty (expected a header of axis names and one point per row)")
    (head_no, head), rows_text = lines[0], lines[1:]
    header = next(csv.reader([head]))
    names: list[str] = []
    for col, h in enumerate(header, 1):
        try:
            name = check_axis_name(h)
        except SweepError as err:
            raise SweepError(f"--points {path}:{head_no}: column {col}: {err}") from None
        if name in names:
            raise SweepError(f"--points {path}:{head_no}: column {name!r} is given twice (columns "
                             f"{names.index(name) + 1} and {col}): expected each axis once")
        names.append(name)
    rows = []
    for line_no, line in rows_text:
        cells = next(csv.reader([line]))
        if len(cells) != len(names):
            raise SweepError(f"--points {path}:{line_no}: {len(cells)} cell(s), the header ({path}:{head_no}) has "
                             f"{len(names)}")
        try:
            rows.append({n: parse_value(n, c) for n, c in zip(names, cells) if c.strip()})
        except SweepError as err:
            raise SweepError(f"--points {path}:{line_no}: {err}") from None
    if not rows:
        raise SweepError(f"--points {path}: no rows (a header at line {head_no}, expected one point per row after it)")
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

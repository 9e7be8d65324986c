"""The ``steady`` run parameter: how a crossing reaches the repetitive ("steady") state of a
line of identical spans (no rclpy).

* ``""`` (default): the line as given (``spans``), nothing measured specially.
* ``"lead-in SECONDS"``: the line gets enough spans that the measured span (single spans)
  or two-span beam starts SECONDS after the front magnet's entry (``lead_in_spans``; it
  sets ``spans``).
* ``"exact"``: the measured span / beam starts from the fixed point of the one-span map of
  the whole loop (maglev_numeric.steady; the numeric path only).

The measured span / beam is the last but one (``measured_unit``): its exit is an interior
support, like every span's of the repeating line. With either mode its entry falls on a
sample: ``place_entry`` moves ``start_time`` later by less than one control period when it
would not (the vehicle waits on the rigid approach that much longer; the run records the
start time it used). The parsing and these rules are here; what the numeric path does
with them is maglev_numeric.steady; docs/guideway.md, "The repetitive state in the plant".
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from maglev_sim.parameters import ParameterError, short_repr

STEADY_HELP = ("crossing of a line of identical spans, measured on the last span but one (two_span: beam): "
               "'exact' starts it from the loop's repetitive state, the fixed point of the one-span map "
               "(simulate.py only), 'lead-in SECONDS' sets spans so that it starts SECONDS after the entry ('' = the "
               "line as given; docs/guideway.md)")


class Steady(NamedTuple):
    """A parsed ``steady`` value: mode '' | 'exact' | 'lead-in', and the lead-in [s] (or None)."""

    mode: str
    seconds: float | None = None


def parse_steady(value: Any) -> Steady:
    """'' | 'exact' | 'lead-in SECONDS' (SECONDS > 0, finite). Raises ParameterError."""
    expected = "expected 'exact', 'lead-in SECONDS' (a lead-in > 0 s, e.g. 'lead-in 2.5') or '' (the line as given)"
    if not isinstance(value, str):
        raise ParameterError(f"steady = {short_repr(value)}: {expected}")
    words = value.replace(":", " ").split()
    if not words:
        return Steady("")
    if words == ["exact"]:
        return Steady("exact")
    if words[0] in ("lead-in", "lead_in", "leadin") and len(words) == 2:
        try:
            seconds = float(words[1])
        except ValueError:
            seconds = math.nan
        if math.isfinite(seconds) and seconds > 0:
            return Steady("lead-in", seconds)
        raise ParameterError(f"steady = {short_repr(value)}: the lead-in {short_repr(words[1])} is not a time > 0 s: "
                             f"{expected}")
    raise ParameterError(f"steady = {short_repr(value)}: {expected}")


def lead_in_spans(layout: str, speed: float, span_length: float, seconds: float) -> int:
    """Spans of a line whose measured span (single_span) / beam (two_span), the last but one,
    starts at least ``seconds`` [s] after the front magnet's entry at ``speed`` [m/s]; at
    least one span (beam) before it and one after it."""
    ahead = math.ceil(seconds * speed / span_length - 1e-9)
    if layout == "single_span":
        return max(3, ahead + 2)
    return 2 * max(1, math.ceil(ahead / 2)) + 4


def measured_unit(spans: int, layout: str) -> int:
    """Index of the measured span (two_span: beam): the last but one, whose exit is an interior
    support as every span's of the repeating line is (the last span's exit is the line's end,
    which the plant steps slightly differently: docs/guideway.md)."""
    units = spans // 2 if layout == "two_span" else spans
    return units - 2


def measured_too_early(mode: str, unit: int, behind: int, layout: str) -> str:
    """The reason a measured unit ``unit`` cannot start from a repetitive state when the train
    loads ``behind`` units behind its front magnet's: they would be the rigid approach."""
    what = "beam" if layout == "two_span" else "span"
    need = (behind + 2) * (2 if layout == "two_span" else 1)
    return (f"steady = {mode!r}: the train still loads {behind} {what}(s) behind the front magnet's when it enters "
            f"the measured {what} ({what} {unit}, the last but one), whose modal states are part of the repeating "
            f"state: expected spans >= {need} (the measured {what} with {behind} before it)")


def measured_entry(start_time: float, spans: int, layout: str, span_length: float, speed: float) -> float:
    """[s] when the front magnet enters the measured unit (``measured_unit``)."""
    per_unit = 2 if layout == "two_span" else 1
    return start_time + measured_unit(spans, layout) * per_unit * span_length / speed


def place_entry(start_time: float, entry: float, period: float) -> float:
    """The start time [s] (>= ``start_time``, later by less than ``period``) that puts the
    measured unit's entry ``entry`` [s] on a sample k T."""
    k = entry / period
    if abs(k - round(k)) <= 1e-9 * max(1.0, abs(k)):
        return start_time
    return start_time + (math.ceil(k) - k) * period


def resolve_steady(cfg: Any) -> None:
    """Check ``cfg.steady`` against the run and apply it: a lead-in sets ``spans``; the measured
    entry is put on the sampling grid (``start_time``); a defaulted crossing duration follows. Raises
    ParameterError (a steady state of something that is not a crossing of flexible spans)."""
    steady = parse_steady(cfg.steady)
    if not steady.mode:
        return
    if cfg.scenario != "crossing" or cfg.guideway == "rigid":
        raise ParameterError(f"steady = {short_repr(cfg.steady)} with scenario = {short_repr(cfg.scenario)} on "
                             f"guideway = {short_repr(cfg.guideway)}: the repetitive state is that of a crossing of a line of "
                             "identical spans: expected scenario crossing with guideway single_span or two_span")
    speed, length = cfg.vehicle_speed(), cfg.beam().span_length
    if steady.mode == "exact" and measured_unit(cfg.spans, cfg.guideway) < 0:
        need = 4 if cfg.guideway == "two_span" else 2
        raise ParameterError(f"steady = 'exact' with spans = {cfg.spans} ({cfg.guideway}): the measured "
                             f"{'beam' if cfg.guideway == 'two_span' else 'span'} is the last but one (its exit an "
                             f"interior support, as in the repeating line): expected spans >= {need}")
    if steady.mode == "exact":
        from maglev_sim.guideway_coupling import units_behind

        offsets = cfg.consist().magnet_offsets
        behind = units_behind(float(offsets.max()), length * (2 if cfg.guideway == "two_span" else 1))
        if measured_unit(cfg.spans, cfg.guideway) < behind:
            raise ParameterError(measured_too_early("exact", measured_unit(cfg.spans, cfg.guideway), behind,
                                                    cfg.guideway))
    if steady.mode == "lead-in":
        cfg.spans = lead_in_spans(cfg.guideway, speed, length, steady.seconds)
    entry = measured_entry(cfg.start_time, cfg.spans, cfg.guideway, length, speed)
    cfg.start_time = place_entry(cfg.start_time, entry, cfg.control_period)

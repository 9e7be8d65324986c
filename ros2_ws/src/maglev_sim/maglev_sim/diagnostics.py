"""What each node reports on ``/diagnostics`` (no rclpy).

Every node of a run publishes a ``diagnostic_msgs/DiagnosticArray`` about once a second
(``DIAGNOSTICS_PERIOD``), as ROS drivers do, so Foxglove's diagnostics panel, ``rqt_runtime_monitor``
or any ROS diagnostics tool shows a long run's health live; the recorder records the topic
like every other (logged at the latest simulated stamp; the message's own header stamp is
the node's wall clock, as ROS diagnostics are). One ``DiagnosticStatus`` per node, named
``<node>: <what>``, hardware_id ``maglev``, its values as text key/value pairs:

- every node: ``rss_mb``, its resident memory [MB, 10^6 bytes];
- the plant (``loop``): the step, and per interval (since its last report) the missed
  deadlines (real time) and per controller the late commands and the fallback steps, with
  the totals, whether the controller is dead and how often it died and came back (a
  restart); level ERROR while a controller is dead, WARN for an interval with misses, late
  commands or fallbacks, else OK;
- a controller (``controller``): the samples answered and the unusable ones (WARN while the
  interval had unusable samples);
- the recorder (``recorder``): the bag's size [MB] and files, the messages recorded, the
  free disk [MB] against ``min_free_disk_mb`` (ERROR once it is below: the disk guard).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: diagnostic_msgs/DiagnosticStatus levels
OK, WARN, ERROR, STALE = 0, 1, 2, 3
HARDWARE_ID = "maglev"


@dataclass
class Status:
    """One DiagnosticStatus: level, its name's second part, message, values (text)."""

    what: str
    level: int = OK
    message: str = ""
    values: dict[str, str] = field(default_factory=dict)


def rss_mb() -> float:
    """This process's resident set size [MB, 10^6 bytes] (psutil)."""
    import psutil

    return psutil.Process().memory_info().rss / 1e6


def text(value: Any) -> str:
    """A value as the text of a KeyValue (floats with 6 significant digits, bools lower case)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class LoopHealth:
    """The plant's loop health per interval: counts since the last :meth:`status`.

    Args:
        loop: the ControlLoop (its ``channels``' counters, ``step``, ``finished``).
        pacing: the pacing (real time: ``deadlines.misses``).
        external: the controllers run by foreign nodes (named as such).
    """

    def __init__(self, loop: Any, pacing: Any, external: list[str] | tuple[str, ...] = ()) -> None:
        self.loop, self.pacing, self.external = loop, pacing, tuple(external)
        self._last: dict[str, int] = {}

    def _delta(self, key: str, total: int) -> int:
        d = total - self._last.get(key, 0)
        self._last[key] = total
        return d

    def status(self, started: bool) -> Status:
        loop = self.loop
        deadlines = getattr(self.pacing, "deadlines", None)
        misses = int(deadlines.misses) if deadlines is not None else 0
        values: dict[str, Any] = {"step": loop.step, "steps_planned": loop.settings.n_steps,
                                  "mode": loop.settings.mode,
                                  "deadline_misses_last_interval": self._delta("misses", misses),
                                  "deadline_misses_total": misses}
        dead, worse = [], False
        for name, ch in loop.channels.items():
            c = ch.counters
            late = self._delta(f"{name}.late", c.late)
            fallback = self._delta(f"{name}.fallback", c.fallback_steps)
            values.update({f"{name}_late_commands_last_interval": late, f"{name}_late_commands_total": c.late,
                           f"{name}_fallback_steps_last_interval": fallback,
                           f"{name}_fallback_steps_total": c.fallback_steps, f"{name}_dead": bool(ch.dead),
                           f"{name}_deaths": c.deaths, f"{name}_recoveries": c.recoveries})
            if name in self.external:   # a foreign node: it reports nothing on /diagnostics itself
                values[f"{name}_controller"] = "external (publishes no diagnostics of its own)"
            worse = worse or late > 0 or fallback > 0
            if ch.dead:
                dead.append(name)
        worse = worse or values["deadline_misses_last_interval"] > 0
        if not started:
            level, message = OK, "waiting for the graph"
        elif loop.finished:
            level, message = (OK if not loop.exit_code else ERROR), f"finished (exit code {int(loop.exit_code or 0)})"
        elif dead:
            level, message = ERROR, f"{' and '.join(dead)} controller dead: passive fallback"
        elif worse:
            level, message = WARN, "missed deadlines, late commands or fallbacks in the last interval"
        else:
            level, message = OK, f"running, step {loop.step} of {loop.settings.n_steps}"
        return Status("loop", level, message, {k: text(v) for k, v in values.items()})

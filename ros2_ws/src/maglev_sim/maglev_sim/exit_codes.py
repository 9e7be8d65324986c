"""Exit codes of every process and script of the project: the one table (no rclpy).

docs/exit-codes.md lists the same table (tests/test_exit_codes.py holds the two equal). A
script's code is the worst of its runs'; a node's is the loop's for the plant.
"""
from __future__ import annotations

from enum import IntEnum


class ExitCode(IntEnum):
    """What a process's exit status means."""

    OK = 0                    # done
    FAILED = 1                # a run failed: a node died, a file could not be written (the disk filled)
    BAD_INPUT = 2             # refused before anything ran: a flag, parameter, file or value that is wrong
    STARTUP_TIMEOUT = 3       # the plant: the graph did not connect within startup_timeout
    DIVERGED = 4              # the loop stopped a run that diverged (plant_diverged, unstable)
    RECORDING_INCOMPLETE = 5  # the recorder closed the bag with messages missing after its drain timeout
    TOUCHDOWN = 6             # the loop stopped the run at a touchdown (air gap < 0, touchdown: stop)
    DISK_LOW = 7              # the free disk space fell below min_free_disk_mb: the run stopped before the disk filled
    INTERRUPTED = 130         # SIGINT (Ctrl-C): every node stopped, the bag closed
    TERMINATED = 143          # SIGTERM: as SIGINT


#: one line per code, for --help texts and the docs table
MEANINGS: dict[ExitCode, str] = {
    ExitCode.OK: "done",
    ExitCode.FAILED: "a run failed (a node died, a file could not be written); what was recorded stays readable",
    ExitCode.BAD_INPUT: "refused before anything ran: the message names the bad flag, parameter, file or value",
    ExitCode.STARTUP_TIMEOUT: "the graph did not connect within startup_timeout (the plant)",
    ExitCode.DIVERGED: "the loop diverged and was stopped (events plant_diverged / unstable); the run directory "
                       "is complete up to the stop",
    ExitCode.RECORDING_INCOMPLETE: "the recorder closed the bag with messages missing after its drain timeout",
    ExitCode.TOUCHDOWN: "a magnet touched the guideway (air gap < 0) and the loop stopped the run (touchdown: "
                        "stop); the run directory is complete up to the stop",
    ExitCode.DISK_LOW: "the free disk space fell below min_free_disk_mb (event disk_low) and the run was stopped "
                       "before the disk filled; the run directory is complete up to the stop",
    ExitCode.INTERRUPTED: "interrupted by SIGINT (Ctrl-C): every node stopped, the bag closed",
    ExitCode.TERMINATED: "terminated by SIGTERM: every node stopped, the bag closed",
}

#: the codes with which the loop itself stops a run, and the events that say why
LOOP_STOPS: dict[ExitCode, tuple[str, ...]] = {
    ExitCode.DIVERGED: ("plant_diverged", "unstable"),
    ExitCode.TOUCHDOWN: ("touchdown",),
}
#: every stop event of the loop (maglev_sim.loop)
STOP_EVENTS: tuple[str, ...] = tuple(code for codes in LOOP_STOPS.values() for code in codes)
#: the codes with which another node asks the plant to stop a run, and the events that ask
#: (published on /maglev/events by that node; the plant stops between two steps:
#: maglev_sim.runner.LoopRunner.request_stop)
REQUESTED_STOPS: dict[ExitCode, tuple[str, ...]] = {
    ExitCode.DISK_LOW: ("disk_low",),
}
#: event code -> the exit code of the run it stops
STOP_REQUEST_CODES: dict[str, ExitCode] = {e: code for code, events in REQUESTED_STOPS.items() for e in events}
#: the plant's event (in its summary) when it stops a run another node asked it to stop
STOP_REQUESTED_EVENT = "stop_requested"
#: the codes and events with which a run stops before its end, cleanly (complete up to the stop)
CLEAN_STOPS: dict[ExitCode, tuple[str, ...]] = {**LOOP_STOPS,
                                                **{code: (STOP_REQUESTED_EVENT,) for code in REQUESTED_STOPS}}


def meaning(code: int) -> str:
    """The table's line for ``code`` (or that it is not one of the project's)."""
    try:
        return MEANINGS[ExitCode(code)]
    except ValueError:
        return f"exit code {code} is not one of the project's (docs/exit-codes.md)"

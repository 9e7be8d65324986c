"""SCHED_FIFO for the loop's processes (``realtime_priority`` in the run config), like
pendulum_control's real-time option: optional, never required.

The graph runner starts the plant and the controller processes (or the single graph
process) under ``chrt --fifo N`` (util-linux), so every thread of the process, the DDS
threads included, runs at that priority from its first instruction. Whether the OS allows
it is checked once, up front, by running ``chrt --fifo N true``: root, CAP_SYS_NICE or an
RLIMIT_RTPRIO >= N (``ulimit -r``) is needed. The recorder (its own process) runs one
priority below the loop (``recorder_priority``): a 1 kHz run writes about 5,000 messages a
second, and a recorder at normal priority on a loaded machine lags past the data topics'
1,000-deep history and loses samples; below the loop it can never delay a step.
"""
from __future__ import annotations

import functools
import shutil
import subprocess

from maglev_sim.parameters import ParameterError

MAX_PRIORITY = 99


def check_priority(priority: int) -> int:
    """``priority`` if it is 0 (normal scheduling) or a SCHED_FIFO priority 1..99, else ParameterError."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 0 <= priority <= MAX_PRIORITY:
        raise ParameterError(f"realtime_priority = {priority!r}: expected 0 (normal scheduling) or a SCHED_FIFO "
                             f"priority 1..{MAX_PRIORITY}")
    return priority


def recorder_priority(loop_priority: int) -> int:
    """SCHED_FIFO priority of the recorder's process: one below the loop's (1 if that is 1), 0 without."""
    return max(1, loop_priority - 1) if check_priority(loop_priority) else 0


def fifo_prefix(priority: int) -> list[str]:
    """The command prefix that runs a process under SCHED_FIFO ``priority`` ([] for 0).

    Whether the OS allows it is asked once per priority and process (it does not change
    while the process runs).

    Raises:
        ParameterError: the priority is out of 0..99, chrt is missing, or the OS refuses it.
    """
    if check_priority(priority) == 0:
        return []
    return list(_allowed_prefix(priority))


@functools.lru_cache(maxsize=None)
def _allowed_prefix(priority: int) -> tuple[str, ...]:
    chrt = shutil.which("chrt")
    if chrt is None:
        raise ParameterError(f"realtime_priority = {priority}: needs the 'chrt' program (util-linux), not found "
                             "on PATH; install util-linux or use realtime_priority: 0")
    probe = subprocess.run([chrt, "--fifo", str(priority), "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        raise ParameterError(f"realtime_priority = {priority}: this user may not use SCHED_FIFO "
                             f"({probe.stderr.strip() or 'chrt failed'}); run as root, grant CAP_SYS_NICE or raise "
                             "RLIMIT_RTPRIO (ulimit -r), or use realtime_priority: 0")
    return (chrt, "--fifo", str(priority))

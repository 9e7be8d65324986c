"""The exit-code table has one owner (maglev_sim.exit_codes) and the docs say the same."""
from __future__ import annotations

import re
from pathlib import Path

from maglev_sim.exit_codes import LOOP_STOPS, MEANINGS, STOP_EVENTS, STOP_REQUEST_CODES, ExitCode, meaning
from maglev_sim import loop

ROOT = Path(__file__).resolve().parent.parent


def test_docs_table_lists_every_code_with_its_meaning() -> None:
    rows = re.findall(r"^\| (\d+) \| (\w+) \| (.+) \|$", (ROOT / "docs" / "exit-codes.md").read_text(), re.M)
    assert [(int(c), n) for c, n, _ in rows] == [(int(c), c.name) for c in ExitCode]
    for code, _, text in rows:
        assert text == MEANINGS[ExitCode(int(code))]


def test_the_loop_stops_with_the_table_codes() -> None:
    assert (loop.EXIT_DIVERGED, loop.EXIT_TOUCHDOWN) == (ExitCode.DIVERGED, ExitCode.TOUCHDOWN)
    assert set(LOOP_STOPS) == {ExitCode.DIVERGED, ExitCode.TOUCHDOWN}
    assert STOP_REQUEST_CODES == {"disk_low": ExitCode.DISK_LOW}   # asked by the recorder (tests/test_disk_guard.py)
    assert set(STOP_EVENTS) == {"plant_diverged", "unstable", "touchdown"}


def test_an_unknown_code_is_named_as_such() -> None:
    assert "not one of the project's" in meaning(77)
    assert meaning(6).startswith("a magnet touched")

"""Node logs rotate by size (maglev_bringup.rotating_log): a long run's logs stay bounded and
keep their latest lines."""
from __future__ import annotations

from pathlib import Path

from maglev_bringup.rotating_log import RotatingLog


def test_a_log_past_its_size_rotates_and_keeps_the_latest_lines(tmp_path: Path) -> None:
    path = tmp_path / "plant.log"
    log = RotatingLog(path, max_bytes=10_000, backups=2)
    lines = [f"[plant] step {k:06d} command_late\n" for k in range(5_000)]   # 33 bytes each: 165 kB
    for line in lines:
        log.write(line)
    log.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["plant.log", "plant.log.1", "plant.log.2"]
    assert all((tmp_path / f).stat().st_size <= 10_000 for f in files)
    kept = "".join((tmp_path / f).read_text() for f in ("plant.log.2", "plant.log.1", "plant.log"))
    assert kept.endswith(lines[-1]) and kept == "".join(lines[-len(kept.splitlines()):])   # the latest, in order


def test_append_continues_the_file_of_a_restarted_node(tmp_path: Path) -> None:
    path = tmp_path / "primary.log"
    first = RotatingLog(path)
    first.write("first process\n")
    first.close()
    second = RotatingLog(path, append=True)
    second.write("restarted\n")
    second.close()
    assert path.read_text() == "first process\nrestarted\n"

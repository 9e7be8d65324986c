"""The command-line flags every sweep-driven script shares."""
from __future__ import annotations

from pathlib import Path


def add_execution_arguments(parser, default_out: Path, what: str = "output directory", shown: str | None = None
                            ) -> None:
    """The execution flags every sweep-driven script shares (scripts/sweep.py,
    scripts/guideway_study.py, scripts/design.py): --out (reused: a rerun skips the points
    already recorded there), --workers, --scheduler, --retry-failed."""
    parser.add_argument("--out", type=Path, default=default_out,
                        help=f"{what} (default {shown or default_out}); rerun with the same --out to resume: points "
                             f"already recorded there are skipped")
    parser.add_argument("--workers", type=int, help="LocalCluster workers (default: one per core; 0: in this process)")
    parser.add_argument("--scheduler", help="address of a running Dask scheduler, e.g. tcp://127.0.0.1:8786")
    parser.add_argument("--retry-failed", action="store_true", help="run points recorded as failed again")

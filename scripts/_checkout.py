"""What every script here sets up before it imports the project (one place for it).

- environment defaults, each a ``setdefault`` so the caller's value wins
  (docs/conventions.md): numpy/OpenBLAS single-threaded (tiny matrices per step),
  DDS discovery on this host only, matplotlib without a screen;
- the packages of ``ros2_ws/src`` appended to ``sys.path``, so a script also runs from a
  checkout without a sourced colcon workspace (an installed package still comes first).

A script imports it first: ``import _checkout`` (scripts/ is on ``sys.path`` when a script
is run; tests that load a script by its path put it there, see each script's first lines).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: the workspace's Python packages (every ros2_ws/src package with a setup.py)
PACKAGES = tuple(sorted(p.parent.name for p in (ROOT / "ros2_ws" / "src").glob("*/setup.py")))

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")

for _pkg in PACKAGES:
    _src = ROOT / "ros2_ws" / "src" / _pkg
    if _src.is_dir() and str(_src) not in sys.path:
        sys.path.append(str(_src))

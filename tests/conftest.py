"""Shared fixtures. Every test that starts DDS participants gets its own ROS_DOMAIN_ID,
and discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST)."""
from __future__ import annotations

import itertools
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "helpers"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as every entry point (docs/conventions.md)

# Domain ids 20..119, distinct per test in this session; offset by pid so two sessions
# on one machine rarely collide (MAGLEV_TEST_DOMAIN_BASE sets the first id, for suites run
# side by side on purpose). Fast DDS supports domain ids 0..232.
_domains = itertools.count(int(os.environ.get("MAGLEV_TEST_DOMAIN_BASE", 20 + (os.getpid() % 5) * 20)))


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh ROS_DOMAIN_ID for this test (also exported to child processes)."""
    domain = next(_domains)
    if domain > 200:
        domain = 20 + domain % 100
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE",
                       os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    return domain


@pytest.fixture
def repo_root() -> Path:
    return ROOT

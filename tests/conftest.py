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


def next_domain() -> int:
    """The session's next distinct ROS_DOMAIN_ID."""
    domain = next(_domains)
    return 20 + domain % 100 if domain > 200 else domain


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """A fresh ROS_DOMAIN_ID for this test (also exported to child processes)."""
    domain = next_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE",
                       os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    return domain


@pytest.fixture(scope="module")
def module_domain() -> int:
    """A fresh ROS_DOMAIN_ID for a module-scoped graph run that several tests read (pass it
    as ``run_graph(..., domain_id=module_domain)``; it is not exported to the environment)."""
    return next_domain()


@pytest.fixture
def repo_root() -> Path:
    return ROOT


# ------------------------------------------------------------------ the long set
# Tests marked ``long`` (pytest.ini) are genuinely long physics: the default suite (the
# README's command, .ci/run) deselects them; ``--long`` runs only them, so the default suite
# plus ``--long`` is every test. An explicit ``-m EXPR`` is left to pytest.
def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--long", action="store_true", default=False,
                     help="run only the tests marked long (deselected by default)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if config.getoption("-m"):
        return
    want_long = config.getoption("--long")
    keep, drop = [], []
    for item in items:
        (keep if (item.get_closest_marker("long") is not None) == want_long else drop).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep


def pytest_report_header(config: pytest.Config) -> str:
    if config.getoption("-m"):
        return "long tests: selected by -m"
    return ("long tests: only these (--long)" if config.getoption("--long")
            else "long tests: deselected (run them with --long)")

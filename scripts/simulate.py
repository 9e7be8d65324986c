#!/usr/bin/env python3
"""Run the same control loop as the node graph without DDS: the plant, the loop library and
the controller classes called directly (maglev_bringup.simulate), recorded like a graph run.

    python scripts/simulate.py                        # the default runs (step + roughness)
    python scripts/simulate.py --design tr06_passive --scenario roughness --duration 60
    python scripts/simulate.py --cars 4 --magnets-per-car 8 --vehicle table1 --scenario step
    python scripts/simulate.py --config my_run.yaml

Flags and --config YAML are those of run_graph.py (one parser, maglev_bringup.cli); the
loop is always lockstep. Each scenario gets a run directory under
OUT/<timestamp>-<design>/<scenario>/ with params.yaml, bag/ (rosbag2/MCAP, the graph's
topics), summary.json and analysis/ (report.md, analysis.json, PNG figures), so
analyze_bag.py, replay_bag.py and the viewers read it as they read a graph run. For the
arrays in memory (no bag), call ``maglev_bringup.simulate.simulate(cfg)`` from Python.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT


def build_parser() -> argparse.ArgumentParser:
    from maglev_bringup.cli import add_output_arguments, add_run_arguments

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_run_arguments(p)
    add_output_arguments(p, ROOT)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from maglev_bringup.scenario_runs import run_and_report

    from maglev_numeric.simulate import run_one

    return run_and_report(args, "simulate", run_one)


if __name__ == "__main__":
    sys.exit(main())

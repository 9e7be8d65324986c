#!/usr/bin/env python3
"""Run the maglev suspension node graph, record it to MCAP and report on it.

    python scripts/run_graph.py                       # the default run (see below)
    python scripts/run_graph.py --design tr06_passive --scenario roughness --duration 60
    python scripts/run_graph.py --config my_run.yaml --single-process
    python scripts/run_graph.py --cars 2 --magnets-per-car 4 --scenario step

The default run is the study's full design (active primary lag-lead + skyhook secondary,
ideal actuators and sensors) on a guideway step and on random roughness, in lockstep.
Each scenario gets a run directory under OUT/<timestamp>-<design>/<scenario>/ with:
    params.yaml      the resolved ROS parameters of every node (loadable with --params-file)
    bag/             the rosbag2 MCAP recording of every topic
    summary.json     loop statistics: steps/s, round trips, late/rejected/fallback commands
    analysis/        report.md, analysis.json and PNG figures (step metrics vs the model,
                     PSD + ride comfort, H1 frequency response, loop health)
A YAML --config holds the same keys as the long flags with '_' for '-', for example
    design: active_primary
    scenario: roughness
    duration: 60
    primary_actuator: {model: electrohydraulic, bandwidth_hz: 50}
Flags given on the command line override the file. Run inside the project environment
(python3 scripts/dev.py run ... does that).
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
    p.add_argument("--single-process", action="store_true", help="all nodes in one process")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the graph (default: the environment's)")
    add_output_arguments(p, ROOT)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from maglev_bringup.scenario_runs import run_and_report, run_graph_one

    return run_and_report(args, "graph", run_graph_one)


if __name__ == "__main__":
    sys.exit(main())

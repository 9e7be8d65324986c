#!/usr/bin/env python3
"""Analyse a recorded run: step response, body-acceleration PSD and ride comfort, H1
frequency response, loop health; writes report.md, analysis.json and PNG figures.

    python scripts/analyze_bag.py RUN_DIR_OR_MCAP [--out DIR] [--limit-curve FILE]

Exit status: 0 analysed (warnings, e.g. a truncated bag, are printed), 2 not a bag of
this project (the error names the file and what was expected).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

from maglev_sim.exit_codes import ExitCode  # noqa: E402



def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", type=Path, help="rosbag2 run directory (metadata.yaml + *.mcap) or an .mcap file")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: <run_dir>/analysis, or <file>_analysis for an .mcap)")
    parser.add_argument("--limit-curve", type=Path, default=None,
                        help="ride-comfort limit curve file (format of maglev_sim.ride_comfort.LimitCurve)")
    args = parser.parse_args(argv)
    from maglev_analysis import BagError, analyze_run, summary_lines, write_report  # after --help

    bag_path: Path = args.bag
    if args.out is not None:
        out = args.out
    elif bag_path.is_dir() and (bag_path / "bag").is_dir():
        out = bag_path / "analysis"          # a run directory: beside its bag/
    elif bag_path.is_dir():
        out = bag_path / "analysis"
    else:
        out = bag_path.with_name(bag_path.stem + "_analysis")
    try:
        result = analyze_run(bag_path, limit_curve=args.limit_curve)
    except BagError as exc:
        print(f"analyze_bag: error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    report = write_report(result, out)
    print("\n".join(summary_lines(result)))
    print(f"report: {report}")
    return ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())

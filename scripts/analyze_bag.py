#!/usr/bin/env python3
"""Analyse a recorded run: step response, body-acceleration PSD and ride comfort, H1
frequency response, loop health; writes report.md, analysis.json and PNG figures.

    python scripts/analyze_bag.py RUN_DIR_OR_BAG [--out DIR] [--force] [--limit-curve FILE]
                                  [--window START:END | all]

RUN_DIR_OR_BAG is a run directory (its bag/), a rosbag2 directory or an .mcap file. The
report goes to --out (default: <run_dir>/analysis, <bag_dir>/analysis, or <file>_analysis
for an .mcap). An --out that exists must be a directory that is empty or holds this bag's
own earlier report: the default directory, or one whose analysed_bag.json (written beside
every report) names this bag; anything else (another bag's report, other files) is refused
unless --force, which writes the report into it (files of this report are replaced, others
are left as they are).

--window START:END analyses only the messages with a log time (the run's simulated time) in
[START, END) seconds (600: to the end, :60 from the start; the run's events and config
whole), reading only the MCAP chunks that hold them: the memory is the window's, not the
bag's. Without it a bag up to 600 s long is analysed whole and a longer one in its first
120 s (the report says which window, and why); --window all reads any bag whole. A window
outside the bag is refused (exit 2) naming the bag's span.

Exit status: 0 analysed (warnings, e.g. a truncated bag, are printed), 2 not a bag of
this project, or an --out that is refused (the error names the file and what was
expected; nothing is written then), 1 the report could not be written (a full disk).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

from maglev_sim.exit_codes import ExitCode  # noqa: E402

#: written beside every report: which bag it is the report of (how a rerun recognises its own report)
MARKER = "analysed_bag.json"
MARKER_FORMAT = "maglev_analysed_bag/1"


class OutError(ValueError):
    """--out cannot take this bag's report."""


def default_out(given: Path, bag: Path) -> Path:
    """Where the report of ``bag`` (resolved from the path ``given``) goes without --out:
    beside the bag of a run directory, inside a bag directory, <file>_analysis for an .mcap."""
    if given.is_dir() and bag != given:
        return given / "analysis"            # a run directory: beside its bag/
    if bag.is_dir():
        return bag / "analysis"
    return bag.with_name(bag.stem + "_analysis")


def _real(path: Path) -> Path:
    return Path(os.path.realpath(path))


def names_bag(out: Path, bag: Path) -> bool:
    """Whether ``out/analysed_bag.json`` names ``bag`` (by its path, or by its path relative
    to the report, so a run directory moved with its report is still recognised)."""
    try:
        marker = json.loads((out / MARKER).read_text(encoding="utf-8"))
        named = [Path(marker["bag"]), out / marker["bag_from_report"]]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return any(_real(p) == _real(bag) for p in named)


def check_out(out: Path, bag: Path, default: Path, force: bool) -> None:
    """Refuse (OutError) an --out that cannot take this bag's report, before anything is read
    or written: a file (or under one), a directory that cannot be written, a directory that
    holds something other than this bag's own earlier report (unless ``force``)."""
    if out.exists() and not out.is_dir():
        raise OutError(f"--out {out}: a file, expected a directory for the report (new, or this bag's earlier report)")
    probe = out
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutError(f"--out {out}: {probe} is a file, expected a directory for the report")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutError(f"--out {out}: {probe} is not writable, expected a writable directory for the report")
    if not out.exists() or force or not any(out.iterdir()):
        return
    if _real(out) == _real(default) or names_bag(out, bag):
        return                                # this bag's own earlier report: written again
    try:
        other = json.loads((out / MARKER).read_text(encoding="utf-8")).get("bag")
    except (OSError, ValueError, AttributeError):
        other = None
    what = (f"holds the report of another bag ({other})" if other else
            f"is not empty and holds no report of this bag (no {MARKER} naming it)")
    raise OutError(f"--out {out} {what}: not overwriting; expected a new or empty directory, this bag's earlier "
                   f"report, or --force")


def write_marker(out: Path, bag: Path) -> None:
    """out/analysed_bag.json: the bag this report is of."""
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"format": MARKER_FORMAT, "bag": str(_real(bag)),
                       "bag_from_report": os.path.relpath(_real(bag), _real(out))}, indent=1)
    (out / MARKER).write_text(text + "\n", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 2)[2],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", type=Path, metavar="RUN_DIR_OR_BAG",
                        help="a run directory (its bag/), a rosbag2 directory (metadata.yaml + *.mcap) or an .mcap "
                             "file")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: <run_dir>/analysis, <bag_dir>/analysis, or <file>_analysis "
                             "for an .mcap); if it exists: empty, or this bag's earlier report (the default directory, "
                             f"or {MARKER} names this bag), else refused unless --force")
    parser.add_argument("--force", action="store_true",
                        help="write the report into --out even if it holds another bag's report or other files "
                             "(this report's files are replaced, others left as they are)")
    parser.add_argument("--limit-curve", type=Path, default=None,
                        help="ride-comfort limit curve file (format of maglev_sim.ride_comfort.LimitCurve)")
    parser.add_argument("--window", default=None, metavar="START:END",
                        help="analyse the messages with a log time in [START, END) seconds only (600: to the end, :60 "
                             "from the start; events and run config whole); 'all': the whole bag; default: the whole "
                             "bag up to 600 s, a longer one its first 120 s")
    args = parser.parse_args(argv)
    from maglev_analysis import BagError, analyze_run, summary_lines, write_report  # after --help
    from maglev_analysis.bag_reader import parse_window, resolve_bag

    try:
        bag = resolve_bag(args.bag)           # the one resolver of the bag tools
        default = default_out(args.bag, bag)
        out = args.out if args.out is not None else default
        check_out(out, bag, default, args.force)
        window = "auto" if args.window is None else parse_window(args.window)
        result = analyze_run(bag, limit_curve=args.limit_curve, window=window)
    except (BagError, OutError) as exc:
        print(f"analyze_bag: error: {exc}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    try:
        write_marker(out, bag)
        report = write_report(result, out)
    except OSError as err:
        print(f"analyze_bag: error: cannot write the report to {err.filename or out}: {err.strerror or err}",
              file=sys.stderr)
        return ExitCode.FAILED
    print("\n".join(summary_lines(result)))
    print(f"report: {report}")
    return ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""Copy a bag with its state and loop-status batches expanded to one message per step.

    python scripts/unbatch_bag.py runs/<time>-<design>/step/bag /tmp/step_per_step
    python scripts/unbatch_bag.py BAG.mcap OUT_DIR

A run records the ground truth and the loop status K steps per message
(/maglev/state_batch, /maglev/loop_status_batch). The analysis, the live Foxglove bridge
and view_bag.py give the rows back as per-step /maglev/state and /maglev/loop_status;
a tool that opens the file itself (PlotJuggler with viewers/plotjuggler_layout.xml,
ros2 bag play into per-step consumers) needs this copy: a rosbag2/MCAP directory with
every other topic's bytes unchanged and the rows as PlantState / LoopStatus messages at
their own times. Exit codes: 0 done, 2 not a readable bag, or OUT_DIR exists, is the source
or lies inside it (nothing is written then).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402,F401  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

from maglev_sim.exit_codes import ExitCode  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path, metavar="RUN_DIR_OR_BAG",
                    help="a run directory (its bag/), a rosbag2 directory (metadata.yaml + *.mcap) or an .mcap file")
    ap.add_argument("out", type=Path, metavar="OUT_DIR",
                    help="new rosbag2 directory to write (must not exist, and not lie inside the source)")
    args = ap.parse_args(argv)
    from maglev_analysis.errors import BagError
    from maglev_analysis.step_rows import unbatch_bag

    try:     # the bag resolved by the one resolver of the bag tools (bag_reader.resolve_bag)
        counts, warnings = unbatch_bag(args.bag, args.out)
    except (BagError, FileExistsError, ValueError) as err:
        print(f"unbatch_bag: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    for w in warnings:
        print(f"unbatch_bag: warning: {w}", file=sys.stderr)
    listing = ", ".join(f"{t} {n}" for t, n in counts.items() if n)
    print(f"unbatch_bag: wrote {args.out}: {sum(counts.values())} messages ({listing})")
    return ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())

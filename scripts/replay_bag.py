#!/usr/bin/env python3
"""Replay a recorded run into a live graph, or re-run a controller on its sensor stream.

    python scripts/replay_bag.py RUN_DIR_OR_MCAP                       # recorded timing
    python scripts/replay_bag.py RUN --rate 2 --topics /maglev/sensors --loop
    python scripts/replay_bag.py RUN --fast                            # as fast as delivery allows
    python scripts/replay_bag.py RUN --rerun primary                   # same parameters: zero difference
    python scripts/replay_bag.py RUN --rerun primary --set gain=3.7e8 --out out/rerun

Play mode republishes the recorded messages byte for byte on their topics (QoS as the
graph's), paced by their recorded times divided by --rate. Re-run mode starts a fresh
controller node with the recorded parameters (from /maglev/run_config), changed by --set
NAME=VALUE, feeds it the recorded /maglev/sensors sample by sample, and reports the max
and r.m.s. difference of its commands from the recorded ones per actuator (JSON with
--out). Run inside the project environment (python3 scripts/dev.py exec ...); DDS
discovery stays on this host; use --domain-id to keep the replay off a running graph.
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", type=Path, metavar="RUN_DIR_OR_BAG",
                   help="a run directory (its bag/), a rosbag2 directory (metadata.yaml + *.mcap) or an .mcap file")
    p.add_argument("--rate", type=float, default=1.0, help="time scale of the playback (default 1.0)")
    p.add_argument("--fast", action="store_true", help="publish as fast as reliable delivery allows")
    p.add_argument("--topics", help="comma-separated topics to play (default: all of the project's)")
    p.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    p.add_argument("--rerun", choices=("primary", "secondary"), help="re-run this controller on the sensors")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="change a controller parameter for --rerun (repeatable)")
    p.add_argument("--out", type=Path, help="write the re-run comparison JSON into this directory")
    p.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID to replay on (default: the environment's)")
    args = p.parse_args(argv)
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)

    from maglev_bringup.replay import BagError, ReplayError, play, rerun_controller

    def progress(i: int, n: int) -> None:
        print(f"[replay] {i}/{n} messages", file=sys.stderr)

    try:
        if args.rerun:
            overrides = {}
            for item in args.set:
                if "=" not in item:
                    raise ReplayError(f"--set {item!r}: expected NAME=VALUE")
                key, value = item.split("=", 1)
                overrides[key.strip()] = value.strip()
            result = rerun_controller(args.bag, args.rerun, overrides, progress=progress)
            d = result.as_dict()
            print(f"[replay] {result.controller} controller re-run on {result.steps} sensor samples, "
                  f"{result.answered} answered")
            for j, (mx, rms, ref) in enumerate(zip(result.max_abs_difference, result.rms_difference,
                                                   result.recorded_rms)):
                print(f"  actuator {j}: max |diff| {mx:.6g} N, r.m.s. diff {rms:.6g} N "
                      f"(recorded r.m.s. {ref:.6g} N)")
            if args.out:
                args.out.mkdir(parents=True, exist_ok=True)
                path = args.out / f"rerun_{result.controller}.json"
                path.write_text(json.dumps(d, indent=2), encoding="utf-8")
                print(f"[replay] comparison written to {path}")
            return ExitCode.OK
        if args.set:
            raise ReplayError("--set only applies with --rerun")
        topics = [t.strip() for t in args.topics.split(",")] if args.topics else None
        counts = play(args.bag, rate=None if args.fast else args.rate, topic_filter=topics, loop=args.loop,
                      progress=progress)
        print(f"[replay] published {sum(counts.values())} messages: {counts}")
        return ExitCode.OK
    except (BagError, ReplayError, ValueError) as err:
        print(f"replay_bag: error: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    except KeyboardInterrupt:
        return ExitCode.INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())

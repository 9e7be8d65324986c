#!/usr/bin/env python3
"""Replay a recorded bag to Foxglove over the same WebSocket server as the live bridge.

    python scripts/view_bag.py runs/<time>-<design>/step/bag            # ws://localhost:8765
    python scripts/view_bag.py BAG --rate 0.25 --loop --port 8766
    python scripts/view_bag.py BAG.mcap --host 0.0.0.0                  # reachable from other machines

Every topic of the bag becomes a channel with the bag's own ros2msg schema and its CDR
bytes, sent at the recorded rate (``--rate`` scales it; ``--loop`` starts over, each pass a
new session so Foxglove clears its plots). Open Foxglove -> Open connection -> Foxglove
WebSocket -> ws://localhost:8765 and import viewers/foxglove_layout.json (the layout of the
live view: every consist). Ctrl-C stops. Exit codes: 0 done, 2 not a readable bag or a bad
address / port (in use), 130 interrupted.
"""
from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

from maglev_sim.exit_codes import ExitCode  # noqa: E402



def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path, metavar="RUN_DIR_OR_BAG",
                    help="a run directory (its bag/), a rosbag2 directory (metadata.yaml + *.mcap) or an .mcap file")
    ap.add_argument("--rate", type=float, default=1.0, help="playback speed, 1 = as recorded (default 1)")
    ap.add_argument("--loop", action="store_true", help="start over at the end until Ctrl-C")
    ap.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any free port)")
    ap.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    ap.add_argument("--wait", type=float, default=0.0, help="wait up to this many seconds for a client to "
                                                            "subscribe before playing (default 0)")
    args = ap.parse_args(argv)
    from maglev_analysis.bag_reader import resolve_bag
    from maglev_analysis.errors import BagError
    from maglev_analysis.foxglove_bridge import BridgeError, bag_messages, play_bag, probe_address

    try:
        bag = resolve_bag(args.bag)          # the one resolver of the bag tools
        probe_address(args.host, args.port)
        schemas, msgs, warnings = bag_messages(bag)
    except (BridgeError, BagError) as err:
        print(f"view_bag: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    for w in warnings:
        print(f"view_bag: warning: {w}", file=sys.stderr)
    span = (msgs[-1][0] - msgs[0][0]) * 1e-9
    stop = threading.Event()

    def _stop(signum, frame):
        stop.set()
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)

    def started(server) -> None:
        host = "localhost" if args.host in ("127.0.0.1", "::1") else args.host
        print(f"view_bag: {len(msgs)} messages on {len(schemas)} topics, {span:.3f} s recorded, at "
              f"{args.rate:g}x{' (loop)' if args.loop else ''}: open Foxglove -> Open connection -> "
              f"Foxglove WebSocket -> ws://{host}:{server.port}", file=sys.stderr, flush=True)
    try:
        res = play_bag(bag, args.host, args.port, rate=args.rate, loop=args.loop, wait_for_client=args.wait,
                       stop=stop, on_start=started, loaded=(schemas, msgs))
    except BridgeError as err:
        print(f"view_bag: {err}", file=sys.stderr)
        return ExitCode.BAD_INPUT
    print(f"view_bag: sent {res.messages} messages in {res.loops} pass(es), {res.wall_time:.1f} s; "
          f"{res.stats.clients_seen} client(s), slow-client drop reports {res.stats.slow_client_reports}",
          file=sys.stderr)
    return ExitCode.INTERRUPTED if stop.is_set() else ExitCode.OK


if __name__ == "__main__":
    sys.exit(main())

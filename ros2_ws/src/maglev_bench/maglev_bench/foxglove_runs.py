"""The graph of the lockstep benchmark with the Foxglove bridge (issue 13): the bridge in its
own process on a free port, and optionally a WebSocket client in this process that
subscribes to every channel and reads everything (standing in for Foxglove)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from maglev_bringup.graph_config import RunConfig

from .loop_runs import run_project


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def foxglove_client(port: int, stop: Any, counts: dict[str, int]) -> None:
    """A WebSocket client that subscribes to every advertised channel and reads until ``stop``."""
    import asyncio

    import websockets

    async def main() -> None:
        ws = None
        while ws is None and not stop.is_set():
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", max_size=None, open_timeout=2,
                                              subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
            except (OSError, asyncio.TimeoutError, websockets.exceptions.InvalidHandshake):
                await asyncio.sleep(0.05)
        if ws is None:
            return
        subscribed: set[int] = set()
        try:
            while not stop.is_set():
                try:
                    msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(msg, bytes):
                    counts["frames"] += 1
                    counts["bytes"] += len(msg)
                    continue
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    new = [c["id"] for c in m["channels"] if c["id"] not in subscribed]
                    subscribed.update(new)
                    await ws.send(json.dumps({"op": "subscribe",
                                               "subscriptions": [{"id": c, "channelId": c} for c in new]}))
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            await ws.close()
    asyncio.run(main())


def run_foxglove(cfg: RunConfig, domain: int, workdir: Path, client: bool) -> dict[str, Any]:
    """run_project with the bridge on a free port (and a client reading everything)."""
    import threading

    cfg = cfg.replace(foxglove=True, foxglove_port=free_port())
    stop, counts = threading.Event(), {"frames": 0, "bytes": 0}
    t = threading.Thread(target=foxglove_client, args=(cfg.foxglove_port, stop, counts), daemon=True)
    if client:
        t.start()
    try:
        out = run_project(cfg, False, domain, workdir)
    finally:
        stop.set()
        if client:
            t.join(timeout=10)
    stats = next(workdir.glob(f"*_{domain}/foxglove_bridge.json"), None)
    fx = json.loads(stats.read_text(encoding="utf-8")) if stats else {}
    out["foxglove"] = {k: fx.get(k) for k in ("received_total", "forwarded_total", "lost_total", "lost",
                                                "clients_seen", "slow_client_reports")}
    out["foxglove"]["client_frames"] = counts["frames"] if client else None
    return out

#!/usr/bin/env python3
"""Benchmark: decode a bag of >= 1,000,000 SuspensionSensors messages with the bulk decoder
and, in the same run, with rosbags deserialisation; print and save both rates as JSON.

    python scripts/bench_analysis.py [--messages 1000000] [--rosbags-subset 200000]
                                     [--out out/bench/analysis.json] [--keep DIR]

The bag (rosbag2 directory, MCAP, one 1-element array per field, as the recorder writes
for one magnet and one car) is written in a temporary directory. Timed paths:
  bulk_decode      CDR payloads -> numpy arrays for every message (cdr_bulk.decode_messages)
  bulk_read        the whole read: MCAP scan + decode (bag_reader.read_bag, one topic)
  rosbags_deserialize  typestore.deserialize_cdr per message on the same payloads
  rosbags_read     rosbags' own Reader.messages() + deserialize_cdr
rosbags paths run on the first ``--rosbags-subset`` messages (0 = all) and their rate is
extrapolated to the full count; the JSON says which count each rate was measured on.
Targets (issue 5): bulk >= 1e6 msg/s and >= 10x rosbags.
"""
from __future__ import annotations

import argparse
import json
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)

ROOT = _checkout.ROOT

import numpy as np  # noqa: E402

from maglev_analysis.bag_reader import read_bag  # noqa: E402
from maglev_analysis.bag_writer import RunBagWriter  # noqa: E402
from maglev_analysis.cdr_bulk import compile_layout, decode_messages  # noqa: E402
from maglev_analysis.mcap_scan import scan_mcap  # noqa: E402
from maglev_sim.topics import SENSORS as TOPIC, TOPIC_TYPES  # noqa: E402

TYPE = TOPIC_TYPES[TOPIC]


def write_bench_bag(path: Path, n: int, dt: float = 1e-3) -> Path:
    """n SuspensionSensors messages; payloads built with numpy from one rosbags template."""
    with RunBagWriter(path, topics=[TOPIC]) as w:
        T = w.store.types
        tmpl = w.msg(TYPE, header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""), step=0,
            air_gap=np.zeros(1), magnet_acceleration=np.zeros(1), body_acceleration=np.zeros(1),
            guideway_deflection=np.zeros(1))
        raw = bytes(w.store.serialize_cdr(tmpl, TYPE))
        layout = compile_layout(w.store, TYPE, raw)
        rng = np.random.default_rng(0)
        block = 100_000
        for start in range(0, n, block):
            m = min(block, n - start)
            recs = np.zeros(m, dtype=layout.dtype)
            recs.view(np.uint8).reshape(m, layout.size)[:] = np.frombuffer(raw, np.uint8)
            k = np.arange(start, start + m)
            t_ns = np.round(k * dt * 1e9).astype(np.int64)
            recs["header.stamp.sec"] = t_ns // 1_000_000_000
            recs["header.stamp.nanosec"] = t_ns % 1_000_000_000
            recs["step"] = k
            for name in ("air_gap", "magnet_acceleration", "body_acceleration", "guideway_deflection"):
                recs[name] = rng.standard_normal((m, 1))
            buf = recs.tobytes()
            size = layout.size
            for i in range(m):
                w.write_raw(TOPIC, buf[i * size:(i + 1) * size], int(t_ns[i]))
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=1_000_000)
    ap.add_argument("--rosbags-subset", type=int, default=200_000,
                    help="messages decoded with rosbags (0 = all); the rate is extrapolated")
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "bench" / "analysis.json")
    ap.add_argument("--keep", type=Path, default=None, help="write the bag here and keep it")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="maglev_bench_"))
    bag_dir = args.keep or tmp / "bench_run"
    try:
        t0 = time.perf_counter()
        write_bench_bag(bag_dir, args.messages)
        t_write = time.perf_counter() - t0
        mcap = next(bag_dir.glob("*.mcap"))
        size = mcap.stat().st_size
        # bulk: whole read (scan + decode), then decode only on the scanned file
        t0 = time.perf_counter()
        bag = read_bag(bag_dir, topics=[TOPIC])
        t_read = time.perf_counter() - t0
        sensors = bag.topics[TOPIC]
        n = len(sensors)
        assert n == args.messages and sensors.n_bulk == n, (n, sensors.n_bulk)
        assert np.array_equal(sensors["step"], np.arange(n, dtype=np.uint64))
        scan = scan_mcap(mcap)
        cid = next(c for c, ch in scan.channels.items() if ch.topic == TOPIC)
        store = RunBagWriter.__new__(RunBagWriter)  # only for its typestore helper
        from maglev_sim.msg_types import maglev_typestore
        store = maglev_typestore()
        decode_messages(scan, cid, store, TYPE)  # warm-up
        reps = []
        for _ in range(3):
            t0 = time.perf_counter()
            dec = decode_messages(scan, cid, store, TYPE)
            reps.append(time.perf_counter() - t0)
        t_decode = min(reps)
        # rosbags on a subset of the same payloads
        n_sub = n if args.rosbags_subset <= 0 else min(args.rosbags_subset, n)
        payloads = [bytes(scan.payload(cid, i)) for i in range(n_sub)]
        t0 = time.perf_counter()
        vals = np.empty(n_sub)
        for i, p in enumerate(payloads):
            vals[i] = store.deserialize_cdr(p, TYPE).body_acceleration[0]
        t_rb = time.perf_counter() - t0
        assert np.array_equal(vals, dec.fields["body_acceleration"][:n_sub, 0])
        del payloads
        from rosbags.rosbag2 import Reader
        t0 = time.perf_counter()
        k = 0
        with Reader(bag_dir) as reader:
            for conn, _t, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)
                k += 1
                if k >= n_sub:
                    break
        t_rb_read = time.perf_counter() - t0
        rates = {
            "bulk_decode_msgs_per_s": n / t_decode,
            "bulk_read_msgs_per_s": n / t_read,
            "rosbags_deserialize_msgs_per_s": n_sub / t_rb,
            "rosbags_read_msgs_per_s": n_sub / t_rb_read,
        }
        result = {
            "messages": n, "message_type": TYPE, "payload_bytes": int(dec.fields and scan.payload_sizes(cid)[0]),
            "mcap_bytes": size, "write_s": t_write,
            "bulk_decode_s": t_decode, "bulk_decode_repeats_s": reps, "bulk_read_s": t_read,
            "rosbags_messages_measured": n_sub, "rosbags_deserialize_s": t_rb,
            "rosbags_read_s": t_rb_read,
            "rosbags_deserialize_s_extrapolated_to_all": t_rb * n / n_sub,
            "rosbags_extrapolated": n_sub < n,
            **rates,
            "speedup_decode": rates["bulk_decode_msgs_per_s"] / rates["rosbags_deserialize_msgs_per_s"],
            "speedup_read": rates["bulk_read_msgs_per_s"] / rates["rosbags_read_msgs_per_s"],
            "targets": {"bulk_msgs_per_s": 1e6, "speedup": 10.0},
            "targets_met": {
                "bulk_read_ge_1e6": rates["bulk_read_msgs_per_s"] >= 1e6,
                "bulk_decode_ge_1e6": rates["bulk_decode_msgs_per_s"] >= 1e6,
                "speedup_decode_ge_10": rates["bulk_decode_msgs_per_s"] >= 10 * rates["rosbags_deserialize_msgs_per_s"],
                "speedup_read_ge_10": rates["bulk_read_msgs_per_s"] >= 10 * rates["rosbags_read_msgs_per_s"]},
            "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
        }
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1), encoding="utf-8")
        print(f"{n} SuspensionSensors messages, {size / 1e6:.1f} MB MCAP (written in {t_write:.1f} s)")
        print(f"  bulk decode        {rates['bulk_decode_msgs_per_s']:12.0f} msg/s ({t_decode:.3f} s)")
        print(f"  bulk read+decode   {rates['bulk_read_msgs_per_s']:12.0f} msg/s ({t_read:.3f} s)")
        sub = f" (measured on {n_sub}, extrapolated)" if n_sub < n else ""
        print(f"  rosbags deserialize{rates['rosbags_deserialize_msgs_per_s']:12.0f} msg/s{sub}")
        print(f"  rosbags read+deser.{rates['rosbags_read_msgs_per_s']:12.0f} msg/s{sub}")
        print(f"  speed-up decode {result['speedup_decode']:.1f}x, read {result['speedup_read']:.1f}x")
        print(f"saved {args.out}")
        return 0 if all(result["targets_met"].values()) else 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())

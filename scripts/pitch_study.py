#!/usr/bin/env python3
"""Figs. 10-13 of Cai, Chen & Rote (1992) with car bodies that pitch (issue 24).

1-4 cars x 8 magnets (Table 1) crossing single spans of the flexible guideway (the
guideway study's Figs. 10-13 runs, maglev_studies.guideway.configs.table1_config: passive
TR06 design, coupled), each run twice through the numeric path: heave only (the study's
model) and with ``pitch`` (maglev_sim.vehicle). In the steady window (the whole train on
the spans + settle, as the guideway study) it takes the peak-to-peak body acceleration of
every car: at the centre for both models, and at the front and rear ends (x = +-l_b/2) with
pitch, and the peak-to-peak pitch angle. Writes into --out (default out/pitch_study):
    pitch_study.json   every number
    summary.md         the table: heave-only centre beside the pitch model's centre and ends
Run with: python3 scripts/dev.py exec python scripts/pitch_study.py [--speeds 100 --cars 1,2,3,4]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

G0 = 9.80665


def _window(state: dict[str, np.ndarray], window: tuple[float, float]) -> np.ndarray:
    t = state["time"]
    return (t >= window[0]) & (t <= window[1])


def run_case(cars: int, speed: float, rate: float, settle: float) -> dict:
    """Heave-only and pitch runs of ``cars`` x 8 magnets at ``speed`` [m/s]: p-p numbers per car."""
    from maglev_numeric.simulate import simulate
    from maglev_sim.body_points import body_point_accelerations
    from maglev_studies.guideway.configs import table1_config

    cfg, window = table1_config(cars, 8, speed, rate, settle=settle)
    out: dict = {"cars": cars, "speed_m_s": speed, "control_rate_hz": rate, "window_s": list(window)}
    t0 = time.monotonic()
    heave = simulate(cfg)
    pitch = simulate(cfg.replace(pitch=True))
    out["wall_s"] = time.monotonic() - t0
    out["exit_codes"] = [heave.exit_code, pitch.exit_code]
    period = 1.0 / rate
    body_length = float(cfg.replace(pitch=True).consist().body_length)
    h = heave.state
    acc_h = np.diff(h["secondary_velocity"], axis=0, prepend=np.zeros((1, cars))) / period
    keep_h = _window(h, window)
    p = pitch.state
    keep_p = _window(p, window)
    points = body_point_accelerations(p["secondary_velocity"], p["pitch_rate"], body_length, period)
    out["per_car"] = []
    for i in range(cars):
        row = {"car": i + 1, "heave_only_centre_pp_m_s2": float(np.ptp(acc_h[keep_h, i]))}
        for name, acc in points.items():
            row[f"pitch_{name}_pp_m_s2"] = float(np.ptp(acc[keep_p, i]))
        row["pitch_pp_rad"] = float(np.ptp(p["pitch"][keep_p, i]))
        out["per_car"].append(row)
    return out


def summary_md(results: list[dict]) -> str:
    lines = ["# Figs. 10-13 with pitch: peak-to-peak body acceleration", "",
             "Table 1 cars x 8 magnets on single spans (flexible guideway, coupled, passive TR06 design), "
             "steady window as the guideway study's. Acceleration peak-to-peak in m/s^2 (and g); the heave-only "
             "model (the study's) has one value per car, the pitch model (issue 24, J = m_s l_b^2/12, "
             "l_b = 25 m) one at the centre and one at each end.", "",
             "| cars | v [m/s] | car | heave only, centre | pitch: centre | pitch: front end | pitch: rear end | "
             "pitch p-p [mrad] |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        for c in r["per_car"]:
            cells = [c["heave_only_centre_pp_m_s2"], c["pitch_centre_pp_m_s2"], c["pitch_front_pp_m_s2"],
                     c["pitch_rear_pp_m_s2"]]
            text = " | ".join(f"{v:.3g} ({v / G0:.3g} g)" for v in cells)
            angle = 1e3 * c["pitch_pp_rad"]
            lines.append(f"| {r['cars']} | {r['speed_m_s']:.0f} | {c['car']} | {text} | {angle:.3g} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cars", default="1,2,3,4", help="car counts, comma-separated (default 1,2,3,4)")
    ap.add_argument("--speeds", default="100", help="speeds [m/s], comma-separated (default 100)")
    ap.add_argument("--rate", type=float, default=250.0, help="control rate [Hz] (the guideway study's 250)")
    ap.add_argument("--settle", type=float, default=2.5, help="crossing before the window [s] (the study's 2.5)")
    ap.add_argument("--out", type=Path, default=Path("out/pitch_study"))
    args = ap.parse_args(argv)
    try:
        cars = [int(c) for c in args.cars.split(",")]
        speeds = [float(v) for v in args.speeds.split(",")]
    except ValueError:
        print(f"pitch_study: --cars {args.cars!r} / --speeds {args.speeds!r}: expected comma-separated numbers",
              file=sys.stderr)
        return 2
    if any(c < 1 for c in cars) or any(v <= 0 for v in speeds):
        print("pitch_study: expected --cars >= 1 and --speeds > 0", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    results = []
    for v in speeds:
        for c in cars:
            r = run_case(c, v, args.rate, args.settle)
            print(f"[pitch_study] {c} car(s) at {v:.0f} m/s: {r['wall_s']:.1f} s, exit codes {r['exit_codes']}",
                  file=sys.stderr)
            results.append(r)
    (args.out / "pitch_study.json").write_text(json.dumps({"format": "maglev_pitch_study/1", "runs": results},
                                                          indent=1), encoding="utf-8")
    text = summary_md(results)
    (args.out / "summary.md").write_text(text, encoding="utf-8")
    print(text)
    return 0 if all(r["exit_codes"] == [0, 0] for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())

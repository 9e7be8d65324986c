#!/usr/bin/env python3
"""Convergence of the flexible-guideway plant step with the control period (docs/guideway.md).

    python3 scripts/dev.py exec python scripts/guideway_convergence.py
        [--rates 250,500,1000,2000,4000,8000] [--substeps 10] [--layout single_span] [--spans 2]
        [--speed 150] [--out out/bench/guideway_convergence.json]

2-DOF TR06 passive crossing (default: two single spans, 150 m/s, v/v_c = 0.60), coupled and
uncoupled: the largest difference over the run (sampled every 2 ms) of the midspan
deflection, y_p and y_s against an independent DOP853 solution of the same equations
(maglev_sim.guideway_convergence) and against the plant itself at 8 kHz, with the observed
order between successive rates and the CPU time per step.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402

from maglev_sim.guideway_convergence import Case, convergence_table  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="250,500,1000,2000,4000,8000")
    ap.add_argument("--substeps", type=int, default=10)
    ap.add_argument("--layout", default="single_span", choices=("single_span", "two_span"))
    ap.add_argument("--spans", type=int, default=2)
    ap.add_argument("--speed", type=float, default=150.0)
    ap.add_argument("--out", default=str(_checkout.ROOT / "out" / "bench" / "guideway_convergence.json"))
    args = ap.parse_args(argv)
    rates = tuple(float(r) for r in args.rates.split(","))
    result = {}
    for coupling in ("uncoupled", "coupled"):
        case = Case(layout=args.layout, spans=args.spans, coupling=coupling, speed=args.speed)
        table = convergence_table(case, rates, args.substeps)
        result[coupling] = table
        print(f"\n{coupling}, {args.layout} x {args.spans}, {args.speed:g} m/s, {args.substeps} substeps "
              f"(peak midspan {table['rows'][0]['vs_ode']['peak_midspan']:.4f} m)")
        print(f"{'rate':>6} | {'midspan vs ODE':>14} {'y_p':>9} {'y_s':>9} | {'vs 8 kHz: mid':>13} {'y_p':>9} "
              f"{'y_s':>9} | order (mid, y_p) | us/step")
        for row in table["rows"]:
            e, s = row["vs_ode"], row["vs_self"]
            order = row.get("order_vs_ode", {})
            o = f"{order.get('midspan', float('nan')):.2f}, {order.get('y_p', float('nan')):.2f}" if order else "-"
            print(f"{row['rate_hz']:6.0f} | {e['midspan']:14.2e} {e['y_p']:9.2e} {e['y_s']:9.2e} | "
                  f"{s['midspan']:13.2e} {s['y_p']:9.2e} {s['y_s']:9.2e} | {o:>16} | {row['cpu_per_step_s'] * 1e6:7.1f}")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2), encoding="utf-8")
    print(f"\nwrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

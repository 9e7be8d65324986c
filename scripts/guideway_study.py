#!/usr/bin/env python3
"""Reproduce Section 2.5 of Cai, Chen & Rote (1992), Figs. 3-17, with the plant.

Every curve comes from the numeric path (maglev_numeric.simulate: the plant, beams and
loop of the graph, no DDS) on the 'crossing' scenario, beside the study's statements and
independent checks. The runs are points of a parameter sweep (maglev_sweeps):
on Dask workers (a LocalCluster with one worker per core, --workers N, 0 = in this
process; or --scheduler ADDRESS), each point keyed by a hash of its run config and of what
the study computes from it, recorded as it finishes. Rerunning with the same --out reuses
every point already recorded (after a kill, or to redraw), a point that fails is recorded
and named (--retry-failed runs it again). Writes into --out:
    guideway_study.json            every number (sweeps, checks, statements, timings)
    summary.md                     the statements against the recomputation, tables, checks
    fig03_04_time_histories.png    2-DOF vehicle: Y_g, primary and secondary accelerations
    fig05_max_ratios.png           2-DOF maxima over v/v_c, single and two-span, (un)coupled
    fig06_08_magnets_100ms.png     one car with 1, 2, 4, 8 (16) magnets at 100 m/s
    fig07_max_midspan_magnets.png  max midspan sag over speed
    fig09_car_and_magnets.png      steady body and magnet accelerations (8 magnets)
    fig10_12_cars_100ms.png        1-4 cars x 8 magnets at 100 m/s
    fig11_13_cars_speed.png        max sag and peak-to-peak body acceleration over speed
    fig14_intercar_stiffness.png   two cars, intercar stiffness varied
    fig15_psd_cars.png, fig16_psd_one_car_speeds.png, fig17_psd_two_cars_speeds.png
                                   body-acceleration PSDs with the EXAMPLE limit curve
                                   (the study's UTACV curve is not shipped)
    sweep/                         the sweep: points.jsonl (the resume state), arrays/ (the
                                   time histories the figures draw), results.parquet/csv
                                   (the sweep metrics per point), summary.md

--quick runs a small grid (a smoke test of every figure).

Run inside the project environment:
    python3 scripts/dev.py exec python scripts/guideway_study.py --out out/guideway_study
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

if str(Path(__file__).resolve().parent) not in sys.path:   # a test loading this file by its path
    sys.path.append(str(Path(__file__).resolve().parent))
import _checkout  # noqa: E402  (environment defaults, ros2_ws/src on sys.path: scripts/_checkout.py)



def build_parser() -> argparse.ArgumentParser:
    from maglev_sweeps.cli_args import add_execution_arguments

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_execution_arguments(parser, Path("out/guideway_study"))   # --out, --workers, --scheduler, --retry-failed
    parser.add_argument("--quick", action="store_true", help="few points per sweep (a smoke test, ~1 min)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs (JSON and summary only)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    from maglev_sim.parameters import ParameterError
    from maglev_studies.guideway import run_study
    from maglev_sweeps.errors import SweepError

    from maglev_bringup.interrupts import exit_code, stop_on_signals

    t0 = time.monotonic()
    try:
        with stop_on_signals():   # SIGINT / SIGTERM: the sweeps keep what is recorded (130 / 143)
            _, paths = run_study(args.out, quick=args.quick, figures=not args.no_figures, progress=not args.quiet,
                                 workers=args.workers, scheduler=args.scheduler, retry_failed=args.retry_failed)
    except (ParameterError, ValueError, RuntimeError, SweepError) as exc:
        print(f"guideway_study.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print("guideway_study.py: interrupted; rerun with the same --out to finish (recorded points are reused)",
              file=sys.stderr)
        return exit_code(err)
    print(f"[guideway_study] done in {time.monotonic() - t0:.1f} s; wrote: " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())

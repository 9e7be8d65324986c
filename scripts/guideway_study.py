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

--quick runs a small grid (a smoke test of every figure) and refines its Fig. 5 / 7 curves
with a small budget (14 added points a curve, the steps beyond the grid's edge among them, to
0.005 in v/v_c and 2 m/s).

After the grid, every Fig. 5 curve (layout x coupling: max Y_g over v/v_c) and every Fig. 7
curve (max midspan sag over speed, per magnet count) has its maximum refined: a best point at
the grid's edge is first followed beyond it in grid steps (Fig. 5 up to the full grid's
v/v_c 0.05-1, Fig. 7 up to --max-speed, default v_c = 249.25 m/s) until it is bracketed, then
bounded Brent (maglev_sweeps.refine.refine_curve) inside the best's bracket, to 0.002 in v/v_c
(Fig. 5) and 0.5 m/s (Fig. 7), at most 20 added points a curve, the extension's among
them (--quick: 14, to 0.005 and 2 m/s), the added
points study points like the grid's (same Dask workers, recorded, reused on a rerun). The
JSON's "refinement" section and summary.md give per curve the refined position and value,
the bracket, the points added and whether the tolerance was met; the Fig. 5 / 7 PNGs mark
the refined maxima. --no-refine: the grid only.

By case: --figures 5,7 runs only those figures' points (Fig. 5: the 2-DOF maxima over
v/v_c, single and two-span, coupled and uncoupled; Fig. 7: one car's max sag over speed)
and writes the same JSON sections (no statements judged, no PNGs), with --alphas (v/v_c of
Fig. 5), --rate (control rate, Hz), --modes (modes per beam), --steady exact (Fig. 5: also
each case in the plant's exact repetitive state, `steady: exact` through simulate, the fixed
point of the loop's one-span map, beside its lead-in and, single span, the independent
model's exact state as the cross-check, with their differences and residuals) or --steady
lead-in SECONDS (the lead-in before the span that counts):
    python scripts/guideway_study.py --figures 5 --alphas 0.25,0.28,0.3 --rate 1000 --steady exact
    python scripts/guideway_study.py --figures 7 --rate 250 --modes 10

Run inside the project environment:
    python3 scripts/dev.py exec python scripts/guideway_study.py --out out/guideway_study
"""
from __future__ import annotations

import argparse
import math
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
    parser.add_argument("--quick", action="store_true", help="few points per sweep (a smoke test of every figure, a few minutes on a loaded 2-core "
                        "machine), the Fig. 5 / 7 maxima refined with a small budget")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs (JSON and summary only)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument("--no-refine", action="store_true",
                        help="the grid only: do not refine the Fig. 5 / Fig. 7 curves' maxima after it")
    parser.add_argument("--max-speed", type=float, metavar="M/S",
                        help="Fig. 7: a maximum at the grid's last speed is followed beyond it in grid steps up to "
                             "this speed [m/s] (default: the critical speed v_c = 2 f_1 L of Table 1's span, "
                             "249.25 m/s)")
    cases = parser.add_argument_group("by case (with --figures)")
    cases.add_argument("--figures", help="comma list of the figures to run by case: 5, 7")
    cases.add_argument("--alphas", help="Fig. 5's v/v_c, comma list (default: the grid's)")
    cases.add_argument("--rate", type=float, help="control rate [Hz] of the Fig. 5 and Fig. 7 runs (default 250)")
    cases.add_argument("--modes", type=int, help="modes per beam (default: 5 per span, 10 per two-span beam)")
    cases.add_argument("--steady", nargs="+", metavar="exact | lead-in SECONDS",
                       help="Fig. 5's repetitive state: 'exact' (also each case run in the plant's exact state, "
                            "the fixed point of its one-span map, beside the independent model's) or "
                            "'lead-in SECONDS' (the last span starts that long after the entry; default 2.5, "
                            "--quick 1)")
    return parser


FIGURES_BY_CASE = (5, 7)


def _cases(args: argparse.Namespace) -> dict | None:
    """StudyGrid fields of --figures/--alphas/--rate/--modes/--steady (None: the whole study).
    Raises ValueError naming the bad flag and what was expected."""
    import math

    given = [f for f in ("alphas", "rate", "modes", "steady") if getattr(args, f) is not None]
    if args.figures is None:
        if given:
            raise ValueError(f"--{given[0]} without --figures: expected --figures 5,7 (the cases it applies to)")
        return None
    try:
        figures = tuple(sorted({int(x) for x in args.figures.split(",") if x.strip()}))
    except ValueError:
        raise ValueError(f"--figures {args.figures!r}: expected a comma list of figure numbers, e.g. 5,7") from None
    bad = [f for f in figures if f not in FIGURES_BY_CASE]
    if not figures or bad:
        raise ValueError(f"--figures {args.figures!r}: {bad or 'none'} cannot be run by case: expected some of "
                         f"{', '.join(map(str, FIGURES_BY_CASE))} (the whole study: leave --figures out)")
    out: dict = {"figures": figures}
    if args.alphas is not None:
        try:
            alphas = tuple(float(x) for x in args.alphas.split(",") if x.strip())
        except ValueError:
            raise ValueError(f"--alphas {args.alphas!r}: expected a comma list of v/v_c values > 0") from None
        if not alphas or any(not (math.isfinite(a) and a > 0) for a in alphas):
            raise ValueError(f"--alphas {args.alphas!r}: expected a comma list of v/v_c values > 0")
        out["alphas"] = alphas
    if args.rate is not None:
        if not (math.isfinite(args.rate) and args.rate > 0):
            raise ValueError(f"--rate {args.rate!r}: expected a control rate > 0 Hz")
        out["sweep_rate"] = out["history_rate"] = float(args.rate)
    if args.modes is not None:
        if args.modes < 1:
            raise ValueError(f"--modes {args.modes}: expected at least 1 mode per beam")
        out["modes"] = args.modes
    if args.steady is not None:
        words = args.steady
        if words == ["exact"]:
            out["steady"] = "exact"
        elif len(words) == 2 and words[0] == "lead-in":
            try:
                seconds = float(words[1])
            except ValueError:
                seconds = math.nan
            if not (math.isfinite(seconds) and seconds >= 0):
                raise ValueError(f"--steady lead-in {words[1]!r}: expected SECONDS >= 0")
            out["steady"], out["settle_time"] = "lead-in", seconds
        else:
            raise ValueError(f"--steady {' '.join(words)!r}: expected 'exact' or 'lead-in SECONDS'")
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    from maglev_sim.parameters import ParameterError
    from maglev_studies.guideway import run_study
    from maglev_sweeps.errors import SweepError

    from maglev_bringup.interrupts import exit_code, stop_on_signals

    t0 = time.monotonic()
    try:
        cases = _cases(args)
        if args.max_speed is not None and not (math.isfinite(args.max_speed) and args.max_speed > 0):
            raise ValueError(f"--max-speed {args.max_speed!r}: expected a speed > 0 m/s (how far a Fig. 7 maximum "
                             "at the grid's edge is followed)")
    except ValueError as exc:
        print(f"guideway_study.py: error: {exc}", file=sys.stderr)
        return 2
    try:
        with stop_on_signals():   # SIGINT / SIGTERM: the sweeps keep what is recorded (130 / 143)
            _, paths = run_study(args.out, quick=args.quick, figures=not args.no_figures, progress=not args.quiet,
                                 workers=args.workers, scheduler=args.scheduler, retry_failed=args.retry_failed,
                                 cases=cases, refine=not args.no_refine, max_speed=args.max_speed)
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

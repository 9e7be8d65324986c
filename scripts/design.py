#!/usr/bin/env python3
"""Reproduce Section 3 of Cai, Chen & Rote (1992): the four suspension designs.

Prints Tables 3, 4 and 5 next to the study's values with the deviation of each, the
solved passive-adjustment parameters and the ride-comfort figures of every design, and
writes into --out:
    design_report.json       every number (eigenvalues, step metrics, PSDs, sweeps, loci,
                             the time-domain sweeps against the LTI ones under "time_domain")
    tables.txt               the printed tables
    step_responses.png       unit-step y_p, y_s of the four designs (Tables 4, 5)
    bode.png                 Bode magnitude/phase of G_p and G_s
    psd.png                  car-body acceleration PSD [g^2/Hz] with the limit curve
    root_locus_primary.png   lag-lead gain K: SDOF design model and coupled loop (Fig. 33)
    root_locus_skyhook.png   skyhook damping c_sky: design model and coupled (Fig. 42)
    sweep_primary_gain.png   K = 1.3e8 ... 3.7e8 N/m (Figs. 48-50), LTI loop
    sweep_skyhook.png        c_sky = 3e4 ... 1.5e5 N s/m (Figs. 51-53), LTI loop
    sweep_time_domain.png    the same gains through the numeric loop beside the LTI numbers
    time_domain/             that sweep (maglev_sweeps: results.parquet/csv,
                             points.jsonl, summary.md); rerun with the same --out to reuse it

The gain sweeps are computed twice: on the LTI closed loop (python-control) and as a
parameter sweep of the numeric loop (each gain on the 1 mm step and on the roughness, on
Dask workers: --workers N, --scheduler ADDRESS; --no-time-domain skips it); the report
says whether they agree within maglev_studies.design_sweeps.TOLERANCE.

Parameters come from ros2_ws/src/maglev_sim/maglev_sim/config/tr06_study.yaml (or
--study FILE). Without --limit-curve the PSD is judged against the shipped EXAMPLE curve
(ISO 2631-1 derived); the study's UTACV curve is not shipped: its numbers have no source
we can cite (docs/design-toolkit.md).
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
    add_execution_arguments(parser, Path("out/design"))    # --out, --workers, --scheduler, --retry-failed
    parser.add_argument("--speed", type=float, default=None, help="vehicle speed v [m/s] (default: study, 100)")
    parser.add_argument("--roughness", type=float, default=None,
                        help="roughness amplitude A [m] of S(w) = A v / w^2 (default: study, 1e-6)")
    parser.add_argument("--limit-curve", default=None, metavar="FILE",
                        help="PSD limit curve, CSV 'frequency_hz,psd_limit_g2_per_hz' or YAML "
                             "{name, source, points}; default: the shipped EXAMPLE curve")
    parser.add_argument("--study", default=None, metavar="FILE", help="study parameter YAML (default: TR06)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNGs (JSON and tables only)")
    parser.add_argument("--no-time-domain", action="store_true",
                        help="only the LTI gain sweeps (no numeric-loop sweep)")
    parser.add_argument("--quiet", action="store_true", help="no sweep progress lines")
    return parser


def time_domain_section(args):
    """The report section of the time-domain gain sweeps (maglev_studies.design_sweeps)."""
    from maglev_studies import design_sweeps as ds

    def section(out: Path, study, data, figures: bool):
        if args.study is not None:
            print("design.py: note: the time-domain sweep runs the shipped study parameters (--study applies to the "
                  "LTI part only)", file=sys.stderr)
        outcome = ds.run_time_domain(out / ds.SWEEP_DIR, speed=args.speed, amplitude=args.roughness,
                                     workers=args.workers, scheduler=args.scheduler,
                                     retry_failed=args.retry_failed, progress=not args.quiet)
        cmp = ds.compare(outcome, study if args.study is None else None, speed=args.speed, amplitude=args.roughness)
        paths = [ds.write_figure(out, cmp)] if figures else []
        return "time_domain", cmp, ds.format_comparison(cmp), paths + [outcome.files["summary"]]
    return section


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)

    from maglev_control.design_report import run
    from maglev_sim.parameters import ParameterError
    from maglev_sweeps.errors import SweepError

    from maglev_bringup.interrupts import exit_code, stop_on_signals

    t0 = time.monotonic()
    try:
        with stop_on_signals():   # SIGINT / SIGTERM: the sweep keeps what is recorded (130 / 143)
            _, text, paths = run(args.out, speed=args.speed, amplitude=args.roughness,
                                 limit_curve=args.limit_curve, study_file=args.study, figures=not args.no_figures,
                                 sections=() if args.no_time_domain else (time_domain_section(args),))
    except (ParameterError, ValueError, FileNotFoundError, SweepError) as exc:
        print(f"design.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:
        print("design.py: interrupted; rerun with the same --out to reuse the recorded sweep points", file=sys.stderr)
        return exit_code(err)
    print(text)
    print()
    print(f"wrote ({time.monotonic() - t0:.1f} s): " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``run_study``: plan the study, run its points through the sweep, analyse, write the
JSON, the summary and the figures (what ``scripts/guideway_study.py`` calls)."""
from __future__ import annotations

import dataclasses
import os
import platform
import time
from pathlib import Path
from typing import Any

from .analysis import analyse, analyse_cases
from .configs import FULL, QUICK, StudyGrid
from .figures import write_figures
from .output import write_cases_summary, write_json, write_summary
from .plan import plan_study
from .refine import refinement_section

JSON_NAME = "guideway_study.json"
SUMMARY_NAME = "summary.md"
SWEEP_SUBDIR = "sweep"


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def run_study(out_dir: str | Path, quick: bool = False, figures: bool = True, progress: bool = True,
              grid: StudyGrid | None = None, workers: int | None = None, scheduler: str | None = None,
              retry_failed: bool = False, cases: dict[str, Any] | None = None, refine: bool = True,
              max_speed: float | None = None) -> tuple[dict[str, Any], list[Path]]:
    """Plan the study, run its points through ``maglev_sweeps.run_sweep`` into
    ``out_dir/sweep`` (a LocalCluster of ``workers`` (default one per core; 0: in this
    process) or the Dask ``scheduler``; points recorded there by an earlier run are
    reused), analyse and write the study into ``out_dir``; returns (result, written paths).
    ``cases``: StudyGrid fields that pick cases (figures, alphas, sweep_rate, modes, steady,
    settle_time): with ``figures`` only those figures' runs, the same JSON sections, no PNGs.
    ``refine``: after the grid, refine each Fig. 5 / Fig. 7 curve's maximum
    (maglev_studies.guideway.refine; ``False``: the grid only); ``max_speed`` [m/s]: how far
    a Fig. 7 maximum at the grid's edge is followed (default Table 1's v_c)."""
    t_start = time.monotonic()
    cpu_start = time.process_time()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    grid = grid or (QUICK if quick else FULL)
    if cases:
        grid = dataclasses.replace(grid, **cases)
    if not refine:
        grid = dataclasses.replace(grid, refine_points=0)
    if max_speed is not None:
        if grid.wants(7) and max_speed < max(grid.magnet_speeds):
            raise ValueError(f"--max-speed {max_speed:g}: below the grid's last Fig. 7 speed "
                             f"{max(grid.magnet_speeds):g} m/s; expected a speed >= it (how far a maximum at "
                             "that edge is followed)")
        grid = dataclasses.replace(grid, max_speed=float(max_speed))
    load_start = _load()
    st = plan_study(grid)
    st.execute(out_dir / SWEEP_SUBDIR, workers=workers, scheduler=scheduler, retry_failed=retry_failed,
               progress=bool(progress))
    t_runs = time.monotonic() - t_start
    if progress:
        print(f"[guideway_study] {len(st.points)} points done in {t_runs:.1f} s elapsed ({st.outcome.ran} run, "
              f"{st.outcome.skipped} reused); checks and analysis ...", flush=True)
    t0 = time.monotonic()
    result = analyse_cases(st) if grid.partial else analyse(st, progress=bool(progress))
    result["refinement"] = refinement_section(st)
    t_analysis = time.monotonic() - t0
    t0 = time.monotonic()
    paths = write_figures(out_dir, result, grid) if figures and not grid.partial else []
    t_fig = time.monotonic() - t0
    recs = [st.records[p.key] for p in st.points]
    meta = {"grid": grid.name, "points": len(st.points), "steps": int(sum(r["extra"]["steps"] for r in recs)),
            "run_time": t_runs, "analysis_time": t_analysis, "figure_time": t_fig,
            "wall_time": time.monotonic() - t_start, "cpu_time": time.process_time() - cpu_start,
            "load_start": load_start, "load_end": _load(),
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
            "backend": st.outcome.backend, "ran": st.outcome.ran, "reused": st.outcome.skipped,
            "sweep_dir": str(st.outcome.out),
            "refine_points": len(st.refine_records), "refine_time": st.refine_time,
            "grid_run_time": t_runs - st.refine_time,
            "points_run_time": float(sum(r.get("wall_time_s") or 0.0 for r in recs)),
            "per_point": [{"key": p.key, "sweep_key": r["key"], "wall_time": r.get("wall_time_s"),
                           "steps": r["extra"]["steps"]} for p, r in zip(st.points, recs)]}
    json_path = out_dir / JSON_NAME
    write_json(json_path, result, meta)
    summary = out_dir / SUMMARY_NAME
    if grid.partial:
        write_cases_summary(summary, result, meta)
    else:
        write_summary(summary, result, grid, meta, paths)
    meta["wall_time"] = time.monotonic() - t_start
    return result, [json_path, summary, *paths, st.outcome.files["summary"]]

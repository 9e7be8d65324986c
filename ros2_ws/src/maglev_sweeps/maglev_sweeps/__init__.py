"""Parameter sweeps of the numeric loop on dask.distributed: resumable, with a tidy table,
figures and a Markdown summary (docs/sweeps.md).

    import maglev_sweeps as sw
    out = sw.sweep({"scenario": "step"}, {"primary_gain": [1.3e8, 2.7e8]}, "out/k")
    out.rows                                   # the table, one row per point

A sweep is a base run (a mapping of ``RunConfig`` fields, as the YAML ``--config``) and
axes or an explicit list of points; every point is resolved to a full RunConfig and keyed
by a hash of it. Each point runs ``maglev_sweeps.worker.run_point`` on a Dask worker (the
numeric loop ``maglev_numeric.simulate``, no ROS; one small record of scalars comes back),
the client appends each record to ``OUT/points.jsonl`` as it arrives (a rerun skips what is
there), then writes ``results.parquet`` / ``results.csv``, ``fig_<metric>.png``,
``summary.md`` and ``sweep.json``.

Modules, by job:
``axes`` (--grid axes, --points CSV), ``points`` (resolved configs and keys), ``worker``
(what a worker runs: a point, the probe, the code fingerprint), ``metrics`` (a point's
metrics from its arrays), ``store`` (points.jsonl, arrays/, the directory lock),
``progress`` (the progress bar), ``execution`` (run_sweep: Dask LocalCluster on 127.0.0.1,
an existing scheduler, or in process), ``table`` (Arrow / Parquet / CSV), ``figures``,
``summary`` (summary.md), ``refine`` (--refine: each curve's extremum by bounded Brent),
``verify`` (the ROS 2 graph check), ``cli_args`` (the shared
execution flags), ``errors``.
"""
from .axes import Axis, check_axis_name, parse_axis, parse_value, read_points_csv
from .cli_args import add_execution_arguments
from .errors import SweepError, SweepInterrupted
from .execution import SweepOutcome, local_cluster, run_sweep, sweep
from .metrics import HEADLINE, METRICS, point_metrics
from .refine import Refine, parse_refine
from .points import SWEEP_FORMAT, Point, base_mapping, build_points, config_key, config_point
from .store import RESULTS_FILE, ResultStore, load_arrays
from .summary import write_summary
from .table import TIMING_COLUMNS, axis_names, read_table
from .verify import STATE_FIELDS, verify_points
from .worker import code_fingerprint, probe_worker, run_point

__all__ = ["HEADLINE", "METRICS", "RESULTS_FILE", "STATE_FIELDS", "SWEEP_FORMAT", "TIMING_COLUMNS", "Axis", "Point",
           "Refine", "ResultStore", "SweepError", "SweepInterrupted", "SweepOutcome", "add_execution_arguments",
           "axis_names", "base_mapping", "build_points", "check_axis_name", "code_fingerprint", "config_key",
           "config_point", "load_arrays", "local_cluster", "parse_axis", "parse_refine", "parse_value",
           "point_metrics", "probe_worker", "read_points_csv", "read_table", "run_point", "run_sweep", "sweep",
           "verify_points", "write_summary"]

"""Section 2.5 of Cai, Chen & Rote (1992), Figs. 3-17, recomputed with the plant.

Every simulated curve comes from the numeric path (``maglev_numeric.simulate.simulate``: the
same plant, beams and loop as the graph, no DDS) on the ``crossing`` scenario; the study's
statements are set beside the numbers, and independent checks (an ODE solution of the
coupled 2-DOF moving oscillator, the uncoupled moving-force library, quasi-static influence
lines, frozen-position eigenvalues) say which of them the physics supports.

``run_study(out_dir, quick=False)`` is what ``scripts/guideway_study.py`` calls: it plans
every run first, runs them as points of a parameter sweep (``maglev_sweeps``: Dask workers
or in process, resumable in ``out_dir/sweep``), then writes ``guideway_study.json`` (all
numbers), ``summary.md`` and the PNG figures into ``out_dir``. No rclpy.

Modules, by job: ``references`` (the study's formulas: beam, vehicle, y_m, influence
lines), ``configs`` (the grids and the run configs), ``runs`` (what the study keeps of a
run), ``metrics`` (a run's numbers), ``worker`` (a point on a sweep worker), ``checks``
(the independent checks, the ODE solver among them), ``plan`` (the plan and its execution
through the sweep), ``refine`` (Figs. 5 and 7's maxima refined after the grid, through the
sweep's refine_curve and the same workers), ``analysis`` (every number of a study run), ``judging`` (the
statements' verdicts), ``figures``, ``output`` (JSON and summary.md), ``study`` (run_study).

Units and signs: SI; up positive (a sag is negative). The study's ratios are reported with
the sag positive: Y_g = w / y_m with y_m = study_reference_deflection(beam, -(m_p + m_s) g)
(< 0), so Y_g > 0 under the weight. The study's acceleration "ratio" ydd / y_m has the unit
1/s^2; we plot the dimensionless ydd / (omega_1^2 |y_m|) (multiply by omega_1^2 = 981 s^-2
for the study's 1/s^2); with (m_p + m_s)/(mL) = 0.5 it is also ydd / g exactly.
"""
from .analysis import analyse
from .checks import (frozen_eigen, library_moving_force, ode_two_dof_single_span, static_limit_check,
                     vehicle_body_modes)
from .configs import (FULL, QUICK, SETTLE_AFTER_EXIT, START_TIME, StudyGrid, steady_window, table1_config,
                      two_dof_config, two_dof_spans)
from .judging import STUDY_STATEMENTS, judge
from .metrics import (band_verdict, harmonic_lines, psd_metrics, table1_metrics, two_dof_history,
                      two_dof_metrics)
from .plan import Study, plan_study
from .references import (TWO_DOF_MODAL_DAMPING, TWO_SPAN_MODES, midspan_influence, nondimensional_vehicle,
                         omega_1, quasi_static_max_midspan, reference_deflection, study_references,
                         table1_beam, table1_car_weight, table1_static_sag, two_dof_beam)
from .runs import Run, crossed_spans, run_from_result, run_point
from .study import JSON_NAME, SUMMARY_NAME, SWEEP_SUBDIR, run_study
from .worker import STUDY_POINT_FN, study_point

__all__ = ["FULL", "JSON_NAME", "QUICK", "SETTLE_AFTER_EXIT", "START_TIME", "STUDY_POINT_FN", "STUDY_STATEMENTS",
           "SUMMARY_NAME", "SWEEP_SUBDIR", "TWO_DOF_MODAL_DAMPING", "TWO_SPAN_MODES", "Run", "Study", "StudyGrid",
           "analyse", "band_verdict", "crossed_spans", "frozen_eigen", "harmonic_lines", "judge",
           "library_moving_force", "midspan_influence", "nondimensional_vehicle", "ode_two_dof_single_span",
           "omega_1", "plan_study", "psd_metrics", "quasi_static_max_midspan", "reference_deflection",
           "run_from_result", "run_point", "run_study", "static_limit_check", "steady_window", "study_point",
           "study_references", "table1_beam", "table1_car_weight", "table1_config", "table1_metrics",
           "table1_static_sag", "two_dof_beam", "two_dof_config", "two_dof_history", "two_dof_metrics",
           "two_dof_spans", "vehicle_body_modes"]

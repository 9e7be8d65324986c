"""Analysis of recorded runs (rosbag2/MCAP), without rclpy.

    from maglev_analysis import read_bag, analyze_run, write_report
    bag = read_bag("runs/step_001")            # topics as numpy arrays, run config, warnings
    result = analyze_run("runs/step_001")      # step / PSD / H1 / loop-health numbers
    write_report(result, "runs/step_001/analysis")

Modules: ``mcap_scan`` (record-level MCAP reader, truncation tolerant), ``cdr_bulk`` (bulk
CDR decoding), ``bag_reader`` (runs and topics), ``spectra`` (Welch PSD, H1), ``step_analysis``,
``loop_health``, ``model`` (the model library's predictions), ``guideway_analysis`` (a
flexible guideway: midspan deflections, static reference, dynamic amplification),
``run_analysis`` (``analyze_run``: every number of a report, as data), ``report_writer``
(report.md, analysis.json), ``report_figures`` (the PNG figures), ``report_summary`` (the
terminal summary), ``report_format`` (how they write a number), ``viewer_layouts``
(Foxglove / PlotJuggler), ``bag_writer`` (bags in the recorder's layout for tests and
examples).
"""
from .bag_reader import Bag, TopicData, read_bag
from .errors import BagError

#: name -> the module that defines it (the report layer)
_REPORT_NAMES = {"RunAnalysis": "run_analysis", "analyze_run": "run_analysis", "summary_lines": "report_summary",
                 "write_report": "report_writer"}


def __getattr__(name: str):
    """The report layer (scipy, the model library) is imported on first use, so that the
    recorder node, which needs only the message types, starts fast."""
    if name in _REPORT_NAMES:
        from importlib import import_module
        return getattr(import_module(f".{_REPORT_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = ["Bag", "BagError", "RunAnalysis", "TopicData", "analyze_run", "read_bag", "summary_lines",
           "write_report"]

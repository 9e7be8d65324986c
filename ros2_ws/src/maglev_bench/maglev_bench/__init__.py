"""Benchmarks of the maglev loop (``scripts/bench_loop.py`` is their command line).

Modules: ``baseline_loop`` (the naive three-process loop the targets are measured
against) and ``floor_loop`` (the floor: a bare ping-pong with the project's messages), both
run as their own processes; ``loop_runs`` (one measurement of a loop: the baseline, the
floor, the project's graph, the numeric path), ``foxglove_runs`` (the graph with the
Foxglove bridge and a client), ``micro`` (the in-process cost of each piece of a lockstep
step), ``plan`` (which measurements a run makes, interleaved over the repeats),
``results`` (medians, targets and verdicts) and ``loop_report`` (the table and the
figure). Nothing of the project imports this package; it may import any of it.
"""

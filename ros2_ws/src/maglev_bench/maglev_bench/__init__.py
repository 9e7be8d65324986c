"""Benchmarks of the maglev loop (``scripts/bench_loop.py`` is their command line).

Modules: ``baseline_loop`` (the naive three-process loop the targets are measured
against) and ``floor_loop`` (the floor: a bare ping-pong with the project's messages), both
run as their own processes. Nothing of the project imports this package; it may import any
of it.
"""

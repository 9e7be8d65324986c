"""All nodes of the graph in one process under one executor (``run_graph.py --single-process``).

Usage: python -m maglev_bringup.graph_host [--no-recorder] [--foxglove] [--external=primary,secondary]
       --ros-args --params-file FILE
(``--external``: those controllers are not started here: an external node speaks the protocol.)
Exit code: the plant's (0 = run completed), or the recorder's if the bag was incomplete.
"""
from __future__ import annotations

import sys

from rclpy.executors import ExternalShutdownException

from maglev_sim.parameters import ParameterError
from maglev_sim.plant_node import PlantNode
from maglev_sim.recorder_node import RecorderNode
from maglev_sim.ros_common import (ensure_localhost_discovery, init_without_signal_handlers, make_executor,
                                   shutdown, spin_until_done, stopped_code)

from maglev_control.primary_controller_node import PrimaryControllerNode
from maglev_control.secondary_controller_node import SecondaryControllerNode
from maglev_sim.exit_codes import ExitCode


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    with_recorder = "--no-recorder" not in argv
    with_foxglove = "--foxglove" in argv   # the Foxglove bridge node beside the others
    external = {name for a in argv if a.startswith("--external=") for name in a.split("=", 1)[1].split(",")}
    argv = [a for a in argv if a not in ("--no-recorder", "--foxglove") and not a.startswith("--external=")]
    ensure_localhost_discovery()
    init_without_signal_handlers(argv)   # SIGINT / SIGTERM: KeyboardInterrupt; the nodes close while rclpy works
    nodes = []
    executor = None
    plant = recorder = None
    code = 0
    try:
        if with_recorder:
            recorder = RecorderNode()
            nodes.append(recorder)
        if with_foxglove:
            from maglev_analysis.foxglove_bridge_node import FoxgloveBridgeNode
            nodes.append(FoxgloveBridgeNode())
        nodes += [factory() for name, factory in (("primary", PrimaryControllerNode),
                                                  ("secondary", SecondaryControllerNode)) if name not in external]
        plant = PlantNode()
        nodes.append(plant)
        executor = make_executor(plant.executor_kind)
        for node in nodes:
            executor.add_node(node)
        if not spin_until_done(executor, plant.done):   # a SIGINT / SIGTERM stopped it mid-run
            code = stopped_code()
            _finish_interrupted(plant, recorder, executor)
            return code
        code = int(plant.done.result() or 0)
        if recorder is not None:
            spin_until_done(executor, recorder.done, timeout_sec=recorder.p["drain_timeout"] + 5)
            if not recorder.done.done():
                print("[graph_host] recorder did not drain in time; closing the bag", file=sys.stderr)
                code = code or ExitCode.RECORDING_INCOMPLETE
            elif recorder.done.result():
                code = code or int(recorder.done.result())
    except ParameterError as err:
        print(f"[graph_host] invalid parameter: {err}", file=sys.stderr)
        code = ExitCode.BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = ExitCode.INTERRUPTED
        _finish_interrupted(plant, recorder, executor)
    finally:
        shutdown(nodes[::-1], executor)   # the plant first: what it sends on the way out is recorded
    return code


def _finish_interrupted(plant, recorder, executor) -> None:
    """Ctrl-C / SIGTERM mid-run: the plant ends the run (run_finished, summary.json) and the
    recorder gets what it published before its bag is closed (up to its drain timeout)."""
    if plant is None or executor is None or not plant.exit_code_pending():
        return
    try:
        plant.runner.finish(ExitCode.INTERRUPTED)
        if recorder is not None:
            spin_until_done(executor, recorder.done, timeout_sec=recorder.p["drain_timeout"], stop_on_signal=False)
    except KeyboardInterrupt:   # a second Ctrl-C: close at once
        pass


if __name__ == "__main__":
    raise SystemExit(main())

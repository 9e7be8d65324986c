"""All nodes of the graph in one process under one executor (``run_graph.py --single-process``).

Usage: python -m maglev_bringup.graph_host [--no-recorder] [--foxglove] --ros-args --params-file FILE
Exit code: the plant's (0 = run completed), or the recorder's if the bag was incomplete.
"""
from __future__ import annotations

import signal
import sys

import rclpy
from rclpy.executors import ExternalShutdownException

from maglev_sim.parameters import ParameterError
from maglev_sim.plant_node import PlantNode
from maglev_sim.recorder_node import RecorderNode
from maglev_sim.ros_common import ensure_localhost_discovery, make_executor, shutdown, spin_until_done

from maglev_control.primary_controller_node import PrimaryControllerNode
from maglev_control.secondary_controller_node import SecondaryControllerNode
from maglev_sim.exit_codes import ExitCode


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    with_recorder = "--no-recorder" not in argv
    with_foxglove = "--foxglove" in argv   # the Foxglove bridge node beside the others
    argv = [a for a in argv if a not in ("--no-recorder", "--foxglove")]
    ensure_localhost_discovery()
    rclpy.init(args=argv)
    nodes = []
    executor = None
    code = 0

    def _stop(signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop)
    try:
        if with_recorder:
            nodes.append(RecorderNode())
        if with_foxglove:
            from maglev_analysis.foxglove_bridge_node import FoxgloveBridgeNode
            nodes.append(FoxgloveBridgeNode())
        nodes += [PrimaryControllerNode(), SecondaryControllerNode()]
        plant = PlantNode()
        nodes.append(plant)
        executor = make_executor(plant.executor_kind)
        for node in nodes:
            executor.add_node(node)
        spin_until_done(executor, plant.done)
        code = int(plant.done.result() or 0)
        if with_recorder:
            recorder = nodes[0]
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
    finally:
        shutdown(nodes, executor)
    return code


if __name__ == "__main__":
    raise SystemExit(main())

"""Node-side helpers shared by every node (this module imports rclpy).

- ``qos_for(topic)``: the QoS of each topic (one place, see maglev_sim.topics)
- ``declare(node, spec)``: declare ROS parameters from a spec and read them back
- ``run_node(factory)``: the ``main()`` of every node: init, spin, clean shutdown on
  Ctrl-C / SIGTERM / ExternalShutdownException, exit code 2 on a bad parameter
"""
from __future__ import annotations

import os
import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import ParameterDescriptor

from . import topics
from .parameters import ParameterError, did_you_mean
from .exit_codes import ExitCode

DATA_DEPTH = 1000
#: how far the recorder may fall behind on a reliable data topic: the history of its subscriptions
#: (node parameter ``history_depth``) and of the data topics' publishers (a reliable keep-last writer
#: drops its oldest sample once its history is full, acknowledged or not): 20 s of a 1 kHz topic, so
#: a recorder below a real-time loop that runs flat out to catch up after an overrun takes the backlog
#: later instead of losing it. DDS memory stays bounded by it, and is used only while a reader lags
RECORDER_DEPTH = 20_000


def message_class(typename: str):
    """``pkg/msg/Name`` -> the generated Python class."""
    import importlib

    pkg, _, name = typename.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def ensure_localhost_discovery() -> None:
    """Keep DDS discovery on this host unless the user chose a range explicitly."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


def qos_for(topic: str, depth: int | None = None) -> QoSProfile:
    """QoS profile of a project topic (``depth``: another history depth of a reliable data topic,
    the recorder's)."""
    if topic in topics.BEST_EFFORT_TOPICS:
        return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                          history=HistoryPolicy.KEEP_LAST)
    if topic in topics.LATCHED_TOPICS:
        return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return QoSProfile(depth=depth or DATA_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                      history=HistoryPolicy.KEEP_LAST)


ParamSpec = Iterable[tuple[str, Any, str]]


def declare(node: Node, spec: ParamSpec, refuse_others: bool = True) -> dict[str, Any]:
    """Declare parameters (name, default, description) and return their values; with
    ``refuse_others`` refuse any parameter given that the node has not declared (a node that
    declares more later, e.g. a plug-in law's, calls ``refuse_undeclared`` itself).

    Raises:
        ParameterError: a value has the wrong type for its default.
    """
    values: dict[str, Any] = {}
    for name, default, description in spec:
        # dynamic_typing: rclpy would otherwise raise its own exception (exit code 1) for an
        # int given to a float parameter (``-p duration:=5``) or any other type mismatch;
        # the checks below convert int -> float and report the rest as a ParameterError
        param = node.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                          dynamic_typing=True))
        value = param.value
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if default is not None and type(value) is not type(default):
            raise ParameterError(f"parameter '{name}' = {value!r}: expected {type(default).__name__}")
        values[name] = value
    if refuse_others:
        refuse_undeclared(node)
    return values


def refuse_undeclared(node: Node) -> None:
    """A parameter given to the node (parameter file, ``-p``, overrides) that it does not
    declare is a ParameterError naming it and the nearest declared name (rclpy would
    silently ignore it: a typo in a parameter file would run with the default)."""
    given = getattr(node, "_parameter_overrides", None) or {}
    declared = set(node._parameters)
    unknown = sorted(name for name in given if name not in declared)
    if unknown:
        hints = []
        for name in unknown:
            hints.append(f"{name!r}" + did_you_mean(name, sorted(declared)))
        raise ParameterError(f"parameter(s) {', '.join(hints)} not declared by {node.get_name()}: expected "
                             f"some of {sorted(declared)}")


def make_executor(kind: str = "events"):
    """An executor: 'events' (rclpy.experimental.EventsExecutor) or 'single'."""
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            pass
    if kind not in ("events", "single"):
        raise ParameterError(f"executor = {kind!r}: expected 'events' or 'single'")
    return rclpy.executors.SingleThreadedExecutor()


#: set by SIGINT / SIGTERM in a node process (init_without_signal_handlers): spinning stops
STOP = threading.Event()
SPIN_SLICE = 0.1   # [s] the longest a stop request waits for the executor to return


def spin_until_done(executor, future, timeout_sec: float | None = None, stop_on_signal: bool = True) -> bool:
    """Spin until ``future`` is done (or ``timeout_sec``, or a SIGINT / SIGTERM when
    ``stop_on_signal``). Returns future.done().

    rclpy 9.1's EventsExecutor never returns from ``spin_until_future_complete`` without
    a timeout (measured here), so this spins in bounded slices.
    """
    deadline = None if timeout_sec is None else time.monotonic() + timeout_sec
    while rclpy.ok() and not future.done() and not (stop_on_signal and STOP.is_set()):
        remaining = SPIN_SLICE if deadline is None else min(SPIN_SLICE, deadline - time.monotonic())
        if remaining <= 0:
            break
        executor.spin_until_future_complete(future, timeout_sec=remaining)
    return future.done()


def init_without_signal_handlers(args: list[str]) -> None:
    """rclpy.init without rclpy's own SIGINT / SIGTERM handlers: those shut the context down
    at once, so a node could no longer publish what it must on the way out (the plant's
    run_finished and summary, messages not yet acknowledged). Here SIGINT and SIGTERM only
    set ``STOP``: spinning returns within a slice, never in the middle of a callback (a
    recorder interrupted inside a bag write would leave a corrupt chunk); ``run_node``
    then closes the node (``close()``) while the context still works, and shuts rclpy down."""
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    STOP.clear()

    def _stop(signum, _frame):
        STOP.signum = signum
        STOP.set()
    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)


def stopped_code() -> int:
    """The exit code of a node stopped by a signal: 130 (SIGINT) or 143 (SIGTERM)."""
    return ExitCode.TERMINATED if getattr(STOP, "signum", signal.SIGINT) == signal.SIGTERM else ExitCode.INTERRUPTED


def run_node(factory: Callable[[], Node], args: list[str] | None = None) -> int:
    """Entry point body of a node: returns the process exit code."""
    ensure_localhost_discovery()
    init_without_signal_handlers(args if args is not None else sys.argv)
    node = None
    executor = None
    code = 0

    try:
        node = factory()
        executor = make_executor(getattr(node, "executor_kind", "events"))
        executor.add_node(node)
        done = getattr(node, "done", None)
        if done is None:  # runs until Ctrl-C / SIGTERM / shutdown
            done = node.done = Future()
        spin_until_done(executor, done)
        if done.done():
            code = int(done.result() or 0)
        elif STOP.is_set():
            code = stopped_code()
    except ParameterError as err:
        who = node.get_name() if node is not None else getattr(factory, "__name__", "node")
        print(f"[{who}] invalid parameter: {err}", file=sys.stderr)
        code = ExitCode.BAD_INPUT
    except OSError as err:  # e.g. the recorder's disk is full or its directory went read-only
        who = node.get_name() if node is not None else getattr(factory, "__name__", "node")
        params = getattr(node, "p", None)
        target = err.filename or (params.get("bag_path") if isinstance(params, dict) else None) or "its output"
        print(f"[{who}] cannot write {target}: {err.strerror or err}; stopping (what was written before "
              f"stays readable)", file=sys.stderr)
        code = ExitCode.FAILED
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            shutdown([node] if node is not None else [], executor)
        except OSError as err:   # closing a bag on a full disk: its flushed part stays readable
            print(f"[{node.get_name() if node is not None else 'node'}] could not close its output cleanly: "
                  f"{err.strerror or err}", file=sys.stderr)
            code = code or ExitCode.FAILED
    return code


def shutdown(nodes: list[Node], executor) -> None:
    """Close (bags first: ``node.close()``), destroy every node, stop the executor and rclpy."""
    for node in nodes:
        close = getattr(node, "close", None)
        if close is not None:
            close()
        node.destroy_node()
    if executor is not None:
        executor.shutdown()
    rclpy.try_shutdown()


def start_diagnostics(node: Node, collect: Callable[[], "Status"], publisher: Any = None,
                      period: float = topics.DIAGNOSTICS_PERIOD) -> Any:
    """Publish ``collect()`` (a maglev_sim.diagnostics.Status) with the node's RSS on
    /diagnostics every ``period`` [s] (a DiagnosticArray of one status named ``<node>: <what>``).
    ``publisher``: the node's own /diagnostics publisher if it has one. Returns the timer."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from .diagnostics import HARDWARE_ID, rss_mb, text

    pub = publisher or node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS))
    name = node.get_name()

    def report() -> None:
        st = collect()
        msg = DiagnosticArray()
        msg.header.stamp = node.get_clock().now().to_msg()
        values = [KeyValue(key=k, value=v) for k, v in st.values.items()]
        values.append(KeyValue(key="rss_mb", value=text(rss_mb())))
        msg.status = [DiagnosticStatus(level=bytes([st.level]), name=f"{name}: {st.what}", message=st.message,
                                       hardware_id=HARDWARE_ID, values=values)]
        pub.publish(msg)
    report()
    return node.create_timer(period, report)

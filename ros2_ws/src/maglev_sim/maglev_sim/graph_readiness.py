"""When the plant may start step 0: the graph's matched endpoints and the nodes' readiness.

No rclpy: the plant node counts its endpoints into :class:`GraphCounts` and asks
:func:`why_not_connected`, which says what is still missing in words a user can act on
(an external controller: which topic and which QoS, docs/controller-protocol.md).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from . import topics


@dataclass(frozen=True)
class GraphCounts:
    """What the plant sees of the graph at one moment (matched endpoints unless said otherwise)."""

    sensor_readers: int                                   # matched readers of /maglev/sensors
    command_writers: dict[str, int]                       # per channel: matched writers of its command topic
    command_writers_any: dict[str, int]                   # per channel: writers on the topic, matched or not
    topic_readers: dict[str, int]                         # per published topic: matched readers
    command_topic_readers: dict[str, int] = field(default_factory=dict)   # per command topic: all its readers
    ready: frozenset[str] = frozenset()                   # nodes whose node_ready arrived


@dataclass(frozen=True)
class Requirements:
    """What a run needs before step 0 (the plant's parameters)."""

    sensor_readers: int                                   # required_sensor_subscribers
    readers_on_every_topic: int                           # required_subscribers_all_topics (the recorder: 1)
    ready_nodes: frozenset[str] = frozenset()             # required_ready_nodes
    external: tuple[str, ...] = ()                        # external_controllers
    pitch_readers: int = 0                                # required_pitch_subscribers (a run with pitch)


def why_not_connected(c: GraphCounts, r: Requirements) -> str:
    """'' when the run may start, else what it still waits for."""
    for name in r.external:   # first what only the external controller can fix (the recorder waits for it too)
        if c.command_writers[name] < 1:
            return no_publisher(name, c, r)
    missing = r.ready_nodes - c.ready
    if missing:
        return f"waiting for 'node_ready' of {sorted(missing)}"
    for name in topics.COMMAND_TOPICS:
        if r.sensor_readers > 0 and c.command_writers[name] < 1:
            return no_publisher(name, c, r)
    if c.sensor_readers < r.sensor_readers:
        if r.external:
            return (f"{c.sensor_readers}/{r.sensor_readers} readers of {topics.SENSORS} matched: the external "
                    f"{' and '.join(r.external)} controller must subscribe it (RELIABLE, docs/controller-protocol.md)")
        return f"{c.sensor_readers}/{r.sensor_readers} sensor subscribers"
    have = c.topic_readers.get(topics.PITCH_SENSORS, 0)
    if have < r.pitch_readers:
        return f"{topics.PITCH_SENSORS}: {have}/{r.pitch_readers} subscribers"
    need = r.readers_on_every_topic
    for topic, have in c.topic_readers.items():
        if topic != topics.CLOCK and have < need:
            return f"{topic}: {have}/{need} subscribers"
    # the recorder must also see the controllers' commands: plant + recorder subscribe there
    for topic in topics.COMMAND_TOPICS.values():
        have = c.command_topic_readers.get(topic, 0)
        if need and have < 1 + need:
            return f"{topic}: {have}/{1 + need} subscribers"
    return ""


def no_publisher(name: str, c: GraphCounts, r: Requirements) -> str:
    """Why channel ``name`` has no matched command writer (an external controller: which topic, which QoS)."""
    topic = topics.COMMAND_TOPICS[name]
    if name not in r.external:
        return f"no {name} command publisher"
    if c.command_writers_any[name] > 0:
        return (f"the external {name} controller publishes {topic} but does not match: expected RELIABLE "
                "reliability and VOLATILE or TRANSIENT_LOCAL durability (docs/controller-protocol.md)")
    return (f"no external {name} controller appeared: nothing publishes {topic} (expected a node that subscribes "
            f"{topics.SENSORS} and answers each sample with an ActuatorCommand carrying its step: "
            "docs/controller-protocol.md)")

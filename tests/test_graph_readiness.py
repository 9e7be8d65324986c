"""maglev_sim.graph_readiness: when the plant may start, and what it says it waits for."""
from __future__ import annotations

from dataclasses import replace

from maglev_sim import topics
from maglev_sim.graph_readiness import GraphCounts, Requirements, why_not_connected

CHANNELS = list(topics.COMMAND_TOPICS)
PUBLISHED = [t for t in topics.TOPIC_TYPES if t not in topics.COMMAND_TOPICS.values()]


def counts(**changes) -> GraphCounts:
    """A connected default graph: both controllers and the recorder matched everywhere."""
    base = GraphCounts(sensor_readers=3, command_writers={n: 1 for n in CHANNELS},
                       command_writers_any={n: 1 for n in CHANNELS}, topic_readers={t: 1 for t in PUBLISHED},
                       command_topic_readers={t: 2 for t in topics.COMMAND_TOPICS.values()},
                       ready=frozenset({"primary_controller", "secondary_controller"}))
    return replace(base, **changes)


NEEDS = Requirements(sensor_readers=2, readers_on_every_topic=1,
                     ready_nodes=frozenset({"primary_controller", "secondary_controller"}))


def test_a_connected_graph_starts() -> None:
    assert why_not_connected(counts(), NEEDS) == ""


def test_each_missing_piece_is_named() -> None:
    assert "node_ready" in why_not_connected(counts(ready=frozenset({"primary_controller"})), NEEDS)
    assert why_not_connected(counts(command_writers={"primary": 1, "secondary": 0}), NEEDS) == \
        "no secondary command publisher"
    assert why_not_connected(counts(sensor_readers=1), NEEDS) == "1/2 sensor subscribers"
    assert why_not_connected(counts(topic_readers={**{t: 1 for t in PUBLISHED}, topics.EVENTS: 0}), NEEDS) == \
        f"{topics.EVENTS}: 0/1 subscribers"
    # /clock may drop (best effort): it is never waited for
    assert why_not_connected(counts(topic_readers={**{t: 1 for t in PUBLISHED}, topics.CLOCK: 0}), NEEDS) == ""
    topic = topics.COMMAND_TOPICS["primary"]
    assert why_not_connected(counts(command_topic_readers={topic: 1}), NEEDS).startswith(f"{topic}: 1/2")


def test_an_external_controller_is_told_which_topic_and_qos() -> None:
    needs = replace(NEEDS, ready_nodes=frozenset({"secondary_controller"}), external=("primary",))
    none = why_not_connected(counts(command_writers={"primary": 0, "secondary": 1},
                                    command_writers_any={"primary": 0, "secondary": 1}), needs)
    assert "no external primary controller appeared" in none and topics.COMMAND_TOPICS["primary"] in none
    unmatched = why_not_connected(counts(command_writers={"primary": 0, "secondary": 1}), needs)
    assert "does not match: expected RELIABLE" in unmatched
    # waited for first, before the project's own nodes' readiness
    assert "external" in why_not_connected(counts(command_writers={"primary": 0, "secondary": 1},
                                                  ready=frozenset()), needs)
    assert "the external primary controller must subscribe" in why_not_connected(counts(sensor_readers=1), needs)

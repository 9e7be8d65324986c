"""Topic names and types of a run, and its node names: the one place they are written down (no rclpy).

A run publishes TOPIC_TYPES; the ground truth and the loop status travel in batches of K
steps (maglev_sim.step_batch), and a bag holds them per step or as batches
(``recorded_topic_types``, run parameter ``bag_layout``). QoS (see ros_common.qos_for): data topics
reliable/keep-all, /clock best-effort depth 1, /maglev/run_config and /maglev/events
transient-local so late joiners get them.
"""
from __future__ import annotations

SENSORS = "/maglev/sensors"
PRIMARY_COMMAND = "/maglev/primary/command"
SECONDARY_COMMAND = "/maglev/secondary/command"
STATE_BATCH = "/maglev/state_batch"
LOOP_STATUS_BATCH = "/maglev/loop_status_batch"
#: the per-step topics the batches stand for: bags recorded before issue 12 have them, and
#: the bag reader gives a batched bag's rows under these names (maglev_sim.step_batch)
STATE = "/maglev/state"
LOOP_STATUS = "/maglev/loop_status"
EVENTS = "/maglev/events"
RUN_CONFIG = "/maglev/run_config"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"   # each node's health, diagnostic_msgs/DiagnosticArray (maglev_sim.diagnostics)
DIAGNOSTICS_PERIOD = 1.0       # [s] between two reports of a node on DIAGNOSTICS
GUIDEWAY = "/maglev/guideway"
#: car bodies that pitch (issue 24; run parameter ``pitch``): the pitch-rate gyro and the body's end
#: accelerometers of each sample, and the pitch's ground truth of each step; published, recorded and
#: subscribed only in a run with pitch (a heave-only run's topics and bag are as before)
PITCH_SENSORS = "/maglev/pitch_sensors"
PITCH_STATE = "/maglev/pitch_state"

#: the command topic of each actuator channel (maglev_sim.loop.CHANNELS)
COMMAND_TOPICS: dict[str, str] = {"primary": PRIMARY_COMMAND, "secondary": SECONDARY_COMMAND}

RUN_CONFIG_FORMAT = "maglev_run_config/1"
#: the controller protocol a run's plant speaks (docs/controller-protocol.md): carried in the run
#: config (/maglev/run_config, params.yaml) as ``controller_protocol``; the number after the
#: slash changes when a controller written for the old one would no longer work
CONTROLLER_PROTOCOL = "maglev_controller_protocol/1"

#: the graph's node names, by role
NODE_NAMES: dict[str, str] = {"plant": "maglev_plant", "primary": "maglev_primary_controller",
                              "secondary": "maglev_secondary_controller", "recorder": "maglev_recorder",
                              "foxglove": "maglev_foxglove_bridge"}

TOPIC_TYPES: dict[str, str] = {
    SENSORS: "maglev_msgs/msg/SuspensionSensors",
    PRIMARY_COMMAND: "maglev_msgs/msg/ActuatorCommand",
    SECONDARY_COMMAND: "maglev_msgs/msg/ActuatorCommand",
    STATE_BATCH: "maglev_msgs/msg/PlantStateBatch",
    LOOP_STATUS_BATCH: "maglev_msgs/msg/LoopStatusBatch",
    EVENTS: "maglev_msgs/msg/RunEvent",
    GUIDEWAY: "maglev_msgs/msg/GuidewayState",
    CLOCK: "rosgraph_msgs/msg/Clock",
    RUN_CONFIG: "std_msgs/msg/String",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
}

#: the topics a run with pitch adds to TOPIC_TYPES (``run_topic_types``), both one message per step: the
#: gyro's, because the secondary controller reads it each step; the pitch state's, not batched (unlike
#: PlantState), so the batch machinery (maglev_sim.step_batch, the bags' per_step expansion, the readers'
#: unbatching) stays as it is and every bag layout holds the message as it travels; a pitch run pays one
#: publication per step for it (docs/viewing-bags.md)
PITCH_TOPIC_TYPES: dict[str, str] = {
    PITCH_SENSORS: "maglev_msgs/msg/BodyPitchSensors",
    PITCH_STATE: "maglev_msgs/msg/PitchState",
}

#: batch topic -> the per-step topic whose rows it carries
BATCHED: dict[str, str] = {STATE_BATCH: STATE, LOOP_STATUS_BATCH: LOOP_STATUS}
#: per-step types of those topics (bags of the per-step format still read)
PER_STEP_TOPIC_TYPES: dict[str, str] = {STATE: "maglev_msgs/msg/PlantState", LOOP_STATUS: "maglev_msgs/msg/LoopStatus"}
#: every topic a bag of this project may have
READABLE_TOPIC_TYPES: dict[str, str] = {**TOPIC_TYPES, **PITCH_TOPIC_TYPES, **PER_STEP_TOPIC_TYPES}
#: the topics whose messages the project encodes itself (maglev_sim.cdr_encode): all but the
#: nodes' /diagnostics, which rclpy serialises (nested statuses)
ENCODED_TOPIC_TYPES: dict[str, str] = {t: v for t, v in READABLE_TOPIC_TYPES.items() if t != DIAGNOSTICS}

#: what a bag holds of the ground truth and the loop status (run parameter ``bag_layout``):
#: "per_step" one PlantState / LoopStatus per step (the recorder and the numeric path
#: expand the batches that travel on the wire), "batched" the batch messages as they travel
BAG_LAYOUTS = ("per_step", "batched")
DEFAULT_BAG_LAYOUT = "per_step"   # the default run's (run parameter bag_layout, the recorder node)


def run_topic_types(pitch: bool = False) -> dict[str, str]:
    """Topic -> type of every topic a run publishes: TOPIC_TYPES, and with ``pitch`` PITCH_TOPIC_TYPES."""
    return {**TOPIC_TYPES, **PITCH_TOPIC_TYPES} if pitch else dict(TOPIC_TYPES)


def recorded_topic_types(bag_layout: str, pitch: bool = False) -> dict[str, str]:
    """Topic -> type of every topic a bag of ``bag_layout`` holds (``run_topic_types(pitch)`` in
    their order, with "per_step" each batch topic replaced by the per-step topic of its rows)."""
    if bag_layout not in BAG_LAYOUTS:
        raise ValueError(f"bag_layout = {bag_layout!r}: expected one of {list(BAG_LAYOUTS)}")
    if bag_layout == "batched":
        return run_topic_types(pitch)
    out: dict[str, str] = {}
    for topic, typename in run_topic_types(pitch).items():
        per_step = BATCHED.get(topic)
        if per_step is None:
            out[topic] = typename
        else:
            out[per_step] = PER_STEP_TOPIC_TYPES[per_step]
    return out


LATCHED_TOPICS = (RUN_CONFIG, EVENTS)
BEST_EFFORT_TOPICS = (CLOCK,)

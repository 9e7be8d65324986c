"""docs/controller-protocol.md against the code that owns each of its facts: the topic table
(maglev_sim/topics.py, ros_common.qos_for), the field tables (the .msg files), the byte layout
(the project's CDR encoder), the run config's keys (what a plant publishes), the gate's
counters (command_gate.ChannelCounters) and the numbers (their declarations)."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from maglev_bringup.graph_config import ORCHESTRATION_PARAMS, RunConfig, node_parameters
from maglev_sim import command_gate, topics
from maglev_sim.loop_messages import LoopMessages
from maglev_sim.msg_types import maglev_typestore
from maglev_sim.plant_setup import make_setup
from maglev_sim.run_params import PLANT_PARAM

DOC = Path(__file__).resolve().parent.parent / "docs" / "controller-protocol.md"
TEXT = DOC.read_text(encoding="utf-8")
STORE = maglev_typestore()


def table_after(marker: str) -> list[list[str]]:
    """The rows (cells stripped, header and rule dropped) of the first table after ``marker``."""
    lines = TEXT[TEXT.index(marker):].splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        rows.append([cell.strip() for cell in line.strip().strip("|").split("|")])
    return rows


def code(cell: str) -> str:
    """The first `code` span of a cell."""
    m = re.search(r"`([^`]+)`", cell)
    return m.group(1) if m else cell


def test_the_protocol_version_is_the_one_the_plant_carries() -> None:
    assert f"**`{topics.CONTROLLER_PROTOCOL}`**" in TEXT
    assert re.findall(r"maglev_controller_protocol/\d+", TEXT) == [topics.CONTROLLER_PROTOCOL] * len(
        re.findall(r"maglev_controller_protocol/\d+", TEXT))


def test_the_topic_table_is_the_code_s() -> None:
    from maglev_sim.ros_common import qos_for

    rows = table_after("## 2. Topics and QoS")
    assert {code(r[0]) for r in rows} >= {topics.SENSORS, *topics.COMMAND_TOPICS.values(), topics.RUN_CONFIG}
    for topic_cell, type_cell, _, qos_cell in rows:
        topic = code(topic_cell)
        assert code(type_cell) == topics.run_topic_types(pitch=True)[topic], topic
        q = qos_for(topic)
        words = [w.strip() for w in qos_cell.split(",")]
        assert words[0] == q.reliability.name.lower().replace("_", " "), topic
        assert words[1] == q.durability.name.lower().replace("_", " "), topic
        assert words[2] == f"keep last {q.depth}" and q.history.name == "KEEP_LAST", topic


def _type_text(detail) -> str:
    kind, spec = detail
    if kind.name == "NAME":
        return spec
    if kind.name == "BASE":
        return spec[0]
    if kind.name == "SEQUENCE":
        return _type_text(spec[0]) + "[]"
    raise AssertionError(detail)


@pytest.mark.parametrize("typename", ["maglev_msgs/msg/SuspensionSensors", "maglev_msgs/msg/ActuatorCommand",
                                      "maglev_msgs/msg/RunEvent", "std_msgs/msg/String",
                                      "maglev_msgs/msg/BodyPitchSensors"])
def test_each_field_table_is_the_message_definition(typename: str) -> None:
    rows = table_after(f"\n`{typename}` ")
    got = [(code(r[0]), code(r[1])) for r in rows]
    consts, fields = STORE.fielddefs[typename]
    assert got == [(name, _type_text(detail)) for name, detail in fields]
    for name, _, value in consts:   # RunEvent's levels
        assert f"`{name}` = {value}" in TEXT


def test_the_byte_layout_is_what_a_command_is_on_the_wire() -> None:
    rows = table_after("is these 44 bytes")
    data = bytes.fromhex(" ".join(code(r[1]) for r in rows))
    assert data == LoopMessages().command(5, 0, 5_000_000, [1.5], "pd")
    assert len(data) == 44


def test_the_run_config_keys_are_in_what_a_plant_publishes() -> None:
    cfg = RunConfig()
    params = node_parameters(cfg)[topics.NODE_NAMES["plant"]]["ros__parameters"]
    from maglev_numeric.simulate import plant_values

    doc = make_setup(plant_values({topics.NODE_NAMES["plant"]: {"ros__parameters": params}})).run_config_document()
    for row in table_after("The keys a controller uses:"):
        assert code(row[0]) in doc, row[0]
    assert doc["controller_protocol"] == topics.CONTROLLER_PROTOCOL


def test_the_gate_table_names_every_counter_and_only_those() -> None:
    rows = table_after("## 7. What the plant does with each command")
    named = {name for r in rows for name in re.findall(r"`(\w+)`", r[1])}
    assert named == {f.name for f in dataclasses.fields(command_gate.ChannelCounters)}
    sources = "".join((Path(command_gate.__file__).parent / f).read_text() for f in ("loop.py", "runner.py"))
    for r in rows:
        for event in re.findall(r"`(\w+)`", r[2]):
            assert f'"{event}"' in sources, event


def test_the_numbers_are_their_declarations() -> None:
    from maglev_sim.plant_node import parameter_spec
    from maglev_sim.ros_common import DATA_DEPTH, RECORDER_DEPTH

    rows = {code(r[0]) + (" " + r[0].split("`")[-1].strip() if r[0].count("`") == 2 and r[0].split("`")[-1].strip()
                          else ""): r[1] for r in table_after("## 8. Timing budget")}
    plant = {name: default for name, default, _ in parameter_spec()}
    orchestration = {p.name: p.default for p in ORCHESTRATION_PARAMS}
    values = {name: default for name, default, _ in parameter_spec()}
    values.update({k: v for k, v in _flat_plant(RunConfig()).items() if k in values})
    dead = {mode: make_setup({**values, "mode": mode}).values["dead_after"] for mode in ("lockstep", "realtime")}
    expected = {
        "command_timeout": f"{PLANT_PARAM['command_timeout'].default} s",
        "dead_after in lockstep": f"{dead['lockstep']} steps",
        "dead_after in real time": f"{dead['realtime']} steps",
        "external_timeout": f"{orchestration['external_timeout']} s",
        "startup_timeout": f"{plant['startup_timeout']} s",
        "settle_time": f"{plant['settle_time']} s",
        "history depth of the data topics' other subscriptions (the plant's of the commands, the controllers', "
        "the bridge's)": f"{DATA_DEPTH}",
        "history depth of the data topics' publishers (plant, controllers) and the recorder's subscriptions":
            f"{RECORDER_DEPTH:,}",
    }
    assert rows == expected


def _flat_plant(cfg) -> dict:
    from maglev_sim.run_params import flatten

    return flatten(node_parameters(cfg)[topics.NODE_NAMES["plant"]]["ros__parameters"])

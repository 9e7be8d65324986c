"""The PlotJuggler layout of a run with pitch has a tab "pitch" whose every series is a field
of the pitch messages (read from the .msg files), first and last car; a heave-only layout has none."""
from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from maglev_analysis.viewer_layouts import main, plotjuggler_layout, plotjuggler_series

MSG = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "maglev_msgs" / "msg"
TOPICS = {"/maglev/pitch_sensors": "BodyPitchSensors", "/maglev/pitch_state": "PitchState"}


def _array_fields(msg: str) -> set[str]:
    text = (MSG / f"{msg}.msg").read_text(encoding="utf-8")
    return {m.group(1) for m in re.finditer(r"^float64\[\]\s+(\w+)", text, flags=re.M)}


def test_the_pitch_tab_plots_fields_of_the_pitch_messages_for_the_first_and_last_car(tmp_path) -> None:
    xml = plotjuggler_layout(3, 4, spans=None, pitch=True)
    tabs = [t.get("tab_name") for t in ET.fromstring(xml).iter("Tab")]
    assert tabs == ["maglev run", "pitch"]
    pitch_series = [s for s in plotjuggler_series(xml) if s.split("/")[2] in ("pitch_sensors", "pitch_state")]
    assert pitch_series
    for series in pitch_series:
        topic, field = series.rsplit("/", 1)
        name, idx = re.fullmatch(r"(\w+)\[(\d+)\]", field).groups()
        assert name in _array_fields(TOPICS[topic]), series
        assert int(idx) in (0, 2), series                     # cars 0 and M-1 of a 3-car consist
    assert {"/maglev/pitch_state/pitch[0]", "/maglev/pitch_sensors/pitch_rate[2]",
            "/maglev/pitch_sensors/body_acceleration_front[2]"} <= set(pitch_series)
    assert "pitch_sensors" not in plotjuggler_layout(3, 4, spans=None)
    out = tmp_path / "pj.xml"
    assert main(["plotjuggler", "--cars", "3", "--magnets-per-car", "4", "--rigid", "--pitch", "-o", str(out)]) == 0
    assert out.read_text(encoding="utf-8") == xml

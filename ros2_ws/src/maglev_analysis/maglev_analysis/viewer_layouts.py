"""Foxglove and PlotJuggler layouts that plot the first and the last magnet and car.

Per-magnet arrays (air gap, magnet acceleration, guideway, y_p, primary force, secondary
link force) have M*N elements, per-car arrays (body acceleration, y_s) M
(``maglev_sim.consist``: magnet j = i * N + n, link j = magnet j).

- Foxglove message paths index from the end (``/maglev/sensors.air_gap[-1]``), so one
  layout (``viewers/foxglove_layout.json`` = :func:`foxglove_layout`) shows the first
  (``[0]``) and last (``[-1]``) element of every consist.
- PlotJuggler's ROS 2 parser names array elements by their position only
  (``/maglev/sensors/air_gap[0]``, ``[1]``, ...; no "last element" name in the released
  versions), and a layout curve that is not in the data is dropped with a warning. So
  :func:`plotjuggler_layout` writes the layout for one consist (first ``[0]``, last
  ``[M*N-1]`` / ``[M-1]``): ``write_report`` puts it next to each run's report as
  ``plotjuggler_layout.xml``, and ``viewers/plotjuggler_layout.xml`` is the one of the
  1 x 1 vehicle (only ``[0]``, which every consist has).
- The flexible guideway (``/maglev/guideway`` midspan_deflection per span, ``/maglev/state``
  beam_deflection per magnet): Foxglove plots ``[0]`` and ``[-1]`` over time and the midspan
  deflections against ``/maglev/guideway.front_position`` (custom x axis); PlotJuggler a
  second tab "guideway" with ``[0]`` and ``[K-1]`` / ``[M*N-1]`` and an XY plot. A run's
  own layout has the tab only when the run has a flexible guideway; the shipped 1 x 1
  layout has it with ``[0]`` (a rigid run: PlotJuggler drops those curves with a warning).
- Car bodies that pitch (``/maglev/pitch_state`` pitch, ``/maglev/pitch_sensors`` gyro and end
  accelerometers, per car): two Foxglove panels, empty in a run without pitch; a PlotJuggler
  layout made for a run with pitch (``pitch=True``, ``--pitch``; a run's own when it pitched)
  has a third tab "pitch" with the first and last car's.

    python -m maglev_analysis.viewer_layouts plotjuggler --cars 2 --magnets-per-car 4 --spans 8 -o pj.xml
    python -m maglev_analysis.viewer_layouts foxglove -o foxglove_layout.json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from maglev_sim.topics import (EVENTS, GUIDEWAY, LOOP_STATUS, PITCH_SENSORS, PITCH_STATE, PRIMARY_COMMAND,
                               RUN_CONFIG, SECONDARY_COMMAND, SENSORS, STATE)

#: (panel id, title, [(topic, field, per "magnet"/"car"/None, label)])
PANELS: list[tuple[str, str, list[tuple[str, str, str | None, str]]]] = [
    ("airgap", "Air gap [m]", [(SENSORS, "air_gap", "magnet", "air gap")]),
    ("accel_magnet", "Magnet acceleration [m/s²]",
     [(SENSORS, "magnet_acceleration", "magnet", "a_p")]),
    ("accel_body", "Car-body acceleration [m/s²]",
     [(SENSORS, "body_acceleration", "car", "a_s")]),
    ("displacement", "Displacement [m] (ground truth)",
     [(STATE, "guideway_displacement", "magnet", "y_i"),
      (STATE, "primary_displacement", "magnet", "y_p"),
      (STATE, "secondary_displacement", "car", "y_s")]),
    ("forces", "Force [N]",
     [(STATE, "primary_force", "magnet", "f_p realised"),
      (PRIMARY_COMMAND, "force", "magnet", "f_p command"),
      (STATE, "secondary_force", "link", "f_s realised"),
      (SECONDARY_COMMAND, "force", "link", "f_s command")]),
    ("latency", "Loop round trip [s]",
     [(LOOP_STATUS, "primary_round_trip", None, "primary"),
      (LOOP_STATUS, "secondary_round_trip", None, "secondary"),
      (LOOP_STATUS, "step_wall_time", None, "plant step wall time")]),
]
#: the flexible guideway (runs with guideway single_span / two_span; docs/guideway.md): per "span"
#: arrays have K elements (every span of the line), per "magnet" M*N
GUIDEWAY_PANELS: list[tuple[str, str, list[tuple[str, str, str | None, str]]]] = [
    ("guideway", "Guideway deflection [m]",
     [(GUIDEWAY, "midspan_deflection", "span", "midspan"),
      (STATE, "beam_deflection", "magnet", "under magnet")]),
]
#: car bodies that pitch (runs with pitch: true; docs/conventions.md "Pitch"): the Foxglove layout
#: has these panels (empty in a run without pitch, as the guideway's on a rigid guideway)
PITCH_PANELS: list[tuple[str, str, list[tuple[str, str, str | None, str]]]] = [
    ("pitch", "Car-body pitch [rad] and pitch rate [rad/s] (nose up +)",
     [(PITCH_STATE, "pitch", "car", "theta"), (PITCH_SENSORS, "pitch_rate", "car", "gyro")]),
    ("accel_body_ends", "Car-body acceleration at the ends [m/s²]",
     [(PITCH_SENSORS, "body_acceleration_front", "car", "front end"),
      (PITCH_SENSORS, "body_acceleration_rear", "car", "rear end")]),
]
#: the guideway's midspan deflection against the front magnet's position (x axis)
GUIDEWAY_X = (GUIDEWAY, "front_position")
FIRST_COLORS = ("#1f77b4", "#2ca02c", "#9467bd", "#17becf")
LAST_COLORS = ("#d62728", "#ff7f0e", "#8c564b", "#e377c2")


def _elements(per: str | None, n_cars: int | None, magnets_per_car: int | None,
              n_spans: int | None = None) -> list[tuple[str, str]]:
    """(index text, label suffix) of the first and last element; Foxglove when n_cars is None."""
    if per is None:
        return [("", "")]
    what = "car" if per == "car" else per
    if n_cars is None:  # Foxglove: negative indices count from the end
        return [("[0]", f"first {what}"), ("[-1]", f"last {what}")]
    if per == "span":
        last = (n_spans or 1) - 1
    else:
        last = n_cars - 1 if per == "car" else n_cars * magnets_per_car - 1
    if last == 0:
        return [("[0]", f"{what} 0")]
    return [("[0]", f"first {what} [0]"), (f"[{last}]", f"last {what} [{last}]")]


def _column(ids: list[str]) -> Any:
    """Foxglove mosaic: panels stacked top to bottom in equal heights."""
    if len(ids) == 1:
        return ids[0]
    return {"direction": "column", "first": ids[0], "second": _column(ids[1:]),
            "splitPercentage": round(100.0 / len(ids), 1)}


def foxglove_layout() -> dict[str, Any]:
    """The Foxglove Studio layout (every consist: [0] first, [-1] last element; the
    guideway's first and last span and the deflection under the first and last magnet,
    over time and against the front magnet's position; empty for a rigid guideway)."""
    config: dict[str, Any] = {}
    for pid, title, series in PANELS + GUIDEWAY_PANELS + PITCH_PANELS:
        paths = []
        for topic, fld, per, label in series:
            for idx, which in _elements(per, None, None):
                paths.append({"value": f"{topic}.{fld}{idx}", "enabled": True, "timestampMethod": "headerStamp",
                              "label": f"{label} ({which})" if which else label})
        config[f"Plot!{pid}"] = {"title": title, "paths": paths, "showXAxisLabels": True,
                                 "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
                                 "showPlotValuesInLegend": False, "isSynced": True, "xAxisVal": "timestamp",
                                 "sidebarDimension": 240}
    x_topic, x_field = GUIDEWAY_X
    config["Plot!guideway_position"] = {
        "title": "Midspan deflection [m] against the front magnet's position [m]",
        "paths": [{"value": f"{x_topic}.midspan_deflection{idx}", "enabled": True, "timestampMethod": "headerStamp",
                   "label": f"midspan ({which})"} for idx, which in _elements("span", None, None)],
        "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True, "legendDisplay": "floating",
        "showPlotValuesInLegend": False, "isSynced": False, "xAxisVal": "custom",
        "xAxisPath": {"value": f"{x_topic}.{x_field}", "enabled": True}, "sidebarDimension": 240}
    config["RawMessages!config"] = {"topicPath": f"{RUN_CONFIG}.data", "diffEnabled": False,
                                    "expansion": "all"}
    config["RawMessages!events"] = {"topicPath": EVENTS, "diffEnabled": False, "expansion": "all"}
    ids = [f"Plot!{pid}" for pid, _, _ in PANELS + GUIDEWAY_PANELS] + ["Plot!guideway_position"] \
        + [f"Plot!{pid}" for pid, _, _ in PITCH_PANELS]
    half = (len(ids) + 1) // 2
    layout = {"direction": "row",
              "first": {"direction": "row", "first": _column(ids[:half]), "second": _column(ids[half:]),
                        "splitPercentage": 50},
              "second": {"direction": "column", "first": "RawMessages!config", "second": "RawMessages!events",
                         "splitPercentage": 50},
              "splitPercentage": 75}
    return {"configById": config, "globalVariables": {}, "userNodes": {}, "playbackConfig": {"speed": 1.0},
            "layout": layout}


def foxglove_layout_json() -> str:
    return json.dumps(foxglove_layout(), indent=1, ensure_ascii=False) + "\n"


def _dock_area(title: str, curves: list[str], mode: str = "TimeSeries") -> str:
    return "\n".join([
        f"      <DockArea name={quoteattr(title)}>",
        f'       <plot mode="{mode}" flip_x="false" flip_y="false" style="Lines">',
        '        <range left="0" right="1" top="1" bottom="0"/>',
        "        <limitY/>",
        *[" " + c for c in curves],
        "       </plot>",
        "      </DockArea>"])


def _sizes(n: int) -> str:
    parts = [round(1.0 / n, 6)] * n
    parts[-1] = round(1.0 - sum(parts[:-1]), 6)
    return ";".join(f"{p:g}" for p in parts)


def plotjuggler_layout(n_cars: int = 1, magnets_per_car: int = 1, spans: int | None = 1, pitch: bool = False) -> str:
    """PlotJuggler layout XML for an M x N consist: first and last magnet/link and car; with
    ``spans`` = K (a flexible guideway of K spans) a second tab "guideway" with the first and
    last span's midspan deflection and the deflection under the first and last magnet over
    time, and the midspan deflections against the front magnet's position (XY plot).
    ``spans=None`` leaves the guideway tab out (a rigid guideway records none of it); ``pitch``
    adds a tab "pitch": the first and last car's pitch, gyro and end accelerations (a run with
    pitch: true; without it none of these topics is recorded)."""
    if n_cars < 1 or magnets_per_car < 1:
        raise ValueError(f"plotjuggler_layout: need n_cars, magnets_per_car >= 1, got {n_cars}, {magnets_per_car}")
    if spans is not None and (isinstance(spans, bool) or not isinstance(spans, int) or spans < 1):
        raise ValueError(f"plotjuggler_layout: need spans >= 1 (or None for a rigid guideway), got {spans!r}")

    def curves_of(series, n_spans=None) -> list[str]:
        curves = []
        for k, (topic, fld, per, _label) in enumerate(series):
            for e, (idx, _which) in enumerate(_elements(per, n_cars, magnets_per_car, n_spans)):
                color = (FIRST_COLORS if e == 0 else LAST_COLORS)[k % len(FIRST_COLORS)]
                curves.append(f'       <curve name={quoteattr(f"{topic}/{fld}{idx}")} color="{color}"/>')
        return curves

    areas = [_dock_area(title, curves_of(series)) for _, title, series in PANELS]
    columns = []
    for part in (areas[:3], areas[3:]):
        columns.append("\n".join(['     <DockSplitter orientation="-" sizes="0.333333;0.333333;0.333334" count="3">',
                                  *part, "     </DockSplitter>"]))
    consist = f"{n_cars} car(s) x {magnets_per_car} magnet(s) per car"
    guideway_tab: list[str] = []
    if spans is not None:
        g_areas = [_dock_area(title, curves_of(series, spans)) for _, title, series in GUIDEWAY_PANELS]
        x_topic, x_field = GUIDEWAY_X
        xy = []
        for e, (idx, _which) in enumerate(_elements("span", n_cars, magnets_per_car, spans)):
            y = f"{x_topic}/midspan_deflection{idx}"
            xy.append(f'       <curve name={quoteattr(f"{y} vs {x_field}")} curve_x='
                      f'{quoteattr(f"{x_topic}/{x_field}")} curve_y={quoteattr(y)} '
                      f'color="{(FIRST_COLORS if e == 0 else LAST_COLORS)[0]}"/>')
        g_areas.append(_dock_area("Midspan deflection [m] against the front magnet's position [m]", xy,
                                  mode="XYPlot"))
        guideway_tab = [
            '  <Tab containers="1" tab_name="guideway">',
            "   <Container>",
            f'    <DockSplitter orientation="-" sizes="{_sizes(len(g_areas))}" count="{len(g_areas)}">',
            *g_areas,
            "    </DockSplitter>",
            "   </Container>",
            "  </Tab>"]
    pitch_tab: list[str] = []
    if pitch:
        p_areas = [_dock_area(title, curves_of(series)) for _, title, series in PITCH_PANELS]
        pitch_tab = [
            '  <Tab containers="1" tab_name="pitch">',
            "   <Container>",
            f'    <DockSplitter orientation="-" sizes="{_sizes(len(p_areas))}" count="{len(p_areas)}">',
            *p_areas,
            "    </DockSplitter>",
            "   </Container>",
            "  </Tab>"]
    gw_note = "" if spans is None else (
        f"; tab 'guideway': first and last span ([0], [{spans - 1}]) of a {spans}-span flexible guideway and the"
        f" deflection under the first and last magnet (a rigid run has none: PlotJuggler drops those curves with"
        f" a warning)")
    return "\n".join([
        "<?xml version='1.0' encoding='UTF-8'?>",
        f"<!-- maglev run layout for {consist}: first and last magnet/link ([0], [{n_cars * magnets_per_car - 1}])"
        f" and car ([0], [{n_cars - 1}]){gw_note}. PlotJuggler names array elements by position only, so a layout"
        f" fits one consist: each run's analysis/plotjuggler_layout.xml is its own, any other comes from"
        f" python -m maglev_analysis.viewer_layouts (docs/viewing-bags.md) -->",
        "<root>",
        ' <tabbed_widget name="Main Window" parent="main_window">',
        '  <Tab containers="1" tab_name="maglev run">',
        "   <Container>",
        '    <DockSplitter orientation="|" sizes="0.5;0.5" count="2">',
        *columns,
        "    </DockSplitter>",
        "   </Container>",
        "  </Tab>",
        *guideway_tab,
        *pitch_tab,
        '  <currentTabIndex index="0"/>',
        " </tabbed_widget>",
        ' <use_relative_time_offset enabled="1"/>',
        " <!-- - - - - - - - - - - - - - - -->",
        " <Plugins>",
        '  <plugin ID="DataLoad MCAP"/>',
        '  <plugin ID="DataLoad ROS2 bags"/>',
        " </Plugins>",
        " <previouslyLoaded_Datafiles/>",
        " <customMathEquations/>",
        " <snippets/>",
        "</root>",
        ""])


def plotjuggler_curves(xml_text: str) -> list[str]:
    """Curve names of a PlotJuggler layout (an XY curve: its name; see plotjuggler_series)."""
    import xml.etree.ElementTree as ET

    return [c.get("name", "") for c in ET.fromstring(xml_text).iter("curve")]


def plotjuggler_series(xml_text: str) -> list[str]:
    """Every data series a PlotJuggler layout needs: time-series curve names, and the
    curve_x / curve_y of XY curves."""
    import xml.etree.ElementTree as ET

    out: list[str] = []
    for c in ET.fromstring(xml_text).iter("curve"):
        if c.get("curve_x") is not None:
            out += [c.get("curve_x", ""), c.get("curve_y", "")]
        else:
            out.append(c.get("name", ""))
    return out


def foxglove_x_paths(layout: dict[str, Any]) -> list[str]:
    """Custom x-axis message paths of the Foxglove plots."""
    return [cfg["xAxisPath"]["value"] for cfg in layout.get("configById", {}).values() if cfg.get("xAxisPath")]


def foxglove_paths(layout: dict[str, Any]) -> list[str]:
    """Message paths of every plot of a Foxglove layout."""
    return [p["value"] for cfg in layout.get("configById", {}).values() for p in cfg.get("paths", [])]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m maglev_analysis.viewer_layouts",
                                 description="Write the Foxglove or PlotJuggler layout of the maglev runs.")
    ap.add_argument("viewer", choices=("foxglove", "plotjuggler"))
    ap.add_argument("--cars", type=int, default=1, help="M (PlotJuggler only)")
    ap.add_argument("--magnets-per-car", type=int, default=1, help="N (PlotJuggler only)")
    ap.add_argument("--spans", type=int, default=1,
                    help="K spans of a flexible guideway (PlotJuggler only; its tab 'guideway' shows [0] and [K-1])")
    ap.add_argument("--rigid", action="store_true", help="no guideway tab (PlotJuggler only; a rigid guideway)")
    ap.add_argument("--pitch", action="store_true", help="a tab 'pitch' (PlotJuggler only; a run with pitch: true)")
    ap.add_argument("-o", "--out", type=Path, default=None, help="output file (default: stdout)")
    args = ap.parse_args(argv)
    if args.cars < 1 or args.magnets_per_car < 1 or args.spans < 1:
        ap.error("--cars, --magnets-per-car and --spans must be >= 1")
    text = foxglove_layout_json() if args.viewer == "foxglove" else \
        plotjuggler_layout(args.cars, args.magnets_per_car, spans=None if args.rigid else args.spans, pitch=args.pitch)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())

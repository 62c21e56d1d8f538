"""The Foxglove layouts that ship with the project, built in code: foxglove/turtle-layout.json (any
run: every panel has data in every built-in scenario's log) and foxglove/turtle-layout-wheel.json
(runs of `traction.method = "wheel"`: the same plus the per-wheel traction panel); `cosim layout LOG`
writes the one whose every panel has data in that log (`for_topics`).

The panels are built with the foxglove-sdk's layout API (`foxglove.layouts`: PlotPanel, PlotConfig,
PlotSeries, ThreeDeePanel, LogPanel), so every config key is the one Foxglove defines. The file is
written in the layout format that Foxglove's "Import from file" reads, and so do the open-source
Foxglove Studio and Lichtblick: {"configById": {"Plot!id": config, ...}, "layout": mosaic tree}, with
each panel's title as `foxglovePanelTitle` (Foxglove, Studio) and as `lichtblickPanelTitle`
(Lichtblick since 1.15 reads only that one); a Plot panel has no "title" key: the app drops it.
`sdk_layout()` gives the same panels as a `foxglove.layouts.Layout` (the SDK's own format).

    .venv/bin/python -m cosim.logging.layout [--check]   # rewrite (or check) the layouts in foxglove/

The report's figures: accelerations of planner, parking brake and body (fig. 4.x), planner cases and
overshoot flags, the traction controller's safety factor and slip flags, velocities, wheel slip, the
per-wheel traction controller's slip and friction estimate (in runs with traction.method = "wheel");
a 3D view of the field following the robot, and the event log.
"""

from __future__ import annotations

import json
import sys

import foxglove.layouts as fl

from cosim.code_version import ROOT
from cosim.logging.topics import TOPICS

LAYOUT_DIR = ROOT / "foxglove"
#: the shipped layouts: variant -> file
LAYOUT_FILES = {"any": LAYOUT_DIR / "turtle-layout.json", "wheel": LAYOUT_DIR / "turtle-layout-wheel.json"}
LAYOUT_FILE = LAYOUT_FILES["any"]
COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
#: panelType of the SDK -> the panel type name of the configById format
_CLASSIC_TYPE = {"Plot": "Plot", "ThreeDee": "3D", "Log": "RosOut"}


def _checked(path: str) -> str:
    """A message path "/topic.field[i]", checked against the topic catalogue (cosim/logging/topics.py,
    the declaration the blocks fill and the schemas come from): a layout cannot plot a field no block
    writes."""
    topic, _, rest = path.rpartition(".")
    name = rest.split("[", 1)[0]
    entry = TOPICS.get(topic)
    if entry is None or name not in entry.field_names():
        raise ValueError(f"layout: {path!r} is not a field of the topic catalogue")
    f = next(f for f in entry.fields if f.name == name)
    if "[" in rest and (f.size is None or not 0 <= int(rest.split("[", 1)[1].rstrip("]")) < f.size):
        raise ValueError(f"layout: {path!r}: index out of the field's size")
    return path


def _plot(title: str, series: list[tuple[str, str]]) -> fl.PlotPanel:
    series = [(_checked(value), label) for value, label in series]
    paths = [fl.PlotSeries(value=value, label=label, enabled=True, timestamp_method="receiveTime",
                           color=COLORS[i % len(COLORS)]) for i, (value, label) in enumerate(series)]
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        paths=paths, show_x_axis_labels=True, show_y_axis_labels=True, show_legend=True,
        legend_display="floating", show_plot_values_in_legend=False, is_synced=True,
        x_axis_val="timestamp", sidebar_dimension=240))


def panels(variant: str = "wheel") -> dict[str, fl.BasePanel]:
    """The layout's panels by id (the part after "Type!" in the file); "any" leaves out the panel of
    the topic only the wheel method logs (/traction/wheels)."""
    out = {
        "turtle": fl.ThreeDeePanel(title="Field (robot: truth, outline: estimate)", config=fl.ThreeDeeConfig(
            camera_state=fl.ThreeDeeCameraState(perspective=True, distance=9, phi=55, theta_offset=45, fovy=45,
                                                near=0.5, far=5000, target=[0, 0, 0], target_offset=[0, 0, 0],
                                                target_orientation=[0, 0, 0, 1]),
            follow_mode="follow-position", follow_tf="robot",
            scene=fl.BaseRendererSceneSettings(transforms=fl.BaseRendererTransforms(show_label=True)),
            transforms={"frame:robot": fl.BaseRendererLayerSettingsTransform(visible=True),
                        "frame:robot_estimate": fl.BaseRendererLayerSettingsTransform(visible=True)},
            topics={"/scene": fl.BaseRendererSceneUpdateTopicSettings(visible=True)})),
        "events": fl.LogPanel(title="Events", config=fl.LogConfig(search_terms=[], min_log_level=1,
                                                                  topic_to_render="/events")),
        "acc_x": _plot("Acceleration x: planner, parking brake, truth (report fig. 4.x)", [
            ("/planner.ax", "planner ax"), ("/parking_brake.ax", "parking brake ax"),
            ("/plant/truth.ax", "truth ax (global)"), ("/plant/truth.ax_local", "truth ax (local)"),
            ("/sensors/accelerometer.a_body_x", "accelerometer (compensated)"), ("/observer.ax", "observer ax")]),
        "acc_y": _plot("Acceleration y: planner, parking brake, truth", [
            ("/planner.ay", "planner ay"), ("/parking_brake.ay", "parking brake ay"),
            ("/plant/truth.ay", "truth ay (global)"), ("/plant/truth.ay_local", "truth ay (local)"),
            ("/sensors/accelerometer.a_body_y", "accelerometer (compensated)"), ("/observer.ay", "observer ay")]),
        "velocities": _plot("Velocities: truth, reference, observer (global)", [
            ("/plant/truth.vx", "truth vx"), ("/plant/truth.vy", "truth vy"), ("/control.ref_vx", "ref vx"),
            ("/control.ref_vy", "ref vy"), ("/observer.vx", "observer vx"), ("/observer.vy", "observer vy")]),
        "slip": _plot("Wheel slip", [(f"/plant/wheels.slip[{i}]", f"wheel {i + 1}") for i in range(3)]),
        "wheels": _plot('Per-wheel traction (traction.method = "wheel"): slip and friction estimate',
                        [(f"/traction/wheels.slip[{i}]", f"slip {i + 1}") for i in range(3)]
                        + [(f"/traction/wheels.mu[{i}]", f"mu {i + 1}") for i in range(3)]),
        "cases": _plot("Planner cases and overshoot flags", [
            ("/planner.case_x", "case x"), ("/planner.case_y", "case y"), ("/planner.overshoot_x", "overshoot x"),
            ("/planner.overshoot_y", "overshoot y"), ("/phimaker.case", "phimaker case")]),
        "safety": _plot("Traction: safety factor, a_max, slip flags", [
            ("/traction.safety_factor", "safety factor"), ("/traction.d_safety_factor", "d safety factor"),
            ("/traction.a_max", "a_max"), ("/traction.slip_x", "slip x"), ("/traction.slip_y", "slip y")]),
    }
    if variant == "any":
        del out["wheels"]
    elif variant != "wheel":
        raise ValueError(f"layout: unknown variant {variant!r}")
    return out


def panel_topics(panel: fl.BasePanel) -> set[str]:
    """The topics a panel reads."""
    config = _dict(panel.config)
    paths = [p["value"] for p in config.get("paths", [])]
    topics = {path.rpartition(".")[0] for path in paths}
    if "topicToRender" in config:
        topics.add(config["topicToRender"])
    topics |= set(config.get("topics", {}))
    if "followTf" in config:
        topics.add("/tf")
    return topics


def for_topics(topics) -> str:
    """The shipped layout variant whose every panel reads topics the log has ("wheel" if it has the
    wheel method's /traction/wheels, else "any"); ValueError if even "any" has a panel without data."""
    topics = set(topics)
    for variant in ("wheel", "any"):
        if all(panel_topics(p) <= topics for p in panels(variant).values()):
            return variant
    missing = sorted(set().union(*(panel_topics(p) for p in panels("any").values())) - topics)
    raise ValueError(f"the log has none of the shipped layouts' topics {', '.join(missing)}")


# The arrangement: (direction, percentage of the first part, first, second); strings are panel ids.
_TREES = {
    "wheel": ("row", 38, ("column", 72, "turtle", "events"),
              ("column", 34, ("row", 50, "acc_x", "acc_y"),
               ("column", 50, ("row", 50, "velocities", ("column", 50, "slip", "wheels")),
                ("row", 50, "cases", "safety")))),
    "any": ("row", 38, ("column", 72, "turtle", "events"),
            ("column", 34, ("row", 50, "acc_x", "acc_y"),
             ("column", 50, ("row", 50, "velocities", "slip"), ("row", 50, "cases", "safety")))),
}


def _dict(model) -> dict:
    return json.loads(model.to_json())


def _panel_key(panel_id: str, panel: fl.BasePanel) -> str:
    return f"{_CLASSIC_TYPE[_dict(panel)['panelType']]}!{panel_id}"


def studio_layout(variant: str = "any") -> dict:
    """The layout in the configById format of Foxglove's "Import from file" (and Studio/Lichtblick)."""
    by_id = panels(variant)
    keys = {pid: _panel_key(pid, p) for pid, p in by_id.items()}
    config_by_id = {}
    for pid, panel in by_id.items():
        config_by_id[keys[pid]] = {**_dict(panel.config), "foxglovePanelTitle": panel.title,
                                   "lichtblickPanelTitle": panel.title}

    def mosaic(node):
        if isinstance(node, str):
            return keys[node]
        direction, percent, first, second = node
        return {"direction": direction, "splitPercentage": percent, "first": mosaic(first),
                "second": mosaic(second)}

    return {"configById": config_by_id, "globalVariables": {}, "userNodes": {}, "linkedGlobalVariables": [],
            "playbackConfig": {"speed": 1}, "layout": mosaic(_TREES[variant])}


def sdk_layout(variant: str = "any") -> fl.Layout:
    """The same panels and arrangement as a `foxglove.layouts.Layout`."""
    by_id = panels(variant)

    def content(node):
        if isinstance(node, str):
            return by_id[node]
        direction, percent, first, second = node
        return fl.SplitContainer(direction=direction, items=[
            fl.SplitItem(proportion=percent, content=content(first)),
            fl.SplitItem(proportion=100 - percent, content=content(second))])

    return fl.Layout(content=content(_TREES[variant]))


def layout_text(variant: str = "any") -> str:
    return json.dumps(studio_layout(variant), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    stale = 0
    for variant, path in LAYOUT_FILES.items():
        if argv == ["--check"]:
            same = path.exists() and path.read_text() == layout_text(variant)
            stale += not same
            print(f"{path}: {'up to date' if same else 'out of date (run python -m cosim.logging.layout)'}")
        else:
            path.write_text(layout_text(variant))
            print(f"wrote {path}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())

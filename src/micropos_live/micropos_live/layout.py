"""The Foxglove layout of the live view (docs/foxglove_layout.json), built with foxglove-sdk's layout types.

Four panels, left to right and top to bottom:

* table positions: ``/table/x/feedback.position`` and ``/table/y/feedback.position`` (m, the axis sensors),
  with ``/table/x/reference.position`` and ``/table/y/reference.position`` (m, the set-points);
* voltages: ``/table/x/command.voltage`` and ``/table/y/command.voltage`` (V, as the plant applies them);
* controller modes: ``/table/x/controller_state.mode`` and ``/table/y/controller_state.mode`` as state transitions
  (0 idle, 1 approach, 2 capture, 3 hold, 4 breakaway, 5 fault);
* the pick-up against the spindle: ``/pickup/raw.samples[:].deflection`` (m) over
  ``/pickup/raw.samples[:].spindle_angle`` (rad), and the same of ``/pickup/estimate.estimates[:]``: an x-y plot,
  each series with its own samples' angles (the two topics are batches, micropos_common.batches; ``[:]`` plots
  every sample of a message).

Each series is a Foxglove message path ``/topic.field`` or ``/topic.items[:].field``: :data:`SERIES` lists them,
so a test can check each against the topic's message definition. Regenerate the file with
``micropos live --layout > docs/...``.
"""

from __future__ import annotations

SERIES = {
    "table positions": ("/table/x/feedback.position", "/table/y/feedback.position",
                        "/table/x/reference.position", "/table/y/reference.position"),
    "voltages": ("/table/x/command.voltage", "/table/y/command.voltage"),
    "controller modes": ("/table/x/controller_state.mode", "/table/y/controller_state.mode"),
    "pick-up against spindle angle": ("/pickup/raw.samples[:].deflection", "/pickup/estimate.estimates[:].deflection"),
}
"""Each panel's series (message paths); the pick-up panel's x values are :data:`X_PATHS`."""
X_PATHS = {"/pickup/raw.samples[:].deflection": "/pickup/raw.samples[:].spindle_angle",
           "/pickup/estimate.estimates[:].deflection": "/pickup/estimate.estimates[:].spindle_angle"}
LABELS = {
    "/table/x/feedback.position": "x measured (m)", "/table/y/feedback.position": "y measured (m)",
    "/table/x/reference.position": "x set-point (m)", "/table/y/reference.position": "y set-point (m)",
    "/table/x/command.voltage": "x voltage (V)", "/table/y/command.voltage": "y voltage (V)",
    "/table/x/controller_state.mode": "x mode", "/table/y/controller_state.mode": "y mode",
    "/pickup/raw.samples[:].deflection": "pick-up raw (m)",
    "/pickup/estimate.estimates[:].deflection": "pick-up estimate (m)",
}


def live_layout():
    """The layout as a ``foxglove.layouts.Layout``."""
    import foxglove.layouts as fl

    def plot(title: str, **config):
        return fl.PlotPanel(title=title, config=fl.PlotConfig(
            paths=[fl.PlotSeries(value=v, label=LABELS[v], timestamp_method="receiveTime",
                                 x_value_path=X_PATHS.get(v)) for v in SERIES[title]],
            show_legend=True, **config))

    modes = fl.StateTransitionsPanel(title="controller modes", config=fl.StateTransitionsConfig(
        paths=[fl.StateTransitionsSeries(value=v, label=LABELS[v]) for v in SERIES["controller modes"]]))
    pickup = plot("pick-up against spindle angle", x_axis_val="custom", x_axis_label="spindle angle (rad)")

    def column(*panels):
        return fl.SplitContainer(direction="column", items=[fl.SplitItem(content=p) for p in panels])

    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(content=column(plot("table positions"), plot("voltages"))),
        fl.SplitItem(content=column(modes, pickup)),
    ]))


def layout_json() -> str:
    """The layout file's text: the SDK's JSON, indented, with a final newline."""
    import json

    return json.dumps(json.loads(live_layout().to_json()), indent=2) + "\n"

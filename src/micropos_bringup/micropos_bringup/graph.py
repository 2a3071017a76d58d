"""The micropos graph: which nodes run, with which parameter files, parameters and remappings.

This is the single description of the graph. The runner behind ``./micropos run`` starts it here;
``launch/micropos.launch.py`` reads the same description on a full ROS 2 install. Each node's
``publishes`` / ``subscribes`` lists are what the runner waits to see matched before a run starts.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from micropos_common import topics

NODE_NAMES = ("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring", "recorder")
#: nodes a job adds on request: ``live`` serves the graph to Foxglove (``--live``); it neither publishes nor
#: subscribes anything the graph waits for
OPTIONAL_NODE_NAMES = ("live",)
#: how far (steps) a paced plant may run ahead of the slowest consumer reporting on /plant/progress; the centring
#: reports every 10 estimates, so the lag it sees stays below 60 steps (issue 12 asks for at most 100)
PACE_WINDOW_STEPS = 50
#: the consumers of the plant's streams that pace it in a centring graph, in the order the samples reach them
PACED_CONSUMERS = ("pickup_estimator", "centring")


@dataclass(frozen=True)
class NodeSpec:
    """One node process of the graph."""

    name: str                       # ROS node name (also the key in its parameter file)
    package: str
    executable: str
    params_file: str                # file name under micropos_bringup's config/
    parameters: dict = field(default_factory=dict)   # overrides on top of the file (-p name:=value)
    remappings: tuple[tuple[str, str], ...] = ()
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()

    def ros_args(self, config_dir: Path) -> list[str]:
        """The ``--ros-args`` part of this node's command line."""
        args = ["--ros-args", "-r", f"__node:={self.name}", "--params-file", str(config_dir / self.params_file)]
        for key, value in self.parameters.items():
            args += ["-p", f"{key}:={_param_text(value)}"]
        for src, dst in self.remappings:
            args += ["-r", f"{src}:={dst}"]
        return args


def _param_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    # Quoted so that rcl's YAML parser keeps it a string ("y" would otherwise become true).
    return "'" + str(value).replace("'", "''") + "'"


def _controller(axis: str) -> NodeSpec:
    return NodeSpec(
        name=f"deadbeat_{axis}", package="micropos_control", executable="deadbeat_node",
        params_file=f"deadbeat_{axis}.yaml", parameters={"axis": axis},
        publishes=(topics.command_topic(axis), topics.controller_state_topic(axis)),
        subscribes=(topics.feedback_topic(axis), topics.reference_topic(axis)))


def graph(nodes: tuple[str, ...] = NODE_NAMES, overrides: dict[str, dict] | None = None) -> list[NodeSpec]:
    """The node specs of the graph, restricted to ``nodes``, with per-node parameter ``overrides``."""
    overrides = overrides or {}
    specs = {
        "plant": NodeSpec(
            name="plant", package="micropos_plant", executable="plant_node", params_file="plant.yaml",
            publishes=(topics.CLOCK, topics.feedback_topic("x"), topics.feedback_topic("y"), topics.PICKUP_RAW,
                       topics.PLANT_TRUTH),
            subscribes=(topics.command_topic("x"), topics.command_topic("y"))),
        "deadbeat_x": _controller("x"),
        "deadbeat_y": _controller("y"),
        "pickup_estimator": NodeSpec(
            name="pickup_estimator", package="micropos_pickup", executable="pickup_estimator_node",
            params_file="pickup_estimator.yaml",
            publishes=(topics.PICKUP_ESTIMATE,), subscribes=(topics.PICKUP_RAW,)),
        "centring": NodeSpec(
            name="centring", package="micropos_pickup", executable="centring_node", params_file="centring.yaml",
            publishes=(topics.reference_topic("x"), topics.reference_topic("y"), topics.CENTRING_STATUS),
            subscribes=(topics.PICKUP_ESTIMATE, topics.controller_state_topic("x"),
                        topics.controller_state_topic("y"))),
        "recorder": NodeSpec(
            name="recorder", package="micropos_bag", executable="recorder_node", params_file="recorder.yaml"),
        "live": NodeSpec(name="live", package="micropos_live", executable="live_node", params_file="live.yaml"),
    }
    # With a centring node, the plant runs at most PACE_WINDOW_STEPS ahead of the estimates it has taken in (and of
    # any other consumer reporting on /plant/progress, e.g. the job): they are not in the handshake, and would
    # otherwise fall behind.
    # Any job may report too (the step job does, for its truth). The estimator and the centring are waited for from
    # a run's first step, and the first step waits until they say their inputs have matched (READY).
    plant_over = overrides.get("plant", {})
    paced = (plant_over.get("mode", "lock-step") == "lock-step"
             and plant_over.get("pace_window_steps", PACE_WINDOW_STEPS) > 0)
    if "plant" in nodes and paced:
        plant = specs["plant"]
        pacing = {"pace_window_steps": PACE_WINDOW_STEPS}
        if "centring" in nodes:
            consumers = [n for n in PACED_CONSUMERS if n in nodes]
            pacing["pace_consumers"] = ",".join(consumers)
            specs["plant"] = NodeSpec(**{**plant.__dict__, "subscribes": (*plant.subscribes, topics.PLANT_PROGRESS)})
            for name in consumers:
                spec = specs[name]
                specs[name] = NodeSpec(**{**spec.__dict__, "publishes": (*spec.publishes, topics.PLANT_PROGRESS)})
        plant = specs["plant"]
        specs["plant"] = NodeSpec(**{**plant.__dict__, "parameters": {**plant.parameters, **pacing}})
    # A lock-step plant's first step waits for its controllers' READY (their feedback reader and command writer
    # matched on their side): named here, it waits for them even before its own view of the graph shows them.
    if "plant" in nodes and plant_over.get("mode", "lock-step") == "lock-step":
        controllers = [n for n in ("deadbeat_x", "deadbeat_y") if n in nodes]
        if controllers:
            plant = specs["plant"]
            specs["plant"] = NodeSpec(**{**plant.__dict__,
                                         "parameters": {**plant.parameters, "controllers": ",".join(controllers)}})
    # A recording recorder subscribes to everything the others publish: the runner then waits for it too, and a
    # run does not start before the recorder hears every stream. (Without a bag_dir it records nothing.)
    if overrides.get("recorder", {}).get("bag_dir"):
        recorded = tuple(dict.fromkeys(t for n, s in specs.items() if n in nodes and n != "recorder"
                                       for t in s.publishes))
        specs["recorder"] = NodeSpec(**{**specs["recorder"].__dict__, "subscribes": recorded})
    unknown = set(nodes) - set(specs)
    if unknown:
        raise ValueError(f"unknown node(s) {sorted(unknown)}; the graph has "
                         f"{', '.join(NODE_NAMES + OPTIONAL_NODE_NAMES)}")
    out = []
    for name in nodes:
        spec = specs[name]
        extra = overrides.get(name)
        if extra:
            spec = NodeSpec(**{**spec.__dict__, "parameters": {**spec.parameters, **extra}})
        out.append(spec)
    return out


def expected_matches(specs: list[NodeSpec]) -> list[tuple[str, str, str]]:
    """Every (topic, publisher node, subscriber node) pair of the graph that must match before a run."""
    pairs = []
    for pub in specs:
        for topic in pub.publishes:
            for sub in specs:
                if topic in sub.subscribes:
                    pairs.append((topic, pub.name, sub.name))
    return pairs

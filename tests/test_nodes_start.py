"""Each node executable starts, is discovered with its declared topics, refuses a bad parameter, stops on signals."""

from __future__ import annotations

import signal

import pytest
from conftest import requires_ros

pytestmark = requires_ros

# (package, executable, node name, an out-of-range or invalid parameter, the range text the refusal must name)
NODES = [
    ("micropos_plant", "plant_node", "plant", "command_timeout_s:=-1.0", "command_timeout_s"),
    ("micropos_control", "deadbeat_node", "deadbeat", "saturation_v:=9.0", "saturation_v"),
    ("micropos_pickup", "pickup_estimator_node", "pickup_estimator", "preset:=magic", "preset"),
    ("micropos_pickup", "centring_node", "centring", "tolerance_m:=5.0", "tolerance_m"),
    ("micropos_bag", "recorder_node", "recorder", "compression:=rar", "compression"),
]


def _graph_spec(node_name: str):
    from micropos_bringup.graph import graph

    name = {"deadbeat": "deadbeat_x"}.get(node_name, node_name)
    return graph((name,))[0]


@pytest.mark.parametrize(("package", "executable", "name", "bad", "param"), NODES, ids=[n[1] for n in NODES])
def test_node_starts_is_discovered_and_stops_on_sigint(ros, launch_node, package, executable, name, bad, param):
    spec = _graph_spec(name)
    proc = launch_node(package, executable)
    probe = ros.node("probe")

    def discovered() -> bool:
        if name not in {n for n, _ in probe.get_node_names_and_namespaces()}:
            return False
        topics = dict(probe.get_publisher_names_and_types_by_node(name, "/"))
        subs = dict(probe.get_subscriber_names_and_types_by_node(name, "/"))
        return set(spec.publishes) <= set(topics) and set(spec.subscribes) <= set(subs) and "/diagnostics" in topics

    assert ros.spin_until(discovered, 20.0), proc.output()
    assert proc.stop(signal.SIGINT) == 0, proc.output()


@pytest.mark.parametrize(("package", "executable", "name", "bad", "param"), NODES, ids=[n[1] for n in NODES])
def test_node_refuses_a_bad_parameter_with_a_clear_message(launch_node, package, executable, name, bad, param):
    proc = launch_node(package, executable, "-p", bad)
    status = proc.proc.wait(timeout=20)
    out = proc.output()
    assert status == 2, out
    assert "refused to start" in out and param in out, out


def test_node_exits_zero_on_sigterm(ros, launch_node):
    proc = launch_node("micropos_control", "deadbeat_node", "-p", "axis:='y'")
    probe = ros.node("probe")
    assert ros.spin_until(lambda: "deadbeat" in {n for n, _ in probe.get_node_names_and_namespaces()}, 20.0)
    assert proc.stop(signal.SIGTERM) == 0, proc.output()


@pytest.mark.parametrize("args", [("batch_steps:=26",), ("pace_window_steps:=15", "batch_steps:=10")],
                         ids=["beyond-range", "window-under-a-batch-and-a-reporting-period"])
def test_plant_refuses_a_batch_its_pace_window_cannot_hold(launch_node, args):
    """A consumer reports the newest step of its last whole batch, or every 10 steps: a pace window under a batch
    plus 10 steps could hold the plant for a report that cannot come (micropos_common.batches, Pacing)."""
    proc = launch_node("micropos_plant", "plant_node", *[a for arg in args for a in ("-p", arg)])
    status = proc.proc.wait(timeout=20)
    out = proc.output()
    assert status == 2 and "refused to start" in out and "batch_steps" in out, out

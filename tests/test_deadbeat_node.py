"""deadbeat_node through a real process: which steps carry a controller_state, and run-time parameters applied.

The node answers every feedback sample with a command; its state goes out on every step while the law works,
and while it idles or holds only on every ``state_period_steps``-th step and on a change of mode or message.
The expected set of steps is computed here by running the same law in-process on the same measurements. It times
every answered sample and reports the distribution on /diagnostics (``deadbeat: law compute``; values checked for
consistency, not against a time limit).
"""

from __future__ import annotations

import numpy as np
from conftest import requires_ros

pytestmark = requires_ros

PERIOD = 10


def _expected_state_steps(positions: list[float], reference: float, period: int) -> tuple[set[int], list[int]]:
    """Steps (1-based) whose state the node must publish, from the law run directly; and the law's modes."""
    from micropos_control.interface import Mode
    from micropos_control.laws import make_controller
    from micropos_plant.params import load_params

    machine = load_params()
    lvdt = machine.sensors.lvdt
    law = make_controller("deadbeat", machine.axes["x"], 0.001, 2.5, friction_compensation=True,
                          sensor_noise_m=lvdt.noise_m, sensor_resolution_m=lvdt.resolution_m)
    law.set_reference(reference)
    expected, modes, last = set(), [], None
    for step, z in enumerate(positions, start=1):
        out = law.update(z)
        state = (int(out.mode), out.message)
        modes.append(int(out.mode))
        if out.mode not in (Mode.IDLE, Mode.HOLD) or state != last or step % period == 0:
            expected.add(step)
            last = state
    return expected, modes


def test_state_every_step_while_working_and_every_nth_while_holding_and_the_period_changes_at_run_time(
        ros, launch_node):
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.srv import SetParameters
    from rclpy.duration import Duration
    from rclpy.parameter import Parameter

    from micropos_common import qos, topics
    from micropos_control.interface import Mode
    from micropos_msgs.msg import AxisCommand, AxisFeedback, AxisReference, ControllerState

    proc = launch_node("micropos_control", "deadbeat_node", "-p", "axis:=x", "-p", "watchdog_periods:=100000",
                       "-p", f"state_period_steps:={PERIOD}")
    node = ros.node("state_rate_test")
    commands: dict[int, float] = {}
    states: dict[int, object] = {}
    compute: list[dict[str, str]] = []
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda a: compute.extend(
        {kv.key: kv.value for kv in s.values} for s in a.status if s.name == "deadbeat: law compute"),
        qos.DIAGNOSTICS_QOS)
    node.create_subscription(AxisCommand, topics.command_topic("x"),
                             lambda m: commands.__setitem__(m.step, m.voltage), qos.STREAM_QOS)
    node.create_subscription(ControllerState, topics.controller_state_topic("x"),
                             lambda m: states.__setitem__(m.step, m), qos.STREAM_QOS)
    ref_pub = node.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
    fb_pub = node.create_publisher(AxisFeedback, topics.feedback_topic("x"), qos.STREAM_QOS)
    client = node.create_client(SetParameters, "/deadbeat/set_parameters")
    assert ros.spin_until(lambda: ref_pub.get_subscription_count() > 0 and fb_pub.get_subscription_count() > 0
                          and node.count_publishers(topics.controller_state_topic("x")) > 0
                          and client.service_is_ready(), 30.0), proc.output()
    reference = 0.0025
    ref_pub.publish(AxisReference(position=reference))
    assert ref_pub.wait_for_all_acked(timeout=Duration(seconds=10.0))
    ros.spin_for(0.3)

    # a table that has to be moved 2 um, then sits where the law put it (noise of the LVDT class)
    rng = np.random.default_rng(3)
    n = 400
    positions = list(reference - 2e-6 * np.exp(-np.arange(n) / 30.0) + 5e-9 * rng.standard_normal(n))
    for step, z in enumerate(positions, start=1):
        fb = AxisFeedback(step=step, position=float(z))
        fb.header.frame_id = "x"
        fb_pub.publish(fb)
        assert ros.spin_until(lambda s=step: s in commands, 10.0), proc.output()
    ros.spin_for(0.5)

    expected, modes = _expected_state_steps(positions, reference, PERIOD)
    assert sorted(commands) == list(range(1, n + 1))            # a command for every sample, whatever the state
    assert set(states) == expected
    working = [s for s, m in enumerate(modes, start=1) if m not in (Mode.IDLE, Mode.HOLD)]
    holding = [s for s, m in enumerate(modes, start=1) if m in (Mode.IDLE, Mode.HOLD)]
    assert working and len(holding) > 100                       # both regimes were exercised
    assert all(s in states for s in working)
    assert len([s for s in holding if s in states]) < len(holding) / 3

    # state_period_steps set to 1 at run time: from then on every step carries a state
    req = SetParameters.Request(parameters=[Parameter("state_period_steps", value=1).to_parameter_msg()])
    fut = client.call_async(req)
    assert ros.spin_until(fut.done, 10.0) and fut.result().results[0].successful
    for step in range(n + 1, n + 51):
        fb = AxisFeedback(step=step, position=float(positions[-1]))
        fb.header.frame_id = "x"
        fb_pub.publish(fb)
        assert ros.spin_until(lambda s=step: s in commands and s in states, 10.0), proc.output()
    assert all(states[s].mode == ControllerState.MODE_HOLD for s in range(n + 1, n + 51))

    # every answered sample was timed (feedback callback to command publish), reported within a second or two
    assert ros.spin_until(lambda: bool(compute) and int(compute[-1]["steps"]) == n + 50, 10.0), compute[-1:]
    last = compute[-1]
    p50, p99, peak = (float(last[k]) for k in ("p50_s", "p99_s", "max_s"))
    assert 0.0 < p50 <= p99 <= peak < 10.0 and last["law"] == "deadbeat"

    # bytes on the feedback topic that are no AxisFeedback's CDR: said on /diagnostics, not answered, and the next
    # sample is answered as if they had not come
    statuses: dict[str, str] = {}
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, lambda a: statuses.update(
        {s.name: s.message for s in a.status}), qos.DIAGNOSTICS_QOS)
    fb_pub.publish(b"\x00\x01\x00\x00" + bytes(range(20)))
    assert ros.spin_until(lambda: "either reader" in statuses.get("deadbeat: feedback unreadable", ""), 10.0), \
        statuses
    fb = AxisFeedback(step=n + 51, position=float(positions[-1]))
    fb.header.frame_id = "x"
    fb_pub.publish(fb)
    assert ros.spin_until(lambda: n + 51 in commands, 10.0), proc.output()
    assert sorted(commands) == list(range(1, n + 52))


def test_plant_applies_a_command_timeout_set_at_run_time(ros, launch_node):
    from helpers.lockstep import LockStepDriver
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    plant = launch_node("micropos_plant", "plant_node")              # command_timeout_s 2 s by default
    driver = LockStepDriver(ros, skip=lambda i, k: i == 0)           # x never answers
    client = driver.node.create_client(SetParameters, "/plant/set_parameters")
    assert ros.spin_until(client.service_is_ready, 20.0), plant.output()
    req = SetParameters.Request(parameters=[Parameter("command_timeout_s", value=0.25).to_parameter_msg()])
    fut = client.call_async(req)
    # the answer, or the plant's word that rmw dropped it after serving the request; either way the diagnostics
    # below show whether the value was applied
    assert ros.spin_until(lambda: fut.done() or plant.gave_up_a_response(), 10.0), plant.output()
    assert not fut.done() or fut.result().results[0].successful
    driver.run(50)
    statuses = driver.statuses()
    assert "within 0.25 s" in statuses.get("plant: command missing: x", ""), statuses
    assert plant.stop() == 0


def test_watchdog_set_at_run_time_counts_steps_so_a_sparse_clock_fakes_no_stale_feedback(ros, launch_node):
    # /clock comes every 10 steps; a 5-period watchdog dated by the clock would see each sample 10 steps old at every
    # clock tick. Counted in steps it stays quiet while feedback flows, and the new value is the one applied.
    from helpers.lockstep import LockStepDriver
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisFeedback, AxisReference

    # the plant is told its controller, as the graph tells it: its own view of the graph may not show it in time
    plant = launch_node("micropos_plant", "plant_node", "-p", "clock_period_steps:=10", "-p", "controllers:=deadbeat")
    ctl = launch_node("micropos_control", "deadbeat_node", "-p", "axis:=x", "-p", "use_sim_time:=true",
                      "-p", "watchdog_periods:=50")
    driver = LockStepDriver(ros, voltage=lambda i, k: 0.0, skip=lambda i, k: i == 0)   # y by the driver, x by ctl
    node = driver.node
    client = node.create_client(SetParameters, "/deadbeat/set_parameters")
    ref_pub = node.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
    fake_pub = node.create_publisher(AxisFeedback, topics.feedback_topic("x"), qos.STREAM_QOS)
    assert ros.spin_until(lambda: client.service_is_ready() and ref_pub.get_subscription_count() > 0, 30.0), \
        ctl.output()
    ref_pub.publish(AxisReference(position=0.0025))          # hold where the table stands
    req = SetParameters.Request(parameters=[Parameter("watchdog_periods", value=5).to_parameter_msg()])
    fut = client.call_async(req)
    # the answer, or the node's word that rmw dropped it after serving the request (the stale-feedback check below
    # shows whether the value was applied)
    assert ros.spin_until(lambda: fut.done() or ctl.gave_up_a_response(), 10.0), ctl.output()
    assert not fut.done() or fut.result().results[0].successful
    truth = driver.run(600)
    assert len({t.step for t in truth}) >= 600
    statuses = driver.statuses()
    assert "deadbeat: stale feedback" not in statuses, statuses      # no fault while every sample came
    assert not any("plant: command missing" in k for k in statuses), (statuses, ctl.output())  # x answered each step
    assert "plant: readers not matched" not in statuses, statuses   # x said READY: the first step did not time out
    # a sample 20 steps old is stale for a 5-period watchdog (50 would have called it out of order instead)
    fake = AxisFeedback(step=truth[-1].step - 20, position=0.0025)
    fake.header.frame_id = "x"
    fake_pub.publish(fake)
    assert ros.spin_until(lambda: "older than 5 periods" in driver.statuses().get("deadbeat: feedback ignored", ""),
                          10.0), driver.statuses()
    assert plant.stop() == 0 and ctl.stop() == 0


def test_a_set_point_for_a_later_step_holds_from_that_step_and_a_late_or_far_one_is_said(ros, launch_node):
    """AxisReference.apply_at_step: the controller keeps the set-point and applies it just before it answers that
    step's feedback, whenever the message came; one for a step already answered holds at once and /diagnostics says
    how late; one for a step absurdly far ahead is refused and changes nothing."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.duration import Duration

    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisCommand, AxisFeedback, AxisReference, ControllerState

    proc = launch_node("micropos_control", "deadbeat_node", "-p", "axis:=x", "-p", "watchdog_periods:=100000",
                       "-p", "state_period_steps:=1")
    node = ros.node("scheduled_reference_test")
    commands: set[int] = set()
    references: dict[int, float] = {}
    said: list[tuple[str, str]] = []
    node.create_subscription(AxisCommand, topics.command_topic("x"), lambda m: commands.add(m.step), qos.STREAM_QOS)
    node.create_subscription(ControllerState, topics.controller_state_topic("x"),
                             lambda m: references.__setitem__(m.step, m.reference), qos.STREAM_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                             lambda a: said.extend((s.name, s.message) for s in a.status), qos.DIAGNOSTICS_QOS)
    ref_pub = node.create_publisher(AxisReference, topics.reference_topic("x"), qos.LATCHED_QOS)
    fb_pub = node.create_publisher(AxisFeedback, topics.feedback_topic("x"), qos.STREAM_QOS)
    assert ros.spin_until(lambda: ref_pub.get_subscription_count() > 0 and fb_pub.get_subscription_count() > 0
                          and node.count_publishers(topics.controller_state_topic("x")) > 0, 30.0), proc.output()

    def send_reference(position: float, step: int) -> None:
        ref_pub.publish(AxisReference(position=position, apply_at_step=step))
        assert ref_pub.wait_for_all_acked(timeout=Duration(seconds=10.0))

    def answer(steps) -> None:
        for step in steps:
            fb = AxisFeedback(step=step, position=0.0025)
            fb.header.frame_id = "x"
            fb_pub.publish(fb)
            assert ros.spin_until(lambda s=step: s in commands and s in references, 10.0), proc.output()

    send_reference(0.0025, 0)
    ros.spin_for(0.3)
    answer(range(1, 11))
    send_reference(0.0025 + 1e-6, 30)                      # comes at step 10, holds from step 30
    answer(range(11, 41))
    assert all(references[k] == 0.0025 for k in range(1, 30)), {k: references[k] for k in range(25, 31)}
    assert all(references[k] == 0.0025 + 1e-6 for k in range(30, 41))
    send_reference(0.0025 - 1e-6, 35)                      # step 35 was answered with the other one
    answer(range(41, 43))
    assert references[41] == 0.0025 - 1e-6
    assert ros.spin_until(lambda: any("set-point late" in n and "applied 6 step(s) late" in m for n, m in said),
                          10.0), said
    send_reference(0.002, 10**9)
    answer(range(43, 46))
    assert references[45] == 0.0025 - 1e-6
    assert ros.spin_until(lambda: any("set-point rejected" in n and "ahead" in m for n, m in said), 10.0), said

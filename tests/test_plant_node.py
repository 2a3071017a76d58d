"""plant_node through a real process: the lock-step protocol, determinism under load, bad commands."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from conftest import cpu_hogs, requires_ros
from helpers.lockstep import LockStepDriver

pytestmark = requires_ros

STEPS = 400


def _truth_table(truth) -> np.ndarray:
    rows = []
    for t in truth:
        rows.append([t.step, *t.x_state, *t.y_state, t.x_position, t.y_position, t.x_stuck, t.y_stuck,
                     t.x_voltage, t.y_voltage, t.part_offset_x, t.part_offset_y, t.spindle_angle,
                     t.pickup_deflection, t.surface_radius])
    return np.array(rows, dtype=float)


def _run_plant(ros, launch_node, seed: int, load: bool = False, steps: int = STEPS, extra=(),
               before=None, until=None) -> np.ndarray:
    """A lock-step run of ``steps``; ``before(driver)`` adds to the driver's node, and the run's end waits for
    ``until()`` too (what those additions expect) before the nodes go."""
    plant = launch_node("micropos_plant", "plant_node", "-p", f"seed:={seed}", *extra)
    driver = LockStepDriver(ros)
    if before is not None:
        before(driver)
    with cpu_hogs(2 if load else 0):
        truth = driver.run(steps)
    if until is not None:
        assert ros.spin_until(until, 10.0), "the run's end: what the caller waits for did not come"
    assert plant.stop() == 0, plant.output()
    for node in list(ros.nodes):
        ros.executor.remove_node(node)
        node.destroy_node()
        ros.nodes.remove(node)
    return _truth_table(truth)


def test_lock_step_truth_is_bit_identical_for_the_same_seed_idle_and_loaded(ros, launch_node):
    a = _run_plant(ros, launch_node, seed=11)
    b = _run_plant(ros, launch_node, seed=11, load=True)
    assert a.shape == (STEPS + 1, a.shape[1])
    np.testing.assert_array_equal(a[:, 0], np.arange(STEPS + 1))  # every step once, in order
    assert np.array_equal(a, b)  # bit for bit, although the second run had both cores busy
    # the command sequence moved the table out and back and it came to rest (stuck) again
    assert a[:, 7].max() - a[0, 7] > 50e-6
    assert a[-1, 9] == 1.0


def test_samples_and_truth_go_out_in_batches_cut_by_step_every_step_once_in_order_and_change_no_result(
        ros, launch_node):
    """batch_steps 7 and truth every 3rd step: the raw batches hold every step once, in order, cut after each step
    k with (k + 1) % 7 == 0 and after the run's last; the truth batches hold every 3rd step and the last; the
    states are those of a run with a message a step (batch_steps 1), bit for bit."""
    from micropos_common import qos, topics
    from micropos_msgs.msg import PickupSampleBatch

    steps = 100
    reference = _run_plant(ros, launch_node, seed=5, steps=steps, extra=("-p", "batch_steps:=1"))
    raw: list = []

    def subscribe(driver) -> None:
        sub = driver.node.create_subscription(PickupSampleBatch, topics.PICKUP_RAW, raw.append, qos.STREAM_QOS)
        assert ros.spin_until(lambda: sub.get_publisher_count() > 0, 20.0)   # matched on this side: no batch lost

    # the last batch goes with the run's last truth: the driver may take that one first
    batched = _run_plant(ros, launch_node, seed=5, steps=steps, before=subscribe,
                         until=lambda: bool(raw) and raw[-1].step == steps - 1,
                         extra=("-p", "batch_steps:=7", "-p", "truth_period_steps:=3"))
    assert [m.step for b in raw for m in b.samples] == list(range(steps))
    ends = [b.step for b in raw]
    assert ends == [k for k in range(steps) if (k + 1) % 7 == 0] + [steps - 1]
    assert all(b.step == b.samples[-1].step and b.header == b.samples[-1].header for b in raw)
    assert list(batched[:, 0]) == [*range(0, steps, 3), steps]
    assert np.array_equal(batched, reference[batched[:, 0].astype(int)])


def test_an_unbounded_run_stopped_mid_batch_still_sends_the_samples_and_truth_of_every_step_out(ros, launch_node):
    """A run without an end, the plant stopped (SIGINT) at whatever step it has reached: every step whose feedback
    went out is in the raw and truth batches, the last partial batch too, once and in order."""
    from micropos_common import qos, topics
    from micropos_common.batches import per_item
    from micropos_msgs.msg import AxisFeedback, PickupSampleBatch

    plant = launch_node("micropos_plant", "plant_node", "-p", "batch_steps:=25")
    driver = LockStepDriver(ros)
    raw: list = []
    fed: list[int] = []
    sub = driver.node.create_subscription(PickupSampleBatch, topics.PICKUP_RAW, per_item(raw.append),
                                          qos.STREAM_QOS)
    driver.node.create_subscription(AxisFeedback, topics.feedback_topic("x"), lambda m: fed.append(m.step),
                                    qos.STREAM_QOS)
    assert ros.spin_until(lambda: sub.get_publisher_count() > 0, 20.0)
    driver.wait_matched()                       # on every side, as a run needs
    future = driver.start_client.call_async(driver.StartRun.Request(steps=0, truth_readers=1))   # without an end
    assert ros.spin_until(future.done, 10.0) and future.result().accepted, future.result()
    assert ros.spin_until(lambda: len(fed) > 0 and fed[-1] >= 160, 30.0), fed[-3:]
    assert plant.stop() == 0, plant.output()
    said = re.search(r"stopped at step (\d+)", plant.output())
    assert said, plant.output()
    last = int(said.group(1))     # the step whose feedback went out last, by the plant's word: checked below

    def drained() -> bool:   # every message the plant sent before its end is in (its partial batch included)
        return bool(raw and fed and driver.truth) and raw[-1].step == fed[-1] == driver.truth[-1].step == last

    assert ros.spin_until(drained, 10.0), (raw[-1].step if raw else None, fed[-1], driver.truth[-1].step, last)
    assert [m.step for m in raw] == list(range(last + 1))
    assert [t.step for t in driver.truth] == list(range(last + 1))


def test_bad_commands_are_dropped_or_zeroed_and_reported(ros, launch_node):
    plant = launch_node("micropos_plant", "plant_node", "-p", "command_timeout_s:=0.3")
    # x skips its command at step 20 (the plant must time out and hold 0 V), y sends one command with a wrong
    # step index at step 10 and a NaN at step 30.
    # x also sends 12 bytes that are no command's CDR at step 45 before its real command, and y sends its command
    # of step 55 as big-endian CDR, which the plant's fast reader refuses and rclpy's reads.
    driver = LockStepDriver(ros, skip=lambda i, k: i == 0 and k == 20, wrong_step=True, nan_at=(1, 30),
                            raw_at={(0, 45): "garbage", (1, 55): "big_endian"})
    t0 = time.monotonic()
    try:
        truth = driver.run(60)
    except AssertionError as exc:
        raise AssertionError(f"{exc}\nplant output:\n{plant.output()}") from exc
    assert time.monotonic() - t0 >= 0.3  # the plant waited for the missing command
    by_step = {t.step: t for t in truth}
    assert by_step[21].x_voltage == 0.0  # held 0 V over step 20 (truth k carries the voltage of step k-1)
    assert by_step[20].x_voltage == 2.5
    assert by_step[31].y_voltage == 0.0  # the NaN was applied as 0 V
    assert by_step[11].y_voltage == 0.0 and by_step[12].y_voltage == 0.0  # the wrong-step 2 V was dropped
    assert by_step[46].x_voltage == 2.5       # the unreadable bytes changed nothing: the real command was applied
    assert by_step[56].y_voltage == 1.8       # the big-endian command was read and applied
    assert driver.ros.spin_until(lambda: len(driver.statuses()) >= 4, 5.0)
    status = driver.statuses()
    assert any("command unreadable" in k for k in status), status
    assert any("command missing" in k for k in status), status
    assert any("non-finite command" in k for k in status), status
    assert any("command dropped" in k for k in status), status
    assert plant.stop() == 0


def test_out_of_range_runtime_parameter_is_refused_and_changes_nothing(ros, launch_node):
    from rcl_interfaces.srv import GetParameters, SetParameters
    from rclpy.parameter import Parameter

    plant = launch_node("micropos_plant", "plant_node")
    node = ros.node("param_client")
    set_client = node.create_client(SetParameters, "/plant/set_parameters")
    get_client = node.create_client(GetParameters, "/plant/get_parameters")
    assert ros.spin_until(lambda: set_client.service_is_ready() and get_client.service_is_ready(), 20.0)
    req = SetParameters.Request(parameters=[Parameter("part_offset_x_m", value=0.5).to_parameter_msg()])
    fut = set_client.call_async(req)
    # the answer, or the plant's word that rmw dropped it after serving the request (a Fast DDS discovery race, seen
    # on a loaded machine); either way the value read back below shows whether it was refused
    assert ros.spin_until(lambda: fut.done() or plant.gave_up_a_response(), 10.0), plant.output()
    if fut.done():
        result = fut.result().results[0]
        assert not result.successful and "part_offset_x_m" in result.reason, result.reason
    fut = get_client.call_async(GetParameters.Request(names=["part_offset_x_m"]))
    assert ros.spin_until(fut.done, 10.0), plant.output()
    assert fut.result().values[0].double_value == 0.0


@pytest.mark.parametrize("steps", [0])
def test_start_twice_is_refused(ros, launch_node, steps):
    from micropos_msgs.srv import StartRun

    launch_node("micropos_plant", "plant_node")
    driver = LockStepDriver(ros)
    node = driver.node
    client = node.create_client(StartRun, "/plant/start")
    assert ros.spin_until(client.service_is_ready, 20.0)
    f1 = client.call_async(StartRun.Request(steps=steps))
    assert ros.spin_until(f1.done, 10.0) and f1.result().accepted
    f2 = client.call_async(StartRun.Request(steps=steps))
    assert ros.spin_until(f2.done, 10.0)
    assert not f2.result().accepted and "already" in f2.result().message


def test_the_first_step_waits_for_every_node_answering_an_axis_to_say_its_feedback_reader_matched(ros, launch_node):
    # A node that reads x's feedback and writes x's commands, and never says READY, holds the first step for the
    # plant's readers_wait_s; the warning then names it, and not the driver, which said READY.
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisCommand, AxisFeedback

    launch_node("micropos_plant", "plant_node", "-p", "readers_wait_s:=1.0")
    # created before the driver: discovery announces one participant's endpoints in order, so the plant, which
    # answers the driver's start and has matched its truth reader, has seen these by then
    silent = ros.node("silent_answerer")
    silent.create_publisher(AxisCommand, topics.command_topic("x"), qos.STREAM_QOS)
    silent.create_subscription(AxisFeedback, topics.feedback_topic("x"), lambda m: None, qos.STREAM_QOS)
    driver = LockStepDriver(ros)
    driver.run(20)
    waited = driver.statuses().get("plant: readers not matched", "")
    assert "silent_answerer's READY" in waited, driver.statuses()
    assert "driver" not in waited, waited


def test_an_absent_controller_is_waited_for_once_then_held_at_zero(ros, launch_node):
    plant = launch_node("micropos_plant", "plant_node", "-p", "command_timeout_s:=0.5")
    # x never answers: the plant waits 0.5 s once, then holds x at 0 V without waiting again
    driver = LockStepDriver(ros, skip=lambda i, k: i == 0)
    t0 = time.monotonic()
    truth = driver.run(300)
    took = time.monotonic() - t0
    assert all(t.x_voltage == 0.0 for t in truth)
    assert any(t.y_voltage != 0.0 for t in truth)
    assert took < 0.5 * 300 / 10  # far from one timeout per step
    assert any("command missing" in k for k in driver.statuses()), driver.statuses()
    assert plant.stop() == 0


def test_a_stalled_plant_process_does_not_blame_the_controllers(ros, launch_node):
    # The plant is SIGSTOPped for longer than its command timeout, and both commands for that step come only just
    # after it runs again: the time the plant itself could not run does not count against the controllers, so
    # no "command missing" and no 0 V step. (Counted, the timeout check that runs first after SIGCONT fires.)
    # Both are held back: a command sent the instant the plant stops may wait for a reliability heartbeat to be
    # sent again, longer than the timeout (seen once under two CPU hogs: x "missing" at step 100).
    import os
    import signal
    import threading

    from helpers.lockstep import scripted_voltage

    # stopped 3 s against a 2 s timeout: the command that comes after SIGCONT has 2 s to arrive, however loaded the
    # machine (the test process itself sends it)
    plant = launch_node("micropos_plant", "plant_node", "-p", "command_timeout_s:=2.0")
    driver = LockStepDriver(ros)
    stopped = threading.Event()

    def hold_back_both_at_100(i, k):
        if k != 100:
            return False
        if not stopped.is_set():
            os.kill(plant.proc.pid, signal.SIGSTOP)
            stopped.set()
        return True     # both answered by the thread below, after SIGCONT

    def resume():
        stopped.wait(60.0)
        time.sleep(3.0)   # the length of the stall: the test's input
        os.kill(plant.proc.pid, signal.SIGCONT)
        time.sleep(0.02)
        for i in (0, 1):
            driver.cmd_pubs[i].publish(driver.AxisCommand(step=100, voltage=scripted_voltage(i, 100)))

    driver.skip = hold_back_both_at_100
    thread = threading.Thread(target=resume, daemon=True)
    thread.start()
    truth = driver.run(300)
    thread.join(5.0)
    assert stopped.is_set()
    assert not any("command missing" in k for k in driver.statuses()), driver.statuses()
    by_step = {m.step: m for m in truth}
    assert all(by_step[k + 1].y_voltage == scripted_voltage(1, k) for k in range(95, 110))
    assert all(by_step[k + 1].x_voltage == scripted_voltage(0, k) for k in range(95, 110))
    assert plant.stop() == 0


def test_the_pace_window_holds_the_plant_for_its_slowest_consumer_and_changes_no_result(ros, launch_node):
    """pace_window_steps: no feedback for step k goes out before every consumer reported k - N; the truth is the same.

    A consumer named in pace_consumers ("late") is waited for from the first step: it never reports, so the plant
    holds step 51 until its command timeout and then drops it. Two stand-in consumers report on /plant/progress
    every 10 steps: "fast" to the end, "slow" up to step 120 and then falls silent. The plant holds step 171
    (120 + 50 + 1) for the slow one until its command timeout, reports it missing and runs on, paced by the fast
    one alone. The run's truth is bit-identical to a run of
    the same seed without the window.
    """
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisFeedback, Progress

    window, silent_after = 50, 120
    unpaced = _run_plant(ros, launch_node, seed=3)
    plant = launch_node("micropos_plant", "plant_node", "-p", "seed:=3", "-p", f"pace_window_steps:={window}",
                        "-p", "pace_consumers:=late", "-p", "command_timeout_s:=1.0")
    driver = LockStepDriver(ros)
    consumers = ros.node("consumers_stand_in")
    progress_pub = consumers.create_publisher(Progress, topics.PLANT_PROGRESS, qos.STREAM_QOS)
    reported = {"slow": None}
    seen: list[tuple[int, int | None, bool]] = []   # (feedback step, slow's progress by then, fault seen by then)
    before_late: list[int] = []                      # feedback steps before "late" was dropped

    def on_feedback(msg) -> None:
        statuses = driver.statuses()
        faulted = any("progress missing: slow" in k for k in statuses)
        seen.append((msg.step, reported["slow"], faulted))
        if not any("progress missing: late" in k for k in statuses):
            before_late.append(msg.step)
        if msg.step % 10 == 0:
            progress_pub.publish(Progress(consumer="fast", step=msg.step))
            if msg.step <= silent_after:
                reported["slow"] = msg.step
                progress_pub.publish(Progress(consumer="slow", step=msg.step))

    consumers.create_subscription(AxisFeedback, topics.feedback_topic("x"), on_feedback, qos.STREAM_QOS)
    assert ros.spin_until(lambda: progress_pub.get_subscription_count() > 0, 20.0), plant.output()
    paced = _truth_table(driver.run(STEPS))
    assert plant.stop() == 0, plant.output()
    assert any("progress missing: slow" in k for k in driver.statuses()), driver.statuses()
    assert not any("progress missing: fast" in k for k in driver.statuses()), driver.statuses()
    assert any("progress missing: late" in k for k in driver.statuses()), driver.statuses()
    assert max(before_late) <= window + 1   # held for "late" from the run's first step
    before_fault = [(k, p) for k, p, faulted in seen if not faulted]
    assert max(k for k, _ in before_fault) <= silent_after + window + 1
    # every step up to the hold went out only once the slow consumer had reported it less the window (the step
    # after the hold may arrive before the fault does: the first assertion bounds it)
    early = [(k, p) for k, p in before_fault if k <= silent_after + window]
    assert all(k <= (p if p is not None else 0) + window for k, p in early), \
        [(k, p) for k, p in early if k > (p if p is not None else 0) + window][:5]
    assert max(k for k, _, _ in seen) >= STEPS - 1  # it ran on once the slow consumer was taken as absent
    np.testing.assert_array_equal(paced, unpaced)

"""The test side of the plant's lock-step protocol, shared by the node tests (plant, recorder).

``LockStepDriver(ros)`` is an in-process node (of the ``ros`` fixture's RosHarness) that answers each
/table/<axis>/feedback with a scripted /table/<axis>/command for the same step, collects /plant/truth and
/diagnostics, and starts runs through /plant/start.
"""

from __future__ import annotations

import math


def scripted_voltage(axis: int, k: int) -> float:
    """A test command sequence: x pushes out and back (through stiction), y a smaller pulse."""
    if axis == 0:
        return 2.5 if k < 150 else (-2.5 if k < 260 else 0.0)
    return 1.8 if 50 <= k < 120 else 0.0


class LockStepDriver:
    """The test side of the lock-step protocol: answers each feedback with a scripted command."""

    def __init__(self, ros, voltage=scripted_voltage, skip=None, wrong_step=False, nan_at=None, raw_at=None):
        """``raw_at``: {(axis index, step): "garbage" | "big_endian"}: at that step the command goes as raw bytes,
        either 12 bytes that are no AxisCommand's CDR (sent before the real command) or the command itself as
        big-endian CDR (written by rosbags, an independent CDR implementation), instead of the typed message."""
        from micropos_common import qos, topics
        from micropos_common.batches import per_item
        from micropos_msgs.msg import AxisCommand, AxisFeedback, PlantTruthBatch
        from micropos_msgs.srv import StartRun

        self.ros = ros
        self.node = ros.node("driver")
        self.truth: list = []
        self.diagnostics: list = []
        self.voltage, self.skip, self.wrong_step, self.nan_at = voltage, skip, wrong_step, nan_at
        self.raw_at = raw_at or {}
        self.cmd_pubs = [self.node.create_publisher(AxisCommand, topics.command_topic(a), qos.STREAM_QOS)
                         for a in topics.AXES]
        self.AxisCommand = AxisCommand
        self.feedback_subs = feedback_subs = [self.node.create_subscription(AxisFeedback, topics.feedback_topic(a),
                                                       lambda m, i=i: self.on_feedback(i, m), qos.STREAM_QOS)
                         for i, a in enumerate(topics.AXES)]
        from micropos_common.progress import ProgressReporter

        # as a controller does: READY once its feedback readers and command writers have matched the plant
        self.readiness = ProgressReporter(self.node)
        self.readiness.announce_when_matched(feedback_subs, self.cmd_pubs)
        self.truth_sub = self.node.create_subscription(PlantTruthBatch, topics.PLANT_TRUTH, per_item(self.truth.append),
                                                       qos.STREAM_QOS)
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append,
                                      qos.DIAGNOSTICS_QOS)
        self.start_client = self.node.create_client(StartRun, topics.START_RUN_SERVICE)
        self.StartRun = StartRun

    def on_feedback(self, i: int, msg) -> None:
        self.readiness.inputs_flowing()
        if self.skip is not None and self.skip(i, msg.step):
            return
        cmd = self.AxisCommand()
        cmd.step = msg.step
        cmd.voltage = math.nan if self.nan_at == (i, msg.step) else self.voltage(i, msg.step)
        if self.wrong_step and i == 1 and msg.step == 10:
            bad = self.AxisCommand(step=msg.step + 7, voltage=2.0)
            self.cmd_pubs[i].publish(bad)
        raw = self.raw_at.get((i, msg.step))
        if raw == "garbage":
            self.cmd_pubs[i].publish(b"\x00\x01\x00\x00\xff\xff\xff\xff\x00\x00\x00\x00")
        elif raw == "big_endian":
            self.cmd_pubs[i].publish(_big_endian_command(msg.step, cmd.voltage))
            return
        self.cmd_pubs[i].publish(cmd)

    def run(self, steps: int, timeout_s: float = 60.0) -> list:
        self.wait_matched()
        before = len(self.truth)
        # and the plant's writer must have matched it (matching happens on each side apart: seen, the unpaced run
        # of test_the_pace_window_... one row short, step 0 sent before the plant had matched this reader)
        future = self.start_client.call_async(self.StartRun.Request(steps=steps, truth_readers=1))
        # The run may start without the answer reaching us: rmw_fastrtps gives a response up ("failed to send
        # response (timeout): client will not receive response") when the service's reply writer has not matched
        # this client's reader yet, though the request went through. The truth then shows the run going.
        # Bounded by the run's own timeout, not 10 s: a plant waiting for a consumer that never says READY starts after
        # its readers_wait_s (10 s), and with the answer given up, the truth is then the first sign (seen once in CI).
        assert self.ros.spin_until(lambda: future.done() or len(self.truth) > before, timeout_s), "no answer and no run"
        if future.done():
            assert future.result().accepted, future.result().message
        assert self.ros.spin_until(lambda: self.truth and self.truth[-1].step >= steps, timeout_s), \
            f"got {len(self.truth)} truth messages"
        return self.truth

    def wait_matched(self) -> None:
        """Until the plant's start service is up and this driver's readers and writers have matched the plant's."""
        assert self.ros.spin_until(self.start_client.service_is_ready, 20.0)
        assert self.ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in self.cmd_pubs), 20.0)
        # the truth of step 0 goes out with the start: this reader must have matched the plant's writer (seen: a
        # freshly started plant's step 0 lost under load, the table then one row short)
        assert self.ros.spin_until(lambda: self.truth_sub.get_publisher_count() > 0, 20.0), "no truth publisher"
        # and its own feedback readers must have matched the plant's writer on this side (the READY condition): a
        # reader matched late loses step 0 for good
        from micropos_common.progress import matched_on_this_side

        assert self.ros.spin_until(lambda: matched_on_this_side(self.node, self.feedback_subs), 20.0), \
            "feedback readers not matched"

    def statuses(self) -> dict[str, str]:
        out = {}
        for arr in self.diagnostics:
            for st in arr.status:
                out[st.name] = st.message
        return out


def _big_endian_command(step: int, voltage: float) -> bytes:
    """An AxisCommand as big-endian CDR, written by rosbags from the message definition."""
    from conftest import TOP
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    text = (TOP / "src" / "micropos_msgs" / "msg" / "AxisCommand.msg").read_text()
    store.register(get_types_from_msg(text, "micropos_msgs/msg/AxisCommand"))
    header = store.types["std_msgs/msg/Header"](stamp=store.types["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                 frame_id="")
    msg = store.types["micropos_msgs/msg/AxisCommand"](header=header, step=step, voltage=voltage)
    return bytes(store.serialize_cdr(msg, "micropos_msgs/msg/AxisCommand", little_endian=False))

"""deadbeat_node: one table axis' controller on the ROS graph.

Subscribes to ``/table/<axis>/feedback`` and ``/table/<axis>/reference`` (a set-point with ``apply_at_step`` is
applied just before the feedback of that step is answered: :mod:`micropos_control.scheduled_reference`); publishes
``/table/<axis>/command`` (answering each feedback sample with the same step index) and
``/table/<axis>/controller_state`` (every step while the law works; while it idles or holds, every
``state_period_steps`` steps and at once on a change of mode, message or set-point); rejections and faults on
``/diagnostics``; ``Progress.READY`` on ``/plant/progress`` (every 50 ms, from its feedback reader's and command
writer's match to its first sample: the lock-step plant's first step waits for it, :mod:`micropos_common.progress`).
``ros2 run micropos_control deadbeat_node --ros-args -p axis:=x``.

Guarantees (the law's core asserts the first): the command never exceeds ``saturation_v``; a NaN, infinite or
out-of-travel set-point is rejected and the previous one kept; duplicate or out-of-order feedback is ignored,
and so, under simulated time, is a sample whose step is more than ``watchdog_periods`` behind the node's clock
(a backlog: stale) or far ahead of it (malformed), each reported on /diagnostics; feedback older than
``watchdog_periods`` sample periods (under ``use_sim_time`` the plant's step clock less the last feedback's
step, so lock-step runs stay deterministic and a /clock sent only every few steps cannot fake an age; else the
node's clock) makes the node command 0 V and report a fault until feedback returns; at an end stop the node
never pushes further into it (0 V and a fault instead). The feedback is taken and the command sent as CDR bytes
(:mod:`micropos_common.handshake_cdr`, a few us where rclpy's message conversion costs tens); feedback that neither
it nor rclpy can read is rejected on /diagnostics and not answered.

Compute time: every feedback sample is timed from the start of its callback to the command being handed to
``publish`` (``time.perf_counter_ns``: the feedback's decoding, the checks, the observer's and the law's work, the
command's encoding), into a fixed-size
histogram (:class:`~micropos_control.compute_stats.ComputeHistogram`, 1 us bins). Its p50, p99 and max over the
node's life go out on /diagnostics as the status ``<node>: law compute`` (level OK; values ``p50_s``, ``p99_s``,
``max_s``, ``steps``, ``law``, and ``cpu_p50_s``, ``cpu_p99_s``, ``cpu_max_s``: the same span in the thread's CPU
time, which leaves out the time the process waited for a core), once a second of wall time while new steps come
in (``./micropos run step --json`` reads it).
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import gc
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from micropos_common import handshake_cdr, qos, topics
from micropos_common.diagnostics import Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_common.progress import ProgressReporter
from micropos_common.step_clock import StepClock
from micropos_control.compute_stats import COMPUTE_STATUS, ComputeHistogram
from micropos_control.interface import MeasurementError, Mode, SetpointError
from micropos_control.laws import LAWS, make_controller
from micropos_control.scheduled_reference import ScheduledReference
from micropos_msgs.msg import AxisCommand, AxisFeedback, AxisReference, ControllerState
from micropos_plant.params import ParameterError, load_model

#: the period (wall s) of the /diagnostics status ``<node>: law compute`` with the compute-time distribution
COMPUTE_REPORT_PERIOD_S = 1.0


class DeadbeatNode(Node):
    def __init__(self):
        super().__init__("deadbeat")
        p = ParameterSet(self)
        self.axis = p.choice("axis", "x", topics.AXES, "table axis this controller drives", read_only=True)
        p.choice("law", "deadbeat", LAWS, "control law")
        p.float("saturation_v", 2.5, 0.1, 2.84, "DA saturation: |command| never exceeds it (V)")
        self.sample_period_s = p.float("sample_period_s", 0.001, 1e-4, 0.1, "control sample period T (s)",
                                       read_only=True)
        model_file = p.string("model_file", "", "the model the node designs from (machine.yaml format); "
                              "empty = micropos_plant/config/model.yaml", read_only=True)
        p.bool("friction_compensation", True, "breakaway and Coulomb feed-forward on/off")
        self.watchdog_periods = p.int("watchdog_periods", 50, 1, 100000,
                                      "feedback older than this many periods is stale: command 0 V, fault")
        self.state_period_steps = p.int("state_period_steps", 10, 1, 1000,
                                        "while the law idles or holds, publish controller_state every this many "
                                        "steps and on every change of mode, message or set-point; else every step")
        p.int("realtime_priority", 0, 0, 98, "SCHED_FIFO priority of every thread of this process (0: normal "
              "scheduling; needs CAP_SYS_NICE or an rtprio limit)", read_only=True)
        p.choice("sensor", "lvdt", ("lvdt", "potentiometer"), "the axis sensor the plant reads (noise model)",
                 read_only=True)
        try:
            self.machine = load_model(model_file or None)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.params = p
        self.controller = self._build()
        self.diag = Diagnostics(self, f"table_{self.axis}")
        self.step_clock = StepClock(self, self.sample_period_s)
        # the handshake as CDR bytes (micropos_common.handshake_cdr: rclpy's conversion of a message object costs
        # more than the rest of the step); on the wire these are AxisCommand and AxisFeedback as any reader knows them
        self.command_pub = self.create_publisher(AxisCommand, topics.command_topic(self.axis), qos.STREAM_WRITER_QOS)
        self._command = handshake_cdr.CommandWriter(self.axis)
        self.state_pub = self.create_publisher(ControllerState, topics.controller_state_topic(self.axis),
                                               qos.STREAM_WRITER_QOS)
        self.feedback_sub = self.create_subscription(AxisFeedback, topics.feedback_topic(self.axis),
                                                     self.on_feedback, qos.STREAM_QOS, raw=True)
        self.reference_sub = self.create_subscription(AxisReference, topics.reference_topic(self.axis),
                                                      self.on_reference, qos.LATCHED_QOS)
        # READY on /plant/progress once the feedback reader and the command writer have matched the plant on this
        # side: a lock-step plant holds its first step for it (step 0 or its command lost to a match made late left
        # the plant waiting 2 s for the command, then running on with this axis at 0 V)
        self.readiness = ProgressReporter(self)
        self.readiness.announce_when_matched([self.feedback_sub], [self.command_pub])
        self.last_step: int | None = None
        self.scheduled = ScheduledReference()   # a set-point waiting for its apply_at_step
        self.last_feedback_ns: int | None = None
        self.last_state: tuple | None = None   # (mode, message) of the last controller_state published
        self.faulted = False
        self._law_fault: str | None = None     # the message of the FAULT the law reported itself, if any
        self.add_on_set_parameters_callback(self._on_parameters)
        self.add_post_set_parameters_callback(self._after_parameters)
        self._pending_rebuild = False
        self.watchdog = None
        self._restart_watchdog()
        # compute time per step: a fixed-size histogram, reported on /diagnostics at a low rate (wall time)
        self.compute = ComputeHistogram()
        self.compute_cpu = ComputeHistogram()     # the same span in this thread's CPU time (no waiting for a core)
        self._compute_reported = 0
        self.compute_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS_QOS)
        self.compute_timer = self.create_timer(COMPUTE_REPORT_PERIOD_S, self.report_compute,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        # what exists now lives as long as the process: out of the collector's full passes (a pass over the
        # start-up heap takes milliseconds, and would land in some step's compute time)
        gc.collect()
        gc.freeze()

    def _restart_watchdog(self) -> None:
        """The watchdog timer checks the age of the feedback twice per watchdog period (node clock)."""
        if self.watchdog is not None:
            self.destroy_timer(self.watchdog)
        self.watchdog = self.create_timer(self.watchdog_periods * self.sample_period_s / 2.0, self.on_watchdog)

    def _build(self, overrides: dict | None = None):
        values = {n: self.params.value(n) for n in ("law", "saturation_v", "friction_compensation", "sensor")}
        values.update(overrides or {})
        axis = self.machine.axes[self.axis]
        if values["saturation_v"] > axis.da_range_v:
            raise StartupError(f"saturation_v = {values['saturation_v']} V exceeds the DA range "
                               f"{axis.da_range_v} V of axis {self.axis}")
        sensors = self.machine.sensors
        if values["sensor"] == "lvdt":
            noise, resolution = sensors.lvdt.noise_m, sensors.lvdt.resolution_m
        else:
            noise, resolution = sensors.potentiometer.noise_m, sensors.potentiometer.step_m
        ctl = make_controller(values["law"], axis, self.sample_period_s, values["saturation_v"],
                              friction_compensation=values["friction_compensation"],
                              sensor_noise_m=noise, sensor_resolution_m=resolution)
        old = getattr(self, "controller", None)
        if old is not None and old.reference is not None:
            ctl.set_reference(old.reference)
        return ctl

    def _after_parameters(self, params) -> None:
        """Values that need no check beyond their declared range, applied once the whole set was accepted."""
        for param in params:
            if param.name == "watchdog_periods":
                self.watchdog_periods = param.value
                self._restart_watchdog()
            elif param.name == "state_period_steps":
                self.state_period_steps = param.value

    def _on_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in ("law", "saturation_v", "friction_compensation")}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self.controller = self._build(changes)
        except (ValueError, StartupError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.get_logger().info(f"controller rebuilt with {changes}")
        return SetParametersResult(successful=True)

    # -- inputs --------------------------------------------------------------------------------
    def on_reference(self, msg: AxisReference) -> None:
        try:
            position = self.controller.check_reference(msg.position)
            now, late = self.scheduled.offer(position, msg.apply_at_step, self.last_step)
        except SetpointError as exc:
            self.diag.reject("set-point rejected", f"{exc}; keeping {self.controller.reference}")
            return
        if late:
            self.diag.reject("set-point late", f"set-point {position} m for step {msg.apply_at_step} came after "
                                               f"step {self.last_step} was answered: applied {late} step(s) late "
                                               "(a lock-step run is then not reproducible)")
        if now is not None:
            self._apply_reference(now)

    def _apply_reference(self, position: float) -> None:
        try:
            self.controller.set_reference(position)
        except SetpointError as exc:    # a law that refuses it (its own check)
            self.diag.reject("set-point rejected", f"{exc}; keeping {self.controller.reference}")

    def on_feedback(self, data: bytes) -> None:
        """One feedback, as the CDR of an AxisFeedback: the law's step, answered with its command."""
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        try:
            msg = handshake_cdr.read(data, handshake_cdr.decode_feedback, _slow_feedback)
        except handshake_cdr.CdrError as exc:
            self.diag.reject("feedback unreadable", f"not an AxisFeedback either reader knows: {exc}")
            return
        clock_step = self.step_clock.now()
        future = self.step_clock.from_the_future(msg.step, clock_step)
        if future:
            self.diag.reject("feedback ignored", f"feedback {future}")
            return
        if clock_step is not None and msg.step + self.watchdog_periods < clock_step:
            # A sample older than the watchdog is stale: skipped. A controller that fell behind the plant
            # (restarted while the plant ran on without it) otherwise worked through a backlog of old samples,
            # answering steps the plant had left, and never caught up (found by tests/test_faults.py: a controller
            # killed mid-move and restarted did not complete the move).
            self.diag.reject("feedback ignored", f"feedback step {msg.step} is stale: older than "
                                                 f"{self.watchdog_periods} periods (clock at step {clock_step})")
            return
        if self.last_step is not None and msg.step <= self.last_step:
            self.diag.reject("feedback ignored", f"feedback step {msg.step} is not after step {self.last_step} "
                                                 "(duplicate or out of order)")
            return
        self.last_step = msg.step
        due = self.scheduled.due(msg.step)
        if due is not None:
            self._apply_reference(due)
        if self.faulted:
            self.faulted = False
            self.diag.clear("stale feedback", f"feedback back at step {msg.step}")
        try:
            out = self.controller.update(msg.position)
        except MeasurementError as exc:
            self.diag.reject("feedback rejected", str(exc))
            out = self.controller.fault(f"bad measurement: {exc}")
        else:
            self._report_law_fault(out)
        pushing = ((msg.at_upper_stop and out.voltage_applied > 0.0)
                   or (msg.at_lower_stop and out.voltage_applied < 0.0))
        if pushing:
            side = "upper" if msg.at_upper_stop else "lower"
            self.diag.fault("end stop", f"axis {self.axis} at its {side} end stop at step {msg.step}: "
                                        f"not pushing into it ({out.voltage_applied:+.3f} V refused, 0 V sent)")
            out = self.controller.fault(f"at the {side} end stop: 0 V instead of pushing into it")
        self._publish(msg.step, (msg.sec, msg.nanosec), out, t0, c0)
        # after the command: the watchdog's bookkeeping (a read of the node's clock) does not delay it
        if self.last_feedback_ns is None:
            self.readiness.inputs_flowing()
        self.last_feedback_ns = self.get_clock().now().nanoseconds

    def _report_law_fault(self, out) -> None:
        """A law that ends in FAULT by itself (e.g. ``identify``: a slide that does not break away) says why on
        /diagnostics once, and that it is clear when it leaves FAULT."""
        law_fault = out.message if out.mode == Mode.FAULT else None
        if law_fault != self._law_fault:
            if law_fault is not None:
                self.diag.fault("law fault", f"axis {self.axis}: {law_fault} (0 V)")
            else:
                self.diag.clear("law fault", f"axis {self.axis}: the law left FAULT")
            self._law_fault = law_fault

    def on_watchdog(self) -> None:
        if self.last_feedback_ns is None:
            return
        now = self.get_clock().now().nanoseconds
        clock_step = self.step_clock.now()
        if clock_step is not None and self.last_step is not None:
            # Under simulated time the age is counted in steps: /clock comes every few steps only, so a clock reading
            # taken when the feedback arrived may be that many steps old, and a false fault would follow.
            age_s = max(clock_step - self.last_step, 0) * self.sample_period_s
        else:
            age_s = (now - self.last_feedback_ns) * 1e-9
        if age_s <= self.watchdog_periods * self.sample_period_s:
            return
        if not self.faulted:
            self.faulted = True
            self.diag.fault("stale feedback", f"no feedback for {age_s * 1e3:.0f} ms "
                                              f"(> {self.watchdog_periods} periods): commanding 0 V")
        out = self.controller.fault("stale feedback: 0 V")
        step = int(round(now * 1e-9 / self.sample_period_s))
        self._publish(step, divmod(self.get_clock().now().nanoseconds, 1_000_000_000), out)

    # -- outputs -------------------------------------------------------------------------------
    def report_compute(self) -> None:
        """Publish the compute-time distribution (``<node>: law compute`` on /diagnostics) if it has new steps."""
        if self.compute.count == self._compute_reported:
            return
        self._compute_reported = self.compute.count
        s = self.compute.summary()
        cpu = self.compute_cpu.summary()
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status.append(DiagnosticStatus(
            level=DiagnosticStatus.OK, name=f"{self.get_name()}: {COMPUTE_STATUS}", hardware_id=f"table_{self.axis}",
            message=(f"compute per step (feedback callback to command publish): p50 {s['p50_s'] * 1e6:.0f} us, "
                     f"p99 {s['p99_s'] * 1e6:.0f} us, max {s['max_s'] * 1e6:.0f} us over {s['steps']} steps"),
            values=[KeyValue(key="p50_s", value=repr(s["p50_s"])), KeyValue(key="p99_s", value=repr(s["p99_s"])),
                    KeyValue(key="max_s", value=repr(s["max_s"])), KeyValue(key="steps", value=str(s["steps"])),
                    KeyValue(key="cpu_p50_s", value=repr(cpu["p50_s"])),
                    KeyValue(key="cpu_p99_s", value=repr(cpu["p99_s"])),
                    KeyValue(key="cpu_max_s", value=repr(cpu["max_s"])),
                    KeyValue(key="law", value=self.controller.law)]))
        self.compute_pub.publish(arr)

    def _publish(self, step: int, stamp: tuple[int, int], out, t0: int | None = None, c0: int | None = None) -> None:
        """The command of ``step``, stamped ``stamp`` = (sec, nanosec), then the controller state when it is due."""
        cmd = self._command.pack(*stamp, step, float(out.voltage_applied))
        if t0 is not None:
            self.compute.add(time.perf_counter_ns() - t0)
            self.compute_cpu.add(time.thread_time_ns() - c0)
        self.command_pub.publish(cmd)
        state = (int(out.mode), out.message, None if math.isnan(out.reference) else out.reference)
        quiet = out.mode in (Mode.IDLE, Mode.HOLD)
        if quiet and state == self.last_state and step % self.state_period_steps:
            return  # holding, nothing changed: the state goes out every state_period_steps
        self.last_state = state
        st = ControllerState()
        st.header.stamp.sec, st.header.stamp.nanosec = stamp
        st.header.frame_id = self.axis
        st.step = step
        st.law = self.controller.law
        st.reference = out.reference
        st.measured_position = out.measured_position
        st.estimated_position = out.estimated_position
        st.estimate = [float(v) for v in out.estimate]
        st.error = out.error
        st.voltage_unsaturated = out.voltage_unsaturated
        st.voltage_applied = out.voltage_applied
        st.saturation = out.saturation
        st.mode = int(out.mode)
        st.fault = out.mode == Mode.FAULT
        st.message = out.message
        self.state_pub.publish(st)


def _slow_feedback(data: bytes) -> handshake_cdr.Feedback:
    """Feedback CDR the fast reader does not know (another encapsulation), read by rclpy."""
    return handshake_cdr.feedback_of(deserialize_message(data, AxisFeedback))


def main(args=None) -> int:
    return run(DeadbeatNode, args, "deadbeat_node")


if __name__ == "__main__":
    sys.exit(main())


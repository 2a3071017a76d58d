"""centring_node: turns revolutions of the estimated pick-up signal into X and Y set-points.

Subscribes to ``/pickup/estimate`` (batches, :mod:`micropos_common.batches`, taken in estimate by estimate) and
both axes' ``controller_state``; publishes ``/table/{x,y}/reference`` (each for the step ``apply_at_step``,
``set_point_lead_s`` after the revolution it comes from), ``/centring/status`` and ``/plant/progress``
(micropos_msgs/Progress: the newest estimate step taken in, every ``progress_period_steps`` estimates and at the end
of every batch; a plant with ``pace_window_steps`` set does not run more than that many steps ahead of it, so the
estimate's lag is bounded by design). A centring run is started by the ``/centring/start`` service (std_srvs/Trigger)
or the ``/centring/centre`` action (micropos_msgs/action/Centre, with feedback per cycle). The logic is the pure
:class:`micropos_pickup.centring.CentringController`; this node only moves messages in and out.
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import math
import sys
from dataclasses import replace

from rcl_interfaces.msg import SetParametersResult
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from std_srvs.srv import Trigger

from micropos_common import qos, topics
from micropos_common.diagnostics import Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_common.progress import ProgressReporter
from micropos_common.step_clock import StepClock
from micropos_msgs.action import Centre
from micropos_msgs.msg import AxisReference, CentringStatus, ControllerState, PickupEstimate, PickupEstimateBatch
from micropos_pickup.centring import CentringController, Done, SetPoint, Status
from micropos_pickup.estimator import frequency_response, lag_s, tuning
from micropos_plant.params import ParameterError, load_model
from micropos_plant.pickup import PickupArm

CONTROLLER_PARAMS = ("tolerance_m", "max_cycles", "machine_kind", "not_round_rms_m", "dwell_s", "estimator_preset",
                     "spindle_rpm", "set_point_lead_s")


class CentringNode(Node):
    def __init__(self):
        super().__init__("centring")
        p = ParameterSet(self)
        p.float("tolerance_m", 1e-7, 1e-9, 1e-3, "eccentricity tolerance (m)")
        p.int("max_cycles", 5, 1, 100, "measure-move cycle limit")
        p.choice("machine_kind", "rotating-stylus", ("rotating-stylus", "rotating-table"), "roundness machine kind")
        p.float("not_round_rms_m", 20e-6, 1e-9, 1e-2, "fit residual RMS above which the part is not round enough (m)")
        p.float("dwell_s", 0.2, 0.0, 60.0, "wait after the table has settled before measuring (s)")
        p.choice("estimator_preset", "realistic", ("realistic", "paper"),
                 "the pick-up estimator's preset: its lag and gain at the spindle frequency are compensated")
        p.float("spindle_rpm", 6.0, 0.1, 60.0, "spindle speed (rpm), for the estimator's lag at its fundamental")
        p.float("set_point_lead_s", 0.1, 0.0, 10.0, "a set-point takes effect this long after the last sample of the "
                "revolution it comes from (AxisReference.apply_at_step; in lock-step it must exceed the plant's "
                "pace window, so that the controllers have it before that step)")
        model_file = p.string("model_file", "", "the model the node designs from (machine.yaml format); "
                              "empty = micropos_plant/config/model.yaml", read_only=True)
        self.progress_period_steps = p.int("progress_period_steps", 10, 1, 1000,
                                           "publish /plant/progress every this many estimate steps, and at the "
                                           "end of every batch of estimates", read_only=True)
        self.params = p
        try:
            self.machine = load_model(model_file or None)
            self.core = self._build({})
        except (ParameterError, ValueError) as exc:
            raise StartupError(str(exc)) from exc
        self.add_on_set_parameters_callback(self._on_parameters)
        self.diag = Diagnostics(self, "centring")
        self.step_clock = StepClock(self, self.machine.sample_period_s)
        self.reference_pubs = {a: self.create_publisher(AxisReference, topics.reference_topic(a), qos.LATCHED_QOS)
                               for a in topics.AXES}
        self.status_pub = self.create_publisher(CentringStatus, topics.CENTRING_STATUS, qos.STATUS_QOS)
        self.progress = ProgressReporter(self, self.progress_period_steps)
        self.estimate_sub = self.create_subscription(PickupEstimateBatch, topics.PICKUP_ESTIMATE, self.on_estimates,
                                                     qos.STREAM_QOS)
        self.state_subs = [
            self.create_subscription(ControllerState, topics.controller_state_topic(a),
                                     lambda msg, a=a: self.on_controller_state(a, msg), qos.STREAM_QOS)
            for a in topics.AXES]
        self.progress.announce_when_matched([self.estimate_sub, *self.state_subs])
        self.start_srv = self.create_service(Trigger, topics.CENTRE_SERVICE, self.on_start)
        self._done_future: Future | None = None
        self._idle_reference: dict[str, float] = {}
        self._feedback = None
        self.action = ActionServer(self, Centre, topics.CENTRE_ACTION, self.execute_goal,
                                   goal_callback=self.on_goal, cancel_callback=self.on_cancel)

    def _build(self, changes: dict) -> CentringController:
        v = {n: self.params.value(n) for n in CONTROLLER_PARAMS}
        v.update(changes)
        # The estimate lags the surface: compensate the filter's phase and gain at the spindle frequency, for the
        # filter the estimator runs (its realistic Q follows the spindle speed, as in estimator_node)
        arm = PickupArm(self.machine.pickup, self.machine.sample_period_s)
        at_speed = replace(self.machine, spindle=replace(self.machine.spindle, speed_rpm=v["spindle_rpm"]))
        filt = tuning(arm, v["estimator_preset"], at_speed)
        f = v["spindle_rpm"] / 60.0
        return CentringController(self.machine, v["machine_kind"], v["tolerance_m"], v["max_cycles"],
                                  not_round_rms_m=v["not_round_rms_m"], dwell_s=v["dwell_s"],
                                  set_point_lead_s=v["set_point_lead_s"], estimator_lag_s=lag_s(filt, f),
                                  estimator_gain=abs(frequency_response(filt, f)))

    def _on_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params if p.name in CONTROLLER_PARAMS}
        if not changes:
            return SetParametersResult(successful=True)
        if self.core.running:
            return SetParametersResult(successful=False, reason="a centring run is going: change it afterwards")
        try:
            self.core = self._build(changes)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- inputs --------------------------------------------------------------------------------
    def on_estimates(self, batch: PickupEstimateBatch) -> None:
        """A batch of estimates (micropos_common.batches), taken in one by one in step order."""
        for msg in batch.estimates:
            self.on_estimate(msg)
        self.progress.flush()   # at every batch's end, whatever progress_period_steps (micropos_common.batches)

    def on_estimate(self, msg: PickupEstimate) -> None:
        future = self.step_clock.from_the_future(msg.step)
        if future:
            self.diag.reject("estimate rejected", future)
            return
        try:
            actions = self.core.feed(msg.step, msg.spindle_angle, msg.revolution, msg.deflection, msg.valid,
                                     msg.over_range)
        except ValueError as exc:
            self.diag.reject("estimate rejected", str(exc))
            actions = []
        self.act(actions)
        self.progress.taken(msg.step)

    def on_controller_state(self, axis: str, msg: ControllerState) -> None:
        future = self.step_clock.from_the_future(msg.step)
        if future:
            self.diag.reject("controller state rejected", f"axis {axis}: {future}")
            return
        # A controller without a set-point yet (IDLE, reference NaN) leaves the table where it stands: take its
        # first estimated position as the reference in force until a real one appears.
        if math.isnan(msg.reference):
            # Only a finite estimate can stand in for the set-point: a controller in FAULT (stale feedback, e.g. a
            # slow start on a loaded machine) reports a NaN estimate, and taking that one fixed the stand-in at NaN
            # for good, every later state of the axis was rejected and the centring failed with "no controller
            # state" (found by tests/test_faults.py).
            if axis not in self._idle_reference and math.isfinite(msg.estimated_position):
                self._idle_reference[axis] = msg.estimated_position
            reference = self._idle_reference.get(axis, math.nan)
        else:
            self._idle_reference.pop(axis, None)
            reference = msg.reference
        try:
            actions = self.core.axis_state(axis, msg.step, reference, msg.estimated_position, msg.mode,
                                           msg.fault)
        except ValueError as exc:
            # reported whether a run is going or not: a malformed input dropped silently is a rejection nobody sees
            # (found by tests/test_fuzz.py; repeats are folded by Diagnostics)
            self.diag.reject("controller state rejected", str(exc))
            return
        self.act(actions)

    def on_start(self, request, response):
        del request
        actions = self.core.start()
        self.act(actions)
        response.success = self.core.running
        response.message = actions[0].message if actions else ""
        return response

    def on_goal(self, goal) -> GoalResponse:
        if self.core.running:
            return GoalResponse.REJECT
        changes = {}
        if goal.tolerance > 0:
            changes["tolerance_m"] = goal.tolerance
        if goal.max_cycles > 0:
            changes["max_cycles"] = int(goal.max_cycles)
        try:
            self.core = self._build(changes)
        except ValueError as exc:
            self.diag.reject("centring goal rejected", str(exc))
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def execute_goal(self, handle):
        """Run one centring as an action (a coroutine: it awaits the run's end without blocking the executor)."""
        self._done_future = Future()
        self._feedback = handle
        self.act(self.core.start())
        done = await self._done_future
        self._feedback = None
        result = Centre.Result(success=done.success, cycles=done.cycle, eccentricity=done.eccentricity,
                               message=done.message)
        if handle.is_cancel_requested:
            handle.canceled()
        elif done.success:
            handle.succeed()
        else:
            handle.abort()
        return result

    def on_cancel(self, goal) -> CancelResponse:
        del goal
        self.act(self.core.stop("cancelled"))
        return CancelResponse.ACCEPT

    # -- outputs -------------------------------------------------------------------------------
    def act(self, actions) -> None:
        for a in actions:
            if isinstance(a, SetPoint):
                for axis, value in (("x", a.x_m), ("y", a.y_m)):
                    msg = AxisReference(position=value, apply_at_step=a.apply_at_step)
                    msg.header.stamp = self.get_clock().now().to_msg()
                    msg.header.frame_id = axis
                    self.reference_pubs[axis].publish(msg)
            elif isinstance(a, Status):
                self.publish_status(a)
            elif isinstance(a, Done):
                if self._done_future is not None and not self._done_future.done():
                    self._done_future.set_result(a)
                level = "CENTRED" if a.success else "FAILED"
                self.get_logger().info(f"centring {level} after {a.cycle} cycle(s): {a.message}")
                if not a.success:
                    self.diag.fault("centring failed", a.message)

    def publish_status(self, s: Status) -> None:
        msg = CentringStatus()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.steps_taken = int(s.steps_taken)
        msg.cycle = s.cycle
        msg.state = s.state
        msg.eccentricity_x, msg.eccentricity_y, msg.eccentricity = s.eccentricity_x, s.eccentricity_y, s.eccentricity
        msg.tolerance = s.tolerance
        msg.fit_residual_rms = s.fit_residual_rms
        msg.mean_radius = s.mean_radius
        msg.set_point_x, msg.set_point_y = s.set_point_x, s.set_point_y
        msg.max_estimator_lag_steps = min(int(s.max_estimator_lag_steps), 2**32 - 1)
        msg.message = s.message
        self.status_pub.publish(msg)
        handle = self._feedback
        if handle is not None:
            handle.publish_feedback(Centre.Feedback(cycle=s.cycle, eccentricity=s.eccentricity, state=s.state))


def main(args=None) -> int:
    return run(CentringNode, args, "centring_node")


if __name__ == "__main__":
    sys.exit(main())

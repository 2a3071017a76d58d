"""pickup_estimator_node: the Kalman estimate of the pick-up deflection on the ROS graph.

Subscribes to ``/pickup/raw``; publishes one ``/pickup/estimate`` batch per raw batch (none for a batch whose
samples all get none), with one estimate per raw sample: the filter of :mod:`micropos_pickup.estimator`, built on
the model's pick-up arm, run sample by sample in step order over the batches of :mod:`micropos_common.batches`.
Over-range, NaN and out-of-order samples are skipped (predict only, ``valid`` false) and reported on
``/diagnostics``; so is, under simulated time, a sample whose step is far ahead of the node's clock (no estimate
for it). It reports on ``/plant/progress`` (micropos_msgs/Progress): READY once its raw subscription has matched
the plant, then the newest sample taken every 10 steps and at the end of every batch that gave estimates, so that
a paced plant neither starts before it can hear the samples nor runs more than its window ahead of it.
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import sys
from dataclasses import replace

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

from micropos_common import qos, topics
from micropos_common.batches import batch_of
from micropos_common.diagnostics import Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_common.progress import ProgressReporter
from micropos_common.step_clock import StepClock
from micropos_msgs.msg import PickupEstimate, PickupEstimateBatch, PickupSample, PickupSampleBatch
from micropos_pickup.estimator import SKIP_OUT_OF_ORDER, PickupEstimator
from micropos_plant.params import ParameterError, load_model
from micropos_plant.pickup import PickupArm


class EstimatorNode(Node):
    def __init__(self):
        super().__init__("pickup_estimator")
        p = ParameterSet(self)
        preset = p.choice("preset", "realistic", ("realistic", "paper"), "Kalman filter tuning preset")
        model_file = p.string("model_file", "", "the model the node designs from (machine.yaml format); "
                              "empty = micropos_plant/config/model.yaml", read_only=True)
        rpm = p.float("spindle_rpm", 6.0, 0.1, 60.0, "spindle speed (rpm): the realistic preset's Q follows it",
                      read_only=True)
        try:
            base = load_model(model_file or None)
        except ParameterError as exc:
            raise StartupError(str(exc)) from exc
        self.params = replace(base, spindle=replace(base.spindle, speed_rpm=rpm))
        self.arm = PickupArm(self.params.pickup, self.params.sample_period_s)
        self.estimator = PickupEstimator(self.arm, preset, self.params)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.diag = Diagnostics(self, "pickup")
        self.step_clock = StepClock(self, self.params.sample_period_s)
        self.estimate_pub = self.create_publisher(PickupEstimateBatch, topics.PICKUP_ESTIMATE, qos.STREAM_WRITER_QOS)
        self.raw_sub = self.create_subscription(PickupSampleBatch, topics.PICKUP_RAW, self.on_raw, qos.STREAM_QOS)
        # a consumer of the plant's samples: a paced plant waits for it (its inputs matched, its samples taken in)
        self.progress = ProgressReporter(self)
        self.progress.announce_when_matched([self.raw_sub])

    def _on_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == "preset" and param.value in ("realistic", "paper"):
                self.estimator = PickupEstimator(self.arm, param.value, self.params)
                self.get_logger().info(f"filter preset now {param.value}; filter restarted")
        return SetParametersResult(successful=True)

    def on_raw(self, batch: PickupSampleBatch) -> None:
        estimates = [est for est in map(self._estimate, batch.samples) if est is not None]
        if not estimates:
            return
        out = batch_of(PickupEstimateBatch, estimates)
        self.estimate_pub.publish(out)
        self.progress.taken(out.step)
        self.progress.flush()   # at every batch's end (micropos_common.batches, Pacing)

    def _estimate(self, msg: PickupSample) -> PickupEstimate | None:
        """One sample through the filter: its estimate, or None for a sample that gets none (rejected, from the
        future, out of order), said on /diagnostics."""
        future = self.step_clock.from_the_future(msg.step)
        if future:
            self.diag.reject("sample skipped", future)
            return None
        try:
            out = self.estimator.update(msg.step, msg.deflection, bool(msg.over_range))
        except ValueError as exc:
            self.diag.reject("sample rejected", str(exc))
            return None
        if not out.valid:
            self.diag.reject("sample skipped", f"step {msg.step}: {out.skipped_reason}")
            if out.skipped_reason.startswith(SKIP_OUT_OF_ORDER):
                return None
        est = PickupEstimate()
        est.header = msg.header
        est.step = msg.step
        est.spindle_angle = msg.spindle_angle
        est.revolution = msg.revolution
        est.deflection = out.deflection
        est.rate = out.rate
        est.covariance = list(out.covariance)
        est.innovation = out.innovation
        est.innovation_variance = out.innovation_variance
        est.valid = out.valid
        est.over_range = bool(msg.over_range)
        return est


def main(args=None) -> int:
    return run(EstimatorNode, args, "pickup_estimator_node")


if __name__ == "__main__":
    sys.exit(main())

"""Reporting how far a consumer of the plant's streams has got, so that a paced plant waits for it.

``ProgressReporter(node)`` publishes ``micropos_msgs/Progress`` on ``/plant/progress``: ``taken(step)`` after a
consumer has taken in the plant's samples of ``step`` sends ``(consumer = node name, step)`` once every
``period_steps`` steps (and at once when the step went back: a new plant). A lock-step plant with
``pace_window_steps`` N > 0 does not publish step k before every consumer it has heard from has reported step
k - N (plant_node's docstring), so a consumer that falls behind holds the plant instead of losing samples
(keep-last 1000 queues drop what is more than a second behind). ``period_steps`` must stay well below N.

``announce_when_matched(subscriptions)``: until the consumer takes its first sample, every ``READY_PERIOD_S`` of wall
time, report ``READY`` once each of ``subscriptions`` has matched a publisher on the consumer's own side
(``get_publisher_count``). A paced plant holds a run's first step until each consumer it waits for is ready: its
own writers matching a reader says nothing about the reader having matched them, and a reader that matched late
lost the first samples (the estimator lost steps 0-50 of most centrings, the centring could then report nothing,
and the plant waited its 2 s timeout and ran on unpaced). Repeated, because a report can be lost the same way.
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from micropos_common import qos, topics
from micropos_msgs.msg import Progress

READY_PERIOD_S = 0.05
"""How often a consumer that has taken nothing yet repeats READY (wall time, s)."""


class ProgressReporter:
    def __init__(self, node: Node, period_steps: int = 10, consumer: str | None = None):
        if isinstance(period_steps, bool) or not isinstance(period_steps, int) or period_steps < 1:
            raise ValueError(f"period_steps must be a positive integer, got {period_steps!r}")
        self.period_steps = period_steps
        self._node = node
        self.consumer = consumer or node.get_name()
        self._pub = node.create_publisher(Progress, topics.PLANT_PROGRESS, qos.STREAM_QOS)
        self._sent: int | None = None
        self._ready_timer = None
        self._inputs: tuple = ()

    def announce_when_matched(self, subscriptions) -> None:
        """Report READY (repeated, wall clock) once every one of ``subscriptions`` has a matched publisher, until
        the first :meth:`taken`."""
        self._inputs = tuple(subscriptions)
        if self._ready_timer is None:
            self._ready_timer = self._node.create_timer(READY_PERIOD_S, self._announce,
                                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _announce(self) -> None:
        if self._sent is not None:
            self._node.destroy_timer(self._ready_timer)
            self._ready_timer = None
            return
        if all(sub.get_publisher_count() > 0 for sub in self._inputs):
            msg = Progress(consumer=self.consumer, step=Progress.READY)
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)

    def taken(self, step: int) -> None:
        """The samples of ``step`` (and before) are taken in; report it if ``period_steps`` have passed."""
        sent = self._sent
        if sent is None or not 0 <= step - sent < self.period_steps:
            self._sent = step
            msg = Progress(consumer=self.consumer, step=int(step))
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)

    def withdraw(self) -> None:
        """This consumer is done: the plant stops waiting for it (until it reports a step again)."""
        self._sent = None
        msg = Progress(consumer=self.consumer, step=Progress.WITHDRAW)
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)

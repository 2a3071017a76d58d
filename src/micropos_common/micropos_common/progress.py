"""Reporting how far a consumer of the plant's streams has got, so that a paced plant waits for it.

``ProgressReporter(node)`` publishes ``micropos_msgs/Progress`` on ``/plant/progress``: ``taken(step)`` after a
consumer has taken in the plant's samples of ``step`` sends ``(consumer = node name, step)`` once every
``period_steps`` steps (and at once when the step went back: a new plant). A lock-step plant with
``pace_window_steps`` N > 0 does not publish step k before every consumer it has heard from has reported step
k - N (plant_node's docstring), so a consumer that falls behind holds the plant instead of losing samples
(keep-last 1000 queues drop what is more than a second behind). ``period_steps`` must stay well below N.
A consumer of the batched streams (micropos_common.batches) calls ``flush()`` after each batch: the newest step it
has taken goes out then whatever the period, so its report lags the plant by at most one batch.

``announce_when_matched(subscriptions, publishers=())``: until the consumer takes its first sample, every
``READY_PERIOD_S`` of wall time, report ``READY`` once each of ``subscriptions`` has matched, on the consumer's own
side, every publisher the graph shows on its topic (``get_publisher_count``), and each of ``publishers`` every
subscription. A paced plant holds a run's first step until each consumer it waits for is ready: its own writers
matching a reader says nothing about the reader having matched them, and a reader that matched late lost the first
samples (the estimator lost steps 0-50 of most centrings, the centring could then report nothing, and the plant
waited its 2 s timeout and ran on unpaced). Repeated, because a report can be lost the same way.

A lock-step controller (or a test's driver) answers the plant's feedback and reports no steps. It announces READY
the same way, for its feedback reader and its command writer (a writer that has not matched the plant's reader on
its own side sends it nothing), and calls ``inputs_flowing()`` at its first sample to stop repeating it. The plant
holds the first step until every node that both reads an axis' feedback and writes its commands has said READY
(plant_node's docstring): step 0 or its command lost to a match made late left the plant waiting 2 s for the
command, then running on with that axis at 0 V (one CI run in three).
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from micropos_common import qos, topics
from micropos_msgs.msg import Progress

READY_PERIOD_S = 0.05
"""How often a consumer that has taken nothing yet repeats READY (wall time, s)."""


def matched_on_this_side(node: Node, subscriptions=(), publishers=()) -> bool:
    """True once every one of ``subscriptions`` has matched, on ``node``'s side, every publisher the graph shows on
    its topic (at least one), and every one of ``publishers`` every subscription shown (at least one): the READY
    condition. Every, not any: a test's own feedback writer matched first made a controller READY before the
    plant's writer had matched."""
    return (all(0 < sub.get_publisher_count() >= node.count_publishers(sub.topic_name) for sub in subscriptions)
            and all(0 < pub.get_subscription_count() >= node.count_subscribers(pub.topic_name) for pub in publishers))


class ProgressReporter:
    def __init__(self, node: Node, period_steps: int = 10, consumer: str | None = None):
        if isinstance(period_steps, bool) or not isinstance(period_steps, int) or period_steps < 1:
            raise ValueError(f"period_steps must be a positive integer, got {period_steps!r}")
        self.period_steps = period_steps
        self._node = node
        self.consumer = consumer or node.get_name()
        self._pub = node.create_publisher(Progress, topics.PLANT_PROGRESS, qos.STREAM_WRITER_QOS)
        self._sent: int | None = None
        self._newest: int | None = None   # the newest step given to taken()
        self._ready_timer = None
        self._inputs: tuple = ()
        self._outputs: tuple = ()
        self._flowing = False

    def announce_when_matched(self, subscriptions, publishers=()) -> None:
        """Report READY (repeated, wall clock) once :func:`matched_on_this_side` holds for ``subscriptions`` and
        ``publishers``, until the first :meth:`taken` or :meth:`inputs_flowing`."""
        self._inputs = tuple(subscriptions)
        self._outputs = tuple(publishers)
        if self._ready_timer is None:
            self._ready_timer = self._node.create_timer(READY_PERIOD_S, self._announce,
                                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def inputs_flowing(self) -> None:
        """The first sample has come: READY is no longer repeated (a consumer that reports steps need not call this:
        its first :meth:`taken` does the same)."""
        self._flowing = True

    def _announce(self) -> None:
        if self._sent is not None or self._flowing:
            self._node.destroy_timer(self._ready_timer)
            self._ready_timer = None
            return
        if matched_on_this_side(self._node, self._inputs, self._outputs):
            msg = Progress(consumer=self.consumer, step=Progress.READY)
            msg.header.stamp = self._node.get_clock().now().to_msg()
            self._pub.publish(msg)

    def taken(self, step: int) -> None:
        """The samples of ``step`` (and before) are taken in; report it if ``period_steps`` have passed."""
        self._newest = step
        sent = self._sent
        if sent is None or not 0 <= step - sent < self.period_steps:
            self._send(step)

    def flush(self) -> None:
        """Report the newest step given to :meth:`taken` if it has not gone out yet: at the end of a batch, whose
        steps came all at once (a paced plant held a batch short of its window would otherwise wait for a report
        due only ``period_steps`` later, which cannot come)."""
        if self._newest is not None and self._newest != self._sent:
            self._send(self._newest)

    def _send(self, step: int) -> None:
        self._sent = step
        msg = Progress(consumer=self.consumer, step=int(step))
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)

    def withdraw(self) -> None:
        """This consumer is done: the plant stops waiting for it (until it reports a step again)."""
        self._sent = self._newest = None
        msg = Progress(consumer=self.consumer, step=Progress.WITHDRAW)
        msg.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(msg)

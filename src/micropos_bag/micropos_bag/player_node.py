"""The publishing side of a replay: a :class:`~micropos_bag.playback.PlaybackPlan` republished on a node.

``BagPlayer(node, plan, rate)`` creates one publisher per topic of the plan with the QoS recorded for it and
publishes each message's CDR bytes as they were recorded (``Publisher.publish(bytes)``), at the times of
:func:`micropos_bag.playback.wall_offset_s` for ``rate`` > 0, or paced by the consumers on ``/plant/progress``
(:class:`micropos_bag.playback.StepPacer`) for ``rate`` 0. The caller's node is spun between messages, so its
own subscriptions (a job's) keep running. :func:`play_main` is ``micropos bag play``'s process: its own rclpy
context and node, stopped by Ctrl-C.
"""

from __future__ import annotations

import time

from rclpy.duration import Duration

from micropos_bag.playback import PlaybackPlan, StepPacer, wall_offset_s

#: the replay's pacing window (steps): the lock-step plant's own (micropos_bringup.graph.PACE_WINDOW_STEPS)
PACE_WINDOW_STEPS = 50
#: without a consumer to pace by (rate 0), wait for every reliable publisher's acknowledgements this often
ACK_EVERY = 200
#: rate 0: a step held this long (s) with no report from the consumers goes out anyway (one per this period): a
#: report lost to a late match would otherwise hold the replay for ever, since a consumer reports only what it
#: takes in, and it takes in only what the player sends
STALL_S = 0.5


class BagPlayer:
    """Republishes a plan on ``node``; ``expect`` names the /plant/progress consumers waited for from the start.

    ``sync_topics`` (rate 0): a message of one of these topics goes out only once the expected consumers have
    reported the step of every other message sent before it. A consumer that reports what it derived from one
    stream (the centring: the estimates of the pick-up samples) then sees the messages of the synchronised
    topics (the controller states) where the recording put them in that stream, not up to a pacing window
    later: the centring's timing decisions (settled since which step, dwell until which) come out as recorded.
    """

    def __init__(self, node, plan: PlaybackPlan, rate: float, expect: tuple[str, ...] = (),
                 sync_topics: tuple[str, ...] = ()) -> None:
        from micropos_common import qos, topics
        from micropos_common.qos import keep_last
        from micropos_common.raw_take import message_class
        from micropos_msgs.msg import Progress

        if not rate >= 0.0:
            raise ValueError(f"rate must be >= 0 (0 = as fast as the subscribers take it), got {rate}")
        self.node, self.plan, self.rate = node, plan, rate
        self.publishers = {}
        for t in plan.topics:
            # at least ACK_EVERY deep: at rate 0 with no consumer that many go out between two waits for the
            # acknowledgements (the recorded depth of a stream writer is 100, micropos_common.qos)
            profile = keep_last(max(t.qos["depth"], ACK_EVERY), t.qos["reliability"], t.qos["durability"])
            self.publishers[t.name] = node.create_publisher(message_class(t.type), t.name, profile)
        first = next((s for s in plan.steps if s is not None), 0)
        self.pacer = StepPacer(PACE_WINDOW_STEPS, expect, first)
        self._progress_sub = None
        self._last_report = time.monotonic()
        self.stalls = 0
        if rate == 0.0:
            self._progress_sub = node.create_subscription(Progress, topics.PLANT_PROGRESS, self._on_progress,
                                                          qos.STREAM_QOS)
        self.expect = tuple(expect)
        self.published = 0
        self.sync_topics = frozenset(sync_topics)
        self._stream_step: int | None = None  # the step of the last published message not of a sync topic
        self._next = 0                       # index of the next message to publish
        self._t0: float | None = None
        self._since_ack = 0

    def _on_progress(self, msg) -> None:
        if msg.step == msg.READY:        # its inputs have matched: nothing taken in yet
            return
        if msg.step == msg.WITHDRAW:
            self.pacer.withdraw(msg.consumer)
        else:
            self.pacer.report(msg.consumer, msg.step)
        self._last_report = time.monotonic()

    def wait_for_consumers(self, spin_once, timeout_s: float) -> bool:
        """rate 0: spin until the expected consumers' /plant/progress publishers have matched (True), at most
        ``timeout_s``."""
        if self._progress_sub is None:
            return True
        deadline = time.monotonic() + timeout_s
        while self._progress_sub.get_publisher_count() < len(self.expect):
            if time.monotonic() >= deadline:
                return False
            spin_once(0.05)
        return True

    def wait_for_subscribers(self, spin_once, timeout_s: float) -> list[str]:
        """Spin until every publisher has at least one subscriber matched (at most ``timeout_s``); the topics
        still without one."""
        deadline = time.monotonic() + timeout_s
        while True:
            lonely = [name for name, pub in self.publishers.items() if pub.get_subscription_count() == 0]
            if not lonely or time.monotonic() >= deadline:
                return lonely
            spin_once(0.05)

    def play(self, spin_once, should_stop=lambda: False, before_index: int | None = None) -> int:
        """Publish the plan from where the last call stopped to its end, or up to message ``before_index``
        (excluded; ``spin_once(timeout_s)`` spins the node); the number published in all. The timing of ``rate``
        > 0 counts from the first call."""
        msgs, steps = self.plan.messages, self.plan.steps
        if not msgs:
            return 0
        if self._t0 is None:
            self._t0 = time.monotonic()
        first = msgs[0].log_time_ns
        while self._next < len(msgs):
            msg, step = msgs[self._next], steps[self._next]
            if should_stop() or (before_index is not None and self._next >= before_index):
                break
            if self.rate > 0:
                due = self._t0 + wall_offset_s(msg.log_time_ns, first, self.rate)
                while (left := due - time.monotonic()) > 0 and not should_stop():
                    spin_once(min(left, 0.05))
            elif step is not None and self.pacer.reported:
                held = time.monotonic()
                while not should_stop() and not (self._synced(msg.topic) and self.pacer.may_publish(step)):
                    spin_once(0.001 if msg.topic in self.sync_topics else 0.01)
                    if time.monotonic() - max(held, self._last_report) > STALL_S:
                        self.stalls += 1
                        break
            elif not self.pacer.reported:
                self._since_ack += 1
                if self._since_ack >= ACK_EVERY:
                    self._since_ack = 0
                    self.wait_for_acks(1.0)
            self.publishers[msg.topic].publish(msg.data)
            self.published += 1
            if step is not None and msg.topic not in self.sync_topics:
                self._stream_step = step
            self._next += 1
            spin_once(0.0)
        return self.published

    def _synced(self, topic: str) -> bool:
        """A message of ``topic`` may go out: not a sync topic, or every expected consumer has reported the step
        of the last other message sent."""
        if topic not in self.sync_topics or self._stream_step is None:
            return True
        return all(self.pacer.reported.get(c, -1) >= self._stream_step for c in self.expect)

    def rewind(self) -> None:
        """Start the plan again from its first message (``--loop``)."""
        self._next, self._t0, self._stream_step = 0, None, None

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Wait until every matched subscriber of every reliable publisher has acknowledged what it was sent (a
        subscriber that had not matched us yet on its side acknowledges only once it has)."""
        return all(pub.wait_for_all_acked(Duration(seconds=timeout_s)) for pub in self.publishers.values())

    def wait_taken(self, consumer: str, step: int, spin_once, timeout_s: float) -> bool:
        """Spin until ``consumer`` has reported step ``step`` on /plant/progress (True), at most ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.pacer.reported.get(consumer, -1) < step:
            if time.monotonic() >= deadline:
                return False
            spin_once(0.01)
        return True


#: how long ``--wait-for-subscribers`` waits (s)
SUBSCRIBER_WAIT_S = 30.0


def play_main(bag: str, topics: list[str] | None, rate: float, loop: bool, progress=print,
              wait_for_subscribers: bool = False) -> int:
    """``micropos bag play``: republish ``bag`` until its end (or forever with ``loop``) or Ctrl-C; with
    ``wait_for_subscribers``, not before every topic has a subscriber (exit 1 if one has none in 30 s)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from micropos_bag.playback import playback_plan
    from micropos_bag.reader import BagReader

    with BagReader(bag) as reader:
        plan = playback_plan(reader, topics)
    rclpy.init()
    node = rclpy.create_node("bag_player")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stopped = []
    try:
        player = BagPlayer(node, plan, rate)
        if wait_for_subscribers:
            lonely = player.wait_for_subscribers(lambda timeout: executor.spin_once(timeout_sec=timeout),
                                                 SUBSCRIBER_WAIT_S)
            if lonely:
                progress(f"no subscriber within {SUBSCRIBER_WAIT_S:g} s on {', '.join(lonely)}: nothing played")
                return 1
        progress(f"playing {len(plan.messages)} messages on {len(plan.topics)} topics "
                 f"({plan.duration_ns * 1e-9:.3f} s recorded) at rate {rate:g}" + (", looping" if loop else ""))
        rounds = 0
        while True:
            player.play(lambda timeout: executor.spin_once(timeout_sec=timeout), lambda: bool(stopped))
            rounds += 1
            if not loop or stopped:
                break
            player.rewind()
        progress(f"published {player.published} messages ({rounds} round{'s' * (rounds != 1)})")
    except KeyboardInterrupt:
        stopped.append(True)
    finally:
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0

"""A node's clock as a plant step index, and the guard against input steps far ahead of it.

Under simulated time (``use_sim_time``, lock-step mode) a node's clock is the plant's step clock,
``t_k = k T`` (T the sample period, s), updated from /clock every ``clock_period_steps`` steps, so it
may lag the newest message by that many steps but never leads it. A message whose step lies more than
``FUTURE_STEPS`` ahead of it is malformed: taken as the newest step it would make every later, real
sample look out of order (found by tests/test_fuzz.py in each node that now uses this guard).
Without simulated time there is no step clock and nothing is refused on that ground.
"""

from __future__ import annotations

from rclpy.clock import ROSClock
from rclpy.node import Node

FUTURE_STEPS = 1000
"""How far ahead of the node's step clock an input's step may be (1 s at 1 kHz; a real one is a few steps)."""


class StepClock:
    """``now()``: the node's clock as a step index (None without simulated time, 0 before the first /clock);
    ``from_the_future(step)``: why ``step`` cannot be right ("" when it can be)."""

    def __init__(self, node: Node, sample_period_s: float, future_steps: int = FUTURE_STEPS):
        if not sample_period_s > 0.0:
            raise ValueError(f"sample_period_s must be positive, got {sample_period_s}")
        self._clock = node.get_clock()
        self._period_s = float(sample_period_s)
        self.future_steps = int(future_steps)
        # The controllers read this clock on every 1 ms step, before their command: rclpy's Clock.now() builds a
        # Time object around the reading (10 us at the median and 35 us at the 99th percentile here, in a process
        # that sleeps between steps, against 3.5 and 16 us for the reading alone). The clock's handle gives the
        # reading and the sim-time flag as Clock.now() and ROSClock.ros_time_is_active take them (a node's clock is
        # a ROSClock; any other clock, or a handle without those calls, goes the public way).
        handle = getattr(self._clock, "handle", None)
        direct = isinstance(self._clock, ROSClock) and all(
            hasattr(handle, a) for a in ("get_now", "get_ros_time_override_is_enabled"))
        self._handle = handle if direct else None

    def now(self) -> int | None:
        handle = self._handle
        if handle is None:
            if not getattr(self._clock, "ros_time_is_active", False):
                return None
            return round(self._clock.now().nanoseconds * 1e-9 / self._period_s)
        with handle:
            if not handle.get_ros_time_override_is_enabled():
                return None
            nanoseconds = handle.get_now().nanoseconds
        return round(nanoseconds * 1e-9 / self._period_s)

    def from_the_future(self, step: int, now: int | None = None) -> str:
        now = self.now() if now is None else now
        if now is None or step <= now + self.future_steps:
            return ""
        return f"step {step} is from the future (clock at step {now})"

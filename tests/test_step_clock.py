"""micropos_common.step_clock: the node's clock as a step index, and the far-future guard, on a real rclpy clock."""

from __future__ import annotations

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def test_no_simulated_time_no_step_clock_nothing_refused(ros):
    from micropos_common.step_clock import StepClock

    clock = StepClock(ros.node("wall_clock_node"), 0.001)
    assert clock.now() is None
    assert clock.from_the_future(10**12) == ""


def test_under_simulated_time_steps_beyond_the_margin_are_from_the_future(ros):
    from rclpy.clock import ROSClock
    from rclpy.time import Time

    from micropos_common.step_clock import FUTURE_STEPS, StepClock

    node = ros.node("sim_clock_node")
    ros_clock = node.get_clock()
    assert isinstance(ros_clock, ROSClock)
    ros_clock._set_ros_time_is_active(True)          # what use_sim_time's TimeSource does on the first /clock
    ros_clock.set_ros_time_override(Time(seconds=2, nanoseconds=400_000))   # t = 2.0004 s
    clock = StepClock(node, 0.001)
    assert clock.now() == 2000                       # the nearest step to 2.0004 s
    assert clock.from_the_future(2000 + FUTURE_STEPS) == ""
    assert clock.from_the_future(2001 + FUTURE_STEPS) == f"step {2001 + FUTURE_STEPS} is from the future " \
                                                          "(clock at step 2000)"
    # a caller's own reading is used as given (the clock itself is at step 2000)
    assert clock.from_the_future(1500, now=0) == "step 1500 is from the future (clock at step 0)"


def test_a_non_positive_sample_period_is_refused(ros):
    from micropos_common.step_clock import StepClock

    with pytest.raises(ValueError, match="sample_period_s"):
        StepClock(ros.node("bad_period_node"), 0.0)

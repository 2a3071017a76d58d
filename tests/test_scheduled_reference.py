"""The controller's set-point for a later step (AxisReference.apply_at_step), as a pure core."""

from __future__ import annotations

import pytest

from micropos_control.interface import SetpointError
from micropos_control.scheduled_reference import ScheduledReference


def _answer(schedule, steps):
    """The set-point applied before answering each feedback step of ``steps`` (None where nothing changed)."""
    return [schedule.due(k) for k in steps]


def test_a_set_point_for_a_later_step_holds_from_that_step_exactly():
    s = ScheduledReference()
    assert s.offer(1e-3, 105, last_answered=100) == (None, 0)
    assert _answer(s, range(101, 108)) == [None, None, None, None, 1e-3, None, None]


def test_a_set_point_without_a_step_or_for_an_answered_step_applies_at_once_and_says_how_late():
    s = ScheduledReference()
    assert s.offer(2e-3, 0, last_answered=100) == (2e-3, 0)
    assert s.offer(2e-3, 100, last_answered=100) == (2e-3, 1)     # step 100 was answered with the old one
    assert s.offer(2e-3, 91, last_answered=100) == (2e-3, 10)
    assert s.offer(2e-3, 101, last_answered=100) == (None, 0)     # the next feedback is 101: on time
    assert s.offer(3e-3, 5, last_answered=None) == (None, 0)       # nothing answered yet: waits for step 5


def test_the_newest_set_point_wins_and_one_without_a_step_cancels_a_kept_one():
    s = ScheduledReference()
    s.offer(1e-3, 200, last_answered=100)
    s.offer(2e-3, 150, last_answered=100)
    assert _answer(s, range(101, 201)).count(None) == 99 and s.due(150) is None and s.pending is None
    s.offer(1e-3, 300, last_answered=200)
    assert s.offer(4e-3, 0, last_answered=201) == (4e-3, 0)
    assert _answer(s, range(202, 400)) == [None] * 198


def test_a_step_too_far_ahead_is_refused_and_changes_nothing():
    s = ScheduledReference(max_lead_steps=1000)
    s.offer(1e-3, 150, last_answered=100)
    with pytest.raises(SetpointError, match="ahead"):
        s.offer(2e-3, 1101, last_answered=100)
    assert s.pending == (150, 1e-3)
    assert s.offer(2e-3, 1100, last_answered=100) == (None, 0)

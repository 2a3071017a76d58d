"""micropos_common.batches: where a batch is cut, which sizes a pace window allows, and the per-step items of a
batch as rclpy and rosbags (an independent CDR decoder) give them."""

from __future__ import annotations

import pytest

from micropos_common.batches import batch_is_due, check_batch_steps


def test_a_batch_is_cut_after_every_multiple_of_its_size_so_every_step_is_in_exactly_one():
    for size in (1, 3, 7, 10, 25):
        cuts = [k for k in range(200) if batch_is_due(k, size)]
        bounds = [-1, *cuts]
        spans = [list(range(a + 1, b + 1)) for a, b in zip(bounds, bounds[1:], strict=False)]
        assert all(len(span) == size for span in spans)      # whole batches of `size` consecutive steps
        assert [k for span in spans for k in span] == list(range(cuts[-1] + 1))


def test_batch_sizes_beyond_range_or_a_window_short_of_a_batch_and_a_reporting_period_are_refused():
    check_batch_steps(10, 50)
    check_batch_steps(25, 0)       # unpaced: any size in range
    check_batch_steps(10, 20)
    check_batch_steps(25, 35)
    for size, window in ((0, 0), (26, 0), (11, 20), (5, 14), (25, 34)):
        with pytest.raises(ValueError, match="batch_steps"):
            check_batch_steps(size, window)


def _first_stall(batch: int, window: int, period: int, flushes: bool, steps: int = 2000) -> int | None:
    """A step-by-step model of a paced plant (step k is held while k - reported > window) and one consumer that
    takes each batch when it is cut and reports as ProgressReporter does: every ``period`` steps taken, and at the
    batch's end if it ``flushes``. Held means stalled: the consumer has taken every batch sent, no report can
    come. Returns the step it stalls at, or None."""
    reported, sent, first = 0, None, 0
    for k in range(steps):
        if k - reported > window:
            return k
        if batch_is_due(k, batch):
            for step in range(first, k + 1):
                if sent is None or not 0 <= step - sent < period:
                    sent = reported = step
            if flushes and sent != k:
                sent = reported = k
            first = k + 1
    return None


@pytest.mark.parametrize(("batch", "window", "period", "flushes"),
                         [(5, 15, 10, False), (25, 35, 10, False), (10, 20, 10, True), (25, 35, 30, True),
                          (7, 17, 45, True), (10, 50, 10, False), (1, 11, 10, False)])
def test_a_paced_plant_never_waits_for_a_report_that_cannot_come(batch, window, period, flushes):
    check_batch_steps(batch, window)
    assert _first_stall(batch, window, period, flushes) is None


def test_the_model_finds_the_stall_of_a_window_the_rule_refuses():
    """The check above can fail: a batch of 5 in a window of 10 stalled before the rule (the review found it)."""
    with pytest.raises(ValueError):
        check_batch_steps(5, 10)
    assert _first_stall(5, 10, 10, flushes=False) is not None
    assert _first_stall(10, 20, 45, flushes=False) is not None    # a long period without flushing: stalls too

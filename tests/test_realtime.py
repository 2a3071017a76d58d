"""micropos_common.realtime: SCHED_FIFO on every thread of the process, or a clear refusal that changes nothing.

Each case runs in a fresh child process (``spawn``), so the test process keeps its own scheduling; a forked child
of a test process that has rclpy running crashed in the garbage collection (native handles copied by fork).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading

import pytest

from micropos_common.realtime import RealtimeError, make_realtime


def _policies() -> set[tuple[int, int]]:
    return {(os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
            for t in os.listdir("/proc/self/task")}


def _child(priority, drop_privilege, queue) -> None:
    stop = threading.Event()
    worker = threading.Thread(target=stop.wait, daemon=True)   # a second thread, as the middleware has
    worker.start()
    if drop_privilege:
        os.setuid(65534)   # nobody: no CAP_SYS_NICE; rtprio limit 0 (set by the parent)
    before = _policies()
    try:
        make_realtime(priority)
        queue.put(("ok", before, _policies()))
    except RealtimeError as exc:
        queue.put(("refused", str(exc), before == _policies()))
    stop.set()


def _run(priority, drop_privilege=False):
    import resource

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    if drop_privilege:
        old = resource.getrlimit(resource.RLIMIT_RTPRIO)
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, old[1]))
    try:
        proc = ctx.Process(target=_child, args=(priority, drop_privilege, queue))
        proc.start()
        result = queue.get(timeout=30)
        proc.join(30)
    finally:
        if drop_privilege:
            resource.setrlimit(resource.RLIMIT_RTPRIO, old)
    return result


def _can_fifo() -> bool:
    policy, priority = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except PermissionError:
        return False
    os.sched_setscheduler(0, policy, os.sched_param(priority))   # back to what the test process had
    return True


@pytest.mark.skipif(not _can_fifo(), reason="this process may not use SCHED_FIFO (no CAP_SYS_NICE, rtprio 0)")
def test_every_thread_gets_sched_fifo_at_the_priority():
    kind, before, after = _run(20)
    assert kind == "ok"
    assert (os.SCHED_FIFO, 20) not in before
    assert after == {(os.SCHED_FIFO, 20)}          # both threads


@pytest.mark.skipif(os.geteuid() != 0, reason="dropping to an unprivileged user needs root")
def test_refused_without_the_privilege_says_how_and_changes_nothing():
    kind, message, unchanged = _run(20, drop_privilege=True)
    assert kind == "refused"
    assert "SCHED_FIFO priority 20 refused" in message and "CAP_SYS_NICE" in message
    assert unchanged


@pytest.mark.parametrize("priority", [0, 99, -1, 2.5, True, "10"])
def test_out_of_range_priority_is_refused(priority):
    with pytest.raises(RealtimeError, match="priority must be an integer"):
        make_realtime(priority)

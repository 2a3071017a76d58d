"""Real-time scheduling for a node process: SCHED_FIFO on every thread, a garbage collector that stays short.

``make_realtime(priority)`` puts every thread of the calling process (the executor's, the middleware's) under
``SCHED_FIFO`` at ``priority`` (1..98; threads created later inherit it from their creator), and freezes the
objects that exist at start-up out of the garbage collector (``gc.freeze``), so that no full collection walks
them in the middle of a period. On this machine it takes the feedback-to-command latency p99 of the 1 kHz
loop from tens of ms to under 1 ms (``micropos bench realtime``, docs/TRANSPORT.md).

Needs CAP_SYS_NICE (root) or an ``rtprio`` limit of at least ``priority`` (``ulimit -r``); without either the
call raises :class:`RealtimeError` and changes nothing. The kernel's RT throttling
(``/proc/sys/kernel/sched_rt_runtime_us``, 95 % by default) keeps a runaway SCHED_FIFO thread from locking
the machine.
"""

from __future__ import annotations

import gc
import os

MAX_PRIORITY = 98


class RealtimeError(Exception):
    """SCHED_FIFO could not be had (permission or an out-of-range priority); the message says which."""


def _threads() -> list[int]:
    return sorted(int(t) for t in os.listdir("/proc/self/task"))


def make_realtime(priority: int) -> str:
    """SCHED_FIFO ``priority`` for every thread of this process and a frozen start-up heap; returns a summary."""
    if isinstance(priority, bool) or not isinstance(priority, int) or not 1 <= priority <= MAX_PRIORITY:
        raise RealtimeError(f"realtime priority must be an integer in [1, {MAX_PRIORITY}], got {priority!r}")
    done: list[tuple[int, int, int]] = []   # (thread, policy before, priority before)
    for t in _threads():
        try:
            before = (os.sched_getscheduler(t), os.sched_getparam(t).sched_priority)
            os.sched_setscheduler(t, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue  # a thread that ended meanwhile
        except PermissionError as exc:
            for thread, policy, prio in done:  # changes nothing: every thread back to what it had
                os.sched_setscheduler(thread, policy, os.sched_param(prio))
            raise RealtimeError(f"SCHED_FIFO priority {priority} refused ({exc.strerror}): run as root, give the "
                                "process CAP_SYS_NICE, or raise its rtprio limit (ulimit -r)") from exc
        done.append((t, *before))
    gc.collect()
    gc.freeze()
    return f"SCHED_FIFO priority {priority} on {len(done)} threads; {gc.get_freeze_count()} objects frozen"

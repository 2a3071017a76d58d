"""The QoS each micropos topic uses.

Lock-step data (commands, feedback, pick-up samples, truth) is reliable. Its readers keep a deep history
(``STREAM_QOS``, 1000) so that a slow subscriber (the recorder) catches up instead of losing samples; its writers
keep ``STREAM_WRITER_DEPTH`` (100) for resending what a reader missed. The writer's history is not the reader's
queue: a sample delivered is in the reader's history, 1000 deep, and the writer's copy only serves a resend of one
that did not get there (a reader whose process stalled past the shared-memory queue: a review's experiment with a 1
kHz writer and a reader stopped by SIGSTOP lost nothing in 0.5 s, 60 samples in 0.65 s and 203 in 0.8 s with 100,
none in 0.8 s with 1000). A deep writer history is paid for in the writer's process: Fast DDS walks it on every
acknowledgement round (``WriterHistory::matches_change``, seen with perf), and with 1000 samples that took 3-5 ms of
a middleware thread in every node about once a second. In real-time mode under SCHED_FIFO those bursts were the
deadline misses (0.27 % of the periods, in trains a second apart; 0.04 % with 100), and a real-time centring's
normal-priority readers, asking for resends of up to 1000 samples, starved (94 % of the job's timing samples lost,
544 estimator pauses; with 100 and the job's timing readers best effort, most runs had none: docs/TRANSPORT.md). A
reader that misses more than the last 100 samples loses them for good; the recorder counts and reports the loss.
Set-points and status are transient-local so that a node joining late gets the last one.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Depth of the lock-step streams: at 1 kHz, one second of history.
STREAM_DEPTH = 1000

STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""Lock-step streams, readers: every sample matters (a lost feedback would stall the lock-step loop)."""

STREAM_WRITER_DEPTH = 100

STREAM_WRITER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_WRITER_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""Lock-step streams, writers: reliable as their readers, with a shorter history for resends (module docstring)."""

LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Set-points: the last one is what counts, also for a node that joins later."""

STATUS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Centring status: a late joiner gets the recent cycles."""

CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,  # depth 10 lost /clock samples to a reader 10 ms late
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

DIAGNOSTICS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


_RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL, "volatile": DurabilityPolicy.VOLATILE}


def keep_last(depth: int, reliability: str, durability: str) -> QoSProfile:
    """A keep-last profile from the policies in rosbag2's spelling (``reliable``/``best_effort``,
    ``volatile``/``transient_local``), as the recorder, the live view and the bag player choose them from the
    publishers' offers; KeyError for another spelling."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=_RELIABILITY[reliability],
                      durability=_DURABILITY[durability])

"""The QoS each micropos topic uses.

Lock-step data (commands, feedback, pick-up samples, truth) is reliable with a deep history so that a
slow subscriber (the recorder) catches up instead of losing samples; set-points and status are
transient-local so that a node joining late gets the last one.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Depth of the lock-step streams: at 1 kHz, one second of history.
STREAM_DEPTH = 1000

STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
"""Lock-step streams: every sample matters (a lost feedback would stall the lock-step loop)."""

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

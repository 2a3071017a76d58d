"""The recorder's bookkeeping, free of rclpy: which topics to record, with which QoS, loss accounting, sim time.

recorder_node.py is the ROS glue around these pieces:

* :func:`is_wanted` says which topics of the graph to subscribe to (all, or a list).
* :func:`subscription_qos` chooses the subscription's reliability, durability and depth from what the
  publishers offer (as rosbag2 adapts to its publishers).
* :class:`LossCounter` counts lost messages from the publishers' sequence numbers: each DDS writer numbers
  its samples 1, 2, 3, ...; a jump from n to m > n + 1 on one publisher means m - n - 1 samples never reached
  the recorder.
* :class:`SimTime` gives the simulated time (ns) of each message in lock-step mode from ``/clock`` and the
  messages' header stamps.

Times are integers in nanoseconds; CDR is the ROS 2 serialization (4-byte encapsulation header, then the
fields; byte 1 of the header is 1 for little-endian, 0 for big-endian).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

HIDDEN_BY_DEFAULT = ("/rosout", "/parameter_events")
"""Topics of every ROS graph that an all-topics recording leaves out (record them by listing them)."""

SIM_STAMP_LEAD_NS = 1_000_000_000
"""A header stamp counts as simulated time only if it is at most this far ahead of the latest /clock."""

_TIME_LE = struct.Struct("<iI")
_TIME_BE = struct.Struct(">iI")
_U32 = 1 << 32


class RecorderConfigError(ValueError):
    """A recorder setting that cannot work (bad topic name in the list, ...)."""


def check_topic_names(names: Iterable[str] | None) -> tuple[str, ...]:
    """The ``topics`` parameter -> a tuple of absolute topic names, refusing malformed ones by name.

    ``None`` or an empty list means every topic. A name must start with ``/``, have no empty, space or
    ``~``/``{`` component and not end with ``/``.
    """
    if names is None:
        return ()
    out = []
    for name in names:
        if not isinstance(name, str):
            raise RecorderConfigError(f"topics: {name!r} is not a string")
        if (not name.startswith("/") or name.endswith("/") or "//" in name or len(name) < 2
                or any(c.isspace() or c in "~{}" for c in name)):
            raise RecorderConfigError(f"topics: {name!r} is not an absolute ROS topic name like '/table/x/command'")
        if name not in out:
            out.append(name)
    return tuple(out)


NODE_SETTINGS_KEY = "micropos_node_settings"
"""The custom_data key of the JSON ``{node: {parameter: value}}`` a job started its nodes with."""


def check_node_settings(text: str) -> str:
    """The ``node_settings`` parameter: a JSON object of objects (node -> parameters), returned unchanged;
    RecorderConfigError saying what is wrong otherwise."""
    import json

    try:
        value = json.loads(text)
    except ValueError as exc:
        raise RecorderConfigError(f"node_settings is not JSON: {exc}") from None
    if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(v, dict) for k, v in value.items()):
        raise RecorderConfigError("node_settings must be a JSON object {node name: {parameter: value}}")
    return text


def is_hidden(name: str) -> bool:
    """A hidden ROS name: one of its components starts with ``_`` (e.g. action topics ``.../_action/...``)."""
    return any(part.startswith("_") for part in name.split("/") if part)


def is_wanted(name: str, requested: Sequence[str] = ()) -> bool:
    """Whether to record topic ``name``: listed in ``requested``, or, when that is empty, any topic except hidden
    ones (:func:`is_hidden`) and HIDDEN_BY_DEFAULT."""
    if requested:
        return name in requested
    return name not in HIDDEN_BY_DEFAULT and not is_hidden(name)


def subscription_qos(offered: Sequence[Mapping[str, object]], depth: int) -> dict[str, object]:
    """The recorder's subscription QoS for a topic, from the publishers' profiles (rosbag2's v9 spelling).

    Reliable if every publisher is reliable (a reliable reader would not match a best-effort writer),
    else best effort; transient local if every publisher is transient local (so the latched history is
    delivered), else volatile; keep last, ``max(depth, the publishers' largest depth)`` deep.
    Returns ``{"reliability": str, "durability": str, "depth": int}``.
    """
    if depth < 1:
        raise RecorderConfigError(f"subscription depth must be >= 1, got {depth}")
    if not offered:
        return {"reliability": "reliable", "durability": "volatile", "depth": depth}
    reliable = all(p.get("reliability") == "reliable" for p in offered)
    latched = all(p.get("durability") == "transient_local" for p in offered)
    deepest = max(int(p.get("depth") or 0) for p in offered)
    return {"reliability": "reliable" if reliable else "best_effort",
            "durability": "transient_local" if latched else "volatile",
            "depth": max(depth, deepest)}


def cdr_time_ns(data: bytes, offset: int = 4) -> int | None:
    """A builtin_interfaces/Time (int32 sec, uint32 nanosec) at ``offset`` of a CDR buffer -> ns, or None.

    Offset 4 is the first field after the encapsulation header: ``header.stamp`` of a type whose first field
    is a std_msgs/Header, ``clock`` of rosgraph_msgs/Clock. None for a buffer too short, an unknown
    encapsulation, a negative second or a nanosecond >= 1e9.
    """
    if len(data) < offset + 8 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nsec = (_TIME_LE if data[1] == 1 else _TIME_BE).unpack_from(data, offset)
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


class SimTime:
    """Simulated time of each recorded message (ns), in lock-step mode.

    ``/clock`` messages set the clock; before the first one there is no simulated time (None). A message whose
    type starts with a std_msgs/Header gets its ``header.stamp`` if that is a simulated time, i.e. not more than
    SIM_STAMP_LEAD_NS ahead of the latest /clock (a wall-clock stamp, ~1.7e18 ns, is not); every other message
    gets the latest /clock.
    """

    def __init__(self) -> None:
        self.clock_ns: int | None = None

    def of_clock(self, data: bytes) -> int | None:
        t = cdr_time_ns(data)
        if t is not None:
            self.clock_ns = t
        return self.clock_ns

    def of_stamped(self, data: bytes) -> int | None:
        clock = self.clock_ns
        if clock is None:
            return None
        t = cdr_time_ns(data)
        if t is not None and t <= clock + SIM_STAMP_LEAD_NS:
            return t
        return clock

    def of_other(self, data: bytes) -> int | None:
        del data
        return self.clock_ns


@dataclass
class LossCounter:
    """Lost messages per topic, from the publication sequence numbers of each publisher.

    :meth:`observe` takes one received message's publisher key (the publisher GID, or the topic name when
    the middleware gives no GID and the topic has one publisher) and its publication sequence number.
    The first message of a publisher sets its baseline: what it published before (while the recorder was not
    yet matched, or a transient-local history cut to its depth) is counted in ``before_first``, not as lost.
    A number at or below the last one (a restarted publisher reusing its GID) sets a new baseline.
    """

    lost: dict[str, int] = field(default_factory=dict)
    before_first: dict[str, int] = field(default_factory=dict)
    _last: dict[object, int] = field(default_factory=dict)

    def observe(self, topic: str, publisher: object, sequence: int) -> int:
        """Account one message; returns how many messages went missing just before it (0 normally)."""
        last = self._last.get(publisher)
        self._last[publisher] = sequence
        if last is None:
            if sequence > 1:
                self.before_first[topic] = self.before_first.get(topic, 0) + sequence - 1
            return 0
        gap = sequence - last - 1
        if gap <= 0:
            return 0
        self.lost[topic] = self.lost.get(topic, 0) + gap
        return gap

    def forget(self, publisher: object) -> None:
        """Drop a publisher's baseline (its topic changed publishers; the next message starts afresh)."""
        self._last.pop(publisher, None)

    @property
    def total(self) -> int:
        return sum(self.lost.values())


def mcap_sequence(publication_sequence: int | None) -> int | None:
    """The MCAP message ``sequence`` (uint32) for a publication sequence number: its low 32 bits."""
    return None if publication_sequence is None else publication_sequence % _U32


def summarize_counts(counts: Mapping[str, int]) -> str:
    """``{topic: n}`` -> ``"/a=3,/b=1"`` for the non-zero ones, sorted by topic (metadata custom_data text)."""
    return ",".join(f"{name}={n}" for name, n in sorted(counts.items()) if n)

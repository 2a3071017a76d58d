"""What a replay of a bag publishes, in which order and when: the pure part of ``micropos bag play``.

:func:`playback_plan` reads a bag (our reader) into a :class:`PlaybackPlan`: the topics to publish, each with the
QoS its publishers offered when it was recorded (rosbag2's ``offered_qos_profiles``, the first publisher's;
``ros2 bag play`` does the same), and the messages in log-time order (receive order; ties keep file order).

Timing, as ``ros2 bag play`` does it: message i goes out at wall time

    t_i = t_start + (log_i - log_0) / rate          (``rate`` > 0; 1 = as recorded)

With ``rate`` 0 the messages go out as fast as the subscribers take them, in order: a message that carries a
plant step (``step`` field: the pick-up samples, the feedback, the controller states) goes out only once every
consumer that reports on ``/plant/progress`` has reported a step at least ``step - window`` (:class:`StepPacer`,
the lock-step plant's own rule, so no keep-last queue overflows however slow the consumer); without such a
consumer the player waits for each publisher's messages to be acknowledged every ``ack_every`` messages.

Pure: no rclpy (the publishing is :mod:`micropos_bag.player_node`).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass

from .metadata import MetadataError, parse_qos_profiles
from .reader import BagError, BagMessage, BagReader, MessageDecoder
from .recording import NODE_SETTINGS_KEY

#: a replayed topic without an offered profile in the bag gets the ROS default (reliable, volatile, keep last 10)
DEFAULT_QOS = {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile"}


@dataclass(frozen=True)
class PlayTopic:
    """A topic to republish: name, type (``pkg/msg/Type``) and QoS (``history``, ``depth``, ``reliability``,
    ``durability`` in rosbag2's spelling)."""

    name: str
    type: str
    qos: dict


@dataclass
class PlaybackPlan:
    """The topics and the messages of a replay; ``steps[i]`` is message i's plant step, or None."""

    topics: list[PlayTopic]
    messages: list[BagMessage]
    steps: list[int | None]
    node_settings: dict | None

    @property
    def duration_ns(self) -> int:
        return self.messages[-1].log_time_ns - self.messages[0].log_time_ns if self.messages else 0


def split_at_step(plan: PlaybackPlan, step: int) -> tuple[PlaybackPlan, int]:
    """The plan reordered so that its first ``n`` messages are those up to ``step``, and ``n``: every message with a
    plant step <= ``step`` and every one without a step (/clock) logged before the last of them, in log order;
    then the rest in log order. A message of a later step logged before one of ``step`` (the recorder takes its
    topics by turns) moves behind it: after the first ``n`` messages a consumer has taken in exactly the inputs of
    steps <= ``step``, however the recorder interleaved them."""
    last = max((i for i, k in enumerate(plan.steps) if k is not None and k <= step), default=-1)
    head = [i for i in range(last + 1) if plan.steps[i] is None or plan.steps[i] <= step]
    order = head + [i for i in range(len(plan.messages)) if i > last or (plan.steps[i] or 0) > step]
    return (PlaybackPlan(plan.topics, [plan.messages[i] for i in order], [plan.steps[i] for i in order],
                         plan.node_settings), len(head))


def play_qos(offered_qos_profiles: str) -> dict:
    """The QoS to republish a topic with, from its recorded ``offered_qos_profiles`` (the first publisher's)."""
    try:
        profiles = parse_qos_profiles(offered_qos_profiles)
    except MetadataError:
        profiles = []
    if not profiles:
        return dict(DEFAULT_QOS)
    p = profiles[0]
    depth = int(p["depth"]) if p["history"] == "keep_last" and int(p["depth"]) > 0 else DEFAULT_QOS["depth"]
    return {"history": "keep_last", "depth": depth, "reliability": p["reliability"] if p["reliability"] in (
        "reliable", "best_effort") else "reliable", "durability": p["durability"] if p["durability"] in (
        "volatile", "transient_local") else "volatile"}


def node_settings(reader: BagReader) -> dict | None:
    """``{node: {parameter: value}}`` the recording job started its nodes with, or None (older bags, other tools)."""
    custom = (reader.metadata_yaml or reader.rosbag2_metadata or {}).get("custom_data") or {}
    text = custom.get(NODE_SETTINGS_KEY)
    if not text:
        return None
    try:
        value = json.loads(text)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def playback_plan(reader: BagReader, topics: Iterable[str] | None = None, require: Iterable[str] = ()) -> PlaybackPlan:
    """The plan to replay ``topics`` of ``reader`` (all when None); BagError naming what is missing when a
    topic of ``require`` is not in the bag or a topic is not CDR."""
    known = {t.name: t for t in reader.topics}
    missing = [t for t in require if t not in known]
    if missing:
        raise BagError(f"{reader.bag_dir} has no {', '.join(missing)}: not a micropos run with them (topics: "
                       f"{', '.join(sorted(known)) or 'none'})")
    names = list(known) if topics is None else list(dict.fromkeys(topics))
    for name in names:
        if name not in known:
            raise BagError(f"{reader.bag_dir} has no topic {name!r} (topics: {', '.join(sorted(known))})")
        if known[name].message_encoding != "cdr":
            raise BagError(f"{name} is encoded {known[name].message_encoding!r}, not cdr: it cannot be republished")
    chosen = [known[n] for n in names]
    decoder = MessageDecoder(chosen)
    indexed = sorted(enumerate(reader.messages(names)), key=lambda im: (im[1].log_time_ns, im[0]))
    messages = [m for _, m in indexed]
    has_step = {t.name for t in chosen if _has_step_field(t.definition)}
    steps = [int(decoder.decode(m).step) if m.topic in has_step else None for m in messages]
    return PlaybackPlan([PlayTopic(t.name, t.type, play_qos(t.offered_qos_profiles)) for t in chosen], messages,
                        steps, node_settings(reader))


def _has_step_field(definition: str) -> bool:
    """True when the top-level message has a ``uint64 step`` field (a plant step)."""
    root = definition.split("\n" + "=" * 80 + "\n", maxsplit=1)[0]
    return any(line.split("#", 1)[0].split() == ["uint64", "step"] for line in root.splitlines())


def wall_offset_s(log_ns: int, first_log_ns: int, rate: float) -> float:
    """When (s after the start) a message logged at ``log_ns`` goes out at ``rate`` (> 0)."""
    return (log_ns - first_log_ns) / rate * 1e-9


class StepPacer:
    """The lock-step plant's pacing rule for a replay: step k goes out once every consumer heard from on
    /plant/progress has reported a step >= k - ``window``. Consumers are added by their first report."""

    def __init__(self, window: int, expect: Iterable[str] = (), first_step: int = 0) -> None:
        """``expect``: consumers waited for from the first message, as if they had reported ``first_step``
        (a consumer that has not taken anything in yet has nothing to say)."""
        if window < 1:
            raise ValueError(f"pacing window must be >= 1 step, got {window}")
        self.window = window
        self.reported: dict[str, int] = dict.fromkeys(expect, first_step)

    def report(self, consumer: str, step: int) -> None:
        self.reported[consumer] = max(step, self.reported.get(consumer, step))

    def withdraw(self, consumer: str) -> None:
        self.reported.pop(consumer, None)

    def may_publish(self, step: int) -> bool:
        return not self.reported or step - min(self.reported.values()) <= self.window

"""recorder_node: records topics of the graph, as the CDR bytes that came, to a rosbag2 MCAP bag.

Parameters (all read-only, declared with their ranges):

* ``bag_dir`` (string): the bag directory to write (must not exist or be empty); "" = do not record.
* ``compression`` (zstd | lz4 | none): MCAP chunk compression.
* ``topics`` (string array): topics to record; empty = every topic of the graph except hidden ones,
  /rosout and /parameter_events (list those to record them). Topics are discovered every
  ``discovery_period_s`` and subscribed to as soon as they have a publisher other than the recorder.
* ``queue_depth`` (int): keep-last depth of each subscription (at least the publisher's depth).
* ``chunk_size_bytes``, ``chunk_interval_s``: a chunk is closed (and synced when ``fsync``) when it holds
  that many bytes or spans that much log time; an idle recorder also closes its open chunk after
  ``chunk_interval_s``. After SIGKILL or power loss, everything up to the last complete chunk is readable
  (``micropos bag repair BAG``).
* ``sim_time`` (bool): store the simulated time (``/clock``, header stamps) of each message; its range lands in
  metadata.yaml's custom_data.
* ``node_settings`` (string): a JSON object, ``{node name: {parameter: value}}``, that the job started its nodes
  with; kept verbatim in custom_data as ``micropos_node_settings`` (a replay starts its nodes the same way).

What is written: one channel per topic with the publishers' offered QoS and type hash; each message's CDR
bytes as received, log time = receive time (the middleware's reception timestamp), publish time = the
sender's source timestamp, MCAP sequence = the publication sequence number (low 32 bits).

Speed: no executor runs the recorded subscriptions. A recording thread sweeps them back to back: it takes what
waits on each (``take_message``, the executor's own call, at most the subscription depth per sweep), counts,
dates and writes it, and sleeps ``POLL_S`` (2 ms) after a sweep that found nothing. ``max backlog`` in the
account is the most messages one sweep took. The executor thread only discovers topics,
serves parameters and reports. Messages wait in the middleware's history (``queue_depth`` per topic) while a
chunk is compressed or synced.

Losses: each DDS publisher numbers its messages; a gap in a publisher's numbers is a lost message. Losses are
reported on /diagnostics (ERROR, "recorder: messages lost") at most once a second, in the log at close, and in
metadata.yaml's custom_data (``micropos_recorder_lost_messages``, and per topic). What a publisher had sent
before the recorder's first message from it (published before the recorder matched it: start the run only once
the recorder is subscribed) is not a loss of the recorder's; it is stated in the log and in
``micropos_recorder_before_first_by_topic``.
Without publisher GIDs in the message info (older rclpy releases) only topics with one publisher can be checked;
the others are named in ``micropos_recorder_unchecked_topics``.

Stopping: SIGINT or SIGTERM shut the rclpy context down (micropos_common.lifecycle.run); ``close()`` then runs
on the main thread: it stops the recording thread after one last sweep (what the middleware received is
written) and finishes the bag (summary, footer, metadata.yaml).
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import sys
import threading
import time

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from micropos_bag import BagWriteError, BagWriter
from micropos_bag.metadata import parse_qos_profiles
from micropos_bag.recording import (
    NODE_SETTINGS_KEY,
    LossCounter,
    RecorderConfigError,
    SimTime,
    check_node_settings,
    check_topic_names,
    is_wanted,
    mcap_sequence,
    subscription_qos,
    summarize_counts,
)
from micropos_common.diagnostics import ERROR, Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_common.qos import keep_last
from micropos_common.raw_take import TakenByAThread, message_class, never_called, take_waiting

POLL_S = 0.002
"""After a sweep that found nothing the recording thread sleeps this long (s): at 1 kHz steps a sweep takes about
twenty messages; an idle sweep of 14 topics costs some 50 us, so idling costs about 2 % of a core."""


class _RecordingBag(BagWriter):
    """BagWriter whose metadata also carries the recorder's loss account (filled in just before close)."""

    extra_custom_data: dict[str, str]

    def metadata(self):
        meta = super().metadata()
        extra = getattr(self, "extra_custom_data", None)
        if extra:
            meta["custom_data"] = {**(meta["custom_data"] or {}), **extra}
        return meta


#: sweeps after the stop event, at most, while each still finds messages (each takes up to a topic's depth)
FINAL_SWEEPS = 100


class _Topic:
    """One recorded topic: its subscription and what the recording thread needs to know about it."""

    __slots__ = ("checked", "depth", "kind", "msg_type", "name", "single_publisher", "sub", "type_name")

    def __init__(self, name: str, type_name: str, msg_type, kind: str) -> None:
        self.name = name
        self.type_name = type_name
        self.msg_type = msg_type
        self.kind = kind  # "clock", "stamped" (starts with a std_msgs/Header) or "other"
        self.sub = None
        self.depth = 1
        self.single_publisher = True
        self.checked = True


def _kind(type_name: str, msg_type) -> str:
    if type_name == "rosgraph_msgs/msg/Clock":
        return "clock"
    fields = list(msg_type.get_fields_and_field_types().items())
    if fields and fields[0] == ("header", "std_msgs/Header"):
        return "stamped"
    return "other"


class RecorderNode(Node):

    # The recorded subscriptions are in a callback group that the SingleThreadedExecutor honours (it leaves them
    # out of its wait set); the EventsExecutor of these wheels also fails every callback that takes a message
    # info (SystemError, docs/TRANSPORT.md). micropos_common.lifecycle gives a node's EXECUTOR precedence.
    EXECUTOR = "single"
    def __init__(self):
        super().__init__("recorder")
        p = ParameterSet(self)
        self.bag_dir = p.string("bag_dir", "", "bag directory to write; empty = do not record", read_only=True)
        self.compression = p.choice("compression", "zstd", ("zstd", "lz4", "none"), "chunk compression",
                                    read_only=True)
        requested = p.topic_names(
            "topics", "topics to record; empty = every topic but hidden ones, /rosout and /parameter_events")
        self.queue_depth = p.int("queue_depth", 1000, 1, 1_000_000, "keep-last depth of each subscription",
                                 read_only=True)
        self.discovery_period_s = p.float("discovery_period_s", 0.5, 0.05, 60.0,
                                          "how often to look for new topics (s)", read_only=True)
        chunk_size = p.int("chunk_size_bytes", 1 << 20, 1024, 1 << 30, "uncompressed bytes per chunk",
                           read_only=True)
        self.chunk_interval_s = p.float("chunk_interval_s", 1.0, 0.001, 3600.0,
                                        "a chunk closes once it spans this much log time (s); also the idle flush",
                                        read_only=True)
        fsync = p.bool("fsync", True, "sync each chunk to disk", read_only=True)
        self.record_sim_time = p.bool("sim_time", True, "store the simulated time (/clock, header stamps)",
                                      read_only=True)
        node_settings = p.string("node_settings", "", "JSON object {node: {parameter: value}} the job started its "
                                 "nodes with, kept in the bag's custom_data; empty = none", read_only=True)
        try:
            self.requested = check_topic_names(requested)
        except RecorderConfigError as exc:
            raise StartupError(str(exc)) from exc
        self.diag = Diagnostics(self, "recorder")
        self.recorded: dict[str, _Topic] = {}
        self._sweep_list: list[_Topic] = []
        self._recorded_group = TakenByAThread()
        self.refused: set[str] = set()
        self.losses = LossCounter()
        self.max_backlog_seen = 0
        self.write_errors = 0
        self.last_write_error = ""
        self.take_errors = 0
        self.last_take_error = ""
        self.thread_error = ""
        self._reported_take_errors = 0
        self._reported_lost = 0
        self._reported_errors = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._closed = False
        self.bag: _RecordingBag | None = None
        if not self.bag_dir:
            self.get_logger().info("bag_dir is empty: not recording")
            return
        try:
            custom = {NODE_SETTINGS_KEY: check_node_settings(node_settings)} if node_settings else None
        except RecorderConfigError as exc:
            raise StartupError(str(exc)) from exc
        try:
            self.bag = _RecordingBag(self.bag_dir, compression=self.compression, chunk_size=chunk_size,
                                     chunk_interval_ns=round(self.chunk_interval_s * 1e9), fsync=fsync,
                                     custom_data=custom)
        except (BagWriteError, OSError) as exc:
            raise StartupError(f"bag_dir: {exc}") from exc
        self.sim = SimTime()
        try:
            self._thread = threading.Thread(target=self._record_loop, name="recording", daemon=True)
            self._thread.start()
            wall = Clock(clock_type=ClockType.STEADY_TIME)
            self.discovery_timer = self.create_timer(self.discovery_period_s, self.discover, clock=wall)
            self.report_timer = self.create_timer(1.0, self.report, clock=wall)
            self.discover()
        except BaseException:
            self.close()  # a finished (if empty) bag rather than a truncated one
            raise
        self.get_logger().info(f"recording to {self.bag.mcap_path} ({self.compression}); topics: "
                               + (", ".join(self.requested) if self.requested else "all"))

    # -- discovery (executor thread) -------------------------------------------------------------------
    def _other_publishers(self, topic: str) -> list:
        me = (self.get_name(), self.get_namespace())
        return [i for i in self.get_publishers_info_by_topic(topic) if (i.node_name, i.node_namespace) != me]

    def discover(self) -> None:
        """Subscribe to the wanted topics that have a publisher now; refresh who publishes what."""
        for name, types in self.get_topic_names_and_types():
            if name in self.recorded or name in self.refused or not is_wanted(name, self.requested):
                continue
            if not self._other_publishers(name):
                continue  # only subscribers so far, or only the recorder itself: nothing to record yet
            if len(types) != 1:
                self.refused.add(name)
                self.diag.reject("topic not recorded", f"{name} has {len(types)} types ({', '.join(types)})")
                continue
            self._subscribe(name, types[0])
        for topic in self.recorded.values():
            single = len(self._other_publishers(topic.name)) <= 1
            if single != topic.single_publisher:
                topic.single_publisher = single
                self.losses.forget(topic.name)

    def _subscribe(self, name: str, type_name: str) -> None:
        try:
            msg_type = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self.refused.add(name)
            self.diag.reject("topic not recorded", f"{name}: type {type_name} is not installed here ({exc})")
            return
        infos = self._other_publishers(name)
        offered = parse_qos_profiles([i.qos_profile for i in infos])
        type_hash = infos[0].topic_type_hash if infos else ""
        try:
            self.bag.add_topic(name, type_name, offered, type_hash)
        except BagWriteError as exc:
            self.refused.add(name)
            self.diag.reject("topic not recorded", str(exc))
            return
        q = subscription_qos(offered, self.queue_depth)
        qos = keep_last(q["depth"], q["reliability"], q["durability"])
        topic = _Topic(name, type_name, msg_type, _kind(type_name, msg_type))
        topic.single_publisher = len(infos) <= 1
        topic.depth = q["depth"]
        topic.sub = self.create_subscription(msg_type, name, never_called, qos, raw=True,
                                             callback_group=self._recorded_group)
        self.recorded[name] = topic
        self._sweep_list = list(self.recorded.values())
        self.get_logger().info(f"recording {name} [{type_name}] ({q['reliability']}, {q['durability']}, "
                               f"depth {q['depth']})")

    # -- recording (recording thread) -----------------------------------------------------------------
    def _record_loop(self) -> None:
        """The recording thread: sweeps until ``close()`` sets the stop event, then once more; a failure is kept
        (``thread_error``) for :meth:`report` and the close summary."""
        try:
            self._sweep_until_stopped()
        except Exception as exc:  # noqa: BLE001 - reported on /diagnostics and at close, never lost
            self.thread_error = f"{type(exc).__name__}: {exc}"

    def _sweep_until_stopped(self) -> None:
        """Take what waits on every recorded topic and write it, sweep after sweep; sleep ``POLL_S`` after a sweep
        that found nothing. After the stop event, sweeps until one finds nothing (at most ``FINAL_SWEEPS``): the
        backlog the middleware holds is written, however far behind the recording was (one sweep takes at most a
        topic's depth, and a recorder a second behind a 1 kHz stream lost its last messages: found by an
        identification run whose bag ended 155 steps early), while publishers that go on cannot keep it forever.
        When a sweep finds nothing and the open chunk is older than ``chunk_interval_s`` of wall time, the chunk is
        closed."""
        period = self.chunk_interval_s
        dirty = False
        last_flush = time.monotonic()
        while True:
            stopping = self._stop.is_set()
            taken = self._sweep()
            if stopping:
                for _ in range(FINAL_SWEEPS):
                    if not taken:
                        break
                    taken = self._sweep()
                return
            if taken:
                dirty = True
                self.max_backlog_seen = max(self.max_backlog_seen, taken)
                continue
            if dirty and time.monotonic() - last_flush >= period:
                self._flush()
                dirty, last_flush = False, time.monotonic()
            time.sleep(POLL_S)

    def _sweep(self) -> int:
        """Take and write what waits on each recorded topic (at most its subscription depth); the number taken."""
        count = 0
        for topic in self._sweep_list:
            batch = []
            try:
                batch = take_waiting(topic.sub, topic.msg_type, topic.depth)
            except Exception as exc:  # noqa: BLE001 - e.g. a handle destroyed at shutdown; counted and reported
                self.take_errors += 1
                self.last_take_error = f"{topic.name}: {type(exc).__name__}: {exc}"
            for data, info in batch:
                self._write(topic, data, info)
            count += len(batch)
        return count

    def _write(self, topic: _Topic, data: bytes, info: dict) -> None:
        """Count losses from the publication sequence numbers, date the message and write it to the bag."""
        losses = self.losses
        sim = self.sim if self.record_sim_time else None
        sequence = info.get("publication_sequence_number")
        if sequence is not None:
            gid = info.get("publisher_gid")
            if gid is not None:
                losses.observe(topic.name, gid["data"], sequence)
            elif topic.single_publisher:
                losses.observe(topic.name, topic.name, sequence)
            else:
                topic.checked = False
        else:
            topic.checked = False
        log_ns = info["received_timestamp"] or time.time_ns()
        pub_ns = info["source_timestamp"] or log_ns
        if sim is None:
            sim_ns = None
        elif topic.kind == "stamped":
            sim_ns = sim.of_stamped(data)
        elif topic.kind == "clock":
            sim_ns = sim.of_clock(data)
        else:
            sim_ns = sim.of_other(data)
        try:
            self.bag.write(topic.name, data, log_ns, pub_ns, sim_ns, sequence=mcap_sequence(sequence))
        except (BagWriteError, OSError) as exc:
            self.write_errors += 1
            self.last_write_error = f"{topic.name}: {exc}"

    def _flush(self) -> None:
        try:
            self.bag.flush()
        except (BagWriteError, OSError) as exc:
            self.write_errors += 1
            self.last_write_error = f"flush: {exc}"

    # -- reporting (executor thread, and close) --------------------------------------------------------
    def lost(self) -> dict[str, int]:
        """Messages lost so far, per topic (gaps in the publication sequence numbers)."""
        return dict(self.losses.lost)

    def loss_text(self) -> str:
        lost = self.lost()
        total = sum(lost.values())
        text = f"{total} messages lost"
        if total:
            text += " (" + ", ".join(f"{n} on {t}" for t, n in sorted(lost.items()) if n) + ")"
        return text

    def report(self) -> None:
        """Once a second: new losses or write errors go to /diagnostics (and the log, the first time)."""
        total = sum(self.lost().values())
        if total != self._reported_lost:
            self._reported_lost = total
            self.diag.reject("messages lost", f"{self.loss_text()}; max backlog {self.max_backlog_seen}", ERROR)
        if self.write_errors != self._reported_errors:
            self._reported_errors = self.write_errors
            self.diag.reject("write failed", f"{self.write_errors} writes failed; last: {self.last_write_error}",
                             ERROR)
        if self.take_errors != self._reported_take_errors:
            self._reported_take_errors = self.take_errors
            self.diag.reject("take failed", f"{self.take_errors} takes failed; last: {self.last_take_error}", ERROR)
        if self.thread_error:
            self.diag.fault("recording stopped", f"the recording thread failed: {self.thread_error}")

    def close(self) -> None:
        """Write the backlog, finish the bag and say what was recorded and what was lost (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self.bag is None:
            return
        self._stop.set()  # the recording thread drains the backlog (FINAL_SWEEPS), then ends
        if self._thread is not None:
            self._thread.join()
        lost = self.lost()
        unchecked = sorted(t.name for t in self.recorded.values() if not t.checked)
        self.bag.extra_custom_data = {
            "micropos_recorder_lost_messages": str(sum(lost.values())),
            "micropos_recorder_lost_by_topic": summarize_counts(lost),
            "micropos_recorder_unchecked_topics": ",".join(unchecked),
            "micropos_recorder_write_errors": str(self.write_errors),
            "micropos_recorder_before_first_by_topic": summarize_counts(self.losses.before_first),
        }
        self.bag.close()
        counts = self.bag.topic_counts()
        before = summarize_counts(self.losses.before_first)
        lines = [f"recorded {self.bag.message_count} messages on {len(counts)} topics to {self.bag.bag_dir}; "
                 f"{self.loss_text()}; max backlog {self.max_backlog_seen}; {self.write_errors} write errors"]
        if self.take_errors or self.thread_error:
            lines.append(f"{self.take_errors} takes failed (last: {self.last_take_error or '-'}); recording thread: "
                         f"{self.thread_error or 'ended normally'}")
        if unchecked:
            lines.append(f"losses not checked on {', '.join(unchecked)} (no publisher GID and several publishers)")
        if before:
            lines.append(f"published before the recorder's first message of a publisher (not recorded): {before}")
        # The context is shut down by now; print as well, so the account reaches the log whatever rclpy does.
        for line in lines:
            print(f"recorder: {line}", file=sys.stderr, flush=True)


def main(args=None) -> int:
    return run(RecorderNode, args, "recorder_node")


if __name__ == "__main__":
    sys.exit(main())

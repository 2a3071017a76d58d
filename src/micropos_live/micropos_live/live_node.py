"""live_node: serves the graph's topics to Foxglove over its WebSocket protocol, as a bag carries them.

Each topic of the graph (but hidden ones, /rosout and /parameter_events, unless listed in ``topics``) is a
channel of a foxglove-sdk WebSocket server (its Rust core does the serving): message encoding ``cdr``, schema
encoding ``ros2msg``, schema name ``pkg/msg/Type`` and schema text the complete message definition a rosbag2
MCAP file stores (:mod:`micropos_bag.schema`). The payload of each message is the CDR the publisher
sent, untouched, so Foxglove decodes it with no plugin; its log time is the middleware's reception time (ns).

Subscribe on demand: a channel is advertised as soon as its topic has a publisher, but the node subscribes to
the topic only while a client watches the channel (:mod:`micropos_live.watchers`), and unsubscribes when the
last one leaves. With no client connected the node has no ROS subscription and costs the graph nothing.

Speed: as in the recorder, no executor runs the served subscriptions: a serving thread takes what waits on
each (``take_message``, raw CDR) and hands it to the server (``Channel.log``, about 3 us); the executor thread
discovers topics and, woken by a guard condition the server's subscribe and unsubscribe callbacks trigger,
reconciles the subscriptions with what the clients watch. With no client the serving thread sleeps on an event
and the executor wakes only for discovery (every ``discovery_period_s``).
Two modes, by ``max_rate_hz``:

* sampled (``max_rate_hz`` > 0, default 50): each served subscription is best effort and keeps only its latest
  message (keep-last depth 1), and the thread takes one per topic every 1/``max_rate_hz`` s. The middleware drops
  the others in C++; Python touches 50 messages a second per topic, not the 1,000 of the loop's streams. A plot
  of the table or of the pick-up against the spindle angle (300 batches of 10 samples per revolution at 10 rpm)
  is what the eye needs.
* every message (``max_rate_hz`` 0): subscriptions ``queue_depth`` deep, swept back to back, every message
  served. With a client watching the 1 kHz streams this costs the graph a core's worth of takes
  (bench/live.py).

A client that reads slower than the messages come loses the oldest beyond ``client_backlog`` (the SDK's
per-client queue).

Parameters (read-only, declared with their ranges): ``host`` (default 127.0.0.1, this host only), ``port``
(8765; 0 = any free port), ``port_file`` (if set, the port actually bound is written there once serving),
``topics``, ``queue_depth``, ``discovery_period_s``, ``max_rate_hz``,
``client_backlog``. A port that cannot be bound is refused at start-up (exit 2, the reason).
"""

from __future__ import annotations

from micropos_common.lifeline import watch_from_start

watch_from_start()  # first: the job's lifeline is watched while the rest of the node imports

import os
import sys
import threading
import time
from pathlib import Path

import foxglove
from foxglove.websocket import ServerListener
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile

from micropos_bag.metadata import parse_qos_profiles
from micropos_bag.recording import RecorderConfigError, check_topic_names, is_wanted, subscription_qos
from micropos_bag.schema import MessageDefinitionError, MessageDefinitionSource
from micropos_common.diagnostics import Diagnostics
from micropos_common.lifecycle import StartupError, run
from micropos_common.parameters import ParameterSet
from micropos_common.qos import keep_last
from micropos_common.raw_take import TakenByAThread, message_class, never_called, take_waiting
from micropos_live.watchers import Watchers

IDLE_S = 0.002
"""The serving thread sleeps this long (s) after a sweep that found nothing."""


class _Listener(ServerListener):
    """foxglove-sdk's callbacks (on the server's thread): who watches which channel."""

    def __init__(self, watchers: Watchers, changed) -> None:
        self.watchers, self.changed = watchers, changed

    def on_subscribe(self, client, channel) -> None:
        self.watchers.subscribe(client.id, channel.topic)
        self.changed()

    def on_unsubscribe(self, client, channel) -> None:
        self.watchers.unsubscribe(client.id, channel.topic)
        self.changed()


class _Served:
    """One advertised topic: its channel, its message class and, while watched, its subscription."""

    __slots__ = ("channel", "depth", "msg_type", "name", "qos", "sub", "type_name")

    def __init__(self, name: str, type_name: str, msg_type, channel, qos: QoSProfile) -> None:
        self.name, self.type_name, self.msg_type, self.channel, self.qos = name, type_name, msg_type, channel, qos
        self.depth = qos.depth
        self.sub = None


class LiveNode(Node):

    # The served subscriptions are in a group the SingleThreadedExecutor leaves out of its wait set (as the
    # recorder's); the EventsExecutor would not honour it.
    EXECUTOR = "single"

    def __init__(self):
        super().__init__("live")
        p = ParameterSet(self)
        host = p.string("host", "127.0.0.1", "address the WebSocket server binds to (0.0.0.0: every interface)",
                        read_only=True)
        port = p.int("port", 8765, 0, 65535, "TCP port of the WebSocket server; 0 = any free port", read_only=True)
        port_file = p.string("port_file", "", "file to write the bound port to once serving; empty = none",
                             read_only=True)
        requested = p.topic_names(
            "topics", "topics to serve; empty = every topic but hidden ones, /rosout and /parameter_events")
        self.queue_depth = p.int("queue_depth", 1000, 1, 100_000, "keep-last depth of each served subscription",
                                 read_only=True)
        discovery_s = p.float("discovery_period_s", 0.5, 0.05, 60.0, "how often to look for new topics (s)",
                              read_only=True)
        max_rate = p.float("max_rate_hz", 50.0, 0.0, 1e4,
                           "sampled: the latest message of each channel this many times a second; 0 = every message",
                           read_only=True)
        backlog = p.int("client_backlog", 4096, 16, 1_000_000, "messages queued per client before the oldest go",
                        read_only=True)
        try:
            self.requested = check_topic_names(requested)
        except RecorderConfigError as exc:
            raise StartupError(str(exc)) from exc
        self.sample_period_s = 1.0 / max_rate if max_rate > 0 else 0.0
        self.diag = Diagnostics(self, "live")
        self.watchers = Watchers()
        self.definitions = MessageDefinitionSource()
        self.served: dict[str, _Served] = {}
        self.refused: set[str] = set()
        self._group = TakenByAThread()
        self._sweep_list: list[_Served] = []
        self._sweep_lock = threading.Lock()     # held by the serving thread through a sweep
        self._has_work = threading.Event()      # set while a subscription is served
        self._seen_generation = -1
        self.take_errors = 0
        self.last_take_error = ""
        self._stop = threading.Event()
        self.fox_context = foxglove.Context()
        self._wake = self.create_guard_condition(self.reconcile)
        try:
            self.server = foxglove.start_server(
                name="micropos", host=host, port=port, context=self.fox_context,
                server_listener=_Listener(self.watchers, self._wake.trigger), capabilities=[],
                message_backlog_size=backlog)
        except Exception as exc:  # noqa: BLE001 - the SDK's error names the cause (address in use, bad host)
            raise StartupError(f"cannot serve the live view on {host}:{port}: {exc}") from exc
        self.port = self.server.port
        self.url = f"ws://{host}:{self.port}"
        self._thread = threading.Thread(target=self._serve_loop, name="serving", daemon=True)
        self._thread.start()
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(discovery_s, self.discover, clock=wall)
        self.discover()
        if port_file:
            _write_atomically(Path(port_file), f"{self.port}\n")
        self.get_logger().info(f"live view on {self.url} (Foxglove: open a connection to it)")

    # -- executor thread -------------------------------------------------------------------------------
    def discover(self) -> None:
        """Advertise a channel for each wanted topic that has a publisher other than this node."""
        me = (self.get_name(), self.get_namespace())
        for name, types in self.get_topic_names_and_types():
            if name in self.served or name in self.refused or not is_wanted(name, self.requested):
                continue
            infos = [i for i in self.get_publishers_info_by_topic(name) if (i.node_name, i.node_namespace) != me]
            if not infos:
                continue
            if len(types) != 1:
                self.refused.add(name)
                self.diag.reject("topic not served", f"{name} has {len(types)} types ({', '.join(types)})")
                continue
            self._advertise(name, types[0], infos)

    def _advertise(self, name: str, type_name: str, infos) -> None:
        try:
            msg_type = message_class(type_name)
            text = self.definitions.definition(type_name)
        except (ImportError, AttributeError, ValueError, MessageDefinitionError) as exc:
            self.refused.add(name)
            self.diag.reject("topic not served", f"{name}: type {type_name} is not installed here ({exc})")
            return
        q = subscription_qos(parse_qos_profiles([i.qos_profile for i in infos]), self.queue_depth)
        # sampled: only the latest message is kept (the publishers' depth does not matter to a view), and the reader
        # is best effort: a reliable one makes every publisher track and acknowledge each 1 kHz message for it
        sampled = bool(self.sample_period_s)
        qos = keep_last(1 if sampled else q["depth"], "best_effort" if sampled else q["reliability"],
                        q["durability"])
        schema = foxglove.Schema(name=type_name, encoding="ros2msg", data=text.encode("utf-8"))
        channel = foxglove.Channel(name, schema=schema, message_encoding="cdr", context=self.fox_context)
        self.served[name] = _Served(name, type_name, msg_type, channel, qos)
        self._seen_generation = -1  # a client may already watch it (a channel of a topic that came back)
        self.reconcile()

    def reconcile(self) -> None:
        """Subscribe to the topics a client watches, unsubscribe from the others (between two sweeps of the
        serving thread: a subscription is never destroyed under it)."""
        generation = self.watchers.generation
        if generation == self._seen_generation:
            return
        self._seen_generation = generation
        wanted = self.watchers.wanted()
        changed = False
        for topic in self.served.values():
            if topic.name in wanted and topic.sub is None:
                topic.sub = self.create_subscription(topic.msg_type, topic.name, never_called, topic.qos, raw=True,
                                                     callback_group=self._group)
                changed = True
            elif topic.name not in wanted and topic.sub is not None:
                with self._sweep_lock:
                    self._sweep_list = [t for t in self._sweep_list if t is not topic]
                    self.destroy_subscription(topic.sub)
                    topic.sub = None
                changed = True
        if changed:
            with self._sweep_lock:
                self._sweep_list = [t for t in self.served.values() if t.sub is not None]
            if self._sweep_list:
                self._has_work.set()
            else:
                self._has_work.clear()
            self.get_logger().info("serving " + (", ".join(t.name for t in self._sweep_list) or "nothing"))

    # -- serving thread --------------------------------------------------------------------------------
    def _serve_loop(self) -> None:
        period = self.sample_period_s
        next_t = time.monotonic()
        while not self._stop.is_set():
            if not self._has_work.is_set():
                self._has_work.wait(0.5)        # no client watches anything: no wake-ups but this one
                next_t = time.monotonic()
                continue
            if period:
                next_t += period
                self._sweep()
                time.sleep(max(0.0, next_t - time.monotonic()))
                next_t = max(next_t, time.monotonic() - period)  # after a stall, no burst to catch up
            elif not self._sweep():
                time.sleep(IDLE_S)

    def _sweep(self) -> int:
        """Take what waits on each served subscription (at most its depth) and hand it to the server."""
        with self._sweep_lock:
            return self._sweep_locked()

    def _sweep_locked(self) -> int:
        count = 0
        for topic in self._sweep_list:
            sub = topic.sub
            if sub is None:
                continue
            try:
                for data, info in take_waiting(sub, topic.msg_type, topic.depth):
                    count += 1
                    topic.channel.log(data, log_time=info["received_timestamp"] or time.time_ns())
            except Exception as exc:  # noqa: BLE001 - a handle destroyed at shutdown; counted, said at close
                self.take_errors += 1
                self.last_take_error = f"{topic.name}: {type(exc).__name__}: {exc}"
        return count

    def close(self) -> None:
        """Stop serving: the thread ends, the server closes its connections."""
        self._stop.set()
        self._has_work.set()
        self._thread.join(timeout=2.0)
        self.server.stop()
        if self.take_errors:
            print(f"live: {self.take_errors} takes failed; last: {self.last_take_error}", file=sys.stderr,
                  flush=True)


def _write_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def main(args=None) -> int:
    return run(LiveNode, args, "live_node")


if __name__ == "__main__":
    sys.exit(main())

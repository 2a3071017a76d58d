"""Which topics the Foxglove clients of the live view watch: the bookkeeping behind subscribe-on-demand.

The live node advertises a channel for every topic of the graph, but takes a topic's messages from the graph
only while at least one client is subscribed to its channel: with no client watching, the node has no ROS
subscription at all, and the graph sends it nothing (DDS delivers only to matched readers).

    watched(topic) = { client ids c : c subscribed to the channel of topic and has not unsubscribed }
    wanted         = { topic : |watched(topic)| > 0 }

The server's thread calls :meth:`Watchers.subscribe` and :meth:`Watchers.unsubscribe` (foxglove-sdk's
``ServerListener`` callbacks, one pair per client and channel, including the unsubscribes of a client that
disconnects); the node's executor thread reads :meth:`Watchers.wanted` and reconciles its ROS subscriptions
with it. A lock makes each call atomic. Pure: no rclpy, no foxglove.
"""

from __future__ import annotations

import threading


class Watchers:
    """The clients subscribed to each topic's channel (client ids are the server's integers)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_topic: dict[str, set[int]] = {}
        self._generation = 0

    def subscribe(self, client_id: int, topic: str) -> None:
        """Client ``client_id`` subscribed to the channel of ``topic`` (a repeat changes nothing)."""
        with self._lock:
            clients = self._by_topic.setdefault(topic, set())
            if client_id not in clients:
                clients.add(client_id)
                self._generation += 1

    def unsubscribe(self, client_id: int, topic: str) -> None:
        """Client ``client_id`` left the channel of ``topic`` (unknown pairs are ignored)."""
        with self._lock:
            clients = self._by_topic.get(topic)
            if clients is None or client_id not in clients:
                return
            clients.discard(client_id)
            if not clients:
                del self._by_topic[topic]
            self._generation += 1

    def wanted(self) -> frozenset[str]:
        """The topics at least one client watches now."""
        with self._lock:
            return frozenset(self._by_topic)

    def clients(self, topic: str) -> int:
        """How many clients watch ``topic``."""
        with self._lock:
            return len(self._by_topic.get(topic, ()))

    @property
    def generation(self) -> int:
        """A counter that changes whenever :meth:`wanted` may have: the node reconciles only then."""
        return self._generation

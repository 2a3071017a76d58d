"""A client of the Foxglove WebSocket protocol, for the tests and the benchmark: connect, subscribe, receive.

It speaks the protocol as the Foxglove app does, from the specification (github.com/foxglove/ws-protocol,
docs/spec.md), not through the server's library: the subprotocol is negotiated in the WebSocket handshake
(``foxglove.sdk.v1``, the one foxglove-sdk 0.30 servers accept); the server's first text frames are
``serverInfo`` and ``advertise`` (JSON: a list of channels, each ``{id, topic, encoding, schemaName, schema,
schemaEncoding}``); the client sends ``{"op": "subscribe", "subscriptions": [{"id": S, "channelId": C}]}``; each
message then comes as a binary frame:

    byte 0: opcode 0x01 (message data) | bytes 1-4: subscription id S (uint32, little-endian)
    bytes 5-12: log time (uint64 ns, little-endian) | bytes 13-: the payload (here CDR)

Pure: websocket-client, no rclpy, no foxglove.
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 0x01
_HEADER = struct.Struct("<BIQ")


class ProtocolError(RuntimeError):
    """The server said something the protocol does not allow, or did not say what it must."""


@dataclass(frozen=True)
class Channel:
    """One advertised channel."""

    id: int
    topic: str
    encoding: str
    schema_name: str
    schema: str
    schema_encoding: str


@dataclass(frozen=True)
class Message:
    """One message frame: the channel it came on, its log time (ns) and its payload."""

    channel: Channel
    log_time_ns: int
    payload: bytes


class FoxgloveClient:
    """A connection to a Foxglove WebSocket server (``ws://host:port``)."""

    def __init__(self, url: str, timeout_s: float = 5.0) -> None:
        import websocket

        self._ws = websocket.create_connection(url, subprotocols=[SUBPROTOCOL], timeout=timeout_s)
        self._timeout_error = websocket.WebSocketTimeoutException
        self._closed_error = websocket.WebSocketConnectionClosedException
        self.subprotocol = self._ws.getsubprotocol()
        if self.subprotocol != SUBPROTOCOL:
            raise ProtocolError(f"the server chose subprotocol {self.subprotocol!r}, not {SUBPROTOCOL!r}")
        self.server_info: dict | None = None
        self.channels: dict[int, Channel] = {}
        self.statuses: list[dict] = []
        self._subscriptions: dict[int, int] = {}   # subscription id -> channel id
        self._next_id = 1
        self.closed = False

    def poll(self, timeout_s: float) -> Message | None:
        """Read one frame (waiting at most ``timeout_s``): a message is returned, a control op is applied."""
        self._ws.settimeout(timeout_s)
        try:
            frame = self._ws.recv()
        except self._timeout_error:
            return None
        except (self._closed_error, OSError):
            frame = None
        if not frame:  # websocket-client's answer to a close frame, or the connection went
            self.closed = True
            return None
        if isinstance(frame, bytes):
            return self._message(frame)
        op = json.loads(frame)
        kind = op.get("op")
        if kind == "serverInfo":
            self.server_info = op
        elif kind == "advertise":
            for c in op["channels"]:
                self.channels[c["id"]] = Channel(c["id"], c["topic"], c["encoding"], c["schemaName"], c["schema"],
                                                 c.get("schemaEncoding", ""))
        elif kind == "unadvertise":
            for cid in op["channelIds"]:
                self.channels.pop(cid, None)
        elif kind == "status":
            self.statuses.append(op)
        return None

    def _message(self, frame: bytes) -> Message:
        if len(frame) < _HEADER.size or frame[0] != MESSAGE_DATA:
            raise ProtocolError(f"unexpected binary frame (opcode {frame[:1].hex() or 'none'}, {len(frame)} bytes)")
        _, sub_id, log_time = _HEADER.unpack_from(frame)
        channel_id = self._subscriptions.get(sub_id)
        if channel_id is None:
            raise ProtocolError(f"a message for subscription {sub_id}, which this client never made")
        return Message(self.channels[channel_id], log_time, frame[_HEADER.size:])

    def wait_for(self, predicate, timeout_s: float, on_message=None) -> bool:
        """Read frames until ``predicate()`` holds (True) or ``timeout_s`` passes (False); messages read on the
        way go to ``on_message``."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if self.closed:
                return False
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            msg = self.poll(min(left, 0.2))
            if msg is not None and on_message is not None:
                on_message(msg)
        return True

    def channel(self, topic: str) -> Channel | None:
        return next((c for c in self.channels.values() if c.topic == topic), None)

    def subscribe(self, channels) -> list[int]:
        """Subscribe to each channel; the subscription ids."""
        subs = []
        for c in channels:
            sub_id, self._next_id = self._next_id, self._next_id + 1
            self._subscriptions[sub_id] = c.id
            subs.append({"id": sub_id, "channelId": c.id})
        self._ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        return [s["id"] for s in subs]

    def unsubscribe(self, sub_ids) -> None:
        self._ws.send(json.dumps({"op": "unsubscribe", "subscriptionIds": list(sub_ids)}))
        for s in sub_ids:
            self._subscriptions.pop(s, None)

    def close(self) -> None:
        self._ws.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

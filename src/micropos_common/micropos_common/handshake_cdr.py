"""The lock-step handshake's two messages as CDR bytes, packed and unpacked with ``struct``. Pure: no rclpy import.

Every step the plant sends two ``micropos_msgs/AxisFeedback`` and takes two ``micropos_msgs/AxisCommand``; each
controller takes one and sends one. rclpy turns a message object into CDR (and back) field by field through its C
type support, and that conversion is most of what a message costs on this machine. Measured (20 000 messages, one
reader in another process, EventsExecutor, reliable, depth 1000): ``publish(AxisFeedback)`` 65-67 us of CPU
against 23-27 us for ``publish(bytes)`` of the same message; ``serialize_message`` then ``publish(bytes)`` 65-73 us
(so rclpy's serialisation is the cost, not the write); a typed take 63-78 us against 38-47 us for a raw one. The
nodes on the handshake therefore publish and take its two types as bytes, with this module's codecs, about 1 us
each. On the wire nothing changes: the bytes are the CDR rclpy writes (a typed reader, the recorder, a bag reader
or another ROS 2 tool sees the same messages), except that padding bytes, which rclpy leaves as whatever the
buffer held, are written as zeros.

The layout is plain CDR (XCDR1), little endian, as Fast DDS writes ROS 2 messages: a 4-byte encapsulation header
``00 01 00 00`` (CDR_LE, options 0), then the fields in order, each aligned to its own size counted from the end
of the header:

==========  =============================  ===============================  ==================================
offset      AxisFeedback                   AxisCommand                      type
==========  =============================  ===============================  ==================================
0           header.stamp.sec               header.stamp.sec                 int32
4           header.stamp.nanosec           header.stamp.nanosec             uint32
8           len(frame_id) + 1 = n          len(frame_id) + 1 = n            uint32
12          frame_id, then a NUL           frame_id, then a NUL             n bytes (UTF-8)
a = 12 + n, rounded up to a multiple of 8
a           step                           step                             uint64
a + 8       position (m)                   voltage (V)                      float64
a + 16      sensor                         (end)                            uint8
a + 17      at_lower_stop                                                   bool
a + 18      at_upper_stop                                                   bool
==========  =============================  ===============================  ==================================

(offsets count from the end of the encapsulation header; a frame_id of one letter puts ``step`` at 16 and gives 39
bytes of feedback and 36 of command.) :func:`decode_feedback` and :func:`decode_command` read that layout and raise
:class:`CdrError` where it is not there: another encapsulation (big endian, XCDR2, options set), a buffer too short,
a string length of 0 or over 256, a string without its NUL or not UTF-8. Like rclpy they ignore bytes after the last
field and what the padding holds, and read any non-zero bool byte as True; unlike rclpy they keep a NUL inside
frame_id (rclpy cuts there; no node reads frame_id). What they refuse and rclpy reads (a length of 0, a long or
non-UTF-8 frame_id) goes to the fallback, which reads it. :func:`read` then falls back on a slower reader the node
passes (rclpy's own deserialisation, :func:`feedback_of` / :func:`command_of`), so that a writer with another
encapsulation is still understood, and a node rejects on /diagnostics what neither can read.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

CDR_LE = b"\x00\x01\x00\x00"
"""The encapsulation header of plain little-endian CDR with no options, as Fast DDS writes it."""

_STAMP_AND_LENGTH = struct.Struct("<iII")      # sec, nanosec, len(frame_id) + 1
_FEEDBACK_TAIL = struct.Struct("<QdB??")      # step, position, sensor, at_lower_stop, at_upper_stop
_COMMAND_TAIL = struct.Struct("<Qd")          # step, voltage
_HEADER = len(CDR_LE)
_MAX_FRAME_ID = 256                           # a longer frame_id is not an axis name: refused


class CdrError(ValueError):
    """The bytes are not this module's CDR of the type asked for (the message says what is wrong)."""


class Feedback(NamedTuple):
    """One ``AxisFeedback`` as read from its CDR: the fields the nodes use, flat (module docstring's table)."""

    sec: int
    nanosec: int
    frame_id: str
    step: int
    position: float
    sensor: int
    at_lower_stop: bool
    at_upper_stop: bool


class Command(NamedTuple):
    """One ``AxisCommand`` as read from its CDR."""

    sec: int
    nanosec: int
    frame_id: str
    step: int
    voltage: float


class _Writer:
    """The packer of one message type for a fixed frame_id: the header and the string are laid out once."""

    def __init__(self, frame_id: str, tail: struct.Struct):
        text = frame_id.encode("utf-8") + b"\x00"
        if len(text) > _MAX_FRAME_ID:
            raise CdrError(f"frame_id of {len(text) - 1} bytes: at most {_MAX_FRAME_ID - 1}")
        pad = -(12 + len(text)) % 8
        self._struct = struct.Struct(f"<4siII{len(text)}s{pad}x{tail.format[1:]}")
        self._text = text


class FeedbackWriter(_Writer):
    """``AxisFeedback`` CDR for one axis (its frame_id): ``pack(sec, nanosec, step, position, sensor, lower,
    upper) -> bytes``."""

    def __init__(self, frame_id: str):
        super().__init__(frame_id, _FEEDBACK_TAIL)

    def pack(self, sec: int, nanosec: int, step: int, position: float, sensor: int, at_lower_stop: bool,
             at_upper_stop: bool) -> bytes:
        return self._struct.pack(CDR_LE, sec, nanosec, len(self._text), self._text, step, position, sensor,
                                 at_lower_stop, at_upper_stop)


class CommandWriter(_Writer):
    """``AxisCommand`` CDR for one axis (its frame_id): ``pack(sec, nanosec, step, voltage) -> bytes``."""

    def __init__(self, frame_id: str):
        super().__init__(frame_id, _COMMAND_TAIL)

    def pack(self, sec: int, nanosec: int, step: int, voltage: float) -> bytes:
        return self._struct.pack(CDR_LE, sec, nanosec, len(self._text), self._text, step, voltage)


def _read_header(data: bytes, tail: struct.Struct, kind: str) -> tuple[int, int, str, int]:
    """(sec, nanosec, frame_id, offset of the tail) of a message's CDR, or CdrError."""
    if len(data) < _HEADER + 12:
        raise CdrError(f"{kind}: {len(data)} bytes is too short for CDR of this type")
    if data[:_HEADER] != CDR_LE:
        raise CdrError(f"{kind}: encapsulation {data[:_HEADER].hex(' ')} is not plain little-endian CDR "
                       f"({CDR_LE.hex(' ')})")
    sec, nanosec, n = _STAMP_AND_LENGTH.unpack_from(data, _HEADER)
    if not 1 <= n <= _MAX_FRAME_ID:
        raise CdrError(f"{kind}: frame_id length field {n} is out of 1..{_MAX_FRAME_ID}")
    start = _HEADER + 12
    tail_at = _HEADER + 12 + n + (-(12 + n) % 8)
    if len(data) < tail_at + tail.size:
        raise CdrError(f"{kind}: {len(data)} bytes, {tail_at + tail.size} needed for a frame_id of {n - 1} bytes")
    if data[start + n - 1] != 0:
        raise CdrError(f"{kind}: frame_id is not NUL-terminated")
    try:
        frame_id = data[start:start + n - 1].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CdrError(f"{kind}: frame_id is not UTF-8 ({exc.reason})") from None
    return sec, nanosec, frame_id, tail_at


def decode_feedback(data: bytes) -> Feedback:
    """``AxisFeedback`` CDR -> :class:`Feedback`; CdrError if it is not this module's layout."""
    sec, nanosec, frame_id, at = _read_header(data, _FEEDBACK_TAIL, "AxisFeedback")
    return Feedback(sec, nanosec, frame_id, *_FEEDBACK_TAIL.unpack_from(data, at))


def decode_command(data: bytes) -> Command:
    """``AxisCommand`` CDR -> :class:`Command`; CdrError if it is not this module's layout."""
    sec, nanosec, frame_id, at = _read_header(data, _COMMAND_TAIL, "AxisCommand")
    return Command(sec, nanosec, frame_id, *_COMMAND_TAIL.unpack_from(data, at))


def feedback_of(msg) -> Feedback:
    """An ``AxisFeedback`` message object (rclpy's) -> :class:`Feedback`."""
    stamp = msg.header.stamp
    return Feedback(stamp.sec, stamp.nanosec, msg.header.frame_id, msg.step, msg.position, msg.sensor,
                    msg.at_lower_stop, msg.at_upper_stop)


def command_of(msg) -> Command:
    """An ``AxisCommand`` message object (rclpy's) -> :class:`Command`."""
    stamp = msg.header.stamp
    return Command(stamp.sec, stamp.nanosec, msg.header.frame_id, msg.step, msg.voltage)


def read(data: bytes, decode, slow_read):
    """``decode(data)`` (:func:`decode_feedback`, :func:`decode_command`); where the bytes are not this module's
    layout, ``slow_read(data)`` (a node passes rclpy's deserialisation followed by :func:`feedback_of` or
    :func:`command_of`). CdrError naming both failures when neither can read them."""
    try:
        return decode(data)
    except CdrError as fast:
        try:
            return slow_read(data)
        except Exception as slow:  # noqa: BLE001 - whatever rclpy raises for bytes it cannot read
            raise CdrError(f"{fast}; rclpy cannot read it either ({type(slow).__name__}: {slow})") from None

"""micropos_common.handshake_cdr: the handshake's CDR, against rclpy (the library it stands in for) and rosbags (an
independent CDR implementation), for the values put in, the bytes themselves and bytes that are not such CDR."""

from __future__ import annotations

import math
import random

import pytest
from conftest import TOP, requires_ros

from micropos_common import handshake_cdr as cdr

pytestmark = requires_ros

FRAME_IDS = ("", "x", "y", "ab", "abc", "table_x", "0123456", "01234567", "012345678", "axe-é", "a" * 40)


def _store():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for name in ("AxisFeedback", "AxisCommand"):
        text = (TOP / "src" / "micropos_msgs" / "msg" / f"{name}.msg").read_text()
        store.register(get_types_from_msg(text, f"micropos_msgs/msg/{name}"))
    return store


def _values(rng: random.Random, kind: str) -> dict:
    edge = rng.random() < 0.3
    v = {"sec": rng.choice((-2**31, 2**31 - 1, 0)) if edge else rng.randint(-2**31, 2**31 - 1),
         "nanosec": rng.choice((0, 2**32 - 1)) if edge else rng.randint(0, 999_999_999),
         "frame_id": rng.choice(FRAME_IDS),
         "step": rng.choice((0, 2**64 - 1)) if edge else rng.randint(0, 2**40)}
    number = rng.choice((0.0, -0.0, 5e-324, -1.7976931348623157e308, math.inf)) if edge else rng.uniform(-3, 3)
    if kind == "feedback":
        v.update(position=number, sensor=rng.randint(0, 255), at_lower_stop=rng.random() < 0.5,
                 at_upper_stop=rng.random() < 0.5)
    else:
        v.update(voltage=number)
    return v


def _pack(kind: str, v: dict) -> bytes:
    if kind == "feedback":
        return cdr.FeedbackWriter(v["frame_id"]).pack(v["sec"], v["nanosec"], v["step"], v["position"], v["sensor"],
                                                      v["at_lower_stop"], v["at_upper_stop"])
    return cdr.CommandWriter(v["frame_id"]).pack(v["sec"], v["nanosec"], v["step"], v["voltage"])


def _fields_of_rclpy(kind: str, msg) -> dict:
    out = {"sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec, "frame_id": msg.header.frame_id,
           "step": msg.step}
    if kind == "feedback":
        out.update(position=msg.position, sensor=msg.sensor, at_lower_stop=msg.at_lower_stop,
                   at_upper_stop=msg.at_upper_stop)
    else:
        out.update(voltage=msg.voltage)
    return out


def _rclpy_message(kind: str, v: dict):
    from micropos_msgs.msg import AxisCommand, AxisFeedback

    msg = AxisFeedback() if kind == "feedback" else AxisCommand()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = v["sec"], v["nanosec"], v["frame_id"]
    for name, value in v.items():
        if name not in ("sec", "nanosec", "frame_id"):
            setattr(msg, name, value)
    return msg


def _rosbags_message(store, kind: str, v: dict):
    Time = store.types["builtin_interfaces/msg/Time"]
    Header = store.types["std_msgs/msg/Header"]
    name = "micropos_msgs/msg/AxisFeedback" if kind == "feedback" else "micropos_msgs/msg/AxisCommand"
    rest = {k: v[k] for k in v if k not in ("sec", "nanosec", "frame_id")}
    return name, store.types[name](header=Header(stamp=Time(sec=v["sec"], nanosec=v["nanosec"]),
                                                 frame_id=v["frame_id"]), **rest)


def _type(kind: str):
    from micropos_msgs.msg import AxisCommand, AxisFeedback

    return AxisFeedback if kind == "feedback" else AxisCommand


@pytest.mark.parametrize("kind", ["feedback", "command"])
def test_the_bytes_written_are_rosbags_cdr_byte_for_byte_and_read_by_rclpy_as_the_values_put_in(kind):
    from rclpy.serialization import deserialize_message

    store, rng = _store(), random.Random(12)
    for _ in range(400):
        v = _values(rng, kind)
        data = _pack(kind, v)
        name, theirs = _rosbags_message(store, kind, v)
        assert data == bytes(store.serialize_cdr(theirs, name)), v     # padding as zeros, as rosbags writes it
        assert _fields_of_rclpy(kind, deserialize_message(data, _type(kind))) == v


@pytest.mark.parametrize("kind", ["feedback", "command"])
def test_what_rclpy_writes_reads_back_as_the_values_it_was_given(kind):
    from rclpy.serialization import serialize_message

    rng = random.Random(34)
    decode = cdr.decode_feedback if kind == "feedback" else cdr.decode_command
    for _ in range(400):
        v = _values(rng, kind)
        assert decode(serialize_message(_rclpy_message(kind, v)))._asdict() == v


@pytest.mark.parametrize("kind", ["feedback", "command"])
def test_big_endian_cdr_is_refused_by_the_fast_reader_and_read_by_the_fallback(kind):
    from rclpy.serialization import deserialize_message

    store, rng = _store(), random.Random(56)
    decode = cdr.decode_feedback if kind == "feedback" else cdr.decode_command
    of = cdr.feedback_of if kind == "feedback" else cdr.command_of
    for _ in range(50):
        v = _values(rng, kind)
        name, theirs = _rosbags_message(store, kind, v)
        data = bytes(store.serialize_cdr(theirs, name, little_endian=False))
        with pytest.raises(cdr.CdrError, match="not plain little-endian"):
            decode(data)
        assert cdr.read(data, decode, lambda b: of(deserialize_message(b, _type(kind))))._asdict() == v


@pytest.mark.parametrize("kind", ["feedback", "command"])
def test_bytes_that_are_not_such_cdr_raise_cdr_error_and_nothing_else(kind):
    decode = cdr.decode_feedback if kind == "feedback" else cdr.decode_command
    good = _pack(kind, _values(random.Random(1), kind) | {"frame_id": "x"})
    bad = [good[:n] for n in range(len(good))]                         # every truncation
    bad += [b"\x00\x00\x00\x00" + good[4:], b"\x00\x07\x00\x00" + good[4:]]   # CDR_BE, XCDR2
    for n in (0, 10_000, 2**32 - 1):                                     # impossible string lengths
        bad.append(good[:12] + n.to_bytes(4, "little") + good[16:])
    bad.append(good[:17] + b"!" + good[18:])                            # "x" not NUL-terminated
    bad.append(good[:12] + (2).to_bytes(4, "little") + b"\xff\x00" + good[18:])   # not UTF-8
    for data in bad:
        with pytest.raises(cdr.CdrError):
            decode(data)
    rng = random.Random(78)
    for _ in range(3000):                                               # and noise never gets past CdrError
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(60)))
        try:
            decode(_maybe_prefixed(rng, data))
        except cdr.CdrError:
            pass


def _maybe_prefixed(rng: random.Random, data: bytes) -> bytes:
    """Half the noise starts with the right encapsulation, so it reaches the length and string checks."""
    return cdr.CDR_LE + data if rng.random() < 0.5 else data


def test_neither_reader_able_to_read_the_bytes_gives_one_cdr_error_naming_both():
    from rclpy.serialization import deserialize_message

    from micropos_msgs.msg import AxisFeedback

    with pytest.raises(cdr.CdrError, match="too short.*rclpy cannot read it either"):
        cdr.read(b"\x00\x01\x00", cdr.decode_feedback,
                 lambda b: cdr.feedback_of(deserialize_message(b, AxisFeedback)))


def test_a_frame_id_too_long_for_an_axis_name_is_refused_when_the_writer_is_made():
    with pytest.raises(cdr.CdrError, match="frame_id of 300 bytes"):
        cdr.FeedbackWriter("a" * 300)

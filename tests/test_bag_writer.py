"""BagWriter's bags read back by two independent implementations, message for message.

* rosbags (its own rosbag2 + MCAP reader): topics, types, definitions, QoS, type hashes, raw bytes, times;
* the ``mcap`` library (Foxglove's reader, CRCs checked) plus rclpy's CDR deserializer: every message equal
  to the object that was serialized, in file order, with publish time and sequence;
* metadata.yaml and the ``rosbag2`` metadata record agree with the file's own statistics.
"""

from __future__ import annotations

import json
import random
import sys
import tempfile
from pathlib import Path

import pytest
import yaml
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, String

from micropos_bag.metadata import normalize_qos_profile
from micropos_bag.schema import message_definition
from micropos_bag.writer import BagWriteError, BagWriter, UnknownTopicError

SHARE = Path(sys.prefix) / "share"
T0 = 1_700_000_000_000_000_000


def installed_hash(type_name: str) -> str:
    pkg, _, name = type_name.split("/")
    info = json.loads((SHARE / pkg / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in info["type_hashes"] if h["type_name"] == type_name)


TOPICS = {
    "/chatter": ("std_msgs/msg/String", String, QoSProfile(depth=10)),
    "/stamped": ("std_msgs/msg/Header", Header,
                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray,
                     QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)),
    "/clock": ("rosgraph_msgs/msg/Clock", Clock, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)),
}


def make_message(topic: str, i: int, rng: random.Random):
    if topic == "/chatter":
        return String(data="x" * rng.randint(0, 300) + f" #{i} é")
    stamp = Time(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)
    if topic == "/stamped":
        return Header(stamp=stamp, frame_id=rng.choice(["x", "y", "spindle"]))
    if topic == "/clock":
        return Clock(clock=stamp)
    statuses = [DiagnosticStatus(level=bytes([rng.randint(0, 3)]), name=f"node{k}", message="ok",
                                 hardware_id="sim", values=[KeyValue(key="k", value=str(rng.random()))])
                for k in range(rng.randint(0, 3))]
    return DiagnosticArray(header=Header(stamp=stamp, frame_id=""), status=statuses)


def record(bag_dir: Path, compression: str, n: int = 600, seed: int = 3, **kwargs):
    """Write a bag; returns the list of (topic, message object, cdr, log, publish, sim) in write order."""
    rng = random.Random(seed)
    written = []
    with BagWriter(bag_dir, compression=compression, chunk_size=4096, fsync=False, **kwargs) as writer:
        for topic, (type_name, _, qos) in TOPICS.items():
            writer.add_topic(topic, type_name, [qos], installed_hash(type_name))
        log = T0
        for i in range(n):
            topic = rng.choice(list(TOPICS))
            msg = make_message(topic, i, rng)
            cdr = serialize_message(msg)
            log += rng.randint(1, 2_000_000)
            arrival = log - rng.randint(0, 3_000_000) if rng.random() < 0.05 else log  # a few out of order
            publish = arrival - rng.randint(0, 500_000)
            sim = i * 1_000_000
            writer.write(topic, cdr, arrival, publish, sim)
            written.append((topic, msg, cdr, arrival, publish, sim))
    return written


@pytest.fixture(scope="module", params=["zstd", "lz4", "none"])
def bag(request, tmp_path_factory):
    bag_dir = tmp_path_factory.mktemp(f"bag_{request.param}") / "run"
    written = record(bag_dir, request.param)
    return bag_dir, written, request.param


def test_rosbags_reads_every_message(bag):
    bag_dir, written, _ = bag
    with RosbagsReader(bag_dir) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(TOPICS)
        for topic, (type_name, _, qos) in TOPICS.items():
            conn = conns[topic]
            assert conn.msgtype == type_name
            assert conn.msgdef.data == message_definition(type_name)
            assert conn.digest == installed_hash(type_name)
            assert conn.msgcount == sum(1 for w in written if w[0] == topic)
            (got_qos,) = conn.ext.offered_qos_profiles
            assert got_qos.depth == qos.depth
            assert got_qos.reliability.name == qos.reliability.name
            assert got_qos.durability.name == qos.durability.name
        got = sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())
    assert got == sorted((w[0], w[3], w[2]) for w in written)


def test_mcap_reader_and_rclpy_decode_every_message_in_order(bag):
    bag_dir, written, compression = bag
    with open(next(bag_dir.glob("*.mcap")), "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        for ch in summary.channels.values():
            assert ch.message_encoding == "cdr"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            expected = normalize_qos_profile(TOPICS[ch.topic][2])
            assert yaml.safe_load(ch.metadata["offered_qos_profiles"]) == [expected]
        assert {ci.compression for ci in summary.chunk_indexes} == {"" if compression == "none" else compression}
        assert len(summary.chunk_indexes) > 10
        seq = dict.fromkeys(TOPICS, 0)
        items = list(reader.iter_messages(log_time_order=False))
        assert len(items) == len(written)
        for (schema, channel, message), (topic, msg, cdr, log, publish, _) in zip(items, written, strict=True):
            assert channel.topic == topic and schema.name == TOPICS[topic][0]
            assert (message.log_time, message.publish_time, message.data) == (log, publish, cdr)
            assert message.sequence == seq[topic]
            seq[topic] += 1
            assert deserialize_message(message.data, TOPICS[topic][1]) == msg
        in_time = [m.log_time for _, _, m in reader.iter_messages(log_time_order=True)]
        assert in_time == sorted(w[3] for w in written)


def test_metadata_yaml_agrees_with_the_file(bag):
    bag_dir, written, _ = bag
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    mcap_path = bag_dir / meta["relative_file_paths"][0]
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary().statistics
        channels = reader.get_summary().channels
        (record_,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == stats.message_count == len(written)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time == min(w[3] for w in written)
    assert meta["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    by_topic = {ch.topic: stats.channel_message_counts.get(cid, 0) for cid, ch in channels.items()}
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert entry["message_count"] == by_topic[tm["name"]]
        assert tm["type"] == TOPICS[tm["name"]][0] and tm["serialization_format"] == "cdr"
        assert tm["offered_qos_profiles"] == [normalize_qos_profile(TOPICS[tm["name"]][2])]
        assert tm["type_description_hash"] == installed_hash(tm["type"])
    assert meta["files"][0]["path"] == mcap_path.name and meta["files"][0]["message_count"] == len(written)
    assert meta["custom_data"]["micropos_sim_time_end_ns"] == str(max(w[5] for w in written))
    assert meta["ros_distro"]
    assert yaml.safe_load(record_.metadata["serialized_metadata"]) == meta


def test_chunk_interval_bounds_what_a_crash_can_lose(tmp_path):
    with BagWriter(tmp_path / "b", chunk_interval_ns=5_000_000, fsync=False) as writer:
        writer.add_topic("/chatter", "std_msgs/msg/String", [], "")
        for i in range(40):
            writer.write("/chatter", serialize_message(String(data="a")), T0 + i * 1_000_000, T0)
    with open(next((tmp_path / "b").glob("*.mcap")), "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    # 40 messages 1 ms apart; a chunk closes with the message that makes it span 5 ms: 6 messages a chunk.
    assert len(chunks) == -(-40 // 6)
    assert all(c.message_end_time - c.message_start_time <= 5_000_000 for c in chunks)


def _good_writer(path):
    writer = BagWriter(path, fsync=False)
    writer.add_topic("/chatter", "std_msgs/msg/String", [], "")
    return writer


@pytest.mark.parametrize("args, what", [
    (("/nope", b"\x00\x01\x00\x00", T0, T0), "add_topic"),
    (("/chatter", "text", T0, T0), "CDR bytes"),
    (("/chatter", b"\x00\x01", T0, T0), "not CDR"),
    (("/chatter", b"\x01\x01\x00\x00", T0, T0), "not CDR"),
    (("/chatter", b"\x00\x01\x00\x00", -1, T0), "log_time_ns"),
    (("/chatter", b"\x00\x01\x00\x00", 1.5, T0), "log_time_ns"),
    (("/chatter", b"\x00\x01\x00\x00", float("nan"), T0), "log_time_ns"),
    (("/chatter", b"\x00\x01\x00\x00", T0, 2**64), "publish_time_ns"),
    (("/chatter", b"\x00\x01\x00\x00", T0, T0, "soon"), "sim_time_ns"),
    (("/chatter", b"\x00\x01\x00\x00", T0, True), "publish_time_ns"),
])
def test_bad_writes_are_refused_and_change_nothing(tmp_path, args, what):
    writer = _good_writer(tmp_path / "b")
    good = serialize_message(String(data="kept"))
    writer.write("/chatter", good, T0, T0)
    with pytest.raises(BagWriteError, match=what):
        writer.write(*args)
    assert writer.message_count == 1 and writer.topic_counts() == {"/chatter": 1}
    writer.write("/chatter", good, T0 + 1, T0 + 1)
    writer.close()
    with RosbagsReader(tmp_path / "b") as reader:
        assert [(t, bytes(r)) for _, t, r in reader.messages()] == [(T0, good), (T0 + 1, good)]


def test_unknown_topic_is_a_key_and_value_error(tmp_path):
    writer = _good_writer(tmp_path / "b")
    with pytest.raises(KeyError):
        writer.write("/other", b"\x00\x01\x00\x00", T0, T0)
    with pytest.raises(UnknownTopicError, match="/other"):
        writer.write("/other", b"\x00\x01\x00\x00", T0, T0)
    writer.close()


@pytest.mark.parametrize("args, what", [
    (("chatter", "std_msgs/msg/String"), "absolute ROS name"),
    (("/a b", "std_msgs/msg/String"), "absolute ROS name"),
    (("/t", "std_msgs/msg/NoSuch"), "no .msg file"),
    (("/t", "std_msgs"), "malformed"),
    (("/t", "std_msgs/msg/String", "- [broken"), "YAML"),
    (("/t", "std_msgs/msg/String", [{"history": "keep_last"}]), "depth"),
    (("/t", "std_msgs/msg/String", [], "RIHS01_xyz"), "type hash"),
])
def test_bad_topics_are_refused_and_register_nothing(tmp_path, args, what):
    writer = _good_writer(tmp_path / "b")
    with pytest.raises(BagWriteError, match=what):
        writer.add_topic(*args)
    writer.close()
    with RosbagsReader(tmp_path / "b") as reader:
        assert [c.topic for c in reader.connections] == ["/chatter"]


def test_same_topic_twice(tmp_path):
    writer = _good_writer(tmp_path / "b")
    assert writer.add_topic("/chatter", "std_msgs/String", [], "") == 1
    with pytest.raises(BagWriteError, match="already recorded"):
        writer.add_topic("/chatter", "std_msgs/msg/Header", [], "")
    writer.close()


def test_refuses_an_existing_bag_and_bad_options_without_creating_anything(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(BagWriteError, match="not empty"):
        BagWriter(tmp_path / "full")
    for kwargs, what in [({"compression": "gzip"}, "compression"), ({"chunk_size": 10}, "chunk_size"),
                         ({"chunk_interval_ns": 0}, "chunk_interval_ns"), ({"file_name": "x.txt"}, "file_name"),
                         ({"custom_data": {"a": 1}}, "custom_data")]:
        with pytest.raises(BagWriteError, match=what):
            BagWriter(tmp_path / "new", **kwargs)
        assert not (tmp_path / "new").exists()


def test_close_is_idempotent_and_final(tmp_path):
    writer = _good_writer(tmp_path / "b")
    writer.close()
    writer.close()
    with pytest.raises(BagWriteError, match="closed"):
        writer.write("/chatter", serialize_message(String()), T0, T0)
    with pytest.raises(BagWriteError, match="closed"):
        writer.add_topic("/x", "std_msgs/msg/String")
    with RosbagsReader(tmp_path / "b") as reader:
        assert reader.message_count == 0


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["/a", "/b", "/c"]), st.binary(min_size=0, max_size=300),
                          st.integers(0, 2**40), st.integers(0, 2**63)), max_size=60),
       st.sampled_from(["zstd", "lz4", "none"]))
def test_any_messages_come_back_from_rosbags(messages, compression):
    with tempfile.TemporaryDirectory() as tmp:
        bag_dir = Path(tmp) / "bag"
        with BagWriter(bag_dir, compression=compression, chunk_size=1024, fsync=False) as writer:
            for topic in ("/a", "/b", "/c"):
                writer.add_topic(topic, "std_msgs/msg/String", [], "")
            for topic, body, log, publish in messages:
                writer.write(topic, b"\x00\x01\x00\x00" + body, T0 + log, publish)
        with RosbagsReader(bag_dir) as reader:
            got = sorted((c.topic, t, bytes(raw)) for c, t, raw in reader.messages())
            assert reader.message_count == len(messages)
    assert got == sorted((t, T0 + log, b"\x00\x01\x00\x00" + body) for t, body, log, _ in messages)

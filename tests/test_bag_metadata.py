"""QoS profile YAML and metadata.yaml (bag/metadata.py) against rclpy, PyYAML and rosbags' parser."""

from __future__ import annotations

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.rosbag2.metadata import parse_qos
from ruamel.yaml import YAML

from micropos_bag.metadata import (
    INFINITE_DURATION_NS,
    QOS_KEYS,
    MetadataError,
    bag_metadata,
    metadata_yaml,
    normalize_qos_profile,
    parse_qos_profiles,
    qos_profiles_yaml,
    read_metadata_yaml,
    to_yaml,
)


def test_rclpy_profile_converts_to_rosbag2_spelling():
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=7, reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL, liveliness=LivelinessPolicy.AUTOMATIC,
                     deadline=Duration(seconds=1, nanoseconds=5), lifespan=Duration(nanoseconds=INFINITE_DURATION_NS),
                     liveliness_lease_duration=Duration(seconds=3))
    out = normalize_qos_profile(qos)
    assert list(out) == list(QOS_KEYS)
    assert out["history"] == "keep_last" and out["depth"] == 7
    assert out["reliability"] == "best_effort" and out["durability"] == "transient_local"
    assert out["liveliness"] == "automatic"
    assert out["deadline"] == {"sec": 1, "nsec": 5}
    assert out["lifespan"] == {"sec": 9223372036, "nsec": 854775807}  # RMW_DURATION_INFINITE
    assert out["liveliness_lease_duration"] == {"sec": 3, "nsec": 0}
    assert out["avoid_ros_namespace_conventions"] is False


def test_yaml_reads_back_equal_and_rosbags_understands_it():
    profiles = [normalize_qos_profile(qos_profile_sensor_data), normalize_qos_profile(QoSProfile(depth=10))]
    text = qos_profiles_yaml(profiles)
    assert yaml.safe_load(text) == profiles
    parsed = parse_qos(text)
    assert parsed[0].history == QosHistory.KEEP_LAST and parsed[0].depth == 5
    assert parsed[0].reliability == QosReliability.BEST_EFFORT
    assert parsed[1].reliability == QosReliability.RELIABLE
    assert parsed[1].durability == QosDurability.VOLATILE
    assert parsed[1].liveliness == QosLiveliness.SYSTEM_DEFAULT


def test_yaml_layout_is_rosbag2s():
    text = qos_profiles_yaml([{"history": "keep_last", "depth": 10, "reliability": "reliable",
                               "durability": "volatile", "liveliness": "automatic"}])
    lines = text.splitlines()
    assert lines[0] == "- history: keep_last"
    assert lines[1] == "  depth: 10"
    assert lines[4:7] == ["  deadline:", "    sec: 0", "    nsec: 0"]
    assert lines[-1] == "  avoid_ros_namespace_conventions: false"
    assert not text.endswith("\n")
    assert qos_profiles_yaml([]) == "[]"


def test_integer_policies_of_older_bags_map_to_names():
    out = parse_qos_profiles([{"history": 1, "depth": 1, "reliability": 2, "durability": 1, "liveliness": 3}])[0]
    assert (out["history"], out["reliability"], out["durability"], out["liveliness"]) == (
        "keep_last", "best_effort", "transient_local", "manual_by_topic")


@pytest.mark.parametrize("bad, what", [
    ({"history": "keep_some", "depth": 1, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic"}, "history"),
    ({"history": "keep_last", "depth": -1, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic"}, "depth"),
    ({"history": "keep_last", "depth": 1.5, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic"}, "depth"),
    ({"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "volatile"}, "liveliness"),
    ({"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic", "deadline": -5}, "deadline"),
    ({"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic", "colour": "red"}, "colour"),
    ({"history": "keep_last", "depth": 1, "reliability": "reliable", "durability": "volatile",
      "liveliness": "automatic", "avoid_ros_namespace_conventions": "no"}, "avoid_ros_namespace_conventions"),
])
def test_bad_profiles_are_refused_by_name(bad, what):
    with pytest.raises(MetadataError, match=what):
        parse_qos_profiles([bad])


@pytest.mark.parametrize("bad", ["- [unclosed", "history: keep_last", "42"])
def test_bad_yaml_strings_are_refused(bad):
    with pytest.raises(MetadataError):
        parse_qos_profiles(bad)


names = st.text(alphabet=st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=20) | st.sampled_from(
    ["1e3", ".inf", ".NaN", "0x1f", "1_000", "0o17", "12:30", "yes", "Off", "null", "Null", "~", "-", "- a", "a: b",
     "#x", "", " lead", "trail ", "/table/x/command", "RIHS01_00", "std_msgs/msg/Header", "a\nb", "\u2028"])


@settings(max_examples=150, deadline=None)
@given(st.recursive(st.none() | st.booleans() | st.integers(-2**63, 2**64) | names,
                    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(
                        st.from_regex(r"[a-z_][a-z0-9_]{0,8}", fullmatch=True), kids, max_size=4),
                    max_leaves=12))
def test_emitter_round_trips_through_pyyaml(value):
    """to_yaml (our yaml-cpp-style emitter) reads back as the same value with PyYAML (YAML 1.1) and with
    ruamel (YAML 1.2, what rosbags reads metadata.yaml with)."""
    text = to_yaml(value)
    assert yaml.safe_load(text) == value
    assert YAML(typ="safe").load(text) == value


def test_metadata_yaml_has_the_version_9_fields():
    qos = parse_qos_profiles([{"history": "keep_all", "depth": 0, "reliability": "reliable",
                               "durability": "volatile", "liveliness": "automatic"}])
    meta = bag_metadata(relative_file="run_0.mcap", starting_time_ns=5, duration_ns=10, message_count=3,
                        topics=[{"name": "/a", "type": "std_msgs/msg/String", "offered_qos_profiles": qos,
                                 "type_description_hash": "", "message_count": 3}],
                        ros_distro="kilted", custom_data={"seed": "7"})
    text = metadata_yaml(meta)
    info = read_metadata_yaml(text)
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time", "message_count",
                          "topics_with_message_count", "compression_format", "compression_mode",
                          "relative_file_paths", "files", "custom_data", "ros_distro"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    topic = info["topics_with_message_count"][0]
    assert topic["topic_metadata"]["offered_qos_profiles"] == qos  # a YAML list in v9, not a string
    assert topic["topic_metadata"]["serialization_format"] == "cdr"
    assert info["files"] == [{"path": "run_0.mcap", "starting_time": {"nanoseconds_since_epoch": 5},
                              "duration": {"nanoseconds": 10}, "message_count": 3}]
    assert info["custom_data"] == {"seed": "7"}
    assert "custom_data: ~" in metadata_yaml({**meta, "custom_data": None})


@pytest.mark.parametrize("bad", ["", "just text", "rosbag2_bagfile_information: 3",
                                 "rosbag2_bagfile_information:\n  version: 9\n", "a: [1,"])
def test_bad_metadata_yaml_is_refused(bad):
    with pytest.raises(MetadataError):
        read_metadata_yaml(bad)


def test_what_rclpy_reports_for_a_live_publisher_converts():
    """The recorder's path: get_publishers_info_by_topic() -> add_topic's QoS list and type hash."""
    import json
    import sys
    from pathlib import Path

    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    from micropos_bag.metadata import check_type_hash

    rclpy.init()
    try:
        node = Node("bag_metadata_probe")
        offered = QoSProfile(depth=3, reliability=ReliabilityPolicy.BEST_EFFORT,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_publisher(String, "/bag_metadata_probe", offered)
        (info,) = node.get_publishers_info_by_topic("/bag_metadata_probe")
        (profile,) = parse_qos_profiles([info.qos_profile])
        type_hash = check_type_hash(info.topic_type_hash)
        node.destroy_node()
    finally:
        rclpy.shutdown()
    assert profile["reliability"] == "best_effort" and profile["durability"] == "transient_local"
    assert profile["liveliness"] == info.qos_profile.liveliness.name.lower()
    assert profile["deadline"]["sec"] * 10**9 + profile["deadline"]["nsec"] == info.qos_profile.deadline.nanoseconds
    installed = json.loads((Path(sys.prefix) / "share/std_msgs/msg/String.json").read_text())
    assert type_hash == installed["type_hashes"][0]["hash_string"]

"""The ros2msg schema text (bag/schema.py) against independent references.

* The RIHS01 type hash that rosbags computes from our text equals the hash rosidl generated at build time
  (the installed ``<pkg>/msg/<Type>.json``): so the text holds every nested type with the right fields.
* rosbags' parser of the concatenated format finds the same fields as rclpy's generated message class.
* The layout (order, separators) is rebuilt by hand from the .msg files for two types.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from micropos_bag.schema import (
    SEPARATOR,
    MessageDefinitionError,
    message_definition,
    msg_dependencies,
    split_definition,
)

SHARE = Path(sys.prefix) / "share"
REPO = Path(__file__).resolve().parents[1]
OUR_MSGS = {"micropos_msgs": REPO / "src" / "micropos_msgs"}

TYPES = [
    "std_msgs/msg/Header", "std_msgs/msg/String", "std_msgs/msg/Float64MultiArray",
    "rosgraph_msgs/msg/Clock", "diagnostic_msgs/msg/DiagnosticArray", "geometry_msgs/msg/PoseWithCovarianceStamped",
    "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState", "geometry_msgs/msg/TransformStamped",
]


def installed_hash(type_name: str) -> str:
    pkg, _, name = type_name.split("/")
    info = json.loads((SHARE / pkg / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in info["type_hashes"] if h["type_name"] == type_name)


def store_for(text: str, type_name: str):
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    return store


@pytest.mark.parametrize("type_name", TYPES)
def test_definition_hashes_to_the_installed_type_hash(type_name):
    text = message_definition(type_name)
    assert store_for(text, type_name).hash_rihs01(type_name) == installed_hash(type_name)


@pytest.mark.parametrize("type_name", TYPES)
def test_definition_has_the_fields_of_the_generated_class(type_name):
    pkg, _, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    store = store_for(message_definition(type_name), type_name)
    fields = [f[0] for f in store.fielddefs[type_name][1]]
    assert fields == list(cls.get_fields_and_field_types())


def test_header_layout_by_hand():
    header = (SHARE / "std_msgs/msg/Header.msg").read_text()
    time = (SHARE / "builtin_interfaces/msg/Time.msg").read_text()
    expected = header + "\n" + "=" * 80 + "\nMSG: builtin_interfaces/Time\n" + time
    assert message_definition("std_msgs/msg/Header") == expected
    assert message_definition("std_msgs/Header") == expected  # the short spelling too


def test_diagnostic_array_layout_by_hand():
    """Dependencies sorted by full name, depth first, each once; unprefixed names take the file's package."""
    def msg(p):
        return (SHARE / p).read_text()

    def sep(name):
        return "\n" + "=" * 80 + f"\nMSG: {name}\n"

    expected = (msg("diagnostic_msgs/msg/DiagnosticArray.msg")
                + sep("diagnostic_msgs/DiagnosticStatus") + msg("diagnostic_msgs/msg/DiagnosticStatus.msg")
                + sep("diagnostic_msgs/KeyValue") + msg("diagnostic_msgs/msg/KeyValue.msg")
                + sep("std_msgs/Header") + msg("std_msgs/msg/Header.msg")
                + sep("builtin_interfaces/Time") + msg("builtin_interfaces/msg/Time.msg"))
    assert message_definition("diagnostic_msgs/msg/DiagnosticArray") == expected


def test_a_shared_dependency_appears_once():
    # PoseWithCovarianceStamped -> Header -> Time, Pose -> Point, Quaternion
    text = message_definition("geometry_msgs/msg/PoseWithCovarianceStamped")
    parts = split_definition(text)
    names = [line[len("MSG: "):] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(names) == len(set(names))
    assert set(parts) - {""} == set(names)
    assert text.count(SEPARATOR) == len(names)


@pytest.mark.parametrize("name", sorted(p.stem for p in (OUR_MSGS["micropos_msgs"] / "msg").glob("*.msg")))
def test_our_messages_parse_and_match_the_source(name):
    type_name = f"micropos_msgs/msg/{name}"
    text = message_definition(type_name, OUR_MSGS)
    assert text.startswith((OUR_MSGS["micropos_msgs"] / "msg" / f"{name}.msg").read_text())
    store = store_for(text, type_name)
    assert type_name in store.fielddefs
    assert "std_msgs/msg/Header" in store.fielddefs  # every one of them has a header


def test_dependencies_skip_comments_primitives_and_constants():
    text = "# pkg/NotAType in a comment\nuint8 A = 1\nfloat64[3] x\nstring s  # Foo/Bar\nFoo y\nother/Bar[] z\n"
    assert msg_dependencies(text, "pkg") == ["other/Bar", "pkg/Foo"]


@pytest.mark.parametrize("bad", ["", "std_msgs", "std_msgs/msg/", "1pkg/msg/X", "a/b/c/d", "std_msgs/srv/Foo", None, 3])
def test_malformed_type_names_are_refused(bad):
    with pytest.raises(MessageDefinitionError, match="type"):
        message_definition(bad)


def test_missing_package_or_type_names_what_was_looked_for():
    with pytest.raises(MessageDefinitionError, match="no_such_pkg/msg/Thing"):
        message_definition("no_such_pkg/msg/Thing")
    with pytest.raises(MessageDefinitionError, match="std_msgs/msg/NoSuchType"):
        message_definition("std_msgs/msg/NoSuchType")


def test_missing_dependency_is_an_error(tmp_path):
    (tmp_path / "msg").mkdir()
    (tmp_path / "msg" / "Outer.msg").write_text("Inner a\n")
    with pytest.raises(MessageDefinitionError, match="Inner"):
        message_definition("demo_pkg/msg/Outer", {"demo_pkg": tmp_path})

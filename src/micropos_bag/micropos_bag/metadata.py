"""rosbag2 bag metadata: the QoS profile YAML, ``metadata.yaml`` (version 9) and the ``rosbag2`` metadata record.

Three texts, all in the layout rosbag2 (rosbag2_storage qos.cpp, yaml.hpp; yaml-cpp's emitter) writes:

* offered QoS profiles of a topic, a YAML sequence of maps with the keys, in this order, ``history``
  (``keep_last`` | ``keep_all`` | ``system_default`` | ``unknown``), ``depth`` (int), ``reliability``
  (``reliable`` | ``best_effort`` | ``system_default`` | ``best_available`` | ``unknown``), ``durability``
  (``volatile`` | ``transient_local`` | ``system_default`` | ``best_available`` | ``unknown``), ``deadline``
  and ``lifespan`` (``{sec, nsec}``), ``liveliness`` (``automatic`` | ``manual_by_topic`` |
  ``system_default`` | ``best_available`` | ``unknown``), ``liveliness_lease_duration`` (``{sec, nsec}``),
  ``avoid_ros_namespace_conventions`` (bool). A duration of d ns is ``sec = d // 10**9, nsec = d % 10**9``;
  "infinite" is d = 2**63 - 1, i.e. ``{sec: 9223372036, nsec: 854775807}``. In the MCAP channel metadata
  ``offered_qos_profiles`` this YAML is a string; in metadata.yaml version 9 it is a nested sequence.
* ``metadata.yaml``: top key ``rosbag2_bagfile_information`` holding the BagMetadata map
  (:func:`bag_metadata`).
* the MCAP Metadata record named ``rosbag2`` with the single key ``serialized_metadata``: the BagMetadata map
  alone, without the top key (:func:`serialized_metadata`).

Times are integers in nanoseconds (log time = receive time, since the Unix epoch). Pure Python: no rclpy.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from typing import Any

import yaml

METADATA_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
INFINITE_DURATION_NS = 2**63 - 1

QOS_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions")
_POLICY_VALUES = {
    "history": ("system_default", "keep_last", "keep_all", "unknown"),
    "reliability": ("system_default", "reliable", "best_effort", "unknown", "best_available"),
    "durability": ("system_default", "transient_local", "volatile", "unknown", "best_available"),
    "liveliness": ("system_default", "automatic", "manual_by_node", "manual_by_topic", "unknown",
                   "best_available"),
}
"""Allowed strings of each policy, listed in the order of the rmw enum values (so index = the int of v8)."""
_DURATION_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")
_TYPE_HASH = re.compile(r"^RIHS01_[0-9a-f]{64}$")


class MetadataError(ValueError):
    """Malformed QoS profile, type hash or metadata.yaml."""


def _duration_ns(value: Any, what: str) -> int:
    """A duration given as ns (int), ``{sec, nsec}`` or an object with ``.nanoseconds`` -> ns (int >= 0)."""
    if isinstance(value, Mapping):
        try:
            sec, nsec = value["sec"], value["nsec"]
        except KeyError as exc:
            raise MetadataError(f"QoS {what}: a duration map needs 'sec' and 'nsec', got {dict(value)!r}") from exc
        ns = _int(sec, f"QoS {what}.sec") * 10**9 + _int(nsec, f"QoS {what}.nsec")
    elif hasattr(value, "nanoseconds"):
        ns = _int(value.nanoseconds, f"QoS {what}")
    else:
        ns = _int(value, f"QoS {what}")
    if not 0 <= ns <= INFINITE_DURATION_NS:
        raise MetadataError(f"QoS {what} = {ns} ns is outside [0, 2**63 - 1]")
    return ns


def _int(value: Any, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and math.isfinite(value) and value == int(value):
            return int(value)
        raise MetadataError(f"{what} must be an integer, got {value!r}")
    return int(value)


def _policy(value: Any, key: str) -> str:
    allowed = _POLICY_VALUES[key]
    if hasattr(value, "name") and not isinstance(value, str):  # an rclpy policy enum: KEEP_LAST -> keep_last
        value = value.name
    if isinstance(value, int) and not isinstance(value, bool):  # the integer spelling of metadata v8
        if 0 <= value < len(allowed):
            return allowed[value]
        raise MetadataError(f"QoS {key} = {value} is not a known rmw {key} policy")
    if not isinstance(value, str) or value.lower() not in allowed:
        raise MetadataError(f"QoS {key} = {value!r} is not one of {', '.join(allowed)}")
    return value.lower()


def normalize_qos_profile(profile: Any) -> dict[str, Any]:
    """One QoS profile (a dict with the QOS_KEYS, or an object with those attributes such as rclpy's
    QoSProfile) -> a plain dict in rosbag2's v9 spelling: strings for policies, ``{sec, nsec}`` durations.

    Missing durations default to 0 (unspecified), a missing ``avoid_ros_namespace_conventions`` to false;
    history, depth, reliability, durability and liveliness are required.
    """
    def get(key: str, default: Any = None) -> Any:
        if isinstance(profile, Mapping):
            return profile.get(key, default)
        return getattr(profile, key, default)

    unknown = set(profile) - set(QOS_KEYS) if isinstance(profile, Mapping) else set()
    if unknown:
        raise MetadataError(f"unknown QoS keys {sorted(unknown)}; allowed: {', '.join(QOS_KEYS)}")
    out: dict[str, Any] = {}
    for key in QOS_KEYS:
        value = get(key)
        if key in _POLICY_VALUES:
            if value is None:
                raise MetadataError(f"QoS profile lacks {key!r}")
            out[key] = _policy(value, key)
        elif key == "depth":
            if value is None:
                raise MetadataError("QoS profile lacks 'depth'")
            depth = _int(value, "QoS depth")
            if depth < 0:
                raise MetadataError(f"QoS depth must be >= 0, got {depth}")
            out[key] = depth
        elif key in _DURATION_KEYS:
            ns = _duration_ns(0 if value is None else value, key)
            out[key] = {"sec": ns // 10**9, "nsec": ns % 10**9}
        else:
            flag = False if value is None else value
            if not isinstance(flag, bool):
                raise MetadataError(f"QoS avoid_ros_namespace_conventions must be a bool, got {flag!r}")
            out[key] = flag
    return out


def parse_qos_profiles(profiles: str | Sequence[Any] | None) -> list[dict[str, Any]]:
    """A YAML string (as rosbag2 writes it) or a list of profiles -> list of normalized profile dicts."""
    if profiles is None:
        return []
    if isinstance(profiles, str):
        if not profiles.strip():
            return []
        try:
            loaded = yaml.safe_load(profiles)
        except yaml.YAMLError as exc:
            raise MetadataError(f"offered_qos_profiles is not valid YAML: {exc}") from exc
        if loaded is None:
            return []
        profiles = loaded
    if isinstance(profiles, Mapping) or not isinstance(profiles, Sequence):
        raise MetadataError(f"offered_qos_profiles must be a list of QoS maps, got {type(profiles).__name__}")
    return [normalize_qos_profile(p) for p in profiles]


def _emit_scalar(value: Any) -> str:
    """A scalar the way yaml-cpp writes it: bare ints, true/false, plain strings, "" or quoted when needed."""
    if value is None:
        return "~"
    if isinstance(value, Mapping):
        return "{}"  # only reached for empty containers
    if isinstance(value, (list, tuple)):
        return "[]"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text == "":
        return '""'
    # Plain only when no YAML 1.1 or 1.2 reader can take it for anything but a string (no leading digit/dot).
    plain_ok = re.fullmatch(r"[A-Za-z_/][A-Za-z0-9_/.\-]*", text) is not None
    if plain_ok and yaml.safe_load(text) == text:  # stays a string when read back (not a number, bool, null)
        return text
    return _double_quoted(text)


def _double_quoted(text: str) -> str:
    """A YAML double-quoted scalar: printable ASCII as is, every other character escaped (\\n, \\uXXXX,
    \\UXXXXXXXX), so no reader folds or rejects it."""
    out = ['"']
    for ch in text:
        code = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif 0x20 <= code < 0x7F:
            out.append(ch)
        elif code <= 0xFFFF:
            out.append(f"\\u{code:04x}")
        else:
            out.append(f"\\U{code:08x}")
    out.append('"')
    return "".join(out)


def _emit(value: Any, indent: int, lines: list[str], prefix: str) -> None:
    """Block-style YAML of nested dicts/lists; ``prefix`` is what precedes the first line (key or dash)."""
    pad = " " * indent
    if isinstance(value, Mapping):
        if not value:
            lines.append(f"{prefix}{{}}" if prefix else "{}")
            return
        first = True
        for key, item in value.items():
            lead = prefix if first else pad
            first = False
            if isinstance(item, (Mapping, list, tuple)) and item:
                lines.append(f"{lead}{key}:")
                _emit(item, indent + 2, lines, " " * (indent + 2))
            elif isinstance(item, (Mapping, list, tuple)):
                lines.append(f"{lead}{key}: " + ("{}" if isinstance(item, Mapping) else "[]"))
            else:
                lines.append(f"{lead}{key}: {_emit_scalar(item)}")
        return
    if isinstance(value, (list, tuple)):
        if not value:
            lines.append(f"{prefix}[]")
            return
        for i, item in enumerate(value):
            lead = (prefix if i == 0 else pad) + "- "
            if isinstance(item, Mapping) and item or isinstance(item, (list, tuple)) and item:
                _emit(item, indent + 2, lines, lead)
            else:
                lines.append(lead + _emit_scalar(item))
        return
    lines.append(prefix + _emit_scalar(value))


def to_yaml(value: Any) -> str:
    """Block-style YAML of nested dicts/lists/scalars in yaml-cpp's layout (no trailing newline)."""
    lines: list[str] = []
    _emit(value, 0, lines, "")
    return "\n".join(lines)


def qos_profiles_yaml(profiles: str | Sequence[Any] | None) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel: the profiles as a YAML sequence ("[]" if none)."""
    return to_yaml(parse_qos_profiles(profiles))


def check_type_hash(type_hash: Any) -> str:
    """``""`` (unknown) or ``RIHS01_`` + 64 lowercase hex digits -> that str; MetadataError otherwise.

    An object whose str() is such a hash (rclpy's TypeHash from get_publishers_info_by_topic) is accepted.
    """
    text = type_hash if isinstance(type_hash, str) else str(type_hash)
    if (text or not isinstance(type_hash, str)) and not _TYPE_HASH.match(text):
        raise MetadataError(f"type hash must be '' or 'RIHS01_' + 64 lowercase hex digits, got {type_hash!r}")
    return text


def bag_metadata(*, relative_file: str, starting_time_ns: int, duration_ns: int, message_count: int,
                 topics: Sequence[Mapping[str, Any]], ros_distro: str,
                 custom_data: Mapping[str, str] | None = None) -> dict[str, Any]:
    """The BagMetadata map (version 9) of a single-file MCAP bag.

    ``topics``: one mapping per topic with ``name``, ``type`` (pkg/msg/Type), ``offered_qos_profiles`` (list
    of normalized profiles), ``type_description_hash`` and ``message_count``. ``duration_ns`` is
    max(log time) - min(log time); ``starting_time_ns`` is min(log time) (both 0 for an empty bag).
    Compression fields are empty: MCAP chunk compression is internal to the storage file, as in rosbag2.
    """
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": int(starting_time_ns)},
        "message_count": int(message_count),
        "topics_with_message_count": [
            {"topic_metadata": {"name": t["name"], "type": t["type"], "serialization_format": "cdr",
                                "offered_qos_profiles": list(t["offered_qos_profiles"]),
                                "type_description_hash": t["type_description_hash"]},
             "message_count": int(t["message_count"])}
            for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_file],
        "files": [{"path": relative_file,
                   "starting_time": {"nanoseconds_since_epoch": int(starting_time_ns)},
                   "duration": {"nanoseconds": int(duration_ns)},
                   "message_count": int(message_count)}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def metadata_yaml(metadata: Mapping[str, Any]) -> str:
    """The text of ``metadata.yaml`` for a BagMetadata map (with a final newline)."""
    return to_yaml({"rosbag2_bagfile_information": metadata}) + "\n"


def serialized_metadata(metadata: Mapping[str, Any]) -> str:
    """The value of ``serialized_metadata`` in the ``rosbag2`` MCAP metadata record."""
    return to_yaml(metadata)


def read_metadata_yaml(text: str) -> dict[str, Any]:
    """Parse metadata.yaml text -> the BagMetadata map; MetadataError naming what is missing or malformed."""
    try:
        loaded = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MetadataError(f"metadata.yaml is not valid YAML: {exc}") from exc
    if not isinstance(loaded, Mapping) or "rosbag2_bagfile_information" not in loaded:
        raise MetadataError("metadata.yaml has no 'rosbag2_bagfile_information' map")
    info = loaded["rosbag2_bagfile_information"]
    if not isinstance(info, Mapping):
        raise MetadataError("'rosbag2_bagfile_information' is not a map")
    for key in ("version", "storage_identifier", "relative_file_paths", "message_count",
                "topics_with_message_count"):
        if key not in info:
            raise MetadataError(f"metadata.yaml lacks '{key}'")
    return dict(info)

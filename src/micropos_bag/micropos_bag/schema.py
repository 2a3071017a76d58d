"""The ``ros2msg`` schema text of a message type: its ``.msg`` file followed by every dependency.

This is the "complete message definition" rosbag2 stores as the MCAP Schema of a topic (schema encoding
``ros2msg``, see docs/BAGS.md), built the way rosbag2_cpp's LocalMessageDefinitionSource builds it:

    text(T) = msg(T) + sum over the dependencies D of T, in sorted order, each only the first time it is met:
              "\\n" + "=" * 80 + "\\n" + "MSG: " + D + "\\n" + text(D)

where msg(T) is the ``.msg`` file exactly as installed, the dependencies of a file are the first words of its
lines that are neither a primitive type nor a comment (``Header`` inside package ``std_msgs`` means
``std_msgs/Header``), and "first time" is over the whole expansion (depth first), so a type shared by two
fields is written once. ``D`` is spelled as in the ``.msg`` file (``std_msgs/Header``, no ``/msg/``).

A package's ``.msg`` files are looked up in ``<share>/<package>/msg/``, the share directory coming from an
explicit mapping, then the ament index (``AMENT_PREFIX_PATH``), then this interpreter's prefix (the venv is
the ament underlay here). Pure Python: no rclpy.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Mapping
from pathlib import Path

SEPARATOR = "=" * 80
"""The delimiter line that precedes every dependency in a ros2msg schema."""

PRIMITIVE_TYPES = frozenset(
    {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
     "int64", "uint64", "string", "wstring"})
"""Built-in field types of the .msg language (rosbag2 omits ``wstring``; we accept it as a primitive)."""

# First word of a line, with an optional array suffix, followed by white space: the field (or constant) type.
_FIELD_TYPE = re.compile(r"^[ \t]*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?[ \t]+", re.MULTILINE)
_NAME = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE_NAME = re.compile(rf"^({_NAME})/(?:({_NAME})/)?({_NAME})$")


class MessageDefinitionError(ValueError):
    """A message type whose definition cannot be built: malformed name, package or .msg file not found."""


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """Split ``pkg/msg/Type`` (or ``pkg/Type``) into ``(pkg, "msg", Type)``; ValueError when malformed."""
    if not isinstance(type_name, str):
        raise MessageDefinitionError(f"message type name must be a str like 'pkg/msg/Type', got {type_name!r}")
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise MessageDefinitionError(f"malformed message type name {type_name!r}: expected 'pkg/msg/Type'")
    package, namespace, name = match.group(1), match.group(2) or "msg", match.group(3)
    if namespace != "msg":
        raise MessageDefinitionError(f"{type_name!r} is not a message type (namespace {namespace!r}, not 'msg')")
    return package, namespace, name


def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``, the spelling rosbag2 uses for topic types."""
    package, namespace, name = split_type_name(type_name)
    return f"{package}/{namespace}/{name}"


def msg_dependencies(text: str, package: str) -> list[str]:
    """The non-primitive field types a .msg text refers to, as ``pkg/Type``, sorted, without repeats.

    ``text`` is the content of one .msg file of package ``package``; a type without a package prefix belongs
    to ``package``. Comment lines never match (their first character is ``#``).
    """
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        word = match.group(1)
        if word in PRIMITIVE_TYPES:
            continue
        found.add(word if "/" in word else f"{package}/{word}")
    return sorted(found)


class MessageDefinitionSource:
    """Finds .msg files and builds complete ros2msg definitions, caching each file it has read.

    ``share_dirs`` maps a package name to the directory that holds its ``msg/`` folder (for example a
    source checkout, ``src/micropos_msgs``); packages not in it are looked up in the ament index and then
    in ``sys.prefix/share``.
    """

    def __init__(self, share_dirs: Mapping[str, str | os.PathLike] | None = None) -> None:
        self._share_dirs = {str(k): Path(v) for k, v in (share_dirs or {}).items()}
        self._texts: dict[tuple[str, str], str] = {}

    def _candidate_dirs(self, package: str) -> list[Path]:
        dirs = []
        if package in self._share_dirs:
            dirs.append(self._share_dirs[package])
        if os.environ.get("AMENT_PREFIX_PATH"):
            try:
                from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
            except ImportError:  # ament_index_python absent: the prefix list below still applies
                pass
            else:
                try:
                    dirs.append(Path(get_package_share_directory(package)))
                except (PackageNotFoundError, OSError, ValueError):
                    pass
        dirs.append(Path(sys.prefix) / "share" / package)
        return dirs

    def msg_text(self, type_name: str) -> str:
        """The installed .msg text of ``type_name`` (``pkg/Type`` or ``pkg/msg/Type``), byte for byte."""
        package, namespace, name = split_type_name(type_name)
        key = (package, name)
        if key in self._texts:
            return self._texts[key]
        tried = []
        for share in self._candidate_dirs(package):
            path = share / namespace / f"{name}.msg"
            tried.append(str(path))
            if path.is_file():
                text = path.read_bytes().decode("utf-8")
                self._texts[key] = text
                return text
        hint = "" if os.environ.get("AMENT_PREFIX_PATH") else " (AMENT_PREFIX_PATH is not set)"
        raise MessageDefinitionError(
            f"no .msg file for {type_name!r}{hint}; looked in: {', '.join(tried)}")

    def definition(self, type_name: str, max_depth: int = 50) -> str:
        """The complete ros2msg definition of ``type_name`` (see the module docstring for the layout)."""
        root = normalize_type_name(type_name)
        seen: set[str] = set()

        def expand(name: str, depth: int) -> str:
            if depth <= 0:
                raise MessageDefinitionError(f"dependencies of {root!r} nest deeper than {max_depth} levels")
            text = self.msg_text(name)
            package = split_type_name(name)[0]
            parts = [text]
            for dep in msg_dependencies(text, package):
                key = normalize_type_name(dep)
                if key in seen:
                    continue
                seen.add(key)
                parts.append(f"\n{SEPARATOR}\nMSG: {dep}\n")
                parts.append(expand(dep, depth - 1))
            return "".join(parts)

        return expand(root, max_depth)


def message_definition(type_name: str, share_dirs: Mapping[str, str | os.PathLike] | None = None) -> str:
    """The complete ros2msg schema text of ``type_name``; MessageDefinitionError (a ValueError) if not found."""
    return MessageDefinitionSource(share_dirs).definition(type_name)


def split_definition(text: str) -> dict[str, str]:
    """Inverse of the layout: ``{"" : root .msg text, "pkg/Type": its .msg text, ...}`` (for tests and tools)."""
    pieces = text.split(f"\n{SEPARATOR}\nMSG: ")
    out = {"": pieces[0]}
    for piece in pieces[1:]:
        name, _, body = piece.partition("\n")
        out[name.strip()] = body
    return out

"""BagWriter: a rosbag2 bag directory with MCAP storage, written without rosbag2 (pure Python, no rclpy).

What lands on disk (docs/BAGS.md has the sources):

* ``<bag_dir>/<name>_0.mcap`` with header profile ``ros2``; one Schema per message type (encoding ``ros2msg``,
  the complete definition from :mod:`.schema`); one Channel per topic (message encoding ``cdr``, metadata
  ``offered_qos_profiles`` = QoS YAML and ``topic_type_hash`` = ``RIHS01_...``); the CDR bytes exactly as
  given, log time = receive time, publish time = the sender's time (ns); messages grouped in chunks
  (zstd, lz4 or no compression), each followed by its message index; on close the ``rosbag2`` Metadata
  record (key ``serialized_metadata``), DataEnd, the summary (schemas, channels, statistics, chunk and
  metadata indexes, summary offsets) and the footer.
* ``<bag_dir>/metadata.yaml`` (version 9), written on close.

Crash safety: Schema and Channel records go to the file as soon as a topic is added, outside any chunk, and
every chunk with its message index is written in one piece and (``fsync=True``) synced to the disk before
the next one starts. A chunk closes when it holds ``chunk_size`` bytes or spans ``chunk_interval_ns`` of log
time, so after SIGKILL or power loss everything up to the last complete chunk can be recovered
(:func:`.reader.repair_bag`), at most one chunk is lost.

Simulated time: MCAP and rosbag2 have no per-message field for it. In lock-step mode our messages' header
stamps carry the simulated time already, so readers (``bag plot``) use ``header.stamp``; the optional
``sim_time_ns`` of :meth:`BagWriter.write` is checked and its range is kept in metadata.yaml's
``custom_data`` (``micropos_sim_time_start_ns``, ``micropos_sim_time_end_ns``, ``micropos_sim_time_messages``)
so that a tool can tell the bag is a simulated run and map its span.
"""

from __future__ import annotations

import operator
import os
import sys
import threading
import zlib
from array import array
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from . import mcap_records as rec
from .lock import lock_for_writing
from .metadata import (
    bag_metadata,
    check_type_hash,
    metadata_yaml,
    parse_qos_profiles,
    serialized_metadata,
    to_yaml,
)
from .schema import MessageDefinitionSource, normalize_type_name

PROFILE = "ros2"
LIBRARY = "micropos_bag 0.1 (rosbag2 MCAP layout)"
DEFAULT_CHUNK_SIZE = 1 << 20
DEFAULT_CHUNK_INTERVAL_NS = 1_000_000_000
DEFAULT_ROS_DISTRO = "kilted"
_U64_LIMIT = 1 << 64
_U32_LIMIT = 1 << 32


class BagWriteError(ValueError):
    """A bad argument to the writer (unknown topic, bad time, bad bytes, existing bag, closed writer)."""


class UnknownTopicError(BagWriteError, KeyError):
    """write() on a topic that add_topic() has not registered."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


def _check_u64(value: Any, what: str) -> int:
    if type(value) is int and 0 <= value < _U64_LIMIT:
        return value
    try:
        if isinstance(value, bool):
            raise TypeError
        number = operator.index(value)
    except TypeError:
        raise BagWriteError(f"{what} must be an integer number of nanoseconds, got {value!r}") from None
    if not 0 <= number < _U64_LIMIT:
        raise BagWriteError(f"{what} = {number} is outside [0, 2**64)")
    return number


class _Channel:
    __slots__ = ("count", "hash", "id", "name", "next_seq", "qos", "type")

    def __init__(self, cid: int, name: str, type_name: str, qos: list, type_hash: str) -> None:
        self.id = cid
        self.name = name
        self.type = type_name
        self.qos = qos
        self.hash = type_hash
        self.count = 0
        self.next_seq = 0


class BagWriter:
    """Writes one rosbag2 MCAP bag directory; see the module docstring for the layout.

    ``bag_dir`` must not exist or be empty. ``compression``: "zstd", "lz4" or "none" (chunk compression).
    ``chunk_size``: uncompressed bytes per chunk (>= 1 KiB). ``chunk_interval_ns``: a chunk also closes once
    it spans this much log time (None: size only). ``fsync``: sync each chunk to disk. ``share_dirs``:
    package -> share directory overrides for finding .msg files. ``custom_data``: extra string pairs for
    metadata.yaml. ``file_name``: the .mcap name (default ``<bag dir name>_0.mcap``, as rosbag2 names it).
    Thread-safe: one lock guards the file.
    """

    def __init__(self, bag_dir: str | os.PathLike, compression: str = "zstd", chunk_size: int = DEFAULT_CHUNK_SIZE,
                 *, chunk_interval_ns: int | None = DEFAULT_CHUNK_INTERVAL_NS, fsync: bool = True,
                 compression_level: int | None = None, ros_distro: str | None = None,
                 share_dirs: Mapping[str, str | os.PathLike] | None = None,
                 custom_data: Mapping[str, str] | None = None, file_name: str | None = None) -> None:
        if compression not in ("zstd", "lz4", "none"):
            raise BagWriteError(f"compression must be 'zstd', 'lz4' or 'none', got {compression!r}")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1024:
            raise BagWriteError(f"chunk_size must be an int >= 1024 bytes, got {chunk_size!r}")
        if chunk_interval_ns is not None:
            chunk_interval_ns = _check_u64(chunk_interval_ns, "chunk_interval_ns")
            if chunk_interval_ns == 0:
                raise BagWriteError("chunk_interval_ns must be > 0 (or None)")
        if custom_data is not None and not all(isinstance(k, str) and isinstance(v, str)
                                               for k, v in custom_data.items()):
            raise BagWriteError("custom_data must map str to str")
        if file_name is not None and (not isinstance(file_name, str) or not file_name.endswith(".mcap")
                                      or "/" in file_name or file_name.startswith(".")):
            raise BagWriteError(f"file_name must be a plain name ending in .mcap, got {file_name!r}")
        self._compressor = self._make_compressor(compression, compression_level)
        self._compression = "" if compression == "none" else compression
        self.bag_dir = Path(bag_dir)
        if self.bag_dir.exists() and (not self.bag_dir.is_dir() or any(self.bag_dir.iterdir())):
            raise BagWriteError(f"bag directory {str(self.bag_dir)!r} already exists and is not empty")
        self.bag_dir.mkdir(parents=True, exist_ok=True)
        self.relative_file = file_name or f"{self.bag_dir.resolve().name}_0.mcap"
        self.mcap_path = self.bag_dir / self.relative_file
        self.metadata_path = self.bag_dir / "metadata.yaml"
        self._chunk_size = chunk_size
        self._chunk_interval = chunk_interval_ns
        self._fsync = fsync
        self._ros_distro = ros_distro or os.environ.get("ROS_DISTRO") or DEFAULT_ROS_DISTRO
        self._custom = dict(custom_data or {})
        self._definitions = MessageDefinitionSource(share_dirs)
        self._lock = threading.Lock()
        self._file = open(self.mcap_path, "wb", buffering=0)  # noqa: SIM115 -- closed in close()
        lock_for_writing(self._file, self.mcap_path)  # held until close(): `bag repair` refuses a bag being written
        self._pos = 0
        self._closed = False
        self._schemas: dict[str, int] = {}
        self._schema_records: list[bytes] = []
        self._channels: dict[str, _Channel] = {}
        self._channel_records: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._message_count = 0
        self._start = 0
        self._end = 0
        self._sim_range: list[int] = []
        self._sim_count = 0
        self._reset_chunk()
        self._emit(rec.MAGIC + rec.header(PROFILE, LIBRARY))

    # ------------------------------------------------------------------------------------------- set-up

    @staticmethod
    def _make_compressor(compression: str, level: int | None):
        if compression == "zstd":
            import zstandard
            compressor = zstandard.ZstdCompressor(level=1 if level is None else level)
            return compressor.compress
        if compression == "lz4":
            import lz4.frame
            lz4_level = 0 if level is None else level
            return lambda data: lz4.frame.compress(data, compression_level=lz4_level)
        return None

    def _emit(self, data: bytes) -> None:
        self._file.write(data)
        self._pos += len(data)

    def _reset_chunk(self) -> None:
        self._buf = bytearray()
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_messages = 0
        self._index: dict[int, array] = {}
        self._last_log: dict[int, int] = {}
        self._unsorted: set[int] = set()

    # ------------------------------------------------------------------------------------------- topics

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: str | Sequence[Any] | None = None,
                  type_hash: str = "", *, definition: str | None = None) -> int:
        """Register a topic; returns its MCAP channel id. Writes its Schema (once per type) and Channel now.

        ``type_name``: ``pkg/msg/Type``. ``offered_qos_profiles``: list of QoS dicts (or rclpy QoSProfiles) or
        the YAML string rosbag2 writes. ``type_hash``: ``RIHS01_...`` from the publishers ('' if unknown).
        ``definition``: the ros2msg text, when not to be built from the installed .msg files. Adding the same
        topic again with the same type is a no-op; with another type it is a BagWriteError.
        """
        if not isinstance(name, str) or not name.startswith("/") or any(c.isspace() for c in name) or len(name) < 2:
            raise BagWriteError(f"topic name must be an absolute ROS name like '/table/x/command', got {name!r}")
        try:
            type_name = normalize_type_name(type_name)
            qos = parse_qos_profiles(offered_qos_profiles)
            type_hash = check_type_hash(type_hash)
        except ValueError as exc:
            raise BagWriteError(f"topic {name}: {exc}") from exc
        with self._lock:
            self._check_open()
            existing = self._channels.get(name)
            if existing is not None:
                if existing.type != type_name:
                    raise BagWriteError(f"topic {name} is already recorded with type {existing.type}, not {type_name}")
                return existing.id
            records = []
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if definition is None:
                    try:
                        definition = self._definitions.definition(type_name)
                    except ValueError as exc:
                        raise BagWriteError(f"topic {name}: {exc}") from exc
                elif not isinstance(definition, str):
                    raise BagWriteError(f"topic {name}: definition must be a str, got {type(definition).__name__}")
                schema_id = len(self._schemas) + 1
                schema_record = rec.schema(schema_id, type_name, "ros2msg", definition.encode("utf-8"))
                records.append(schema_record)
            cid = len(self._channels) + 1
            channel_record = rec.channel(cid, schema_id, name, "cdr",
                                         {"offered_qos_profiles": to_yaml(qos), "topic_type_hash": type_hash})
            records.append(channel_record)
            self._emit(b"".join(records))
            if len(records) == 2:
                self._schemas[type_name] = schema_id
                self._schema_records.append(records[0])
            self._channels[name] = _Channel(cid, name, type_name, qos, type_hash)
            self._channel_records.append(channel_record)
            return cid

    # ------------------------------------------------------------------------------------------ messages

    def write(self, topic: str, cdr_bytes: bytes | bytearray | memoryview, log_time_ns: int, publish_time_ns: int,
              sim_time_ns: int | None = None, *, sequence: int | None = None) -> None:
        """Append one message: ``cdr_bytes`` as received (CDR with its 4-byte encapsulation header).

        ``log_time_ns``: receive time; ``publish_time_ns``: the sender's time; ``sim_time_ns``: simulated time
        in lock-step mode (kept as a range in metadata, see the module docstring); ``sequence``: publisher
        sequence number (default: a per-topic counter). All ints in [0, 2**64) (sequence: [0, 2**32)).
        BagWriteError (UnknownTopicError for a topic not added) and nothing is written on bad input.
        """
        channel = self._channels.get(topic)
        if channel is None:
            raise UnknownTopicError(f"topic {topic!r} was not added to the bag (add_topic first)")
        if type(cdr_bytes) is not bytes:
            if not isinstance(cdr_bytes, (bytearray, memoryview)):
                raise BagWriteError(f"{topic}: message must be CDR bytes, got {type(cdr_bytes).__name__}")
            cdr_bytes = bytes(cdr_bytes)
        if len(cdr_bytes) < 4 or cdr_bytes[0] != 0:
            raise BagWriteError(f"{topic}: {len(cdr_bytes)} bytes are not CDR (no encapsulation header)")
        log_time_ns = _check_u64(log_time_ns, "log_time_ns")
        publish_time_ns = _check_u64(publish_time_ns, "publish_time_ns")
        if sim_time_ns is not None:
            sim_time_ns = _check_u64(sim_time_ns, "sim_time_ns")
        if sequence is not None:
            sequence = _check_u64(sequence, "sequence")
            if sequence >= _U32_LIMIT:
                raise BagWriteError(f"sequence = {sequence} does not fit in 32 bits")
        with self._lock:
            self._check_open()
            cid = channel.id
            if sequence is None:
                sequence = channel.next_seq
            channel.next_seq = (sequence + 1) % _U32_LIMIT
            buf = self._buf
            if self._chunk_messages == 0:
                self._chunk_start = self._chunk_end = log_time_ns
            elif log_time_ns < self._chunk_start:
                self._chunk_start = log_time_ns
            elif log_time_ns > self._chunk_end:
                self._chunk_end = log_time_ns
            index = self._index.get(cid)
            if index is None:
                index = self._index[cid] = array("Q")
            elif log_time_ns < self._last_log[cid]:
                self._unsorted.add(cid)
            self._last_log[cid] = log_time_ns
            index.append(log_time_ns)
            index.append(len(buf))
            buf += rec.MESSAGE_PREFIX.pack(rec.OP_MESSAGE, rec.MESSAGE_HEADER_SIZE + len(cdr_bytes), cid,
                                           sequence, log_time_ns, publish_time_ns)
            buf += cdr_bytes
            self._chunk_messages += 1
            channel.count += 1
            if self._message_count == 0:
                self._start = self._end = log_time_ns
            elif log_time_ns < self._start:
                self._start = log_time_ns
            elif log_time_ns > self._end:
                self._end = log_time_ns
            self._message_count += 1
            if sim_time_ns is not None:
                self._sim_count += 1
                if not self._sim_range:
                    self._sim_range = [sim_time_ns, sim_time_ns]
                elif sim_time_ns < self._sim_range[0]:
                    self._sim_range[0] = sim_time_ns
                elif sim_time_ns > self._sim_range[1]:
                    self._sim_range[1] = sim_time_ns
            if len(buf) >= self._chunk_size or (
                    self._chunk_interval is not None and self._chunk_end - self._chunk_start >= self._chunk_interval):
                self._finish_chunk()

    def _finish_chunk(self) -> None:
        """Write the open chunk and its message index in one piece; sync it when asked. Lock held."""
        if self._chunk_messages == 0:
            return
        data = bytes(self._buf)
        payload = self._compressor(data) if self._compressor is not None else data
        chunk_record = rec.chunk(self._chunk_start, self._chunk_end, len(data), zlib.crc32(data),
                                 self._compression, payload)
        chunk_offset = self._pos
        pieces = [chunk_record]
        pos = chunk_offset + len(chunk_record)
        index_start = pos
        offsets = {}
        for cid in sorted(self._index):
            pairs = self._index[cid]
            if cid in self._unsorted:
                ordered = sorted(zip(pairs[0::2], pairs[1::2], strict=True))
                pairs = array("Q", [v for pair in ordered for v in pair])
            if sys.byteorder != "little":
                pairs = array("Q", pairs)
                pairs.byteswap()
            index_record = rec.message_index(cid, pairs.tobytes())
            offsets[cid] = pos
            pieces.append(index_record)
            pos += len(index_record)
        self._emit(b"".join(pieces))
        if self._fsync:
            os.fsync(self._file.fileno())
        self._chunk_indexes.append(rec.chunk_index(
            self._chunk_start, self._chunk_end, chunk_offset, len(chunk_record), offsets, pos - index_start,
            self._compression, len(payload), len(data)))
        self._reset_chunk()

    def flush(self) -> None:
        """Close the open chunk now (written, and synced when ``fsync``), e.g. from a periodic timer."""
        with self._lock:
            self._check_open()
            self._finish_chunk()

    # ------------------------------------------------------------------------------------------- closing

    def _check_open(self) -> None:
        if self._closed:
            raise BagWriteError(f"bag {str(self.bag_dir)!r} is already closed")

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return self._message_count

    def topic_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return {name: ch.count for name, ch in self._channels.items()}

    def metadata(self) -> dict[str, Any]:
        """The BagMetadata map (version 9) of what has been written so far."""
        custom = dict(self._custom)
        if self._sim_range:
            custom["micropos_sim_time_start_ns"] = str(self._sim_range[0])
            custom["micropos_sim_time_end_ns"] = str(self._sim_range[1])
            custom["micropos_sim_time_messages"] = str(self._sim_count)
        return bag_metadata(
            relative_file=self.relative_file, starting_time_ns=self._start, duration_ns=self._end - self._start,
            message_count=self._message_count, ros_distro=self._ros_distro, custom_data=custom,
            topics=[{"name": ch.name, "type": ch.type, "offered_qos_profiles": ch.qos,
                     "type_description_hash": ch.hash, "message_count": ch.count}
                    for ch in self._channels.values()])

    def close(self) -> None:
        """Finish the file (last chunk, rosbag2 metadata record, summary, footer) and write metadata.yaml.

        Idempotent and thread-safe. On SIGINT/SIGTERM call it from the main loop after the handler has set a
        flag (rclpy's spin returns on SIGINT): a handler that runs close() itself may interrupt a write() on
        the same thread, which holds the lock, and would wait for it forever.
        """
        with self._lock:
            if self._closed:
                return
            try:
                self._finish_chunk()
                meta = self.metadata()
                meta_offset = self._pos
                meta_record = rec.metadata("rosbag2", {"serialized_metadata": serialized_metadata(meta)})
                self._emit(meta_record + rec.data_end(0))
                summary_start = self._pos
                groups = [(rec.OP_SCHEMA, self._schema_records), (rec.OP_CHANNEL, self._channel_records),
                          (rec.OP_STATISTICS, [rec.statistics(
                              self._message_count, len(self._schemas), len(self._channels), 1,
                              len(self._chunk_indexes), self._start, self._end,
                              {ch.id: ch.count for ch in self._channels.values()})]),
                          (rec.OP_CHUNK_INDEX, self._chunk_indexes),
                          (rec.OP_METADATA_INDEX, [rec.metadata_index(meta_offset, len(meta_record), "rosbag2")])]
                summary = bytearray()
                offsets = []
                for opcode, records in groups:
                    if not records:
                        continue
                    group = b"".join(records)
                    offsets.append(rec.summary_offset(opcode, summary_start + len(summary), len(group)))
                    summary += group
                summary_offset_start = summary_start + len(summary)
                summary += b"".join(offsets)
                footer = rec.footer_prefix(summary_start, summary_offset_start)
                crc = zlib.crc32(footer, zlib.crc32(summary))
                self._emit(bytes(summary) + footer + crc.to_bytes(4, "little") + rec.MAGIC)
                if self._fsync:
                    os.fsync(self._file.fileno())
            finally:
                self._file.close()
                self._closed = True
            tmp = self.metadata_path.with_name("metadata.yaml.tmp")
            with open(tmp, "w", encoding="utf-8") as out:
                out.write(metadata_yaml(meta))
                out.flush()
                if self._fsync:
                    os.fsync(out.fileno())
            os.replace(tmp, self.metadata_path)

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

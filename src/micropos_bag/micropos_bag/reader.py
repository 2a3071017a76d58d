"""Reading our bags back: open a bag directory or a .mcap file, tolerate a truncated tail, repair, info, decode.

* :class:`BagReader` opens a rosbag2 bag directory (``metadata.yaml`` + one ``.mcap``), a directory holding
  a single ``.mcap`` without metadata (what a killed recorder leaves), or a ``.mcap`` file. A finished file
  is described from its summary section; an unfinished one (no footer: SIGKILL, power loss, a cut copy) is
  a :class:`TruncatedBagError` unless ``tolerate_truncation=True``, in which case everything up to the last
  sound record (for our writer: the last complete chunk) is read.
* :func:`repair_bag` rewrites such a bag as a finished one and says how many messages it recovered.
* :class:`MessageDecoder` turns CDR bytes into message objects with the definitions stored in the bag itself
  (rosbags' pure-Python CDR deserializer), so it needs neither rclpy nor the message packages to be built.
* :func:`flatten` turns a decoded message into ``{"header.stamp.sec": ..., "estimate[0]": ...}`` columns.

Times are ns since the Unix epoch (log time = receive time). Pure Python: no rclpy.
"""

from __future__ import annotations

import dataclasses
import mmap
import os
import shutil
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from micropos_common.batches import items_of

from . import mcap_records as rec
from .lock import writer_pid
from .metadata import MetadataError, check_type_hash, metadata_yaml, parse_qos_profiles, read_metadata_yaml
from .writer import BagWriter


class BagError(ValueError):
    """A path that cannot be read as a bag, or a bad request about one."""


class NotABagError(BagError):
    """The path does not exist or holds no rosbag2/MCAP bag."""


class TruncatedBagError(BagError):
    """The MCAP file was not finished (no footer); ``recoverable_messages`` can be read back or repaired."""

    def __init__(self, message: str, recoverable_messages: int) -> None:
        super().__init__(message)
        self.recoverable_messages = recoverable_messages


class BagBeingWrittenError(BagError):
    """The bag's MCAP file is held by a live writer (``pid``; -1 where the system does not tell which)."""

    def __init__(self, path: Path, pid: int):
        self.path, self.pid = Path(path), pid
        who = f"process {pid}" if pid > 0 else "another process"
        super().__init__(f"{path} is being written by {who} (a live recorder holds its lock): stop that recorder "
                         "or let its job end first; a bag being written is not repaired")


class TopicNotFoundError(BagError):
    """A topic the bag does not hold."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: its channel and schema, and how many messages it has."""

    name: str
    type: str
    count: int
    message_encoding: str
    offered_qos_profiles: str
    type_hash: str
    definition: str
    schema_encoding: str


@dataclass(frozen=True)
class BagMessage:
    """One recorded message: raw CDR bytes and the two times (ns)."""

    topic: str
    type: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


def resolve_bag(path: str | os.PathLike) -> tuple[Path, Path, dict | None]:
    """``path`` -> (bag directory, .mcap file, metadata.yaml map or None); NotABagError when it is none."""
    path = Path(path)
    if not path.exists():
        raise NotABagError(f"{str(path)!r} does not exist")
    if path.is_file():
        if path.name == "metadata.yaml":
            return resolve_bag(path.parent)
        if path.suffix != ".mcap":
            raise NotABagError(f"{str(path)!r} is neither a bag directory nor a .mcap file")
        meta = None
        meta_path = path.parent / "metadata.yaml"
        if meta_path.is_file():
            try:
                meta = read_metadata_yaml(meta_path.read_text(encoding="utf-8"))
            except (MetadataError, OSError, UnicodeDecodeError):
                meta = None
            if meta is not None and path.name not in [Path(p).name for p in meta.get("relative_file_paths", [])]:
                meta = None
        return path.parent, path, meta
    meta_path = path / "metadata.yaml"
    if meta_path.is_file():
        try:
            meta = read_metadata_yaml(meta_path.read_text(encoding="utf-8"))
        except UnicodeDecodeError as exc:
            raise NotABagError(f"{str(meta_path)!r} is not UTF-8 text: {exc}") from exc
        except MetadataError as exc:
            raise NotABagError(f"{str(meta_path)!r}: {exc}") from exc
        if meta.get("storage_identifier") != "mcap":
            raise NotABagError(f"bag {str(path)!r} uses storage {meta.get('storage_identifier')!r}; only mcap is read")
        files = meta.get("relative_file_paths") or []
        if len(files) != 1:
            raise NotABagError(f"bag {str(path)!r} lists {len(files)} storage files; only single-file bags are read")
        mcap_path = path / Path(files[0]).name
        if not mcap_path.is_file():
            raise NotABagError(f"bag {str(path)!r}: its metadata.yaml names {files[0]!r}, which is missing")
        return path, mcap_path, meta
    candidates = sorted(p for p in path.glob("*.mcap") if p.is_file())
    if not candidates:
        raise NotABagError(f"{str(path)!r} holds neither a metadata.yaml nor a .mcap file: not a bag")
    if len(candidates) > 1:
        raise NotABagError(f"{str(path)!r} has no metadata.yaml and {len(candidates)} .mcap files; name one")
    return path, candidates[0], None


class BagReader:
    """A bag opened for reading (see the module docstring). Use as a context manager or call close()."""

    def __init__(self, path: str | os.PathLike, *, tolerate_truncation: bool = False) -> None:
        self.bag_dir, self.mcap_path, self.metadata_yaml = resolve_bag(path)
        self._file = open(self.mcap_path, "rb")  # noqa: SIM115 -- closed in close()
        try:
            size = os.fstat(self._file.fileno()).st_size
            if size < len(rec.MAGIC):
                raise NotABagError(f"{str(self.mcap_path)!r} is {size} bytes long: not an MCAP file")
            self._data = mmap.mmap(self._file.fileno(), 0, access=mmap.ACCESS_READ)
            self.size_bytes = size
            self._open(tolerate_truncation)
        except BaseException:
            self.close()
            raise

    def _open(self, tolerate_truncation: bool) -> None:
        if self._data[:len(rec.MAGIC)] != rec.MAGIC:
            raise NotABagError(f"{str(self.mcap_path)!r} is not an MCAP file (bad magic)")
        try:
            summary = rec.read_summary(self._data)
        except (rec.McapFormatError, ValueError) as exc:
            summary = None
            self.truncation_reason = f"the summary is damaged ({exc})"
        else:
            self.truncation_reason = "" if summary is not None else "the file has no footer (recording not finished)"
        self.finished = summary is not None
        self.intact = self.finished and summary.has_statistics
        self.rosbag2_metadata: dict | None = None
        try:
            self.profile, self.library = rec.read_header(self._data)
        except rec.McapFormatError as exc:
            raise NotABagError(f"{str(self.mcap_path)!r}: {exc}") from exc
        if self.intact:
            self._schemas, self._channels = summary.schemas, summary.channels
            self._counts = dict(summary.channel_message_counts)
            self.message_count = summary.message_count
            self.start_ns, self.end_ns = summary.message_start_time, summary.message_end_time
            self.chunk_count = summary.chunk_count
            self.compressions = sorted(summary.compressions)
            for offset, length in summary.metadata_offsets.get("rosbag2", []):
                try:
                    record = rec.read_metadata_at(self._data, offset, length)
                    self.rosbag2_metadata = yaml.safe_load(record.metadata.get("serialized_metadata", "")) or None
                except (rec.McapFormatError, yaml.YAMLError):
                    self.rosbag2_metadata = None
            self._scan = None
            return
        scan = rec.ScanResult()
        counts: dict[int, int] = {}
        start = end = None
        for channel, message in rec.walk(self._data, scan):
            counts[channel.id] = counts.get(channel.id, 0) + 1
            start = message.log_time if start is None else min(start, message.log_time)
            end = message.log_time if end is None else max(end, message.log_time)
        self._scan = scan
        if self.finished:  # a finished file without statistics (another writer): read, not truncated
            self.intact = True
            self.truncation_reason = ""
        elif scan.complete:
            self.truncation_reason = f"{self.truncation_reason}; the data section is whole"
        else:
            self.truncation_reason = f"{self.truncation_reason}; {scan.stop_reason}"
        if not self.intact and not tolerate_truncation:
            raise TruncatedBagError(
                f"bag {str(self.bag_dir)!r} is truncated: {self.truncation_reason}. {scan.message_count} messages "
                f"in complete chunks can be recovered with 'micropos bag repair {self.bag_dir}'",
                scan.message_count)
        self._schemas, self._channels, self._counts = scan.schemas, scan.channels, counts
        self.message_count = scan.message_count
        self.start_ns, self.end_ns = start or 0, end or 0
        self.chunk_count = scan.chunk_count
        self.compressions = sorted(scan.compressions)
        for meta in scan.metadata:
            if meta.name == "rosbag2":
                try:
                    self.rosbag2_metadata = yaml.safe_load(meta.metadata.get("serialized_metadata", "")) or None
                except yaml.YAMLError:
                    self.rosbag2_metadata = None

    # ------------------------------------------------------------------------------------------ queries

    @property
    def valid_bytes(self) -> int:
        """Bytes up to the end of the last sound record (the whole file when it is finished)."""
        return self._scan.valid_bytes if self._scan is not None and not self.finished else self.size_bytes

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0

    @property
    def topics(self) -> list[TopicInfo]:
        """The topics in channel order."""
        out = []
        for cid in sorted(self._channels):
            ch = self._channels[cid]
            schema = self._schemas.get(ch.schema_id)
            out.append(TopicInfo(
                name=ch.topic, type=schema.name if schema else "", count=self._counts.get(cid, 0),
                message_encoding=ch.message_encoding, offered_qos_profiles=ch.metadata.get("offered_qos_profiles", ""),
                type_hash=ch.metadata.get("topic_type_hash", ""),
                definition=schema.data.decode("utf-8", errors="replace") if schema else "",
                schema_encoding=schema.encoding if schema else ""))
        return out

    def topic(self, name: str) -> TopicInfo:
        for info in self.topics:
            if info.name == name:
                return info
        known = ", ".join(t.name for t in self.topics) or "none"
        raise TopicNotFoundError(f"bag {str(self.bag_dir)!r} has no topic {name!r} (topics: {known})")

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """The messages in file order (for our writer: chunk by chunk, receive order), optionally of some topics."""
        wanted = None
        if topics is not None:
            wanted = set(topics)
            for name in wanted:
                self.topic(name)
        types = {cid: (self._schemas[ch.schema_id].name if ch.schema_id in self._schemas else "")
                 for cid, ch in self._channels.items()}
        for channel, message in rec.walk(self._data, rec.ScanResult()):
            if wanted is not None and channel.topic not in wanted:
                continue
            yield BagMessage(channel.topic, types.get(channel.id, ""), message.log_time, message.publish_time,
                             message.sequence, message.data)

    def close(self) -> None:
        data = getattr(self, "_data", None)
        if data is not None:
            self._data = None
            try:
                data.close()
            except BufferError:  # a view is still alive (a suspended messages() or a traceback): unmapped on GC
                pass
        if getattr(self, "_file", None) is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------- repair


@dataclass
class RepairReport:
    """What :func:`repair_bag` did."""

    bag_dir: Path
    mcap_path: Path
    was_intact: bool
    recovered_messages: int
    topic_counts: dict[str, int] = field(default_factory=dict)
    lost_bytes: int = 0
    reason: str = ""
    backup_path: Path | None = None


def repair_bag(path: str | os.PathLike, out_dir: str | os.PathLike | None = None) -> RepairReport:
    """Rewrite an unfinished bag as a finished one with every message that can be read back.

    ``out_dir`` None: in place; the damaged file is kept beside it as ``<name>.mcap.truncated`` and
    metadata.yaml is (re)written. Otherwise a new bag directory ``out_dir`` (must not exist or be empty).
    A finished bag repaired in place is left alone (its metadata.yaml is restored if missing).
    BagError (NotABagError, ...) on a path that is not a bag.
    """
    in_place = out_dir is None
    with BagReader(path, tolerate_truncation=True) as reader:
        bag_dir, mcap_path = reader.bag_dir, reader.mcap_path
        pid = writer_pid(mcap_path)
        if pid:
            raise BagBeingWrittenError(mcap_path, pid)
        if reader.intact and in_place:
            report = RepairReport(bag_dir, mcap_path, True, reader.message_count,
                                  {t.name: t.count for t in reader.topics}, 0, "the bag is finished; nothing to do")
            meta = reader.rosbag2_metadata
            if reader.metadata_yaml is None and Path(path).is_dir() and isinstance(meta, dict):
                (bag_dir / "metadata.yaml").write_text(metadata_yaml(meta), encoding="utf-8")
                report.reason += "; metadata.yaml restored from the rosbag2 record"
            return report
        work_dir = bag_dir.parent / f".{bag_dir.name}.repair-{os.getpid()}" if in_place else Path(out_dir)
        compression = next((c for c in reader.compressions if c), "none")
        writer = BagWriter(work_dir, compression=compression, custom_data=_custom_data_of(reader.metadata_yaml),
                           file_name=mcap_path.name if in_place else None)
        try:
            for info in reader.topics:
                try:
                    qos = parse_qos_profiles(info.offered_qos_profiles)
                except ValueError:
                    qos = []
                type_hash = info.type_hash if _is_type_hash(info.type_hash) else ""
                writer.add_topic(info.name, info.type, qos, type_hash, definition=info.definition)
            for msg in reader.messages():
                writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns, sequence=msg.sequence)
        finally:
            writer.close()
        valid = reader.valid_bytes
        report = RepairReport(bag_dir if in_place else work_dir, writer.mcap_path, reader.intact,
                              writer.message_count, writer.topic_counts(), reader.size_bytes - valid,
                              reader.truncation_reason)
    if in_place:
        backup = mcap_path.with_name(mcap_path.name + ".truncated")
        os.replace(mcap_path, backup)
        os.replace(work_dir / mcap_path.name, mcap_path)
        if Path(path).is_dir() or (bag_dir / "metadata.yaml").exists():
            os.replace(work_dir / "metadata.yaml", bag_dir / "metadata.yaml")
        shutil.rmtree(work_dir, ignore_errors=True)
        report.mcap_path = mcap_path
        report.backup_path = backup
    return report


def _is_type_hash(text: str) -> bool:
    try:
        check_type_hash(text)
    except ValueError:
        return False
    return True


def _custom_data_of(meta: dict | None) -> dict[str, str] | None:
    custom = (meta or {}).get("custom_data")
    if isinstance(custom, dict):
        return {str(k): str(v) for k, v in custom.items()}
    return None


# -------------------------------------------------------------------------------------------- decoding


class MessageDecoder:
    """CDR bytes -> message objects, from the ros2msg definitions stored in the bag.

    Uses rosbags' typestore (pure Python, independent of rclpy and of whether the message packages are
    built or sourced); fields are attributes, primitive arrays are numpy arrays.
    """

    def __init__(self, topics: Iterable[TopicInfo]) -> None:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        self._store = get_typestore(Stores.EMPTY)
        types: dict = {}
        for info in topics:
            if info.schema_encoding != "ros2msg":
                raise BagError(f"topic {info.name}: schema encoding {info.schema_encoding!r} is not ros2msg")
            try:
                types.update(get_types_from_msg(info.definition, info.type))
            except Exception as exc:  # rosbags raises its own parser errors
                raise BagError(f"topic {info.name}: cannot parse the definition of {info.type}: {exc}") from exc
        self._store.register(types)

    def decode(self, message: BagMessage) -> Any:
        try:
            return self._store.deserialize_cdr(message.data, message.type)
        except Exception as exc:  # truncated or foreign bytes
            raise BagError(f"message on {message.topic} at {message.log_time_ns} does not decode as "
                           f"{message.type}: {exc}") from exc


    def decode_items(self, message: BagMessage) -> list[Any]:
        """The message's per-step records: the items of a batch (micropos_common.batches: /pickup/raw,
        /pickup/estimate, /plant/truth), oldest first, or ``[the message]`` for any other type."""
        return items_of(message.type, self.decode(message))


def flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    """A decoded message -> ordered ``{column: scalar}``: nested fields dotted, array items as ``name[i]``."""
    out: dict[str, Any] = {}
    _flatten_into(obj, prefix, out)
    return out


def _is_class_var(annotation: Any) -> bool:
    # rosbags' generated classes declare constants as ClassVar under postponed annotations (a string), which
    # dataclasses then lists as fields.
    text = annotation if isinstance(annotation, str) else repr(annotation)
    return text.startswith(("ClassVar", "typing.ClassVar"))


def _flatten_into(obj: Any, prefix: str, out: dict[str, Any]) -> None:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        for f in dataclasses.fields(obj):
            if f.name.startswith("__") or _is_class_var(f.type):  # __msgtype__ and the constants: not fields
                continue
            _flatten_into(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name, out)
        return
    if isinstance(obj, (list, tuple)) or (hasattr(obj, "shape") and hasattr(obj, "tolist")):
        items = obj.tolist() if hasattr(obj, "tolist") else obj
        for i, item in enumerate(items):
            _flatten_into(item, f"{prefix}[{i}]", out)
        return
    out[prefix] = obj

"""MCAP records: their byte layout (encode) and a sequential scan that stops cleanly at a truncated tail.

An MCAP file (https://mcap.dev/spec) is ``MAGIC, Header, data records..., DataEnd, summary records...,
Footer, MAGIC`` with ``MAGIC = 89 'MCAP0' 0D 0A``. Every record is ``opcode (u8), length (u64), body``,
all integers little endian; a string is ``u32 byte length + UTF-8``, a byte array ``u32 length + bytes``
(u64 for chunk records), a map ``u32 byte length + entries``. The records used here:

=============  ======  ===================================================================================
record         opcode  body
=============  ======  ===================================================================================
Header         0x01    profile (str), library (str)
Footer         0x02    summary_start (u64), summary_offset_start (u64), summary_crc (u32)
Schema         0x03    id (u16), name (str), encoding (str), data (u32-prefixed bytes)
Channel        0x04    id (u16), schema_id (u16), topic (str), message_encoding (str), metadata (map str->str)
Message        0x05    channel_id (u16), sequence (u32), log_time (u64), publish_time (u64), data (rest)
Chunk          0x06    start (u64), end (u64), uncompressed_size (u64), uncompressed_crc (u32),
                       compression (str), records (u64-prefixed bytes)
MessageIndex   0x07    channel_id (u16), u32 byte length + (log_time u64, offset u64) pairs
ChunkIndex     0x08    start, end, chunk_start_offset, chunk_length (u64 each), message_index_offsets
                       (map u16->u64), message_index_length (u64), compression (str), compressed_size,
                       uncompressed_size (u64)
Statistics     0x0B    message_count (u64), schema_count (u16), channel_count, attachment_count,
                       metadata_count, chunk_count (u32 each), start, end (u64), channel_message_counts
                       (map u16->u64)
Metadata       0x0C    name (str), metadata (map str->str)
MetadataIndex  0x0D    offset (u64), length (u64), name (str)
SummaryOffset  0x0E    group_opcode (u8), group_start (u64), group_length (u64)
DataEnd        0x0F    data_section_crc (u32)
=============  ======  ===================================================================================

Times are ns (u64). CRCs are zlib CRC-32 (0 = not computed).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

RECORD_PREFIX = struct.Struct("<BQ")
MESSAGE_PREFIX = struct.Struct("<BQHIQQ")
"""opcode, length, channel_id, sequence, log_time, publish_time: the 31 bytes before a message's data."""
MESSAGE_HEADER_SIZE = 22
"""Body bytes of a Message record before its data (u16 + u32 + u64 + u64)."""
FOOTER_SIZE = RECORD_PREFIX.size + 8 + 8 + 4

COMPRESSIONS = ("", "zstd", "lz4")


class McapFormatError(ValueError):
    """Bytes that are not a well-formed MCAP record."""


def _str(text: str) -> bytes:
    raw = text.encode("utf-8")
    return struct.pack("<I", len(raw)) + raw


def _bytes32(data: bytes) -> bytes:
    return struct.pack("<I", len(data)) + data


def _str_map(entries: Mapping[str, str]) -> bytes:
    body = b"".join(_str(k) + _str(v) for k, v in entries.items())
    return _bytes32(body)


def record(opcode: int, body: bytes) -> bytes:
    """One record: opcode, u64 body length, body."""
    return RECORD_PREFIX.pack(opcode, len(body)) + body


def header(profile: str, library: str) -> bytes:
    return record(OP_HEADER, _str(profile) + _str(library))


def schema(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return record(OP_SCHEMA, struct.pack("<H", schema_id) + _str(name) + _str(encoding) + _bytes32(data))


def channel(channel_id: int, schema_id: int, topic: str, message_encoding: str,
            metadata: Mapping[str, str]) -> bytes:
    return record(OP_CHANNEL, struct.pack("<HH", channel_id, schema_id) + _str(topic) + _str(message_encoding)
                  + _str_map(metadata))


def chunk(start: int, end: int, uncompressed_size: int, uncompressed_crc: int, compression: str,
          data: bytes) -> bytes:
    body = struct.pack("<QQQI", start, end, uncompressed_size, uncompressed_crc) + _str(compression)
    return record(OP_CHUNK, body + struct.pack("<Q", len(data)) + data)


def message_index(channel_id: int, pairs: bytes) -> bytes:
    """``pairs``: the packed ``(log_time u64, offset u64)`` entries, already in log-time order."""
    return record(OP_MESSAGE_INDEX, struct.pack("<H", channel_id) + _bytes32(pairs))


def chunk_index(start: int, end: int, chunk_start_offset: int, chunk_length: int,
                message_index_offsets: Mapping[int, int], message_index_length: int, compression: str,
                compressed_size: int, uncompressed_size: int) -> bytes:
    offsets = b"".join(struct.pack("<HQ", cid, off) for cid, off in sorted(message_index_offsets.items()))
    body = (struct.pack("<QQQQ", start, end, chunk_start_offset, chunk_length) + _bytes32(offsets)
            + struct.pack("<Q", message_index_length) + _str(compression)
            + struct.pack("<QQ", compressed_size, uncompressed_size))
    return record(OP_CHUNK_INDEX, body)


def statistics(message_count: int, schema_count: int, channel_count: int, metadata_count: int,
               chunk_count: int, start: int, end: int, channel_message_counts: Mapping[int, int]) -> bytes:
    counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(channel_message_counts.items()))
    body = struct.pack("<QHIIIIQQ", message_count, schema_count, channel_count, 0, metadata_count,
                       chunk_count, start, end) + _bytes32(counts)
    return record(OP_STATISTICS, body)


def metadata(name: str, entries: Mapping[str, str]) -> bytes:
    return record(OP_METADATA, _str(name) + _str_map(entries))


def metadata_index(offset: int, length: int, name: str) -> bytes:
    return record(OP_METADATA_INDEX, struct.pack("<QQ", offset, length) + _str(name))


def summary_offset(group_opcode: int, group_start: int, group_length: int) -> bytes:
    return record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", group_opcode, group_start, group_length))


def data_end(data_section_crc: int = 0) -> bytes:
    return record(OP_DATA_END, struct.pack("<I", data_section_crc))


def footer_prefix(summary_start: int, summary_offset_start: int) -> bytes:
    """The footer up to (not including) its CRC: the bytes the summary CRC covers after the summary."""
    return RECORD_PREFIX.pack(OP_FOOTER, 20) + struct.pack("<QQ", summary_start, summary_offset_start)


# --------------------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class SchemaRecord:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class MessageRecord:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class MetadataRecord:
    name: str
    metadata: dict[str, str]


class _Cursor:
    """Reads little-endian fields from a bytes-like body; McapFormatError past its end."""

    def __init__(self, data: bytes | memoryview) -> None:
        self.data = memoryview(data)
        self.pos = 0

    def take(self, n: int) -> memoryview:
        if n < 0 or self.pos + n > len(self.data):
            raise McapFormatError("record field runs past the end of its record")
        out = self.data[self.pos:self.pos + n]
        self.pos += n
        return out

    def unpack(self, fmt: struct.Struct) -> tuple:
        return fmt.unpack(self.take(fmt.size))

    def u16(self) -> int:
        return self.unpack(_U16)[0]

    def u32(self) -> int:
        return self.unpack(_U32)[0]

    def u64(self) -> int:
        return self.unpack(_U64)[0]

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode("utf-8")
        except UnicodeDecodeError as exc:
            raise McapFormatError(f"string field is not UTF-8: {exc}") from exc

    def str_map(self) -> dict[str, str]:
        sub = _Cursor(self.take(self.u32()))
        out = {}
        while sub.pos < len(sub.data):
            key = sub.string()
            out[key] = sub.string()
        return out


_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_MSG_BODY = struct.Struct("<HIQQ")


def parse_schema(body: bytes | memoryview) -> SchemaRecord:
    cur = _Cursor(body)
    sid = cur.u16()
    name = cur.string()
    encoding = cur.string()
    data = bytes(cur.take(cur.u32()))
    return SchemaRecord(sid, name, encoding, data)


def parse_channel(body: bytes | memoryview) -> ChannelRecord:
    cur = _Cursor(body)
    cid = cur.u16()
    sid = cur.u16()
    topic = cur.string()
    enc = cur.string()
    return ChannelRecord(cid, sid, topic, enc, cur.str_map())


def parse_metadata(body: bytes | memoryview) -> MetadataRecord:
    cur = _Cursor(body)
    name = cur.string()
    return MetadataRecord(name, cur.str_map())


def decompress(compression: str, data: bytes | memoryview, uncompressed_size: int) -> bytes:
    """Chunk records of one chunk, decompressed; McapFormatError on an unknown or corrupt compression."""
    try:
        if compression == "":
            return bytes(data)
        if compression == "zstd":
            import zstandard
            return zstandard.ZstdDecompressor().decompress(bytes(data), max_output_size=uncompressed_size)
        if compression == "lz4":
            import lz4.frame
            return lz4.frame.decompress(bytes(data))
    except Exception as exc:  # a damaged frame: the libraries raise their own error types
        raise McapFormatError(f"{compression} chunk does not decompress: {exc}") from exc
    raise McapFormatError(f"unsupported chunk compression {compression!r}")


def parse_chunk(body: bytes | memoryview) -> tuple[str, list]:
    """A Chunk body -> (compression, the records inside: SchemaRecord | ChannelRecord | MessageRecord).

    Checks the uncompressed size and, when it is not 0, the CRC; McapFormatError when either disagrees.
    """
    cur = _Cursor(body)
    cur.u64()
    cur.u64()
    size = cur.u64()
    crc = cur.u32()
    compression = cur.string()
    data = decompress(compression, cur.take(cur.u64()), size)
    if len(data) != size:
        raise McapFormatError(f"chunk decompresses to {len(data)} bytes, its header says {size}")
    if crc and zlib.crc32(data) != crc:
        raise McapFormatError("chunk CRC mismatch")
    out: list = []
    view = memoryview(data)
    pos = 0
    while pos < len(view):
        if pos + RECORD_PREFIX.size > len(view):
            raise McapFormatError("chunk ends inside a record prefix")
        opcode, length = RECORD_PREFIX.unpack_from(view, pos)
        pos += RECORD_PREFIX.size
        if pos + length > len(view):
            raise McapFormatError("chunk record runs past the end of the chunk")
        rec_body = view[pos:pos + length]
        pos += length
        if opcode == OP_MESSAGE:
            if length < MESSAGE_HEADER_SIZE:
                raise McapFormatError("message record shorter than its header")
            cid, seq, log_time, pub_time = _MSG_BODY.unpack_from(rec_body, 0)
            out.append(MessageRecord(cid, seq, log_time, pub_time, bytes(rec_body[MESSAGE_HEADER_SIZE:])))
        elif opcode == OP_SCHEMA:
            out.append(parse_schema(rec_body))
        elif opcode == OP_CHANNEL:
            out.append(parse_channel(rec_body))
    return compression, out


@dataclass
class ScanResult:
    """What a sequential scan found: everything up to the first incomplete or damaged record."""

    profile: str = ""
    library: str = ""
    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)
    metadata: list[MetadataRecord] = field(default_factory=list)
    compressions: set[str] = field(default_factory=set)
    chunk_count: int = 0
    complete: bool = False
    """True when the scan reached DataEnd (the data section is whole)."""
    valid_bytes: int = 0
    """Offset just past the last record that was read in full and was sound."""
    message_count: int = 0
    stop_reason: str = ""


def walk(data: bytes | memoryview, res: ScanResult) -> Iterator[tuple[ChannelRecord, MessageRecord]]:
    """Walk the data section of MCAP bytes in file order, tolerating a truncated or damaged tail.

    Yields ``(channel, message)`` for every message of every sound chunk (and loose message), in file order,
    and fills ``res`` as it goes. The walk stops at DataEnd, at the end of the bytes, or at the first record
    that is incomplete, fails its CRC or does not parse (``res.stop_reason`` says which); a damaged chunk
    yields none of its messages. McapFormatError if the bytes do not start with the MCAP magic and a Header.
    """
    view = memoryview(data)
    if bytes(view[:len(MAGIC)]) != MAGIC:
        raise McapFormatError("not an MCAP file (bad magic)")
    pos = len(MAGIC)
    first = True
    while True:
        if pos + RECORD_PREFIX.size > len(view):
            res.stop_reason = "the file ends before its data section is closed (no DataEnd record)"
            break
        opcode, length = RECORD_PREFIX.unpack_from(view, pos)
        body_start = pos + RECORD_PREFIX.size
        if body_start + length > len(view):
            res.stop_reason = f"the record at byte {pos} (opcode 0x{opcode:02x}) is cut off by the end of the file"
            break
        body = view[body_start:body_start + length]
        records: list = []
        try:
            if first:
                if opcode != OP_HEADER:
                    raise McapFormatError("first record is not a Header")
                cur = _Cursor(body)
                res.profile = cur.string()
                res.library = cur.string()
                first = False
            elif opcode == OP_SCHEMA:
                schema_rec = parse_schema(body)
                res.schemas[schema_rec.id] = schema_rec
            elif opcode == OP_CHANNEL:
                channel_rec = parse_channel(body)
                res.channels[channel_rec.id] = channel_rec
            elif opcode == OP_CHUNK:
                compression, records = parse_chunk(body)
                _register(res, records)
                res.chunk_count += 1
                res.compressions.add(compression)
            elif opcode == OP_MESSAGE:
                if length < MESSAGE_HEADER_SIZE:
                    raise McapFormatError("message record shorter than its header")
                cid, seq, log_time, pub_time = _MSG_BODY.unpack_from(body, 0)
                records = [MessageRecord(cid, seq, log_time, pub_time, bytes(body[MESSAGE_HEADER_SIZE:]))]
                _register(res, records)
            elif opcode == OP_METADATA:
                res.metadata.append(parse_metadata(body))
            elif opcode == OP_DATA_END:
                res.complete = True
                res.valid_bytes = body_start + length
                break
        except (McapFormatError, struct.error) as exc:
            if first:
                raise McapFormatError(f"not a readable MCAP file: {exc}") from exc
            res.stop_reason = f"the record at byte {pos} (opcode 0x{opcode:02x}) is damaged: {exc}"
            break
        pos = body_start + length
        res.valid_bytes = pos
        for message in records:
            if isinstance(message, MessageRecord):
                res.message_count += 1
                yield res.channels[message.channel_id], message
    if first:
        raise McapFormatError("not a readable MCAP file: no Header record")


def scan(data: bytes | memoryview) -> ScanResult:
    """Walk all of ``data`` (see :func:`walk`) and return what was found, without keeping the messages."""
    res = ScanResult()
    for _ in walk(data, res):
        pass
    return res


def _register(res: ScanResult, records: list) -> None:
    """Register a chunk's schemas and channels; McapFormatError if a message names an unknown channel.

    All or nothing: this runs before any message of the chunk is handed out.
    """
    for item in records:
        if isinstance(item, SchemaRecord):
            res.schemas[item.id] = item
        elif isinstance(item, ChannelRecord):
            res.channels[item.id] = item
    for item in records:
        if isinstance(item, MessageRecord) and item.channel_id not in res.channels:
            raise McapFormatError(f"message on unknown channel {item.channel_id}")


def read_header(data: bytes | memoryview) -> tuple[str, str]:
    """(profile, library) of the Header record after the magic; McapFormatError if it is not there."""
    view = memoryview(data)
    if bytes(view[:len(MAGIC)]) != MAGIC:
        raise McapFormatError("not an MCAP file (bad magic)")
    pos = len(MAGIC)
    if pos + RECORD_PREFIX.size > len(view):
        raise McapFormatError("the file ends inside its Header record")
    opcode, length = RECORD_PREFIX.unpack_from(view, pos)
    if opcode != OP_HEADER:
        raise McapFormatError("the first record is not a Header")
    if pos + RECORD_PREFIX.size + length > len(view):
        raise McapFormatError("the file ends inside its Header record")
    cur = _Cursor(view[pos + RECORD_PREFIX.size:pos + RECORD_PREFIX.size + length])
    return cur.string(), cur.string()


def read_footer(data: bytes | memoryview) -> tuple[int, int, int] | None:
    """(summary_start, summary_offset_start, summary_crc) of a finished file, None if the tail is not a footer."""
    view = memoryview(data)
    if len(view) < 2 * len(MAGIC) + FOOTER_SIZE or bytes(view[-len(MAGIC):]) != MAGIC:
        return None
    start = len(view) - len(MAGIC) - FOOTER_SIZE
    opcode, length = RECORD_PREFIX.unpack_from(view, start)
    if opcode != OP_FOOTER or length != 20:
        return None
    return struct.unpack_from("<QQI", view, start + RECORD_PREFIX.size)


@dataclass
class Summary:
    """The summary section of a finished file: what ``bag info`` needs without reading the chunks."""

    schemas: dict[int, SchemaRecord] = field(default_factory=dict)
    channels: dict[int, ChannelRecord] = field(default_factory=dict)
    message_count: int = 0
    chunk_count: int = 0
    message_start_time: int = 0
    message_end_time: int = 0
    channel_message_counts: dict[int, int] = field(default_factory=dict)
    compressions: set[str] = field(default_factory=set)
    metadata_offsets: dict[str, list[tuple[int, int]]] = field(default_factory=dict)
    has_statistics: bool = False


def read_summary(data: bytes | memoryview) -> Summary | None:
    """Parse the summary section of a finished MCAP file; None when the file has no (sound) footer/summary.

    McapFormatError when the footer is there but the summary CRC or a summary record is wrong.
    """
    view = memoryview(data)
    footer = read_footer(view)
    if footer is None:
        return None
    summary_start, summary_offset_start, summary_crc = footer
    footer_start = len(view) - len(MAGIC) - FOOTER_SIZE
    if summary_start == 0:
        return None
    if not len(MAGIC) <= summary_start <= footer_start:
        raise McapFormatError(f"footer points to a summary at byte {summary_start}, outside the file")
    if summary_crc:
        crc = zlib.crc32(view[summary_start:footer_start])
        crc = zlib.crc32(view[footer_start:footer_start + RECORD_PREFIX.size + 16], crc)
        if crc != summary_crc:
            raise McapFormatError("summary CRC mismatch")
    out = Summary()
    pos = summary_start
    end = summary_offset_start if summary_offset_start else footer_start
    while pos < end:
        opcode, length = RECORD_PREFIX.unpack_from(view, pos)
        body = view[pos + RECORD_PREFIX.size:pos + RECORD_PREFIX.size + length]
        if len(body) != length:
            raise McapFormatError("summary record runs past the footer")
        cur = _Cursor(body)
        if opcode == OP_SCHEMA:
            s = parse_schema(body)
            out.schemas[s.id] = s
        elif opcode == OP_CHANNEL:
            c = parse_channel(body)
            out.channels[c.id] = c
        elif opcode == OP_STATISTICS:
            out.has_statistics = True
            out.message_count = cur.u64()
            cur.u16()
            cur.u32()
            cur.u32()
            cur.u32()
            out.chunk_count = cur.u32()
            out.message_start_time = cur.u64()
            out.message_end_time = cur.u64()
            counts = _Cursor(cur.take(cur.u32()))
            while counts.pos < len(counts.data):
                cid = counts.u16()
                out.channel_message_counts[cid] = counts.u64()
        elif opcode == OP_CHUNK_INDEX:
            for _ in range(4):
                cur.u64()
            cur.take(cur.u32())
            cur.u64()
            out.compressions.add(cur.string())
        elif opcode == OP_METADATA_INDEX:
            offset = cur.u64()
            rec_len = cur.u64()
            out.metadata_offsets.setdefault(cur.string(), []).append((offset, rec_len))
        pos += RECORD_PREFIX.size + length
    return out


def read_metadata_at(data: bytes | memoryview, offset: int, length: int) -> MetadataRecord:
    """The Metadata record a MetadataIndex points to."""
    view = memoryview(data)
    if offset + length > len(view) or length < RECORD_PREFIX.size:
        raise McapFormatError("metadata index points outside the file")
    opcode, body_len = RECORD_PREFIX.unpack_from(view, offset)
    if opcode != OP_METADATA or body_len + RECORD_PREFIX.size != length:
        raise McapFormatError("metadata index does not point to a Metadata record")
    return parse_metadata(view[offset + RECORD_PREFIX.size:offset + length])

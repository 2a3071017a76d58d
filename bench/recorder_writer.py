"""Throughput of BagWriter alone (no ROS graph): messages/s and MB/s for 100-300 byte CDR messages.

Baselines measured in the same process, on the same messages and the same disk:
  * ``raw file write``: the payloads appended to a file with no framing (the I/O ceiling);
  * ``mcap-python``: the reference ``mcap`` library's Writer (chunked, same compression, no fsync);
  * ``foxglove-sdk``: foxglove-sdk's MCAP sink (``foxglove.open_mcap``, Rust mcap writer behind a Python call per
    message; chunked 1 MiB, zstd at our level 1 / lz4 / none, chunk CRCs, single-threaded compression as ours,
    no fsync). It allows the compression, level, chunk size, profile, channel metadata and metadata records we
    write; it does not allow a message's publish time or sequence (``log()`` takes the log time; publish time =
    log time, sequence = its own per-channel counter), a chunk closed after 1 s of log time, fsync, a lock, or
    metadata.yaml (see run_foxglove). ``--foxglove-threads`` adds its default multi-threaded zstd.
Ratios are ours / baseline ("x0.55" against foxglove-sdk: ours writes 0.55 of its messages per second). The goal
is far above 20,000 messages/s (the graph publishes about 8 topics at 1 kHz in lock-step mode, i.e. well under
10,000 messages/s).

Measured (issue 14 item 3, 2-core machine shared with other work, 200,000 messages, 8 topics; fsync off unless
said): 100-300 B zstd: ours 515,000 msg/s, mcap-python 245,000 (ours x2.10), foxglove-sdk 931,000 (ours x0.55);
over every size and compression ours is x1.3-3.6 of mcap-python and x0.36-0.55 of foxglove-sdk (x0.28-0.64 with
our fsync on). The SDK is about twice as fast but does not write our bag (docs/BAGS.md, "Our writer or a
library's"), so BagWriter stays.

Run: scripts/with-env.sh python bench/recorder_writer.py [--messages N] [--foxglove-threads]
     scripts/with-env.sh python bench/recorder_writer.py --compare     # the two bags side by side
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import tempfile
import time
from pathlib import Path

from micropos_bag.writer import BagWriter

TOPICS = [f"/bench/t{i}" for i in range(8)]


def make_messages(n: int, lo: int, hi: int, seed: int = 1) -> list[tuple[str, bytes, int]]:
    rng = random.Random(seed)
    out = []
    t = 1_700_000_000_000_000_000
    for i in range(n):
        size = rng.randint(lo, hi)
        payload = b"\x00\x01\x00\x00" + bytes(rng.getrandbits(8) for _ in range(16)) + bytes(size - 20)
        t += 125_000  # 8 kHz aggregate
        out.append((TOPICS[i % len(TOPICS)], payload, t))
    return out


def run_ours(root: Path, messages, compression: str, fsync: bool) -> float:
    bag = root / f"ours_{compression}_{int(fsync)}"
    start = time.perf_counter()
    with BagWriter(bag, compression=compression, fsync=fsync) as writer:
        for topic in TOPICS:
            writer.add_topic(topic, "std_msgs/msg/ByteMultiArray", [], "", definition="uint8[] data\n")
        write = writer.write
        for topic, payload, t in messages:
            write(topic, payload, t, t)
    elapsed = time.perf_counter() - start
    shutil.rmtree(bag)
    return elapsed


def run_raw(root: Path, messages) -> float:
    path = root / "raw.bin"
    start = time.perf_counter()
    with open(path, "wb") as out:
        for _, payload, _ in messages:
            out.write(payload)
    elapsed = time.perf_counter() - start
    path.unlink()
    return elapsed


def run_mcap_python(root: Path, messages, compression: str) -> float:
    from mcap.writer import CompressionType, Writer

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
    path = root / "ref.mcap"
    start = time.perf_counter()
    with open(path, "wb") as out:
        writer = Writer(out, compression=kind)
        writer.start("ros2", "bench")
        sid = writer.register_schema("std_msgs/msg/ByteMultiArray", "ros2msg", b"uint8[] data\n")
        ids = {topic: writer.register_channel(topic, "cdr", sid, {}) for topic in TOPICS}
        for topic, payload, t in messages:
            writer.add_message(ids[topic], t, payload, t)
        writer.finish()
    elapsed = time.perf_counter() - start
    path.unlink()
    return elapsed


def run_foxglove(root: Path, messages, compression: str, threads: int | None = 0) -> float:
    """foxglove-sdk's MCAP sink: one Channel per topic (cdr, ros2msg schema, our channel metadata), profile ros2,
    in a Context of its own. Same chunk size (1 MiB), zstd level 1 as ours, lz4 at its default, CRCs on;
    ``threads`` 0 = single-threaded compression as ours (None: the SDK's default, one thread per physical CPU).
    What it cannot do: set a message's publish time or sequence (log() takes the log time only), close a chunk
    after 1 s of log time, fsync, or write metadata.yaml."""
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    kind = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, "none": None}[compression]
    options = MCAPWriteOptions(compression=kind, profile="ros2", chunk_size=1 << 20,
                               compression_level=1 if compression == "zstd" else 0, compression_threads=threads)
    path = root / "foxglove.mcap"
    start = time.perf_counter()
    context = foxglove.Context()
    writer = foxglove.open_mcap(path, context=context, writer_options=options)
    schema = foxglove.Schema(name="std_msgs/msg/ByteMultiArray", encoding="ros2msg", data=b"uint8[] data\n")
    channels = {topic: foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=context,
                                        metadata={"offered_qos_profiles": "", "topic_type_hash": ""})
                for topic in TOPICS}
    logs = {topic: channel.log for topic, channel in channels.items()}
    for topic, payload, t in messages:
        logs[topic](payload, log_time=t)
    writer.write_metadata("rosbag2", {"serialized_metadata": ""})
    writer.close()
    elapsed = time.perf_counter() - start
    for channel in channels.values():
        channel.close()
    path.unlink()
    return elapsed


def compare_bags(root: Path) -> None:
    """The same 50 std_msgs/String messages through BagWriter and foxglove-sdk (with our channel metadata and
    metadata record): the records of each MCAP file, where the schemas sit, the first messages' times and
    sequences, and what rosbags reads from each folder (the SDK's without, then with our metadata.yaml)."""
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions
    from mcap.reader import make_reader
    from mcap.stream_reader import StreamReader
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import String

    t0 = 1_700_000_000_000_000_000
    msgs = [(t0 + i * 1_000_000, t0 + i * 1_000_000 - 500, 100 + i, serialize_message(String(data=f"m{i}")))
            for i in range(50)]
    ours, fox = root / "ours", root / "fox"
    with BagWriter(ours) as w:
        w.add_topic("/chatter", "std_msgs/msg/String", [QoSProfile(depth=10)], "")
        for log, pub, seq, data in msgs:
            w.write("/chatter", data, log, pub, sequence=seq)
    with open(ours / "ours_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        channel, schema = next(iter(summary.channels.values())), next(iter(summary.schemas.values()))
        records = list(reader.iter_metadata())
    fox.mkdir()
    context = foxglove.Context()
    writer = foxglove.open_mcap(fox / "fox_0.mcap", context=context,
                                writer_options=MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="ros2"))
    sdk = foxglove.Channel("/chatter", message_encoding="cdr", context=context, metadata=dict(channel.metadata),
                           schema=foxglove.Schema(name=schema.name, encoding=schema.encoding, data=schema.data))
    for log, _, _, data in msgs:
        sdk.log(data, log_time=log)
    for record in records:
        writer.write_metadata(record.name, dict(record.metadata))
    writer.close()
    for path in (ours / "ours_0.mcap", fox / "fox_0.mcap"):
        with open(path, "rb") as f:
            order = [type(r).__name__ for r in StreamReader(f, skip_magic=False, emit_chunks=True).records]
        with open(path, "rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            s = reader.get_summary()
            ch, sc = next(iter(s.channels.values())), next(iter(s.schemas.values()))
            first = [(m.log_time - t0, m.publish_time - t0, m.sequence) for _, _, m in list(reader.iter_messages())[:2]]
            meta = [m.name for m in reader.iter_metadata()]
        print(f"{path.name}: profile {header.profile!r}, library {header.library!r}; records {' '.join(order)}")
        print(f"  schema {sc.name} {sc.encoding}; channel {ch.message_encoding} {sorted(ch.metadata)}; "
              f"metadata {meta}; (log, publish time - t0, sequence) {first}")
    for label in ("without", "with"):
        if label == "with":
            (fox / "metadata.yaml").write_text((ours / "metadata.yaml").read_text().replace("ours_0", "fox_0"))
        try:
            with Reader(fox) as a, Reader(ours) as b:
                count = a.message_count
                same = [(c.topic, t, bytes(d)) for c, t, d in a.messages()] == \
                       [(c.topic, t, bytes(d)) for c, t, d in b.messages()]
            print(f"rosbags, SDK folder {label} our metadata.yaml: {count} messages, the same as ours: {same}")
        except Exception as exc:  # noqa: BLE001 - what rosbags says is the finding
            print(f"rosbags, SDK folder {label} our metadata.yaml: refused ({type(exc).__name__}: {exc})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--messages", type=int, default=200_000)
    parser.add_argument("--foxglove-threads", action="store_true",
                        help="also foxglove-sdk with its default multi-threaded zstd compression")
    parser.add_argument("--compare", action="store_true",
                        help="only write a small bag with ours and with foxglove-sdk and compare the two")
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bag_bench_", dir=os.environ.get("BENCH_DIR")))
    try:
        if args.compare:
            compare_bags(root)
            return
        for lo, hi in ((100, 100), (200, 200), (300, 300), (100, 300)):
            messages = make_messages(args.messages, lo, hi)
            mbytes = sum(len(p) for _, p, _ in messages) / 1e6
            raw = run_raw(root, messages)
            print(f"\nmessages {lo}-{hi} B, n = {len(messages)}, payload {mbytes:.1f} MB; raw file write "
                  f"{len(messages) / raw:,.0f} msg/s {mbytes / raw:,.1f} MB/s")
            for compression in ("zstd", "lz4", "none"):
                ref = run_mcap_python(root, messages, compression)
                fox = run_foxglove(root, messages, compression)
                n = len(messages)
                print(f"  {compression:<4} mcap-python {n / ref:>10,.0f} msg/s | foxglove-sdk {n / fox:>10,.0f} msg/s")
                for fsync in (False, True):
                    ours = run_ours(root, messages, compression, fsync)
                    sync = "on " if fsync else "off"
                    print(f"  {compression:<4} fsync={sync}  ours {n / ours:>10,.0f} msg/s "
                          f"{mbytes / ours:6.1f} MB/s | vs mcap-python x{ref / ours:4.2f} "
                          f"| vs foxglove-sdk x{fox / ours:4.2f} | vs raw write x{raw / ours:5.3f}")
                if compression == "zstd" and args.foxglove_threads:
                    many = run_foxglove(root, messages, compression, threads=None)
                    print(f"  zstd foxglove-sdk with its default compression threads {n / many:>10,.0f} msg/s")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()

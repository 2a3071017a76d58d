"""Throughput of BagWriter alone (no ROS graph): messages/s and MB/s for 100-300 byte CDR messages.

Baselines measured in the same process, on the same messages and the same disk:
  * ``raw file write``: the payloads appended to a file with no framing (the I/O ceiling);
  * ``mcap-python``: the reference ``mcap`` library's Writer (chunked, same compression, no fsync).
Ratios are ours / baseline. The goal is far above 20,000 messages/s (the graph publishes about 8 topics at
1 kHz in lock-step mode, i.e. well under 10,000 messages/s).

Run: PYTHONPATH=src/micropos_bringup /tmp/probe/.venv/bin/python bench/recorder_writer.py [--messages N]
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--messages", type=int, default=200_000)
    args = parser.parse_args()
    root = Path(tempfile.mkdtemp(prefix="bag_bench_", dir=os.environ.get("BENCH_DIR")))
    try:
        for lo, hi in ((100, 100), (200, 200), (300, 300), (100, 300)):
            messages = make_messages(args.messages, lo, hi)
            mbytes = sum(len(p) for _, p, _ in messages) / 1e6
            raw = run_raw(root, messages)
            print(f"\nmessages {lo}-{hi} B, n = {len(messages)}, payload {mbytes:.1f} MB; raw file write "
                  f"{len(messages) / raw:,.0f} msg/s {mbytes / raw:,.1f} MB/s")
            for compression in ("zstd", "lz4", "none"):
                ref = run_mcap_python(root, messages, compression)
                for fsync in (False, True):
                    ours = run_ours(root, messages, compression, fsync)
                    sync = "on " if fsync else "off"
                    print(f"  {compression:<4} fsync={sync}  ours {len(messages) / ours:>10,.0f} msg/s "
                          f"{mbytes / ours:6.1f} MB/s | vs mcap-python x{ref / ours:4.2f} "
                          f"| vs raw write x{raw / ours:5.3f}")
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()

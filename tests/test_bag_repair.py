"""A bag cut mid-file (what SIGKILL or power loss leaves) is read back up to its last complete chunk and repaired.

The expected survivors are computed independently of our reader: the ``mcap`` library lists the chunks of
the intact file (offsets from its chunk index, messages from its own chunk decoder); a cut at byte c keeps
exactly the messages of the chunks that end at or before c. The repaired bag is then read with rosbags.
A real SIGKILL of a writing process and a SIGTERM-then-close are checked as well.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.rosbag2 import Reader as RosbagsReader

from micropos_bag.reader import BagReader, NotABagError, TruncatedBagError, repair_bag
from micropos_bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000
REPO = Path(__file__).resolve().parents[1]


def cdr(i: int, size: int) -> bytes:
    return b"\x00\x01\x00\x00" + i.to_bytes(4, "little") + bytes(size)


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    """An intact bag (two topics, many small chunks) and, per chunk, (end offset, [(topic, log, data)])."""
    bag_dir = tmp_path_factory.mktemp("intact") / "run"
    rng = random.Random(5)
    with BagWriter(bag_dir, compression="zstd", chunk_size=2048, fsync=False) as writer:
        writer.add_topic("/table/x/feedback", "std_msgs/msg/String", [], "")
        writer.add_topic("/pickup/raw", "std_msgs/msg/Header", [], "")
        for i in range(400):
            topic = "/table/x/feedback" if i % 3 else "/pickup/raw"
            writer.write(topic, cdr(i, rng.randint(0, 120)), T0 + i * 1000, T0 + i * 1000 - 7)
    mcap_path = next(bag_dir.glob("*.mcap"))
    data = mcap_path.read_bytes()
    with open(mcap_path, "rb") as f:
        summary = make_reader(f).get_summary()
    ends = [ci.chunk_start_offset + ci.chunk_length for ci in summary.chunk_indexes]
    topics = {cid: ch.topic for cid, ch in summary.channels.items()}
    with open(mcap_path, "rb") as f:
        chunk_records = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunk_records) == len(ends) > 10
    chunks = [(end, [(topics[m.channel_id], m.log_time, m.data) for m in breakup_chunk(ch) if isinstance(m, Message)])
              for end, ch in zip(ends, chunk_records, strict=True)]
    return data, mcap_path.name, chunks


def survivors(chunks, cut: int):
    return [m for end, msgs in chunks if end <= cut for m in msgs]


def cut_positions(data: bytes, chunks) -> list[int]:
    ends = [end for end, _ in chunks]
    rng = random.Random(11)
    picks = {ends[0] - 1, ends[0], ends[0] + 1, ends[3] + 5, ends[-1] - 1, ends[-1], ends[-1] + 40, len(data) - 1,
             len(data) - 8, 300}
    picks.update(rng.randrange(ends[0], len(data)) for _ in range(6))
    return sorted(p for p in picks if 0 < p < len(data))


def cut_bag(tmp: Path, name: str, data: bytes, cut: int) -> Path:
    bag_dir = tmp / f"cut_{cut}"
    bag_dir.mkdir()
    (bag_dir / name).write_bytes(data[:cut])  # no metadata.yaml: the recorder never got to close
    return bag_dir


def test_every_cut_recovers_exactly_the_complete_chunks(intact, tmp_path):
    data, name, chunks = intact
    all_messages = survivors(chunks, len(data))
    for cut in cut_positions(data, chunks):
        expected = survivors(chunks, cut)
        bag_dir = cut_bag(tmp_path, name, data, cut)
        with pytest.raises(TruncatedBagError, match="repair") as err:
            BagReader(bag_dir)
        assert err.value.recoverable_messages == len(expected), cut
        with BagReader(bag_dir, tolerate_truncation=True) as reader:
            assert [(m.topic, m.log_time_ns, m.data) for m in reader.messages()] == expected
        report = repair_bag(bag_dir)
        assert report.recovered_messages == len(expected) and not report.was_intact
        assert report.backup_path.read_bytes() == data[:cut]
        with RosbagsReader(bag_dir) as reader:
            got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        assert got == sorted(expected, key=lambda m: m[1])
        meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert meta["message_count"] == len(expected)
        assert len(expected) <= len(all_messages)


def test_a_cut_after_the_data_section_loses_nothing(intact, tmp_path):
    data, name, chunks = intact
    everything = survivors(chunks, len(data))
    footer_and_magic = 8 + 1 + 8 + 20
    bag_dir = cut_bag(tmp_path, name, data, len(data) - footer_and_magic)  # summary there, footer gone
    report = repair_bag(bag_dir, tmp_path / "fixed")
    assert report.recovered_messages == len(everything)
    with RosbagsReader(tmp_path / "fixed") as reader:
        assert reader.message_count == len(everything)
    assert (bag_dir / name).stat().st_size == len(data) - footer_and_magic  # --out leaves the input alone


def test_a_cut_inside_the_header_is_not_a_bag(intact, tmp_path):
    data, name, _ = intact
    for cut in (3, 12):
        with pytest.raises(NotABagError):
            BagReader(cut_bag(tmp_path, name, data, cut), tolerate_truncation=True)


def test_a_finished_bag_is_left_alone(intact, tmp_path):
    data, name, chunks = intact
    bag_dir = tmp_path / "whole"
    bag_dir.mkdir()
    (bag_dir / name).write_bytes(data)
    report = repair_bag(bag_dir)
    assert report.was_intact and report.recovered_messages == len(survivors(chunks, len(data)))
    assert (bag_dir / name).read_bytes() == data
    assert (bag_dir / "metadata.yaml").exists()  # restored from the rosbag2 record in the file
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == report.recovered_messages


WRITER_CHILD = textwrap.dedent("""
    import signal, sys, time
    from micropos_bag.writer import BagWriter
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))   # flag only; close from the loop
    w = BagWriter(sys.argv[1], compression="zstd", chunk_size=4096, fsync=True)
    w.add_topic("/pickup/raw", "std_msgs/msg/String", [], "")
    print("ready", flush=True)
    i = 0
    t_end = time.monotonic() + 30
    while not stop and time.monotonic() < t_end:
        w.write("/pickup/raw", b"\\x00\\x01\\x00\\x00" + i.to_bytes(4, "little") + bytes(100), 10**18 + i, 10**18 + i)
        i += 1
        if i % 500 == 0:
            time.sleep(0.001)
    w.close()
    print(i, flush=True)
""")


def start_writer(bag_dir: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO / "src" / "micropos_bag"),
                                                        os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", WRITER_CHILD, str(bag_dir)], stdout=subprocess.PIPE, text=True,
                            env=env)
    assert proc.stdout.readline().strip() == "ready"
    mcap_path = bag_dir / f"{bag_dir.name}_0.mcap"
    deadline = time.monotonic() + 20
    while mcap_path.stat().st_size < 60_000 and time.monotonic() < deadline:
        time.sleep(0.02)
    return proc


def test_sigkill_while_writing_then_repair(tmp_path):
    bag_dir = tmp_path / "killed"
    proc = start_writer(bag_dir)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert not (bag_dir / "metadata.yaml").exists()
    report = repair_bag(bag_dir)
    assert report.recovered_messages > 0
    with RosbagsReader(bag_dir) as reader:
        indices = [int.from_bytes(bytes(raw)[4:8], "little") for _, _, raw in reader.messages()]
    assert indices == list(range(report.recovered_messages))  # a gap-free prefix of what was written


def test_sigterm_then_close_leaves_a_finished_bag(tmp_path):
    bag_dir = tmp_path / "stopped"
    proc = start_writer(bag_dir)
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=20)
    written = int(out.split()[-1])
    with BagReader(bag_dir) as reader:  # no tolerate_truncation: must be finished
        assert reader.intact and reader.message_count == written
    with RosbagsReader(bag_dir) as reader:
        assert reader.message_count == written


def test_repair_refuses_a_bag_that_a_live_writer_holds_and_changes_nothing(tmp_path):
    from micropos_bag.reader import BagBeingWrittenError
    from micropos_bringup.cli.main import main as cli_main

    bag_dir = tmp_path / "live"
    proc = start_writer(bag_dir)
    try:
        before = sorted(p.name for p in bag_dir.iterdir())
        with pytest.raises(BagBeingWrittenError) as refused:
            repair_bag(bag_dir)
        assert refused.value.pid == proc.pid
        assert cli_main(["bag", "repair", str(bag_dir)]) == 2
        assert sorted(p.name for p in bag_dir.iterdir()) == before  # nothing renamed, nothing written beside it
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=20)
    # once the writer has finished, the lock is gone with it
    assert repair_bag(bag_dir).was_intact

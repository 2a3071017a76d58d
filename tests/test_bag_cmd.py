"""``micropos bag info|plot|export|repair`` on a synthetic lock-step run of our own message types, and on bad input.

The run's messages are serialized by rosbags from the .msg sources (micropos_msgs need not be built); the
expected numbers come from the values put in (export), from rosbags' reader (info), and from the byte
layout of PNG files (plot).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.interfaces import Nodetype
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from micropos_bag.schema import message_definition
from micropos_bag.writer import BagWriter
from micropos_bringup.cli import bag_cmd

REPO = Path(__file__).resolve().parents[1]
OUR_MSGS = {"micropos_msgs": REPO / "src" / "micropos_msgs"}
T0 = 1_700_000_000_000_000_000
STEP = 1_000_000  # 1 kHz lock-step, ns
N = 1500
SATURATION = 2.5

TYPES = {
    "/table/x/feedback": "micropos_msgs/msg/AxisFeedback", "/table/y/feedback": "micropos_msgs/msg/AxisFeedback",
    "/table/x/reference": "micropos_msgs/msg/AxisReference", "/table/y/reference": "micropos_msgs/msg/AxisReference",
    "/table/x/command": "micropos_msgs/msg/AxisCommand", "/table/y/command": "micropos_msgs/msg/AxisCommand",
    "/table/x/controller_state": "micropos_msgs/msg/ControllerState",
    "/pickup/raw": "micropos_msgs/msg/PickupSample", "/pickup/estimate": "micropos_msgs/msg/PickupEstimate",
    "/centring/status": "micropos_msgs/msg/CentringStatus", "/plant/truth": "micropos_msgs/msg/PlantTruth",
    "/clock": "rosgraph_msgs/msg/Clock",
}
#: the streams the graph records in batches (micropos_common.batches): topic -> (batch type, items field)
BATCHED = {"/pickup/raw": ("micropos_msgs/msg/PickupSampleBatch", "samples"),
           "/pickup/estimate": ("micropos_msgs/msg/PickupEstimateBatch", "estimates"),
           "/plant/truth": ("micropos_msgs/msg/PlantTruthBatch", "states")}
BATCH_STEPS = 10
BASE_DEFAULTS = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}


def make_store():
    store = get_typestore(Stores.EMPTY)
    for type_name in {*TYPES.values(), *(b for b, _ in BATCHED.values())}:
        store.register(get_types_from_msg(message_definition(type_name, OUR_MSGS), type_name))
    return store


def build(store, type_name: str, **values):
    """A rosbags message object with ``values`` and defaults (0, "", False, zeros) for every other field."""
    fields = {}
    for name, (kind, detail) in store.fielddefs[type_name][1]:
        if name in values:
            fields[name] = values[name]
        elif kind == Nodetype.BASE:
            fields[name] = BASE_DEFAULTS.get(detail[0], 0)
        elif kind == Nodetype.NAME:
            fields[name] = build(store, detail)
        elif kind == Nodetype.ARRAY:
            fields[name] = np.zeros(detail[1], dtype=np.float64)
        else:
            fields[name] = []
    return store.types[type_name](**fields)


def stamp(store, k: int):
    t = k * STEP
    return build(store, "std_msgs/msg/Header", stamp=build(store, "builtin_interfaces/msg/Time",
                                                           sec=t // 10**9, nanosec=t % 10**9), frame_id="x")


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory):
    """A small centring run: returns (bag_dir, {topic: [(log_ns, values dict)]})."""
    store = make_store()
    bag_dir = tmp_path_factory.mktemp("cmd") / "run"
    sent: dict[str, list] = {t: [] for t in TYPES}

    pending: dict[str, list] = {t: [] for t in BATCHED}

    def put(writer, topic, k, **values):
        log = T0 + k * STEP + 3000
        msg = build(store, TYPES[topic], **values) if "header" in values or topic == "/clock" else build(
            store, TYPES[topic], header=stamp(store, k), **values)
        sent[topic].append((log, values))
        type_name = TYPES[topic]
        if topic in BATCHED:      # as the plant sends it: BATCH_STEPS steps to a message
            pending[topic].append(msg)
            if (k + 1) % BATCH_STEPS:
                return
            type_name, field = BATCHED[topic]
            msg = build(store, type_name, header=msg.header, step=k, **{field: pending[topic]})
            pending[topic] = []
        writer.write(topic, bytes(store.serialize_cdr(msg, type_name)), log, log - 1000, k * STEP)

    with BagWriter(bag_dir, share_dirs=OUR_MSGS, fsync=False, chunk_size=16384) as writer:
        for topic, type_name in TYPES.items():
            writer.add_topic(topic, BATCHED.get(topic, (type_name,))[0], [], "")
        for axis in "xy":
            put(writer, f"/table/{axis}/reference", 0, position=0.0)
        rev_steps = 500
        for k in range(N):
            t = k * STEP * 1e-9
            for axis, start in (("x", 5e-3), ("y", -2e-3)):
                pos = start * math.exp(-t / 0.08) * math.cos(40 * t)
                put(writer, f"/table/{axis}/feedback", k, step=k, position=pos)
                volt = max(-SATURATION, min(SATURATION, -400.0 * pos))
                put(writer, f"/table/{axis}/command", k, step=k, voltage=volt)
                if axis == "x":
                    put(writer, "/table/x/controller_state", k, step=k, voltage_applied=volt,
                        voltage_unsaturated=-400.0 * pos, saturation=SATURATION, reference=0.0,
                        estimate=np.array([pos / 0.01, 0.0, 0.1]))
            theta = 2 * math.pi * (k % rev_steps) / rev_steps
            defl = 20e-6 * math.cos(theta - 0.3) * math.exp(-t)
            put(writer, "/pickup/raw", k, step=k, spindle_angle=theta, revolution=k // rev_steps,
                deflection=defl + 1e-7 * math.sin(7 * k), over_range=False)
            put(writer, "/pickup/estimate", k, step=k, spindle_angle=theta, revolution=k // rev_steps,
                deflection=defl, valid=True)
            put(writer, "/plant/truth", k, step=k, x_position=5e-3 * math.exp(-t / 0.08),
                y_position=-2e-3 * math.exp(-t / 0.08), x_state=np.array([0.5, 0.0, 0.0]))
            put(writer, "/clock", k, clock=build(store, "builtin_interfaces/msg/Time", sec=0, nanosec=k * STEP))
            if k % rev_steps == rev_steps - 1:
                cycle = k // rev_steps + 1
                ecc = 20e-6 * 10.0 ** (-cycle)
                put(writer, "/centring/status", k, cycle=cycle, state=2, eccentricity=ecc, eccentricity_x=ecc,
                    tolerance=1e-7, message=f"cycle {cycle}, e = {ecc:.3g} m")
    return bag_dir, sent


def cli(argv: list[str], capsys) -> tuple[int, str, str]:
    parser = argparse.ArgumentParser(prog="micropos")
    bag_cmd.add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    status = args.func(args)
    out = capsys.readouterr()
    return status, out.out, out.err


def test_info_json_agrees_with_rosbags(run_bag, capsys):
    bag_dir, _ = run_bag
    status, out, err = cli(["bag", "info", str(bag_dir), "--json"], capsys)
    assert status == 0 and err == ""
    info = json.loads(out)
    with RosbagsReader(bag_dir) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        times = [t for _, t, _ in reader.messages()]
    assert info["message_count"] == len(times) == sum(counts.values())
    assert info["duration_s"] == pytest.approx((max(times) - min(times)) * 1e-9, abs=1e-9)
    assert {t["name"]: t["count"] for t in info["topics"]} == counts
    assert {t["name"]: t["type"] for t in info["topics"]} == types
    feedback = next(t for t in info["topics"] if t["name"] == "/table/x/feedback")
    assert feedback["rate_hz"] == pytest.approx(N / info["duration_s"])
    assert info["compression"] == "zstd"
    assert info["sim_time"]["duration_s"] == pytest.approx((N - 1) * STEP * 1e-9)


def test_info_for_humans_lists_every_topic(run_bag, capsys):
    bag_dir, sent = run_bag
    status, out, _ = cli(["bag", "info", str(bag_dir)], capsys)
    assert status == 0
    for topic, items in sent.items():
        line = next(line for line in out.splitlines() if line.strip().startswith(topic + " "))
        # a batched topic: its batch type, a message per BATCH_STEPS steps (the bag's messages, not the steps)
        type_name, count = (BATCHED[topic][0], len(items) // BATCH_STEPS) if topic in BATCHED else (TYPES[topic],
                                                                                                       len(items))
        assert f" {type_name} " in line and f" {count} msgs" in line


def test_export_of_a_batched_topic_gives_a_row_per_step_in_order_with_its_batch_times(run_bag, capsys):
    bag_dir, sent = run_bag
    status, out, _ = cli(["bag", "export", str(bag_dir), "--topic", "/pickup/raw"], capsys)
    assert status == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    expected = sent["/pickup/raw"]
    assert len(rows) == len(expected) == N
    for row, (_, values) in zip(rows, expected, strict=True):
        assert int(row["step"]) == values["step"] and float(row["deflection"]) == values["deflection"]
        batch_end = values["step"] // BATCH_STEPS * BATCH_STEPS + BATCH_STEPS - 1   # the step its batch went with
        assert int(row["log_time_ns"]) == T0 + batch_end * STEP + 3000


def test_export_gives_back_the_values_put_in(run_bag, capsys, tmp_path):
    bag_dir, sent = run_bag
    status, out, _ = cli(["bag", "export", str(bag_dir), "--topic", "/table/x/controller_state"], capsys)
    assert status == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    expected = sent["/table/x/controller_state"]
    assert len(rows) == len(expected)
    for row, (log, values) in zip(rows, expected, strict=True):
        assert int(row["log_time_ns"]) == log and int(row["publish_time_ns"]) == log - 1000
        assert float(row["voltage_applied"]) == values["voltage_applied"]  # repr round-trips exactly
        assert float(row["voltage_unsaturated"]) == values["voltage_unsaturated"]
        assert int(row["step"]) == values["step"]
        assert [float(row[f"estimate[{i}]"]) for i in range(3)] == list(values["estimate"])
        t = values["step"] * STEP
        assert (int(row["header.stamp.sec"]), int(row["header.stamp.nanosec"])) == (t // 10**9, t % 10**9)
        assert row["fault"] == "0" and row["header.frame_id"] == "x"
    target = tmp_path / "status.csv"
    status, _, err = cli(["bag", "export", str(bag_dir), "--topic", "/centring/status", "--csv", str(target)], capsys)
    assert status == 0 and "wrote 3 rows" in err
    with target.open() as f:
        rows = list(csv.DictReader(f))
    assert [r["message"] for r in rows] == [v["message"] for _, v in sent["/centring/status"]]
    fields = (REPO / "src/micropos_msgs/msg/CentringStatus.msg").read_text().splitlines()
    names = [line.split()[1] for line in fields if line.strip() and not line.startswith("#") and "=" not in line]
    header = ["log_time_ns", "publish_time_ns", "header.stamp.sec", "header.stamp.nanosec", "header.frame_id"]
    assert list(rows[0]) == header + names[1:]  # the fields in .msg order, constants left out


def test_plot_writes_the_paper_figures(run_bag, capsys, tmp_path):
    bag_dir, _ = run_bag
    status, out, _ = cli(["bag", "plot", str(bag_dir), "--out", str(tmp_path / "plots"), "--json"], capsys)
    assert status == 0
    paths = [Path(p) for p in json.loads(out)["plots"]]
    assert sorted(p.name for p in paths) == sorted(["table_position.png", "control_voltage.png", "pickup_signal.png",
                                                    "centring_eccentricity.png", "profile_polar.png"])
    import matplotlib.image as mpimg
    for path in paths:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        pixels = mpimg.imread(path)
        assert pixels.shape[0] > 300 and pixels.shape[1] > 300
        assert pixels[..., :3].std() > 0.05  # not a blank canvas


def test_plot_plots_what_there_is(tmp_path, capsys):
    with BagWriter(tmp_path / "only_clock", fsync=False) as writer:
        writer.add_topic("/clock", "rosgraph_msgs/msg/Clock", [], "")
        writer.write("/clock", b"\x00\x01\x00\x00" + bytes(8), T0, T0)
    status, _, err = cli(["bag", "plot", str(tmp_path / "only_clock")], capsys)
    assert status == 2 and "none of the plotted topics" in err


def test_repair_command_says_how_many_it_recovered(run_bag, capsys, tmp_path):
    bag_dir, sent = run_bag
    mcap = next(bag_dir.glob("*.mcap"))
    cut_dir = tmp_path / "cut"
    cut_dir.mkdir()
    data = mcap.read_bytes()
    (cut_dir / mcap.name).write_bytes(data[: len(data) * 2 // 3])
    status, _, err = cli(["bag", "info", str(cut_dir)], capsys)
    assert status == 2 and "truncated" in err and "bag repair" in err
    status, out, _ = cli(["bag", "repair", str(cut_dir), "--json"], capsys)
    assert status == 0
    report = json.loads(out)
    total = sum(len(v) for v in sent.values())
    assert 0 < report["recovered_messages"] < total
    with RosbagsReader(cut_dir) as reader:
        assert reader.message_count == report["recovered_messages"]
    status, out, _ = cli(["bag", "repair", str(cut_dir)], capsys)
    assert status == 0 and "nothing to do" in out


def test_bad_input_exits_2_with_a_clear_message(run_bag, tmp_path, capsys):
    bag_dir, _ = run_bag
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "fake.mcap").write_bytes(b"not an mcap file at all")
    bad_meta = tmp_path / "bad_meta"
    bad_meta.mkdir()
    (bad_meta / "metadata.yaml").write_text("rosbag2_bagfile_information: [1, 2")
    cases = [
        (["bag", "info", str(tmp_path / "missing")], "does not exist"),
        (["bag", "info", str(tmp_path / "empty")], "not a bag"),
        (["bag", "info", str(tmp_path / "notes.txt")], "neither a bag directory nor a .mcap"),
        (["bag", "info", str(tmp_path / "fake.mcap")], "not an MCAP file"),
        (["bag", "info", str(bad_meta)], "metadata.yaml"),
        (["bag", "export", str(bag_dir), "--topic", "/no/such"], "no topic '/no/such'"),
        (["bag", "plot", str(bag_dir), "--saturation-v", "-1"], "saturation"),
        (["bag", "repair", str(tmp_path / "empty")], "not a bag"),
    ]
    for argv, what in cases:
        status, out, err = cli(argv, capsys)
        assert status == 2, argv
        assert what in err, (argv, err)
        assert out == ""

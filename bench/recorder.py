"""The sustained rate recorder_node keeps up with, with zero loss, against the graph's own rate.

Run inside the built environment, from the repository root:

    scripts/with-env.sh python bench/recorder.py [--seconds 3] [--rates 5000,10000,...] [--compression zstd]

Each trial is three processes: a flood publisher (this file, ``--publish``) sending the graph's own message
types on 10 topics named like the graph's (``/bench/...``, same QoS) at a paced total rate, the subscriber under
test, and this driver. The subscriber is either

* the recorder: the installed ``recorder_node`` writing a bag (fsync on), stopped with SIGINT afterwards; a
  trial has zero loss when metadata.yaml's count of every topic equals what the publisher sent and the
  recorder's own loss account (publication sequence gaps) is 0;
* the baseline, measured in the same run: a plain rclpy subscriber (``--sink``: raw=True, one executor
  callback per message, counting only), the rate an ordinary Python node keeps up with.

Rates go up until a trial loses a message; the highest clean one is the sustained rate. The graph's own rate
is counted from the graph description (micropos_bringup/graph.py): every topic published once per 1 kHz
lock-step step, but the batched streams (/pickup/raw, /pickup/estimate, /plant/truth: one batch of 10 steps per
10 steps, micropos_common.batches; flooded here as such batches), plus one /diagnostics per node and second, per
simulated second; the lock-step graph runs at up to about 2x real time. Goal: at least 20,000 messages/s, ten
times a full 1 kHz graph.
Uses ROS_DOMAIN_ID from the environment (62 if unset), discovery on this host.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

GOAL_MSG_S = 20_000
SAMPLE_RATE_HZ = 1000
DEFAULT_RATES = (5_000, 10_000, 15_000, 20_000, 25_000, 30_000, 40_000, 50_000, 60_000, 80_000)
EVENT_TOPICS = ("reference", "status")  # published per centring cycle, not per step
# /plant/progress: each paced consumer's report, every 10 steps or batch (about 200 messages/s in all): left out


def _bench_topics(graph_qos: bool | None = None):
    """The 10 per-step topics of the graph as bench topics: name -> (type name, class, QoS).

    /clock gets the streams' QoS (keep-last 1000) unless ``graph_qos`` (default: env MICROPOS_BENCH_GRAPH_QOS=1):
    the graph's CLOCK_QOS is keep-last 10, and a reliable keep-last-10 writer at 1 kHz drops samples on its own
    side whenever any reader (or its own sending thread) is 10 ms late, which would hide the recorder's limit.
    """
    if graph_qos is None:
        graph_qos = os.environ.get("MICROPOS_BENCH_GRAPH_QOS") == "1"
    from rosgraph_msgs.msg import Clock

    from micropos_common import qos
    from micropos_msgs.msg import (
        AxisCommand,
        AxisFeedback,
        ControllerState,
        PickupEstimateBatch,
        PickupSampleBatch,
        PlantTruthBatch,
    )

    out = {"/bench/clock": ("rosgraph_msgs/msg/Clock", Clock, qos.CLOCK_QOS if graph_qos else qos.STREAM_QOS),
           "/bench/pickup/raw": ("micropos_msgs/msg/PickupSampleBatch", PickupSampleBatch, qos.STREAM_QOS),
           "/bench/pickup/estimate": ("micropos_msgs/msg/PickupEstimateBatch", PickupEstimateBatch, qos.STREAM_QOS),
           "/bench/plant/truth": ("micropos_msgs/msg/PlantTruthBatch", PlantTruthBatch, qos.STREAM_QOS)}
    for axis in ("x", "y"):
        out[f"/bench/table/{axis}/feedback"] = ("micropos_msgs/msg/AxisFeedback", AxisFeedback, qos.STREAM_QOS)
        out[f"/bench/table/{axis}/command"] = ("micropos_msgs/msg/AxisCommand", AxisCommand, qos.STREAM_QOS)
        out[f"/bench/table/{axis}/controller_state"] = ("micropos_msgs/msg/ControllerState", ControllerState,
                                                        qos.STREAM_QOS)
    return out


def _payloads(cls, n: int) -> list[bytes]:
    """``n`` serialized messages of ``cls`` with realistic contents (stamps, step indices, short strings; a batch type
    holds DEFAULT_BATCH_STEPS items)."""
    import importlib

    from rclpy.serialization import serialize_message

    from micropos_common.batches import BATCH_ITEMS, DEFAULT_BATCH_STEPS

    field = BATCH_ITEMS.get(f"micropos_msgs/msg/{cls.__name__}")
    out = []
    for k in range(n):
        msg = cls()
        if field:
            item = getattr(importlib.import_module("micropos_msgs.msg"), cls.__name__.removesuffix("Batch"))
            setattr(msg, field, [item(step=k) for _ in range(DEFAULT_BATCH_STEPS)])
        if hasattr(msg, "header"):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
            msg.header.frame_id = "x"
        if hasattr(msg, "clock"):
            msg.clock.sec, msg.clock.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        if hasattr(msg, "step"):
            msg.step = k
        if hasattr(msg, "law"):
            msg.law = "deadbeat"
        out.append(serialize_message(msg))
    return out


def graph_rate() -> tuple[int, float, list[str]]:
    """(messages, bytes) the lock-step graph publishes per simulated second, and the per-step topics."""
    from micropos_bringup.graph import graph

    bench = _bench_topics()
    sizes = {name.removeprefix("/bench"): len(_payloads(cls, 1)[0]) for name, (_, cls, _) in bench.items()}
    specs = graph()
    per_step = sorted({t for s in specs for t in s.publishes
                       if not t.endswith(EVENT_TOPICS) and t != "/plant/progress"})
    missing = set(per_step) - set(sizes)
    if missing:
        raise SystemExit(f"bench topics lack {sorted(missing)}: update _bench_topics()")
    from micropos_common.batches import BATCHED_TOPICS, DEFAULT_BATCH_STEPS

    rate = {t: SAMPLE_RATE_HZ / (DEFAULT_BATCH_STEPS if t in BATCHED_TOPICS else 1) for t in per_step}
    messages = round(sum(rate.values())) + len(specs)  # + one /diagnostics per node and second
    size = sum(rate[t] * sizes[t] for t in per_step) + len(specs) * _diagnostics_size()
    return messages, size, per_step


def _diagnostics_size() -> int:
    """Bytes of a typical /diagnostics message: one status with a name, a message and a count."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name="plant: command dropped", hardware_id="plant",
                              message="axis y step 17 (waiting for step 10); 1 dropped",
                              values=[KeyValue(key="count", value="1")])
    return len(serialize_message(DiagnosticArray(status=[status])))


# ------------------------------------------------------------------------------------------ child processes

def publish(rate: float, seconds: float, out: Path) -> None:
    import rclpy
    from rclpy.duration import Duration

    rclpy.init()
    node = rclpy.create_node("bench_flood")
    topics = _bench_topics()
    pubs = [node.create_publisher(cls, name, qos) for name, (_, cls, qos) in topics.items()]
    pools = [_payloads(cls, 64) for _, cls, _ in topics.values()]
    deadline = time.monotonic() + 30
    while not all(p.get_subscription_count() for p in pubs):
        if time.monotonic() > deadline:
            raise SystemExit("bench publisher: no subscriber matched within 30 s")
        time.sleep(0.02)
    time.sleep(0.5)
    out.with_suffix(".started").write_text("")
    total = int(rate * seconds)
    n = len(pubs)
    counts = [0] * n
    size = 0
    sent = 0
    t0 = time.perf_counter()
    while sent < total:
        due = min(total, int((time.perf_counter() - t0) * rate) + 1)
        while sent < due:
            i = sent % n
            data = pools[i][counts[i] % 64]
            pubs[i].publish(data)
            counts[i] += 1
            size += len(data)
            sent += 1
        time.sleep(0.0002)
    elapsed = time.perf_counter() - t0
    for p in pubs:
        p.wait_for_all_acked(Duration(seconds=10))
    out.write_text(json.dumps({"counts": dict(zip(topics, counts, strict=True)), "bytes": size,
                               "elapsed": elapsed}))
    node.destroy_node()
    rclpy.try_shutdown()


def sink(out: Path) -> None:
    """The baseline: an ordinary rclpy subscriber, one executor callback per message, counting."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("bench_sink")
    counts = dict.fromkeys(_bench_topics(), 0)

    def counter(name):
        def on_message(data, info):
            counts[name] += 1
        return on_message

    for name, (_, cls, qos) in _bench_topics().items():
        node.create_subscription(cls, name, counter(name), qos, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    out.write_text(json.dumps({"counts": counts}))
    node.destroy_node()
    rclpy.try_shutdown()


# ---------------------------------------------------------------------------------------------- the driver

def _recorder_command(bag_dir: Path, compression: str, queue_depth: int) -> list[str]:
    from micropos_bringup.graph import graph
    from micropos_bringup.runner import executable_path

    names = "[" + ",".join(f"'{t}'" for t in _bench_topics()) + "]"
    return [str(executable_path(graph(("recorder",))[0])), "--ros-args", "-p", f"bag_dir:={bag_dir}",
            "-p", f"compression:={compression}", "-p", f"topics:={names}", "-p", f"queue_depth:={queue_depth}"]


def trial(kind: str, rate: float, seconds: float, work: Path, compression: str, queue_depth: int,
          env: dict) -> dict:
    from pingpong import process_cpu_seconds  # bench/pingpong.py, beside this file

    tag = f"{kind}_{int(rate)}"
    bag_dir = work / tag
    sink_out = work / f"{tag}.sink.json"
    pub_out = work / f"{tag}.pub.json"
    log = open(work / f"{tag}.log", "wb")  # noqa: SIM115 - closed below
    if kind == "recorder":
        cmd = _recorder_command(bag_dir, compression, queue_depth)
    else:
        cmd = [sys.executable, __file__, "--sink", str(sink_out)]
    subscriber = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, stdin=subprocess.DEVNULL)
    try:
        publisher = subprocess.Popen([sys.executable, __file__, "--publish", str(pub_out), "--rate", str(rate),
                                      "--seconds", str(seconds)], env=env)
        started = pub_out.with_suffix(".started")
        while not started.exists() and publisher.poll() is None:
            time.sleep(0.01)
        cpu0 = process_cpu_seconds(subscriber.pid)
        if publisher.wait(timeout=seconds * 4 + 60) != 0:
            raise RuntimeError(f"bench publisher failed with status {publisher.returncode}")
        time.sleep(1.0)
        cpu = process_cpu_seconds(subscriber.pid) - cpu0
    finally:
        if subscriber.poll() is None:
            subscriber.send_signal(signal.SIGINT)
        try:
            subscriber.wait(timeout=30)
        except subprocess.TimeoutExpired:
            subscriber.kill()
            subscriber.wait()
        log.close()
    pub = json.loads(pub_out.read_text())
    result = {"kind": kind, "target": rate, "published": sum(pub["counts"].values()),
              "rate": sum(pub["counts"].values()) / pub["elapsed"], "mb_s": pub["bytes"] / pub["elapsed"] / 1e6}
    if kind == "recorder":
        meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        got = {e["topic_metadata"]["name"]: e["message_count"] for e in meta["topics_with_message_count"]}
        result["recorder_lost"] = int(meta["custom_data"]["micropos_recorder_lost_messages"])
        result["file_mb"] = sum(p.stat().st_size for p in bag_dir.glob("*.mcap")) / 1e6
        shutil.rmtree(bag_dir)
    else:
        got = json.loads(sink_out.read_text())["counts"]
    result["cpu_us_per_msg"] = cpu / max(1, result["published"]) * 1e6
    result["missing_by_topic"] = {t: n - got.get(t, 0) for t, n in pub["counts"].items() if n != got.get(t, 0)}
    result["missing"] = sum(result["missing_by_topic"].values())
    result["clean"] = result["missing"] == 0 and result.get("recorder_lost", 0) == 0
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=3.0, help="length of each trial (s)")
    parser.add_argument("--rates", default=",".join(str(r) for r in DEFAULT_RATES),
                        help="total publish rates to try, msg/s, ascending")
    parser.add_argument("--compression", default="zstd", choices=("zstd", "lz4", "none"))
    parser.add_argument("--no-baseline", action="store_true", help="skip the plain-subscriber baseline")
    parser.add_argument("--queue-depth", type=int, default=1000, help="the recorder's queue_depth parameter")
    parser.add_argument("--graph-qos", action="store_true",
                        help="publish /bench/clock with the graph's CLOCK_QOS (keep-last 10) instead of the streams'")
    parser.add_argument("--publish", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--sink", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish:
        publish(args.rate, args.seconds, args.publish)
        return
    if args.sink:
        sink(args.sink)
        return

    env = {**os.environ, "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", "62"),
           "MICROPOS_BENCH_GRAPH_QOS": "1" if args.graph_qos else "0",
           "ROS_AUTOMATIC_DISCOVERY_RANGE": os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
           "PYTHONUNBUFFERED": "1"}
    rates = [float(r) for r in args.rates.split(",")]
    graph_msgs, graph_bytes, per_step = graph_rate()
    print(f"graph (lock-step, {SAMPLE_RATE_HZ} Hz): {len(per_step)} per-step topics + /diagnostics = "
          f"{graph_msgs:,} msg and {graph_bytes / 1e6:.2f} MB per simulated second")
    print(f"trials: {len(_bench_topics())} topics of the graph's types, {args.seconds:g} s each, "
          f"recorder compression {args.compression}, fsync on; /bench/clock QoS: "
          f"{'the graph CLOCK_QOS (keep-last 10)' if args.graph_qos else 'the streams (keep-last 1000)'}; "
          f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} (other work competes: the figures "
          "are what the recorder sustains under it)")
    work = Path(tempfile.mkdtemp(prefix="recorder_bench_", dir=os.environ.get("BENCH_DIR")))
    best: dict[str, dict | None] = {}
    try:
        for kind in (("recorder",) if args.no_baseline else ("plain-subscriber", "recorder")):
            best[kind] = None
            for rate in rates:
                r = trial(kind, rate, args.seconds, work, args.compression, args.queue_depth, env)
                extra = (f", recorder counted {r['recorder_lost']} lost, bag {r['file_mb']:.1f} MB"
                         if kind == "recorder" else "")
                print(f"  {kind:<16} target {rate:>8,.0f} msg/s: published {r['published']:>8,} at "
                      f"{r['rate']:>8,.0f} msg/s ({r['mb_s']:5.2f} MB/s), missing {r['missing']:>7,}{extra}, "
                      f"CPU {r['cpu_us_per_msg']:.1f} us/msg  {'ok' if r['clean'] else 'LOSS'}", flush=True)
                if not r["clean"]:
                    if r["missing_by_topic"]:
                        print("    missing: " + ", ".join(f"{t} {n:,}" for t, n in r["missing_by_topic"].items()))
                    break
                best[kind] = r
                if r["rate"] < 0.9 * rate:
                    print(f"  (the publisher reached only {r['rate']:,.0f} msg/s: it is the limit here)")
                    break
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"load average at the end: {os.getloadavg()[0]:.1f}")
    rec = best.get("recorder")
    if rec is None:
        print("recorder: lost messages at every rate tried")
        return
    print(f"\nrecorder sustained, zero loss: {rec['rate']:,.0f} msg/s, {rec['mb_s']:.2f} MB/s; at that rate it used "
          f"{rec['cpu_us_per_msg']:.1f} us of CPU per message (all its threads, DDS included): "
          f"{rec['rate'] * rec['cpu_us_per_msg'] / 1e6:.0%} of one core")
    print(f"  vs the graph at 1x real time ({graph_msgs:,} msg/s, {graph_bytes / 1e6:.2f} MB/s): "
          f"x{rec['rate'] / graph_msgs:.2f} in msg/s, x{rec['mb_s'] * 1e6 / graph_bytes:.2f} in MB/s; "
          f"at 2x real time: x{rec['rate'] / (2 * graph_msgs):.2f}")
    base = best.get("plain-subscriber")
    if base is not None:
        print(f"  vs a plain rclpy subscriber (one callback per message, no writing), same run: "
              f"{base['rate']:,.0f} msg/s ({base['cpu_us_per_msg']:.1f} us CPU/msg), "
              f"recorder/plain x{rec['rate'] / base['rate']:.2f}")
    elif "plain-subscriber" in best:
        print("  the plain rclpy subscriber lost messages at every rate tried")
    met = rec["target"] >= GOAL_MSG_S and rec["rate"] >= 0.99 * rec["target"]
    print(f"  goal {GOAL_MSG_S:,} msg/s (a clean trial at that target, the publisher within 1 % of it): "
          f"{'met' if met else 'NOT met'}")


if __name__ == "__main__":
    main()

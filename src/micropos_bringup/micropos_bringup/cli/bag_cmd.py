"""``micropos bag info|plot|export|repair BAG``: inspect, plot, export and repair a recorded run.

* ``bag info BAG [--json]``: topics, types, message counts, duration, rates, compression. JSON keys include
  ``duration_s``, ``message_count`` and ``topics`` (a list of ``name``, ``type``, ``count``, ``rate_hz``).
* ``bag plot BAG [--out DIR] [--saturation-v V] [--json]``: PNG figures (see micropos_bag.plot).
* ``bag export BAG --topic T [--csv FILE]``: one topic's messages as CSV columns (``log_time_ns``,
  ``publish_time_ns``, then every field, nested ones dotted, arrays as ``name[i]``); stdout without --csv.
* ``bag repair BAG [--out DIR] [--json]``: rewrite a bag whose recorder was killed (no footer) as a finished
  one, with every message up to the last complete chunk; says how many it recovered.

BAG is a bag directory (metadata.yaml + .mcap), a directory with one .mcap, or a .mcap file.
Exit status: 0 done; 2 bad input (not a bag, truncated bag for info/plot/export, unknown topic, bad option).
Messages are decoded with the definitions stored in the bag (rosbags' CDR deserializer): no rclpy start-up,
and it works for bags whose message packages are not built here.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path

EXIT_OK = 0
EXIT_BAD_INPUT = 2


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``bag`` sub-command (and its info/plot/export/repair verbs); returns its parser."""
    parser = subparsers.add_parser(
        "bag", help="inspect, plot, export or repair a recorded bag (rosbag2 MCAP)",
        description="Inspect, plot, export or repair a recorded run (a rosbag2 bag with MCAP storage).")
    verbs = parser.add_subparsers(dest="bag_command", metavar="{info,plot,export,repair}")
    verbs.required = True

    info = verbs.add_parser("info", help="topics, types, counts, duration, rates, compression")
    info.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    info.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")

    plot = verbs.add_parser("plot", help="PNG plots like the paper's figures")
    plot.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    plot.add_argument("--out", metavar="DIR", default=None, help="directory for the PNG files (default BAG/plots)")
    plot.add_argument("--saturation-v", type=float, default=None, metavar="V",
                      help="DA saturation (V) to draw when the bag has no controller_state topic")
    plot.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")

    export = verbs.add_parser("export", help="one topic's messages as CSV columns")
    export.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    export.add_argument("--topic", required=True, metavar="T", help="topic to export, e.g. /table/x/feedback")
    export.add_argument("--csv", metavar="FILE", default=None, help="write here instead of stdout")

    repair = verbs.add_parser("repair", help="recover a bag whose recorder was killed")
    repair.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    repair.add_argument("--out", metavar="DIR", default=None,
                        help="write the repaired bag to this new directory instead of in place")
    repair.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")

    play = verbs.add_parser("play", help="republish a recorded run, with its /clock, as ros2 bag play would",
                            description="Each topic is republished with the QoS its publishers offered when it was "
                                        "recorded, the recorded CDR bytes, in log-time order. --rate R scales the "
                                        "recorded timing (1 = as recorded); --rate 0 goes as fast as the "
                                        "subscribers take it: steps are paced by the consumers reporting on "
                                        "/plant/progress, as the lock-step plant paces them.")
    play.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    play.add_argument("--topics", default=None, metavar="T[,T]", help="topics to republish (default: all)")
    play.add_argument("--rate", type=float, default=1.0, metavar="R", help="time scale (default 1; 0 = lock-step)")
    play.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    play.add_argument("--wait-for-subscribers", action="store_true",
                      help="start only once every republished topic has a subscriber (at most 30 s)")
    for verb in (info, plot, export, repair, play):
        verb.set_defaults(func=run)
    parser.set_defaults(func=run)
    return parser


def run(args) -> int:
    """Run the verb in ``args.bag_command``; returns the exit status (errors go to stderr, status 2)."""
    from micropos_bag.reader import BagError

    handlers = {"info": _info, "plot": _plot, "export": _export, "repair": _repair, "play": _play}
    handler = handlers.get(getattr(args, "bag_command", None))
    if handler is None:
        print("micropos bag: choose one of info, plot, export, repair, play", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        return handler(args)
    except BagError as exc:
        print(f"micropos bag {args.bag_command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"micropos bag {args.bag_command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


# ------------------------------------------------------------------------------------------------ play


def _play(args) -> int:
    import math

    from micropos_bag.player_node import play_main

    if not math.isfinite(args.rate) or args.rate < 0:
        print(f"micropos bag play: --rate {args.rate}: a time scale >= 0 (0 = as fast as the subscribers take it)",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    topics = [t.strip() for t in args.topics.split(",") if t.strip()] if args.topics is not None else None
    return play_main(args.bag, topics, args.rate, args.loop,
                     lambda text: print(f"micropos bag play: {text}", file=sys.stderr, flush=True),
                     wait_for_subscribers=args.wait_for_subscribers)


# ------------------------------------------------------------------------------------------------ info


def bag_info(path: str) -> dict:
    """The facts ``bag info`` prints, as a JSON-ready dict."""
    from micropos_bag.reader import BagReader

    with BagReader(path) as reader:
        duration_s = reader.duration_ns * 1e-9
        topics = [{"name": t.name, "type": t.type, "count": t.count,
                   "rate_hz": (t.count / duration_s) if duration_s > 0 else None,
                   "type_hash": t.type_hash} for t in reader.topics]
        custom = (reader.metadata_yaml or reader.rosbag2_metadata or {}).get("custom_data") or {}
        sim = None
        if "micropos_sim_time_start_ns" in custom and "micropos_sim_time_end_ns" in custom:
            try:
                start, end = int(custom["micropos_sim_time_start_ns"]), int(custom["micropos_sim_time_end_ns"])
                sim = {"start_s": start * 1e-9, "end_s": end * 1e-9, "duration_s": (end - start) * 1e-9}
            except (TypeError, ValueError):
                sim = None
        compressions = [c or "none" for c in reader.compressions] or ["none"]
        meta = reader.metadata_yaml or reader.rosbag2_metadata or {}
        return {
            "path": str(reader.bag_dir), "file": reader.mcap_path.name, "size_bytes": reader.size_bytes,
            "storage": "mcap", "profile": reader.profile, "library": reader.library,
            "compression": ",".join(compressions), "chunk_count": reader.chunk_count,
            "has_metadata_yaml": reader.metadata_yaml is not None, "ros_distro": meta.get("ros_distro"),
            "start_time_ns": reader.start_ns, "end_time_ns": reader.end_ns, "duration_s": duration_s,
            "message_count": reader.message_count, "sim_time": sim, "topics": topics,
        }


def _human_size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return str(n)


def _info(args) -> int:
    info = bag_info(args.bag)
    if args.json:
        print(json.dumps(info))
        return EXIT_OK
    out = io.StringIO()
    out.write(f"Bag:          {info['path']}\n")
    out.write(f"File:         {info['file']} ({_human_size(info['size_bytes'])})"
              f"{'' if info['has_metadata_yaml'] else '  [no metadata.yaml]'}\n")
    out.write(f"Storage:      mcap, profile {info['profile']!r}, compression {info['compression']}, "
              f"{info['chunk_count']} chunks\n")
    out.write(f"Duration:     {info['duration_s']:.6f} s\n")
    out.write(f"Start:        {info['start_time_ns']} ns\n")
    out.write(f"Messages:     {info['message_count']}\n")
    if info["sim_time"]:
        sim = info["sim_time"]
        out.write(f"Sim time:     {sim['start_s']:.6f} .. {sim['end_s']:.6f} s ({sim['duration_s']:.6f} s)\n")
    out.write("Topics:\n")
    width = max([len(t["name"]) for t in info["topics"]] + [5])
    type_width = max([len(t["type"]) for t in info["topics"]] + [4])
    for t in info["topics"]:
        rate = f"{t['rate_hz']:10.2f} Hz" if t["rate_hz"] is not None else "         - Hz"
        out.write(f"  {t['name']:<{width}}  {t['type']:<{type_width}}  {t['count']:>9} msgs  {rate}\n")
    sys.stdout.write(out.getvalue())
    return EXIT_OK


# ------------------------------------------------------------------------------------------------ plot


def _plot(args) -> int:
    from micropos_bag.plot import plot_bag

    if args.saturation_v is not None and not (math.isfinite(args.saturation_v) and args.saturation_v > 0):
        print(f"micropos bag plot: error: --saturation-v must be a positive voltage, got {args.saturation_v}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    paths = plot_bag(args.bag, args.out, saturation_v=args.saturation_v)
    if args.json:
        print(json.dumps({"plots": [str(p) for p in paths]}))
    else:
        for path in paths:
            print(f"wrote {path}")
    return EXIT_OK


# ---------------------------------------------------------------------------------------------- export


def export_rows(path: str, topic: str) -> tuple[list[str], list[dict]]:
    """(columns, rows) of one topic: ``log_time_ns``, ``publish_time_ns``, then the flattened fields; a batched
    topic (micropos_common.batches) gives one row per step."""
    from micropos_bag.reader import BagReader, MessageDecoder, flatten

    with BagReader(path) as reader:
        info = reader.topic(topic)
        decoder = MessageDecoder([info])
        columns: dict[str, None] = {"log_time_ns": None, "publish_time_ns": None}
        rows = []
        for msg in reader.messages([topic]):
            for item in decoder.decode_items(msg):   # a batched topic: a row per step, with its batch's times
                row = {"log_time_ns": msg.log_time_ns, "publish_time_ns": msg.publish_time_ns}
                for key, value in flatten(item).items():
                    row[key] = int(value) if isinstance(value, bool) else value
                    columns.setdefault(key, None)
                rows.append(row)
    return list(columns), rows


def _cell(value) -> str:
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _export(args) -> int:
    columns, rows = export_rows(args.bag, args.topic)
    target = open(Path(args.csv), "w", newline="", encoding="utf-8") if args.csv else sys.stdout  # noqa: SIM115
    try:
        writer = csv.writer(target, lineterminator="\n")
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_cell(row[c]) if c in row else "" for c in columns])
    finally:
        if args.csv:
            target.close()
    if args.csv:
        print(f"wrote {len(rows)} rows of {args.topic} to {args.csv}", file=sys.stderr)
    return EXIT_OK


# ---------------------------------------------------------------------------------------------- repair


def _repair(args) -> int:
    from micropos_bag.reader import repair_bag

    report = repair_bag(args.bag, args.out)
    result = {"bag": str(report.bag_dir), "file": str(report.mcap_path), "was_intact": report.was_intact,
              "recovered_messages": report.recovered_messages, "topics": report.topic_counts,
              "lost_bytes": report.lost_bytes, "reason": report.reason,
              "backup": str(report.backup_path) if report.backup_path else None}
    if args.json:
        print(json.dumps(result))
        return EXIT_OK
    if report.was_intact and args.out is None:
        print(f"{report.bag_dir}: {report.reason} ({report.recovered_messages} messages)")
        return EXIT_OK
    print(f"recovered {report.recovered_messages} messages into {report.mcap_path}")
    if report.reason:
        print(f"  damage: {report.reason}; {report.lost_bytes} bytes after the last complete chunk dropped")
    for name, count in report.topic_counts.items():
        print(f"  {name}: {count}")
    if report.backup_path:
        print(f"  the damaged file is kept as {report.backup_path}")
    return EXIT_OK

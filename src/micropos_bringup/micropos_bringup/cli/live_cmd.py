"""``--live [PORT]`` on every ``micropos run``, and ``micropos live``: the graph served to Foxglove.

``--live`` adds the ``live`` node (micropos_live) to the job's graph: a Foxglove WebSocket server on
``--live-host`` (default 127.0.0.1, this host only) and PORT (default 8765; 0 = any free port), which the job
names once it serves. ``micropos live`` starts the same node by hand, to join a graph that already runs: on the
ROS domain of ``--domain`` (a job that took a domain of its own names it: "ROS domain N of its own"), else on
``ROS_DOMAIN_ID``. In Foxglove: Open connection > Foxglove WebSocket > ws://127.0.0.1:8765; the layout
``docs/foxglove_layout.json`` shows the table, the controllers and the pick-up.
Exit status of ``micropos live``: the node's (0 after Ctrl-C), 2 for bad input or a port that cannot be bound.
"""

from __future__ import annotations

import os
import shlex
import sys

DEFAULT_PORT = 8765


def add_live_options(parser) -> None:
    """``--live [PORT]`` and ``--live-host HOST`` on a ``micropos run`` parser."""
    parser.add_argument("--live", type=int, nargs="?", const=DEFAULT_PORT, default=None, metavar="PORT",
                        help=f"serve the graph to Foxglove over WebSocket while the job runs (port {DEFAULT_PORT} "
                             "unless given; 0 = any free port)")
    parser.add_argument("--live-host", default="127.0.0.1", metavar="HOST",
                        help="address the live view binds to (default 127.0.0.1; 0.0.0.0 for every interface)")


def live_view(args):
    """The :class:`~micropos_bringup.jobs.graph_job.LiveView` the options ask for, or None; ValueError if bad."""
    from micropos_bringup.jobs.graph_job import LiveView

    if args.live is None:
        return None
    return LiveView(port=args.live, host=args.live_host)


def add_parser(sub) -> None:
    p = sub.add_parser("live", help="serve a running graph to Foxglove (WebSocket protocol, ros2msg, CDR)",
                       description="Start the live node by hand on a graph that already runs: every topic "
                                   "becomes a Foxglove channel with its ros2msg schema, its messages the CDR the "
                                   "publishers sent. Ctrl-C stops it.")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"TCP port (default {DEFAULT_PORT}; 0 = any)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--domain", type=int, default=None, metavar="ID",
                   help="ROS domain of the graph (default: ROS_DOMAIN_ID, else 0)")
    p.add_argument("--topics", default="", metavar="T[,T]", help="serve only these topics (default: all)")
    p.add_argument("--max-rate-hz", type=float, default=None,
                   help="the newest message of each channel this many times a second (default: the node's, 50); "
                        "0 serves every message")
    p.add_argument("--layout", action="store_true",
                   help="print the Foxglove layout of the live view (docs/foxglove_layout.json) and exit")
    p.set_defaults(func=run)


def run(args) -> int:
    from micropos_bringup.cli.node_cmd import node_command
    from micropos_bringup.jobs.graph_job import LiveView

    if args.layout:
        from micropos_live.layout import layout_json

        sys.stdout.write(layout_json())
        return 0
    try:
        LiveView(port=args.port, host=args.host)
        if args.domain is not None and not 0 <= args.domain <= 232:
            raise ValueError(f"--domain {args.domain}: a ROS domain ID in [0, 232]")
        overrides = {"host": args.host, "port": args.port}
        if args.max_rate_hz is not None:
            overrides["max_rate_hz"] = float(args.max_rate_hz)
        topics = [t.strip() for t in args.topics.split(",") if t.strip()]
        argv, env = node_command("live", overrides)
    except (ValueError, FileNotFoundError) as exc:
        print(f"micropos live: {exc}", file=sys.stderr)
        return 2
    if topics:
        argv += ["-p", "topics:=[" + ",".join(f"'{t}'" for t in topics) + "]"]
    if args.domain is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain)
    print(f"micropos live: serving ROS domain {env.get('ROS_DOMAIN_ID', '0')} on ws://{args.host}:{args.port}: "
          f"{shlex.join(argv)}", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os.execve(argv[0], argv, env)
    return 1  # not reached: execve replaces this process or raises

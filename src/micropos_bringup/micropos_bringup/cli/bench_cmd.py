"""``micropos bench graph|realtime``: the graph's lock-step speed against the transport, and its real-time timing."""

from __future__ import annotations

import json
import math
import sys


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="measure the graph: lock-step speed (graph) or 1 kHz wall-clock timing (realtime)")
    b = p.add_subparsers(dest="bench", metavar="BENCH")
    g = b.add_parser("graph", help="full graph in lock-step vs a bare ping-pong with the same executor and QoS")
    g.add_argument("--seconds", type=float, default=10.0)
    g.add_argument("--no-record", action="store_true", help="leave the recorder out")
    g.add_argument("--out", default=None)
    g.add_argument("--json", action="store_true")
    g.add_argument("--live", type=int, nargs="?", const=0, default=None, metavar="PORT",
                   help="with the live node serving the graph (no client; any free port unless given): its cost; "
                        "bench/live.py also measures it with a client watching every channel")
    g.add_argument("--batch-steps", type=int, default=None, metavar="N",
                   help="the plant's batch_steps: pick-up samples and truth N steps to a message (default: the "
                        "plant's, 10; 1: a message a step, as before batching)")
    g.set_defaults(func=run_graph)
    r = b.add_parser("realtime", help="plant on a 1 kHz wall timer: deadline misses and feedback-to-command latency")
    r.add_argument("--seconds", type=float, default=10.0)
    r.add_argument("--hog", action="store_true", help="also with a CPU hog pinned to core 0")
    r.add_argument("--priority", type=int, default=0,
                   help="also with the plant and both controllers under SCHED_FIFO at this priority (1..98)")
    r.add_argument("--centring", action="store_true",
                   help="a whole centring (estimator and centring node too) instead of holding for --seconds")
    r.add_argument("--rpm", type=float, default=30.0, help="spindle speed of the --centring run (rpm)")
    r.add_argument("--out", default=None)
    r.add_argument("--json", action="store_true")
    r.set_defaults(func=run_realtime)
    p.set_defaults(func=lambda args: (p.print_help(sys.stderr), 2)[1])


def _check_seconds(args) -> bool:
    if not math.isfinite(args.seconds) or not 0.5 <= args.seconds <= 3600:
        print(f"micropos bench: --seconds {args.seconds} must be in [0.5, 3600]", file=sys.stderr)
        return False
    return True


def _progress(args):
    return lambda text: print(f"micropos bench {args.bench}: {text}", file=sys.stderr, flush=True)


def _show(d: dict, as_json: bool) -> None:
    if as_json:
        print(json.dumps(d))
        return
    def shown(v) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    for k, v in d.items():
        if isinstance(v, dict):
            text = ", ".join(f"{n} {x:.0f}" if isinstance(x, float) and k != "centring" else f"{n} {shown(x)}"
                             for n, x in v.items())
        else:
            text = shown(v)
        print(f"  {k:<28} {text}")


def run_graph(args) -> int:
    from micropos_bringup.cli.run_cmd import default_run_dir
    from micropos_bringup.jobs.bench import BenchUnavailable, graph_speed, pingpong_module
    from micropos_bringup.jobs.graph_job import LiveView

    if not _check_seconds(args):
        return 2
    try:
        pingpong_module()
        live = None if args.live is None else LiveView(port=args.live)
    except (BenchUnavailable, ValueError) as exc:
        print(f"micropos bench graph: {exc}", file=sys.stderr)
        return 2
    from micropos_common.batches import MAX_BATCH_STEPS

    if args.batch_steps is not None and not 1 <= args.batch_steps <= MAX_BATCH_STEPS:
        print(f"micropos bench graph: --batch-steps {args.batch_steps} must be in [1, {MAX_BATCH_STEPS}]",
              file=sys.stderr)
        return 2
    overrides = {} if args.batch_steps is None else {"plant": {"batch_steps": args.batch_steps}}
    d = graph_speed(args.seconds, default_run_dir("bench-graph", args.out), _progress(args), not args.no_record,
                    overrides, live=live)
    d["live"] = live is not None
    d["batch_steps"] = args.batch_steps
    _show(d, args.json)
    return 0


def run_realtime(args) -> int:
    from micropos_bringup.cli.run_cmd import default_run_dir
    from micropos_bringup.jobs.bench import realtime, realtime_centring

    if not _check_seconds(args):
        return 2
    if not 0 <= args.priority <= 98:
        print(f"micropos bench realtime: --priority {args.priority} must be in [1, 98] (0: not measured)",
              file=sys.stderr)
        return 2
    if not (math.isfinite(args.rpm) and 0.1 <= args.rpm <= 60.0):
        print(f"micropos bench realtime: --rpm {args.rpm} must be in [0.1, 60]", file=sys.stderr)
        return 2
    run_dir = default_run_dir("bench-realtime", args.out)
    out = {}
    for priority in (0, args.priority) if args.priority else (0,):
        for hog in (False, True) if args.hog else (False,):
            name = ("hog" if hog else "idle") + (f"_fifo{priority}" if priority else "")
            if args.centring:
                out[name] = realtime_centring(run_dir / name, hog, _progress(args), priority=priority,
                                              rpm=args.rpm)
            else:
                out[name] = realtime(args.seconds, run_dir / name, hog, _progress(args), priority=priority)
    if args.json:
        print(json.dumps(out if len(out) > 1 else out["idle"]))
    else:
        for name, d in out.items():
            print(f"{name}:")
            _show(d, False)
    return 0

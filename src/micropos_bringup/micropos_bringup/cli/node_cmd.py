"""``micropos node NAME [-p KEY:=VALUE ...]``: start one node of the graph by hand, as a job's runner would.

The command line is the runner's own: ``<prefix>/lib/<pkg>/<exe> --ros-args -r __node:=NAME --params-file
<config>/<file> -p ...``, from the graph's description (``micropos_bringup.graph``) with the given overrides
merged into the node's parameters, and the lock-step rule of the jobs (every node but the plant gets
``use_sim_time:=true`` unless ``-p use_sim_time:=false``). The environment is the runner's too: discovery on
this host unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` / ``ROS_STATIC_PEERS`` say otherwise (docs/MULTI_HOST.md).

By default the command replaces this process (same PID, so Ctrl-C and ``kill <pid>`` reach the node);
``--print`` prints the command line instead, ``--json`` prints it with the discovery environment.
Exit status: the node's when it runs; 0 for ``--print``/``--json``; 2 for bad input or a missing install.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import sys

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
DISCOVERY_VARIABLES = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "RMW_IMPLEMENTATION")


def add_parser(sub) -> None:
    from micropos_bringup.graph import NODE_NAMES, OPTIONAL_NODE_NAMES

    names = NODE_NAMES + OPTIONAL_NODE_NAMES
    p = sub.add_parser("node", help="start one node of the graph by hand (another host: docs/MULTI_HOST.md)",
                       description="Start one node of the graph with the graph's parameter file and the given "
                                   "overrides: the exact command line a job's runner uses. A job run with "
                                   "--external-nodes prints the command for each external node.")
    p.add_argument("name", choices=names, metavar="NAME", help=f"the node: {', '.join(names)}")
    p.add_argument("-p", "--param", action="append", default=[], metavar="KEY:=VALUE", dest="params",
                   help="a parameter override, read as rcl reads --ros-args -p (repeatable): true/yes/on/y "
                        "and false/no/off/n are booleans, so quote such a string: -p axis:=\"'y'\"")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--print", action="store_true", help="print the command line and exit")
    out.add_argument("--json", action="store_true", help="print {node, argv, env} as one JSON object and exit")
    p.set_defaults(func=run)


def parse_overrides(items: list[str]) -> dict:
    """``["seed:=3", "sensor:=lvdt"]`` -> ``{"seed": 3, "sensor": "lvdt"}`` (values as rcl reads them).

    Raises ValueError naming the item for a missing ``:=``, a bad parameter name or a bad value.
    """
    from micropos_bringup.jobs.graph_job import parameter_value

    out: dict = {}
    for item in items:
        key, sep, text = item.partition(":=")
        if not sep:
            raise ValueError(f"-p {item!r}: expected KEY:=VALUE")
        if not _NAME.fullmatch(key):
            raise ValueError(f"-p {item!r}: {key!r} is not a parameter name")
        try:
            out[key] = parameter_value(text)
        except ValueError as exc:
            raise ValueError(f"-p {item!r}: {exc}") from None
    return out


def node_command(name: str, overrides: dict) -> tuple[list[str], dict]:
    """``(argv, env)`` that start node ``name`` with ``overrides``, exactly as a job's runner would.

    The node is wired as in the whole graph (e.g. a plant is paced by its consumers: ``pace_window_steps``).
    """
    from micropos_bringup.graph import NODE_NAMES, graph
    from micropos_bringup.jobs.graph_job import lock_step_overrides
    from micropos_bringup.runner import config_dir, executable_path, node_environment

    nodes = NODE_NAMES if name in NODE_NAMES else (name,)
    spec = next(s for s in graph(nodes, lock_step_overrides(nodes, {name: overrides})) if s.name == name)
    argv = [str(executable_path(spec)), *spec.ros_args(config_dir())]
    return argv, node_environment()


def run(args) -> int:
    try:
        overrides = parse_overrides(args.params)
        argv, env = node_command(args.name, overrides)
    except (ValueError, FileNotFoundError) as exc:
        print(f"micropos node: {exc}", file=sys.stderr)
        return 2
    discovery = {k: env[k] for k in DISCOVERY_VARIABLES if k in env}
    if args.json:
        print(json.dumps({"node": args.name, "argv": argv, "env": discovery}))
        return 0
    if args.print:
        print(shlex.join(argv))
        return 0
    where = ", ".join(f"{k}={v}" for k, v in discovery.items())
    print(f"micropos node: {args.name}: {shlex.join(argv)}  ({where})", file=sys.stderr, flush=True)
    sys.stdout.flush()
    os.execve(argv[0], argv, env)
    return 1  # not reached: execve replaces this process or raises

"""Running one job on the graph: processes up, matched, a lock-step run started, streams collected.

``GraphJob`` wraps :class:`micropos_bringup.runner.GraphRunner` and a CLI-side rclpy session of
its own: it starts the nodes, waits for the graph, lets the job publish set-points and start the
plant for a number of steps, collects the messages the job asked for (as numpy-friendly rows),
and stops every process on the way out, whatever happens.

``external=("plant",)`` runs the job against nodes started elsewhere (another host, by hand with
``micropos node <name> ...``; see docs/MULTI_HOST.md): they are not started here, the job waits for
them on the graph, prints the command that starts each one with the job's parameters, and fails
with :class:`~micropos_bringup.runner.ExternalNodeLost` (a ``NodeFailed``) if one leaves the graph during the run.

A job owns its graph: unless ``ROS_DOMAIN_ID`` is set (the user chose a domain, e.g. to watch the graph with
their own tools) or nodes run elsewhere (they must find the job on a domain both sides know), the job takes a
ROS domain of its own (:func:`micropos_common.ros_domain.take_domain`), so two jobs on one host never cross; its
nodes inherit the domain's lock, so the domain stays taken until the last of them has ended. On any domain the
runner knows its nodes by their enclave and refuses to go on if another job's node has a name it expects.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from micropos_bringup.cli.session import GraphSession
from micropos_bringup.graph import NodeSpec, graph
from micropos_bringup.runner import GraphRunner
from micropos_common.ros_domain import take_domain


class JobError(RuntimeError):
    """The job could not run to its end (a node failed, the plant refused to start, a timeout)."""


@dataclass(frozen=True)
class LiveView:
    """``--live [PORT] --live-host HOST``: the job's graph served to Foxglove by a ``live`` node (micropos_live).

    ``port`` 0 takes any free port; the job says the URL once the node serves (:attr:`GraphJob.live_url`).
    """

    port: int = 8765
    host: str = "127.0.0.1"

    def __post_init__(self) -> None:
        if not isinstance(self.port, int) or not 0 <= self.port <= 65535:
            raise ValueError(f"--live {self.port!r}: a TCP port in [0, 65535] (0 = any free port)")
        if not isinstance(self.host, str) or not self.host.strip() or any(c.isspace() for c in self.host):
            raise ValueError(f"--live-host {self.host!r}: an address to bind, e.g. 127.0.0.1 or 0.0.0.0")


#: how long a job waits for its live node to serve (s)
LIVE_START_TIMEOUT_S = 20.0


#: nodes whose timers are on the wall clock and that have no use for /clock: the live view
WALL_CLOCK_NODES = ("live",)


def lock_step_overrides(nodes: tuple[str, ...], overrides: dict[str, dict]) -> dict[str, dict]:
    """``overrides`` plus the lock-step rule: every node but the plant follows the plant's /clock.

    ``use_sim_time: true`` for each node of ``nodes`` other than ``plant`` and the wall-clock nodes
    (:data:`WALL_CLOCK_NODES`), unless ``overrides`` set it. Returns a new dict; the input is not changed.
    """
    out = {k: dict(v) for k, v in overrides.items()}
    for name in nodes:
        if name != "plant" and name not in WALL_CLOCK_NODES:
            out.setdefault(name, {}).setdefault("use_sim_time", True)
    return out


_TRUE = ("true", "True", "TRUE", "y", "Y", "yes", "Yes", "YES", "on", "On", "ON")
_FALSE = ("false", "False", "FALSE", "n", "N", "no", "No", "NO", "off", "Off", "OFF")
# strtol(text, &end, 0), the whole text: hexadecimal, octal (a leading 0), decimal
_INT = re.compile(r"[-+]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
_FLOAT = re.compile(r"[-+]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?")
_NOT_FINITE = re.compile(r"[-+]?(inf|infinity|nan)", re.IGNORECASE)
_PLAIN = re.compile(r"[A-Za-z0-9_/][A-Za-z0-9_./+-]*")


def parameter_value(text: str) -> bool | int | float | str:
    """The value of ``-p name:=<text>`` as rcl reads it: a quoted string, bool, integer, float or plain string.

    rcl's order: quotes ('...' with '' for a quote, or "...") keep a string a string; its words for
    booleans (true/yes/on/y and false/no/off/n in the spellings it accepts) give a bool; a whole-text
    ``strtol(text, 0)`` an int (so ``0x10`` is 16 and ``010`` is 8); a decimal or exponent number a
    float; anything else is a string. Raises ValueError for an empty value, a non-finite float (nan,
    inf), and arrays or maps, which belong in a parameter file.
    """
    if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"":
        return text[1:-1].replace("''", "'") if text[0] == "'" else text[1:-1]
    if not text:
        raise ValueError("no value (an empty string is written '')")
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _INT.fullmatch(text):
        value = int(text, 0) if not re.fullmatch(r"[-+]?0[0-7]+", text) else int(text, 8)
        if -(2**63) <= value < 2**63:
            return value
    if _FLOAT.fullmatch(text):
        return float(text)
    if _NOT_FINITE.fullmatch(text):
        raise ValueError(f"{text!r} is not a finite number")
    if text[:1] in ("[", "{"):
        raise ValueError(f"{text!r}: arrays and maps are not taken here; put them in a parameter file")
    return text


def parameter_text(value) -> str:
    """``value`` as a ``-p`` value that :func:`parameter_value` (and rcl) read back as the same value.

    A string is left plain only if it is a simple word that reads back as itself; any other (``y``,
    ``30``, ``010``, one with spaces, colons or quotes, the empty string) is single-quoted.
    """
    if isinstance(value, str):
        plain = bool(_PLAIN.fullmatch(value)) and parameter_value(value) == value
        return value if plain else "'" + value.replace("'", "''") + "'"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(int(value))
    return repr(float(value))


def external_command(spec: NodeSpec) -> str:
    """The ``micropos node`` command line that starts ``spec`` by hand with the job's parameter overrides."""
    words = ["micropos", "node", spec.name]
    for key, value in spec.parameters.items():
        words += ["-p", f"{key}:={parameter_text(value)}"]
    return shlex.join(words)


class GraphJob:
    def __init__(self, nodes: tuple[str, ...], overrides: dict[str, dict], run_dir: Path,
                 bag_dir: Path | None = None, progress: Callable[[str], None] | None = None, *,
                 external: tuple[str, ...] = (), ready_timeout_s: float | None = None,
                 live: LiveView | None = None):
        nodes = tuple(nodes)
        overrides = {k: dict(v) for k, v in overrides.items()}
        self.run_dir = Path(run_dir)
        self.live = live
        self.live_url: str | None = None
        self._live_port_file = self.run_dir / "live_port"
        if live is not None:
            nodes = (*nodes, "live") if "live" not in nodes else nodes
            self._live_port_file.unlink(missing_ok=True)
            overrides.setdefault("live", {}).update(host=live.host, port=live.port,
                                                    port_file=str(self._live_port_file))
        if bag_dir is not None:
            nodes = (*nodes, "recorder") if "recorder" not in nodes else nodes
        stepped = lock_step_overrides(nodes, overrides)
        if bag_dir is not None:
            # the bag says how the job started each node (micropos_node_settings): a replay starts them the same way
            settings = {n: p for n, p in stepped.items() if n in nodes and n not in ("recorder", "live")}
            stepped["recorder"].update(bag_dir=str(bag_dir), node_settings=json.dumps(settings, sort_keys=True))
        self.specs: list[NodeSpec] = graph(nodes, stepped)
        self._domain_lock = None
        domain = None
        if not os.environ.get("ROS_DOMAIN_ID") and not external:
            domain, self._domain_lock = take_domain()
        self.domain_id = domain if domain is not None else int(os.environ.get("ROS_DOMAIN_ID") or 0)
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_id))
        keep = (self._domain_lock.fileno(),) if self._domain_lock is not None else ()
        self.runner = GraphRunner(self.specs, self.run_dir, env=env, external=tuple(external), keep_fds=keep)
        self.session = GraphSession("micropos_job", domain_id=self.domain_id)
        self.progress = progress or (lambda text: None)
        # someone has to start an external node by hand: give them longer than the runner needs
        self.ready_timeout_s = ready_timeout_s if ready_timeout_s is not None else (300.0 if external else 60.0)
        self.ready_s = 0.0

    def __enter__(self) -> GraphJob:
        t0 = time.monotonic()
        for spec in self.specs:
            if spec.name in self.runner.external:
                self.progress(f"waiting up to {self.ready_timeout_s:.0f} s for node {spec.name}, which runs "
                              f"elsewhere; start it there with: {external_command(spec)}")
        try:
            self.runner.start()
            self.session.__enter__()
            self.runner.wait_ready(self.session.node, timeout_s=self.ready_timeout_s, spin=self.session.spin)
            if self.live is not None:
                self._wait_live()
        except BaseException:
            self.close()
            raise
        self.ready_s = time.monotonic() - t0
        here = len(self.runner.procs)
        elsewhere = f", {len(self.runner.external)} elsewhere" if self.runner.external else ""
        own = " of its own" if self._domain_lock is not None else ""
        self.progress(f"graph up and matched in {self.ready_s:.1f} s ({here} processes{elsewhere}, "
                      f"ROS domain {self.domain_id}{own})")
        return self

    def _wait_live(self) -> None:
        """Wait until the live node serves (it writes the port it bound), then say where."""
        if not self.spin_until(self._live_port_file.exists, LIVE_START_TIMEOUT_S):
            raise JobError(f"the live view did not start serving within {LIVE_START_TIMEOUT_S:.0f} s "
                           f"(its log: {self.run_dir / 'logs' / 'live.log'})")
        port = int(self._live_port_file.read_text().strip())
        self.live_url = f"ws://{self.live.host}:{port}"
        self.progress(f"live view on {self.live_url}: in Foxglove, Open connection > Foxglove WebSocket, this "
                      "URL; layout docs/foxglove_layout.json")

    @property
    def node(self):
        return self.session.node

    def spin_until(self, predicate, timeout_s: float) -> bool:
        return self.session.spin_until(predicate, timeout_s, poll=self._poll)

    def _poll(self) -> None:
        self.runner.check_alive()
        self.runner.check_external(self.node)

    def wait_subscribed(self, publishers, timeout_s: float = 20.0) -> None:
        if not self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in publishers), timeout_s):
            raise JobError("the graph did not subscribe to the job's publishers in time")

    def start_plant(self, steps: int, truth_readers: int = 0, inputs=()) -> None:
        """Start the plant's run of ``steps`` (0: until stopped); ``truth_readers``: the job's own /plant/truth
        readers, which the plant waits to have matched before its first step; ``inputs``: the job's subscriptions
        to the plant's streams, started only once each has matched a publisher on the job's side (the plant sees
        only its own side of the match, and a reader that matches late loses the first samples)."""
        from micropos_common import topics
        from micropos_msgs.srv import StartRun

        if not self.spin_until(lambda: all(sub.get_publisher_count() > 0 for sub in inputs), 20.0):
            lonely = [sub.topic_name for sub in inputs if sub.get_publisher_count() == 0]
            raise JobError(f"the job's subscriptions to {', '.join(lonely)} matched no publisher in 20 s")
        client = self.node.create_client(StartRun, topics.START_RUN_SERVICE)
        if not self.spin_until(client.service_is_ready, 20.0):
            raise JobError("the plant's start service did not appear")
        future = client.call_async(StartRun.Request(steps=steps, truth_readers=truth_readers))
        if not self.spin_until(future.done, 10.0):
            raise JobError("the plant did not answer the start request")
        if not future.result().accepted:
            raise JobError(f"the plant refused to start: {future.result().message}")

    def close(self) -> dict:
        try:
            self.session.__exit__(None, None, None)
        finally:
            statuses = self.runner.stop()
            if self._domain_lock is not None:
                self._domain_lock.close()
                self._domain_lock = None
        return statuses

    def __exit__(self, *exc) -> None:
        self.close()

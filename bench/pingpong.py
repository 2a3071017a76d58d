"""Ping-pong between processes over rclpy: the transport's limit for the lock-step loop.

In lock-step mode every simulated step needs one exchange: the plant publishes the feedback of
step k, each controller answers with its command for step k, and only then does step k+1 start.
Whatever the nodes compute, the loop cannot run faster than the bare exchange. This module
measures that bare exchange with the same executors and QoS the nodes can use:

* the **pong** role (one process per pong, ``python bench/pingpong.py --role pong
  --index I --prefix P ...``) subscribes to ``P/ping_I`` and answers every message at once on
  ``P/pong_I``: a controller that does no work;
* the **ping** role (:func:`measure_pingpong`, in the calling process, on an rclpy Context of its
  own) publishes exchange number ``n`` to every pong, waits until all ``fan_out`` replies carrying
  ``n`` have arrived, and only then publishes ``n + 1``: a plant that does no work. With
  ``fan_out=2`` it waits for two replies per exchange, as the plant waits for the x and y commands.

One round trip = one completed exchange (all ``fan_out`` replies in). Figures:
``round_trips_per_s = N / (t1 - t0)`` over the exchanges completed in the window [t0, t1] (s);
round-trip latency ``L_n = t_last_reply(n) - t_publish(n)`` (s) with its median and 99th percentile;
CPU of each side in percent of one core, ``100 * (cpu_s(t1) - cpu_s(t0)) / (t1 - t0)``, from
``time.process_time`` for this process and ``/proc/<pid>/stat`` (utime + stime) for each pong.

Payloads (message types both ways):
``Float64``: std_msgs/Float64 -> std_msgs/Float64 (exchange number in ``data``);
``AxisFeedback``: micropos_msgs/AxisFeedback -> micropos_msgs/AxisCommand (the lock-step pair);
``PlantTruth``: micropos_msgs/PlantTruth (the largest per-step message) -> micropos_msgs/AxisCommand;
``AxisFeedbackCDR``: the lock-step pair as the micropos nodes send it, CDR bytes on raw publishers and
subscriptions, packed and read by micropos_common.handshake_cdr.

Executors: ``single`` (rclpy SingleThreadedExecutor), ``events`` (rclpy.experimental.EventsExecutor,
rclpy >= 7.1.4 on Jazzy), ``multi`` (MultiThreadedExecutor, 2 threads). Spin styles: ``once``
(``spin_once(timeout)`` in a Python loop, what micropos_common.lifecycle does) or ``spin`` (the loop
inside the executor: pong ``spin()``, or for ``events`` ``spin_until_future_complete(f, timeout_sec=1)``
repeated, because its ``spin()`` without a deadline hangs; ping ``spin_until_future_complete(done,
timeout)`` with a steady-clock timer watching for lost exchanges). Callback groups for the subscriptions:
``default`` (the node's mutually exclusive group), ``reentrant`` (one ReentrantCallbackGroup) or
``separate`` (one MutuallyExclusiveCallbackGroup each); they matter to ``multi`` only.

Start-up: each pong prints ``ready`` once its reply publisher has matched the ping's subscription;
the ping waits for that and for its own publishers to match, then runs ``warmup_s`` of exchanges
that are not timed, then ``seconds`` of measured ones. It stops at an exchange boundary (nothing in
flight), then closes each pong's stdin; the pong exits (also if this process dies, as its stdin
closes) after printing its counts as one JSON line. Every pong is waited for; none is left behind.

Where it lives: in bench/, beside the benchmarks that use it (centring.py, transport.py, recorder.py, which import
it as ``pingpong`` since a script's own directory is on its path). It is a benchmark harness, not part of the
graph. ``./micropos bench graph`` compares the graph with it and loads this file from the repository it runs in
(micropos_bringup.jobs.bench.pingpong_module); the pongs are this file run as a script.
Run by hand: ``scripts/with-env.sh python bench/pingpong.py --executor events --fan-out 2 --payload AxisFeedback``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import selectors
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

EXECUTORS = ("single", "events", "multi")
RELIABILITIES = ("reliable", "best_effort")
PAYLOADS = ("Float64", "AxisFeedback", "PlantTruth", "AxisFeedbackCDR")
CALLBACK_GROUPS = ("default", "reentrant", "separate")
SPIN_STYLES = ("once", "spin")
FAN_OUTS = (1, 2)
DEFAULT_DEPTH = 1000          # micropos_common.qos.STREAM_DEPTH: what the lock-step streams use
MIN_WARMUP_ROUND_TRIPS = 10
SPIN_POLL_S = 0.05            # spin_once timeout in the ``once`` loops (s)
SPIN_CHUNK_S = 1.0            # deadline of one EventsExecutor spin in the ``spin`` style (s)
PONG_EXIT_GRACE_S = 5.0       # a pong whose stdin closed exits by force after this long (s)
READY = "ready"

_counter = 0


class PingPongError(RuntimeError):
    """A pong process did not come up, failed, or the exchange could not start; the message says which."""


@dataclass(frozen=True)
class Transport:
    """The executor and QoS settings both sides of one ping-pong use."""

    executor: str = "single"
    reliability: str = "reliable"
    depth: int = DEFAULT_DEPTH
    payload: str = "Float64"
    callback_group: str = "default"
    spin: str = "once"

    def __post_init__(self):
        for name, allowed in (("executor", EXECUTORS), ("reliability", RELIABILITIES), ("payload", PAYLOADS),
                              ("callback_group", CALLBACK_GROUPS), ("spin", SPIN_STYLES)):
            value = getattr(self, name)
            if value not in allowed:
                raise ValueError(f"{name} = {value!r}: must be one of {', '.join(allowed)}")
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or not 1 <= self.depth <= 100_000:
            raise ValueError(f"depth = {self.depth!r}: must be an integer in [1, 100000]")

    def qos(self):
        """The QoS profile of the four ping-pong topics: keep-last ``depth``, volatile."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        rel = ReliabilityPolicy.RELIABLE if self.reliability == "reliable" else ReliabilityPolicy.BEST_EFFORT
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth, reliability=rel,
                          durability=DurabilityPolicy.VOLATILE)

    def argv(self) -> list[str]:
        """These settings as pong command-line options."""
        return ["--executor", self.executor, "--reliability", self.reliability, "--depth", str(self.depth),
                "--payload", self.payload, "--callback-group", self.callback_group, "--spin", self.spin]


# -- messages ------------------------------------------------------------------------------------
class _Messages:
    """The ping and reply types of one payload, and how the exchange number travels in them."""

    def __init__(self, payload: str):
        from std_msgs.msg import Float64

        self.payload = payload
        #: AxisFeedbackCDR: the AxisFeedback -> AxisCommand exchange as the micropos nodes make it, CDR bytes packed
        #: and read by micropos_common.handshake_cdr on raw publishers and subscriptions
        self.raw = payload == "AxisFeedbackCDR"
        if payload == "Float64":
            self.ping_type = self.reply_type = Float64
            return
        from micropos_msgs.msg import AxisCommand, AxisFeedback, PlantTruth

        self.ping_type = AxisFeedback if payload in ("AxisFeedback", "AxisFeedbackCDR") else PlantTruth
        self.reply_type = AxisCommand
        if self.raw:
            from micropos_common import handshake_cdr

            self._cdr = handshake_cdr
            self._feedback = [handshake_cdr.FeedbackWriter(a) for a in "xy"]
            self._command = {a: handshake_cdr.CommandWriter(a) for a in "xy"}

    def ping(self, n: int, index: int):
        """Ping message of exchange ``n`` for pong ``index``: filled like the plant fills it."""
        if self.raw:
            sec, nanosec = divmod(n * 1_000_000, 1_000_000_000)
            return self._feedback[index].pack(sec, nanosec, n, 0.0025 + 1e-9 * n, 1, False, False)
        msg = self.ping_type()
        if self.payload == "Float64":
            msg.data = float(n)
            return msg
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(n * 1_000_000, 1_000_000_000)
        msg.step = n
        if self.payload == "AxisFeedback":
            msg.header.frame_id = "xy"[index]
            msg.position = 0.0025 + 1e-9 * n
            return msg
        msg.header.frame_id = "table"
        msg.x_state = [0.1, 0.0, 0.0]
        msg.y_state = [0.1, 0.0, 0.0]
        msg.x_position = msg.y_position = 0.0025
        msg.spindle_angle = 1e-3 * n
        return msg

    def reply(self, ping):
        """The pong's answer to ``ping``, carrying the same exchange number."""
        if self.raw:
            fb = self._cdr.decode_feedback(ping)
            return self._command[fb.frame_id].pack(fb.sec, fb.nanosec, fb.step, 0.0)
        if self.payload == "Float64":
            out = self.reply_type()
            out.data = ping.data
            return out
        out = self.reply_type()
        out.header = ping.header
        out.step = ping.step
        out.voltage = 0.0
        return out

    def number(self, reply) -> int:
        """Exchange number carried by a reply."""
        if self.raw:
            return int(self._cdr.decode_command(reply).step)
        return int(reply.data) if self.payload == "Float64" else int(reply.step)


def ping_topic(prefix: str, index: int) -> str:
    return f"{prefix}/ping_{index}"


def pong_topic(prefix: str, index: int) -> str:
    return f"{prefix}/pong_{index}"


# -- rclpy plumbing shared by both roles ------------------------------------------------------------
def make_executor(name: str, context):
    """An executor of kind ``name`` (EXECUTORS) on ``context``.

    ``events`` is rclpy.experimental.EventsExecutor. Never spin it without a deadline: with the
    rclpy 9.1.2 wheels ``spin()``, ``spin_once()`` and ``spin_until_future_complete(f)`` without
    ``timeout_sec`` busy-loop at 100 % CPU, run no callback and ignore SIGINT/SIGTERM
    (docs/TRANSPORT.md); every loop in this module passes a finite timeout.
    """
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    if name == "single":
        return SingleThreadedExecutor(context=context)
    if name == "multi":
        return MultiThreadedExecutor(num_threads=2, context=context)
    if name == "events":
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError as exc:
            raise ValueError("executor = 'events' needs rclpy.experimental.EventsExecutor "
                             "(rclpy >= 7.1.4 on Jazzy, any Kilted): not in this rclpy") from exc
        return EventsExecutor(context=context)
    raise ValueError(f"executor = {name!r}: must be one of {', '.join(EXECUTORS)}")


def _callback_groups(kind: str, n: int) -> list:
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup

    if kind == "default":
        return [None] * n
    if kind == "reentrant":
        return [ReentrantCallbackGroup()] * n
    return [MutuallyExclusiveCallbackGroup() for _ in range(n)]


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` (all its threads), from /proc/<pid>/stat (clock ticks, 10 ms)."""
    with open(f"/proc/{pid}/stat", "rb") as fh:
        fields = fh.read().rsplit(b")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _quantile(sorted_values: list[float], q: float) -> float:
    """Linear-interpolated quantile ``q`` in [0, 1] of an ascending list (numpy's default method)."""
    if not sorted_values:
        return math.nan
    pos = q * (len(sorted_values) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)


# -- pong role -------------------------------------------------------------------------------------
def run_pong(index: int, prefix: str, transport: Transport, ready_timeout_s: float = 30.0) -> dict:
    """Answer every ping on ``prefix/ping_<index>`` until SIGINT/SIGTERM or stdin closes; returns the counts.

    Prints ``ready`` on stdout once the reply publisher has matched a subscriber.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.task import Future

    rclpy.init()
    context = rclpy.get_default_context()
    counts = {"index": index, "pid": os.getpid(), "pings_received": 0, "replies_sent": 0}
    node = rclpy.create_node(f"pong_{index}", start_parameter_services=False)
    executor = make_executor(transport.executor, context)
    messages = _Messages(transport.payload)
    qos = transport.qos()
    pub = node.create_publisher(messages.reply_type, pong_topic(prefix, index), qos)
    reply = messages.reply

    def on_ping(msg) -> None:
        counts["pings_received"] += 1
        pub.publish(reply(msg))
        counts["replies_sent"] += 1

    (group,) = _callback_groups(transport.callback_group, 1)
    node.create_subscription(messages.ping_type, ping_topic(prefix, index), on_ping, qos, callback_group=group,
                             raw=messages.raw)
    executor.add_node(node)

    def watch_stdin() -> None:
        # EOF on stdin (the ping closed it, or died): stop the same way Ctrl-C would; if the
        # executor does not return in time (a hung executor ignores signals), leave regardless.
        sys.stdin.buffer.read()
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(PONG_EXIT_GRACE_S)
        print(json.dumps({**counts, "forced_exit": True}), flush=True)
        os._exit(3)

    try:
        # started inside the try: stdin may already be at EOF, and the interrupt must land where it is caught
        threading.Thread(target=watch_stdin, name="stdin-watch", daemon=True).start()
        end = time.monotonic() + ready_timeout_s
        # the context may go down under this loop (stdin closed: the ping is gone before it subscribed), and then
        # the count raises: a pong told to stop while it waits just stops
        while context.ok() and _subscription_count(pub, context) < 1:
            if time.monotonic() > end:
                raise PingPongError(f"pong {index}: no subscriber on {pong_topic(prefix, index)} "
                                    f"within {ready_timeout_s} s")
            time.sleep(0.005)
        if context.ok():
            print(READY, flush=True)
        if transport.spin == "spin" and transport.executor == "events":
            # Never without a deadline: EventsExecutor.spin() (and spin_once() or
            # spin_until_future_complete() without timeout_sec) busy-loops at 100 % CPU and runs no
            # callback with the rclpy 9.1.2 wheels (docs/TRANSPORT.md). A finite deadline keeps the
            # loop inside the executor, which is what ``spin`` measures.
            never = Future()
            while context.ok():
                executor.spin_until_future_complete(never, timeout_sec=SPIN_CHUNK_S)
        elif transport.spin == "spin":
            executor.spin()
        else:
            while context.ok():
                executor.spin_once(timeout_sec=SPIN_POLL_S)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return counts


def _subscription_count(pub, context) -> int:
    """``pub``'s matched subscriptions; 0 once ``context`` has been shut down (the call then raises RCLError)."""
    try:
        return pub.get_subscription_count()
    except Exception:  # noqa: BLE001 - rclpy's RCLError "publisher's context is invalid"; anything else re-raised
        if context.ok():
            raise
        return 0


# -- ping role -------------------------------------------------------------------------------------
class _PingSide:
    """The ping's state machine: one exchange in flight, completed when all ``fan_out`` replies are in."""

    def __init__(self, messages: _Messages, pubs: list, warmup_s: float, seconds: float, loss_timeout_s: float,
                 pong_pids: list[int], done):
        self.messages, self.pubs = messages, pubs
        self.fan_out = len(pubs)
        self.warmup_s, self.seconds, self.loss_timeout_ns = warmup_s, seconds, int(loss_timeout_s * 1e9)
        self.pong_pids = pong_pids
        self.done = done                      # rclpy Future, set when the window is over
        self.lock = threading.Lock()          # replies may come on two threads (multi executor)
        self.n = -1
        self.got = [False] * self.fan_out
        self.remaining = 0
        self.sent_ns = 0
        self.phase = "warmup"
        self.warmup_end_ns = 0
        self.window_end_ns = 0
        self.t0_ns = self.t1_ns = 0
        self.cpu0: dict[str, float] = {}
        self.cpu1: dict[str, float] = {}
        self.latencies_ns: list[int] = []
        self.pings_sent = 0
        self.replies_received = 0
        self.stale_replies = 0
        self.warmup_round_trips = 0
        self.warmup_lost = 0
        self.lost = 0

    def cpu_snapshot(self) -> dict[str, float]:
        snap = {"ping": time.process_time()}
        for i, pid in enumerate(self.pong_pids):
            snap[f"pong_{i}"] = process_cpu_seconds(pid)
        return snap

    def start(self) -> None:
        with self.lock:
            self.warmup_end_ns = time.perf_counter_ns() + int(self.warmup_s * 1e9)
            self._send()

    def _send(self) -> None:
        self.n += 1
        self.got = [False] * self.fan_out
        self.remaining = self.fan_out
        msgs = [self.messages.ping(self.n, i) for i in range(self.fan_out)]
        self.sent_ns = time.perf_counter_ns()
        for pub, msg in zip(self.pubs, msgs, strict=True):
            pub.publish(msg)
        self.pings_sent += self.fan_out

    def _finish(self, now_ns: int) -> None:
        self.t1_ns = now_ns
        self.cpu1 = self.cpu_snapshot()
        self.phase = "done"
        self.done.set_result(True)

    def _next(self, now_ns: int) -> None:
        """After an exchange ended (completed or lost) at ``now_ns``: switch phase, or send the next ping."""
        if self.phase == "warmup":
            if now_ns >= self.warmup_end_ns and self.warmup_round_trips >= MIN_WARMUP_ROUND_TRIPS:
                self.phase = "measure"
                self.cpu0 = self.cpu_snapshot()
                self.t0_ns = time.perf_counter_ns()
                self.window_end_ns = self.t0_ns + int(self.seconds * 1e9)
        elif now_ns >= self.window_end_ns:
            self._finish(now_ns)
            return
        self._send()

    def on_reply(self, index: int, msg) -> None:
        now_ns = time.perf_counter_ns()
        with self.lock:
            self.replies_received += 1
            if self.phase == "done" or self.messages.number(msg) != self.n or self.got[index]:
                self.stale_replies += 1
                return
            self.got[index] = True
            self.remaining -= 1
            if self.remaining:
                return
            if self.phase == "warmup":
                self.warmup_round_trips += 1
            else:
                self.latencies_ns.append(now_ns - self.sent_ns)
            self._next(now_ns)

    def watchdog(self) -> None:
        """Give up on an exchange whose replies are older than the loss timeout (best effort can lose them)."""
        now_ns = time.perf_counter_ns()
        with self.lock:
            if self.phase == "done" or now_ns - self.sent_ns < self.loss_timeout_ns:
                return
            if self.phase == "warmup":
                self.warmup_lost += 1
            else:
                self.lost += 1
            self._next(now_ns)


def _check_measure_args(seconds, fan_out, warmup_s, loss_timeout_s, startup_timeout_s) -> None:
    for name, value, lo, hi in (("seconds", seconds, 0.05, 3600.0), ("warmup_s", warmup_s, 0.0, 600.0),
                                ("startup_timeout_s", startup_timeout_s, 0.1, 600.0)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or not lo <= value <= hi:
            raise ValueError(f"{name} = {value!r}: must be a finite number in [{lo}, {hi}] s")
    if loss_timeout_s is not None and (isinstance(loss_timeout_s, bool) or not isinstance(loss_timeout_s, (int, float))
                                       or not math.isfinite(loss_timeout_s) or not 1e-4 <= loss_timeout_s <= 60.0):
        raise ValueError(f"loss_timeout_s = {loss_timeout_s!r}: must be None or a finite number in [0.0001, 60] s")
    if isinstance(fan_out, bool) or fan_out not in FAN_OUTS:
        raise ValueError(f"fan_out = {fan_out!r}: must be one of {FAN_OUTS}")


def _start_pongs(prefix: str, transport: Transport, fan_out: int, env: dict) -> list[tuple[subprocess.Popen, object]]:
    started = []
    for i in range(fan_out):
        err = tempfile.TemporaryFile()  # noqa: SIM115 - closed in _stop_pongs
        cmd = [sys.executable, str(Path(__file__).resolve()), "--role", "pong", "--index", str(i),
               "--prefix", prefix, *transport.argv()]
        proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, env=env,
                                start_new_session=True)
        started.append((proc, err))
    return started


def _tail(err, lines: int = 12) -> str:
    try:
        err.seek(0)
        return "\n".join(err.read().decode(errors="replace").splitlines()[-lines:])
    except (OSError, ValueError):
        return ""


def _wait_ready(pongs, deadline: float) -> None:
    """Block until every pong printed ``ready``; PingPongError naming the pong if one exits or is late."""
    sel = selectors.DefaultSelector()
    waiting = {}
    for i, (proc, _err) in enumerate(pongs):
        sel.register(proc.stdout, selectors.EVENT_READ, i)
        waiting[i] = b""
    try:
        while waiting:
            left = deadline - time.monotonic()
            if left <= 0:
                i = min(waiting)
                raise PingPongError(f"pong {i} (pid {pongs[i][0].pid}) not ready in time; its stderr:\n"
                                    f"{_tail(pongs[i][1])}")
            for key, _ in sel.select(timeout=min(left, 0.2)):
                i = key.data
                chunk = os.read(key.fileobj.fileno(), 4096)
                if not chunk:
                    proc, err = pongs[i]
                    proc.wait(timeout=5)
                    raise PingPongError(f"pong {i} (pid {proc.pid}) exited with status {proc.returncode} before "
                                        f"it was ready; its stderr:\n{_tail(err)}")
                waiting[i] += chunk
                if READY.encode() in waiting[i]:
                    del waiting[i]
                    sel.unregister(key.fileobj)
    finally:
        sel.close()


def _stop_pongs(pongs, timeout_s: float = 10.0) -> list[dict]:
    """Close each pong's stdin, collect its counts line, and wait for it; kill what does not stop."""
    reports = []
    for proc, _err in pongs:
        try:
            proc.stdin.close()
        except OSError:
            pass
    for i, (proc, err) in enumerate(pongs):
        report = {"index": i, "pid": proc.pid}
        # The counts line is far smaller than a pipe buffer: the pong never blocks writing it, so
        # waiting first and reading after cannot deadlock.
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
                report["killed"] = True
        out = proc.stdout.read()
        proc.stdout.close()
        report["exit_status"] = proc.returncode
        for line in reversed((out or b"").decode(errors="replace").splitlines()):
            if line.startswith("{"):
                report.update(json.loads(line))
                break
        if proc.returncode != 0:
            report["stderr_tail"] = _tail(err)
        err.close()
        reports.append(report)
    return reports


def measure_pingpong(seconds: float = 1.0, executor: str = "single", reliability: str = "reliable",
                     depth: int = DEFAULT_DEPTH, payload: str = "Float64", fan_out: int = 1, *,
                     callback_group: str = "default", spin: str = "once", warmup_s: float = 0.3,
                     loss_timeout_s: float | None = None, startup_timeout_s: float = 30.0,
                     env: dict | None = None) -> dict:
    """Run a ping-pong for ``seconds`` (s) against ``fan_out`` pong processes; returns its figures.

    ``loss_timeout_s``: an exchange whose replies are not all in after this wall time is counted
    lost and the next one starts (default 1 s reliable, 20 ms best effort). ``env``: environment of
    the pong processes (default: this process'; ROS_DOMAIN_ID and discovery range come from it).

    Returns a dict: the settings; ``seconds_measured`` (t1 - t0, s); ``round_trips`` and
    ``round_trips_per_s`` (completed exchanges in the window); ``latency_p50_s``, ``latency_p99_s``,
    ``latency_mean_s``, ``latency_max_s`` (round trip, s); ``lost`` (exchanges given up in the window:
    replies not all in within ``loss_timeout_s``), ``stale_replies`` (replies that came too late or
    twice); whole-run counts ``warmup_round_trips``, ``warmup_lost``, ``pings_sent``, ``replies_received``;
    ``cpu_percent`` {"ping": %, "pong_0": %, ...} (percent of one core over the window); ``pongs``: each
    pong's ``pid``, ``exit_status``, ``pings_received``, ``replies_sent``.
    Raises ValueError for a bad argument (before anything starts), PingPongError when a pong fails.
    """
    transport = Transport(executor, reliability, depth, payload, callback_group, spin)
    _check_measure_args(seconds, fan_out, warmup_s, loss_timeout_s, startup_timeout_s)
    if loss_timeout_s is None:
        loss_timeout_s = 1.0 if reliability == "reliable" else 0.02

    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    global _counter  # noqa: PLW0603 - a per-process sequence number for unique topic names
    _counter += 1
    prefix = f"/micropos_pingpong/p{os.getpid()}_{_counter}"
    messages = _Messages(payload)
    qos = transport.qos()
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = ex = None
    pongs: list = []
    reports: list[dict] = []
    try:
        node = rclpy.create_node(f"ping_{os.getpid()}_{_counter}", context=context, start_parameter_services=False)
        ex = make_executor(executor, context)
        pubs = [node.create_publisher(messages.ping_type, ping_topic(prefix, i), qos) for i in range(fan_out)]
        groups = _callback_groups(callback_group, fan_out)
        done = Future()
        side = _PingSide(messages, pubs, warmup_s, seconds, loss_timeout_s, [], done)
        for i in range(fan_out):
            node.create_subscription(messages.reply_type, pong_topic(prefix, i),
                                     lambda msg, i=i: side.on_reply(i, msg), qos, callback_group=groups[i],
                                     raw=messages.raw)
        if spin == "spin":
            node.create_timer(min(loss_timeout_s / 2, 0.02), side.watchdog,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        ex.add_node(node)

        pongs = _start_pongs(prefix, transport, fan_out, dict(os.environ if env is None else env))
        side.pong_pids = [p.pid for p, _ in pongs]
        deadline = time.monotonic() + startup_timeout_s
        _wait_ready(pongs, deadline)
        while any(p.get_subscription_count() < 1 for p in pubs):
            if time.monotonic() > deadline:
                raise PingPongError(f"the pongs' subscriptions did not match within {startup_timeout_s} s")
            time.sleep(0.005)

        limit_s = warmup_s + seconds + 30.0 + 10 * loss_timeout_s
        side.start()
        started = time.monotonic()
        if spin == "spin":
            ex.spin_until_future_complete(done, timeout_sec=limit_s)
        else:
            while not done.done() and time.monotonic() - started < limit_s:
                ex.spin_once(timeout_sec=SPIN_POLL_S)
                side.watchdog()
        if not done.done():
            raise PingPongError(f"the ping-pong did not finish within {limit_s:.0f} s "
                                f"({side.warmup_round_trips} warm-up round trips, phase {side.phase})")
        for i, (proc, err) in enumerate(pongs):
            if proc.poll() is not None:
                raise PingPongError(f"pong {i} (pid {proc.pid}) exited with status {proc.returncode} during the "
                                    f"run; its stderr:\n{_tail(err)}")
    finally:
        if pongs:
            reports = _stop_pongs(pongs)
        if ex is not None:
            ex.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)

    window_s = (side.t1_ns - side.t0_ns) * 1e-9
    lat = sorted(v * 1e-9 for v in side.latencies_ns)
    result = asdict(transport)
    result.update({
        "fan_out": fan_out,
        "seconds_measured": window_s,
        "round_trips": len(lat),
        "round_trips_per_s": len(lat) / window_s if window_s > 0 else math.nan,
        "latency_p50_s": _quantile(lat, 0.50),
        "latency_p99_s": _quantile(lat, 0.99),
        "latency_mean_s": sum(lat) / len(lat) if lat else math.nan,
        "latency_max_s": lat[-1] if lat else math.nan,
        "lost": side.lost,
        "stale_replies": side.stale_replies,
        "warmup_round_trips": side.warmup_round_trips,
        "warmup_lost": side.warmup_lost,
        "pings_sent": side.pings_sent,
        "replies_received": side.replies_received,
        "cpu_percent": {k: 100.0 * (side.cpu1[k] - side.cpu0[k]) / window_s for k in side.cpu0},
        "pongs": reports,
    })
    return result


# -- command line ----------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python bench/pingpong.py",
                                 description="rclpy ping-pong between processes (the lock-step transport limit)")
    ap.add_argument("--role", choices=("ping", "pong"), default="ping",
                    help="ping: measure (starts the pongs itself) and print JSON; pong: answer pings")
    ap.add_argument("--index", type=int, default=0, help="pong: which pong this is (topic suffix)")
    ap.add_argument("--prefix", default="/micropos_pingpong/manual", help="pong: topic prefix")
    ap.add_argument("--executor", choices=EXECUTORS, default="single")
    ap.add_argument("--reliability", choices=RELIABILITIES, default="reliable")
    ap.add_argument("--depth", type=int, default=DEFAULT_DEPTH)
    ap.add_argument("--payload", choices=PAYLOADS, default="Float64")
    ap.add_argument("--callback-group", choices=CALLBACK_GROUPS, default="default")
    ap.add_argument("--spin", choices=SPIN_STYLES, default="once")
    ap.add_argument("--fan-out", type=int, choices=FAN_OUTS, default=1, help="ping: number of pongs")
    ap.add_argument("--seconds", type=float, default=2.0, help="ping: measured window (s)")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        transport = Transport(args.executor, args.reliability, args.depth, args.payload, args.callback_group,
                              args.spin)
        if args.role == "pong":
            counts = run_pong(args.index, args.prefix, transport)
            print(json.dumps(counts), flush=True)
            return 0
        result = measure_pingpong(args.seconds, fan_out=args.fan_out, **asdict(transport))
    except (ValueError, PingPongError) as exc:
        print(f"pingpong: {exc}", file=sys.stderr, flush=True)
        return 2
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The graph runner behind ``./micropos run``: one process per node, readiness, clean stop.

``GraphRunner(specs, run_dir)`` starts each node of :mod:`micropos_bringup.graph` as its own
process (its installed executable, its parameter file, its overrides), with its output in
``run_dir/logs/<node>.log``. :meth:`GraphRunner.wait_ready` returns once every node is on the graph
and every expected publisher/subscriber pair is visible, and raises :class:`NodeFailed` naming
the node as soon as one exits. The runner knows its own nodes by their enclave: each is started with
``--enclave /micropos/<job id>`` (a name only, with ROS security off), and a node of an expected name under
another enclave is another job's: the runner refuses to go on (:class:`GraphNotReady`) rather than adopt it.
:meth:`GraphRunner.stop` stops every process it started, by its own PID (SIGINT, then SIGTERM, then
SIGKILL), and waits for each, so that none is left behind. Each node is started with its stop signals held
until it can handle them and holds the runner's
lifeline (:mod:`micropos_common.lifeline`): if the runner's process ends without ``stop()`` (SIGKILL, a crash),
every node it started stops within about 1.5 s. ``keep_fds`` are descriptors every node inherits (a job's ROS
domain lock, so that the domain stays taken while any of its nodes lives).
:meth:`GraphRunner.restart` starts one node again after its process exited (fault tests kill nodes).
``external=("plant",)`` names nodes that run elsewhere (another host, started by hand with
``micropos node``): they are not started here but are waited for on the graph and in the expected
matches like the others, and :meth:`GraphRunner.check_external` raises :class:`ExternalNodeLost` (a
:class:`NodeFailed`) for one that leaves the graph.

Discovery: ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` come from the environment;
the latter defaults to ``LOCALHOST`` (this host only) unless the user set it.
"""

from __future__ import annotations

import os
import secrets
import signal
import subprocess
import time
from pathlib import Path

from micropos_bringup.graph import NodeSpec, expected_matches
from micropos_common.lifeline import Lifeline, spawn

#: nodes a runner stops after all the others (they take in what the others send)
STOPPED_LAST = ("recorder",)


class NodeFailed(RuntimeError):
    """A node process exited while the graph was starting or running."""

    def __init__(self, name: str, returncode: int | None, log_tail: str):
        self.name, self.returncode, self.log_tail = name, returncode, log_tail
        super().__init__(f"node '{name}' failed (exit status {returncode}); its last output:\n{log_tail}")


class ExternalNodeLost(NodeFailed):
    """A node that runs elsewhere (``external``) left the graph while the graph was running."""

    def __init__(self, name: str):
        self.name, self.returncode, self.log_tail = name, None, ""
        RuntimeError.__init__(self, f"node '{name}' runs elsewhere and has left the graph (stopped, killed or cut "
                                    "off); its output is on its own host")


class GraphNotReady(RuntimeError):
    """The graph did not come up in time; the message lists what is missing."""


def node_environment(base: dict | None = None) -> dict:
    """The environment for node processes: discovery on this host unless the user said otherwise."""
    env = dict(os.environ if base is None else base)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def executable_path(spec: NodeSpec) -> Path:
    """``<prefix>/lib/<package>/<executable>``: where ``ros2 run`` finds a node."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = get_package_prefix(spec.package)
    except PackageNotFoundError as exc:
        raise FileNotFoundError(f"package {spec.package} is not installed: run 'make setup'") from exc
    path = Path(prefix) / "lib" / spec.package / spec.executable
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist: run 'make setup'")
    return path


def config_dir() -> Path:
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory("micropos_bringup")) / "config"


def _raise_interrupt(signum, frame) -> None:
    del signum, frame
    raise KeyboardInterrupt("SIGTERM")


def _stop_on_sigterm() -> None:
    """Make SIGTERM to the runner's own process unwind like Ctrl-C, so that stop() runs and no node is orphaned.

    Only where SIGTERM still has its default action (killing the process outright) and only in the main thread.
    """
    import threading

    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        signal.signal(signal.SIGTERM, _raise_interrupt)


class GraphRunner:
    def __init__(self, specs: list[NodeSpec], run_dir: str | Path, env: dict | None = None,
                 external: tuple[str, ...] = (), keep_fds: tuple[int, ...] = ()):
        self.specs = list(specs)
        names = [s.name for s in self.specs]
        unknown = [n for n in external if n not in names]
        if unknown:
            raise ValueError(f"external node(s) {', '.join(map(repr, unknown))} are not in this graph; "
                             f"it has {', '.join(names)}")
        self.external = tuple(external)
        self._external_seen = 0.0
        self.run_dir = Path(run_dir)
        self.log_dir = self.run_dir / "logs"
        self.env = node_environment(env)
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, object] = {}
        self.keep_fds = tuple(keep_fds)
        self._lifeline: Lifeline | None = None
        # the enclave names this runner's nodes on the graph; with ROS security on, enclaves are the keystore's
        security = self.env.get("ROS_SECURITY_ENABLE", "").lower() == "true"
        self.enclave = None if security else f"/micropos/job_{os.getpid()}_{secrets.token_hex(4)}"

    # -- processes -----------------------------------------------------------------------------
    def start(self) -> None:
        _stop_on_sigterm()
        if self._lifeline is None:
            self._lifeline = Lifeline()
        self.log_dir.mkdir(parents=True, exist_ok=True)
        cfg = config_dir()
        for spec in self.specs:
            if spec.name not in self.external:
                self._launch(spec, cfg, "wb")

    def _launch(self, spec: NodeSpec, cfg: Path, log_mode: str) -> None:
        cmd = [str(executable_path(spec)), *spec.ros_args(cfg)]
        if self.enclave:
            cmd += ["--enclave", self.enclave]
        log = open(self.log_dir / f"{spec.name}.log", log_mode)  # noqa: SIM115 - closed in stop()
        self._logs[spec.name] = log

        def register(proc: subprocess.Popen) -> None:
            self.procs[spec.name] = proc

        # Its own session: a Ctrl-C at the terminal reaches the runner only, which then stops
        # every node in order instead of all of them racing.
        spawn(cmd, lifeline=self._lifeline, env=self.env, pass_fds=self.keep_fds, register=register,
              stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)

    def restart(self, name: str) -> int:
        """Start node ``name`` again, with the same command line, after its process exited (or was killed).

        Its output is appended to the same log. Returns the new PID. Raises ValueError for a node that is not
        in the graph and RuntimeError for one whose process is still running (stop or kill it first).
        """
        spec = next((s for s in self.specs if s.name == name), None)
        if spec is None or name not in self.procs:
            raise ValueError(f"no started node {name!r} in this graph; it has {', '.join(s.name for s in self.specs)}")
        old = self.procs[name]
        if old.poll() is None:
            raise RuntimeError(f"node '{name}' is still running (pid {old.pid}): stop it before restarting it")
        self._logs[name].close()
        self._launch(spec, config_dir(), "ab")
        return self.procs[name].pid

    def pids(self) -> dict[str, int]:
        return {name: p.pid for name, p in self.procs.items()}

    def log_tail(self, name: str, lines: int = 15) -> str:
        try:
            text = (self.log_dir / f"{name}.log").read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def check_alive(self, allow_exit: tuple[str, ...] = ()) -> None:
        """Raise :class:`NodeFailed` for the first node process that has exited."""
        for name, proc in self.procs.items():
            rc = proc.poll()
            if rc is not None and name not in allow_exit:
                raise NodeFailed(name, rc, self.log_tail(name))

    def check_external(self, probe, every_s: float = 1.0) -> None:
        """Raise :class:`ExternalNodeLost` for an external node no longer on the graph (at most every ``every_s``).

        The runner has no process to watch for a node that runs elsewhere: a node that left the graph is the
        sign. A node stopped cleanly leaves at once; one killed or cut off leaves when its discovery lease
        runs out (Fast DDS: 20 s by default).
        """
        if not self.external or time.monotonic() - self._external_seen < every_s:
            return
        present = {n for n, _ns in probe.get_node_names_and_namespaces()}
        for name in self.external:
            if name not in present:
                raise ExternalNodeLost(name)
        self._external_seen = time.monotonic()

    def stop(self, timeout_s: float = 5.0, last: tuple[str, ...] = STOPPED_LAST) -> dict[str, int | None]:
        """Stop every started process by its PID; returns each one's exit status. The nodes named in ``last`` are
        stopped once the others have ended: the recorder takes in what the others sent up to their end (a
        recorder stopped with them could end before a loaded machine had delivered their last messages to it;
        seen: an identification bag that ended 1 step before the manoeuvre's end the job had seen)."""
        first = [p for name, p in self.procs.items() if name not in last]
        final = [p for name, p in self.procs.items() if name in last]
        for wave in (first, final):
            self._stop_processes(wave, timeout_s)
        for log in self._logs.values():
            log.close()
        if self._lifeline is not None:
            self._lifeline.cut()  # a node that outlived its SIGKILL (it cannot) would stop on this
            self._lifeline = None
        return {name: p.returncode for name, p in self.procs.items()}

    @staticmethod
    def _stop_processes(procs, timeout_s: float) -> None:
        """SIGINT, then SIGTERM, then SIGKILL, each to the processes still running, waiting after each."""
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            running = [p for p in procs if p.poll() is None]
            if not running:
                break
            for p in running:
                try:
                    os.kill(p.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + wait
            for p in running:
                try:
                    p.wait(timeout=max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass

    def __enter__(self) -> GraphRunner:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- readiness -----------------------------------------------------------------------------
    def _own_nodes(self, probe, names: set[str]) -> set[str]:
        """The expected node names on the graph that are this runner's (or external); GraphNotReady on a stranger.

        A node of ours carries our enclave. One of an expected name under another enclave belongs to another
        job on this domain: refused at once, whatever order discovery brings the two graphs in.
        """
        if self.enclave is None:   # ROS security on: enclaves are not ours to set; a name must appear only once
            listed = [n for n, _ns in probe.get_node_names_and_namespaces()]
            strangers = sorted({n for n in names if listed.count(n) > 1})
            present = set(listed)
        else:
            present, strangers = set(), set()
            for name, _ns, enclave in probe.get_node_names_and_namespaces_with_enclaves():
                if name not in names:
                    continue
                if name in self.external or enclave == self.enclave:
                    present.add(name)
                else:
                    strangers.add(name)
            strangers = sorted(strangers)
        if strangers:
            raise GraphNotReady(
                f"node {', '.join(strangers)} on ROS domain {self.env.get('ROS_DOMAIN_ID', '0')} belongs to another "
                "job (a graph this runner did not start runs on this domain): this job adopts no node it did not "
                "start; stop the other job or run this one on another domain")
        return present

    def wait_ready(self, probe, timeout_s: float = 30.0, spin=None) -> float:
        """Wait until every node is up and every expected pub/sub pair is on the graph.

        ``probe`` is an rclpy node of the caller's used to read the graph; ``spin(t)`` spins the
        caller's executor for ``t`` seconds (the graph cache fills from discovery traffic).
        Returns the seconds it took.
        """
        t0 = time.monotonic()
        names = {s.name for s in self.specs}
        pairs = expected_matches(self.specs)
        missing: list[str] = []
        while time.monotonic() - t0 < timeout_s:
            self.check_alive()
            if spin is not None:
                spin(0.05)
            else:
                time.sleep(0.05)
            present = self._own_nodes(probe, names)
            missing = [f"node {n}" + (" (external: start it on its own host)" if n in self.external else "")
                       for n in sorted(names - present)]
            if not missing:
                for topic, pub, sub in pairs:
                    pubs = {i.node_name for i in probe.get_publishers_info_by_topic(topic)}
                    subs = {i.node_name for i in probe.get_subscriptions_info_by_topic(topic)}
                    if pub not in pubs or sub not in subs:
                        missing.append(f"{topic}: {pub} -> {sub}")
            if not missing:
                return time.monotonic() - t0
        self.check_alive()
        raise GraphNotReady(f"the graph was not ready after {timeout_s:.0f} s; missing: {', '.join(missing)}")

"""Two hosts: the plant in one network namespace, the controllers and the centring in another, over Fast DDS.

The test hosts are two network namespaces of the test's own (``ip netns``) joined by a veth pair,
10.213.7.1/24 (host A: the plant) and 10.213.7.2/24 (host B: the job, its controllers, estimator and
centring); nothing else is on that link. The test process stays in the root namespace and reads the
job's JSON. A machine that does not allow namespaces skips these tests with the reason.

Also here, without namespaces: ``micropos node`` gives the runner's own command line, ``-p`` values read
back as rcl reads them, and the runner's ``external`` nodes are waited for but not started.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import TOP, built, node_executable, requires_ros

ADDR_A, ADDR_B = "10.213.7.1", "10.213.7.2"
MICROPOS = TOP / "micropos"
WITH_ENV = TOP / "scripts" / "with-env.sh"


# -- micropos node: the runner's command line ---------------------------------------------------------------

class _FakeProc:
    """Stands in for a node process: records the command, has exited (so stop() sends no signal)."""

    def __init__(self, cmd, **kwargs):
        self.cmd, self.env, self.pid, self.returncode = list(cmd), kwargs.get("env"), -1, 0

    def poll(self):
        return 0

    def wait(self, timeout=None):
        return 0


def _runner_commands(monkeypatch, specs, tmp_path, external=()):
    from micropos_bringup import runner as runner_mod

    launched: list[_FakeProc] = []
    with monkeypatch.context() as m:
        m.setattr(runner_mod.subprocess, "Popen", lambda cmd, **kw: launched.append(_FakeProc(cmd, **kw))
                  or launched[-1])
        r = runner_mod.GraphRunner(specs, tmp_path, external=external)
        r.start()
        r.stop()
    return r, launched


def _cli_json(*args: str, env: dict | None = None) -> dict:
    out = subprocess.run([str(MICROPOS), *args], check=False, capture_output=True, text=True, timeout=60,
                         env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@requires_ros
def test_micropos_node_prints_the_command_line_the_runner_starts(monkeypatch, tmp_path):
    import yaml

    from micropos_bringup.graph import NODE_NAMES, graph

    given = {"spindle_rpm": 30.0, "seed": 3, "sensor": "lvdt", "part_offset_x_m": 3e-4}
    got = _cli_json("node", "plant", "--json", "-p", "spindle_rpm:=30.0", "-p", "seed:=3", "-p", "sensor:=lvdt",
                    "-p", "part_offset_x_m:=0.0003")
    # the plant as the whole graph wires it (paced by the centring), which is how `micropos node` starts it
    specs = [s for s in graph(NODE_NAMES, {"plant": given}) if s.name == "plant"]
    runner, launched = _runner_commands(monkeypatch, specs, tmp_path)
    # the runner's own nodes also carry its enclave (how it knows them on the graph); one started by hand has none
    assert launched[0].cmd[-2:] == ["--enclave", runner.enclave]
    assert got["argv"] == launched[0].cmd[:-2]
    # and independently of both: the installed executable, the graph's parameter file for this node, the overrides
    argv = got["argv"]
    assert Path(argv[0]) == node_executable("micropos_plant", "plant_node")
    pfile = Path(argv[argv.index("--params-file") + 1])
    assert "ros__parameters" in yaml.safe_load(pfile.read_text())["plant"]
    assert argv[argv.index("-r") + 1] == "__node:=plant"
    pairs = [argv[i + 1] for i, a in enumerate(argv) if a == "-p"]
    wiring = ["pace_window_steps", "pace_consumers", "controllers"]   # as the whole graph paces and wires it
    assert sorted(p.split(":=")[0] for p in pairs) == sorted([*given, *wiring])
    # discovery: the runner's default unless the environment says otherwise
    assert got["env"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert got["env"]["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"]
    subnet = _cli_json("node", "plant", "--json", env={"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                                                       "ROS_STATIC_PEERS": ADDR_A})
    assert subnet["env"]["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert subnet["env"]["ROS_STATIC_PEERS"] == ADDR_A


@requires_ros
def test_micropos_node_applies_the_jobs_lock_step_rule(tmp_path):
    from micropos_bringup.cli.node_cmd import node_command
    from micropos_bringup.jobs.graph_job import GraphJob
    from micropos_bringup.runner import config_dir

    # the consumers pacing the plant depend on the nodes present: these are the whole graph's
    # (and the controllers a lock-step plant waits for: both axes')
    job = GraphJob(("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring"),
                   {"deadbeat_y": {"sensor": "lvdt"}}, tmp_path)
    cfg = config_dir()
    for spec, overrides in zip(job.specs, ({}, {}, {"sensor": "lvdt"}, {}, {}), strict=True):
        argv, _env = node_command(spec.name, overrides)
        assert argv[1:] == spec.ros_args(cfg), spec.name
        assert ("use_sim_time:=true" in argv) == (spec.name != "plant")
    argv, _env = node_command("centring", {"use_sim_time": False})
    assert "use_sim_time:=false" in argv and "use_sim_time:=true" not in argv


@requires_ros
@pytest.mark.parametrize("args, what", [
    (["-p", "seed"], "expected KEY:=VALUE"),
    (["-p", "seed:=nan"], "not a finite number"),
    (["-p", "seed:="], "no value"),
    (["-p", "1seed:=3"], "not a parameter name"),
    (["-p", "gains:=[1, 2]"], "parameter file"),
])
def test_micropos_node_refuses_bad_overrides(args, what, capsys):
    from micropos_bringup.cli.main import main

    assert main(["node", "plant", "--print", *args]) == 2
    assert what in capsys.readouterr().err


def _rcl_reads(texts: list[str]) -> list:
    """What rcl itself makes of ``-p k<i>:=<text>``: a context of our own parses the arguments."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    args = ["--ros-args"] + [a for i, t in enumerate(texts) for a in ("-p", f"k{i}:={t}")]
    rclpy.init(args=args, context=ctx, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("micropos_rcl_reads", context=ctx,
                                 automatically_declare_parameters_from_overrides=True)
        values = [node.get_parameter(f"k{i}").value for i in range(len(texts))]
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return values


@requires_ros
def test_parameter_texts_read_back_as_rcl_reads_them():
    from micropos_bringup.jobs.graph_job import parameter_text, parameter_value

    rng = np.random.default_rng(7)
    values: list = [True, False, 0, -3, 2**40, 0.0, 3e-4, -2e-4, 1e-07, 30.0, 1e300, -0.5,
                    "lvdt", "rotating-stylus", "y", "n", "no", "on", "30", "1e-07", "", "it's", "a: b", "#x",
                    "hello world", "'q'"]
    values += [float(v) for v in rng.normal(0, 1, 20) * 10.0 ** rng.integers(-9, 9, 20)]
    alphabet = list("abcXYZ019 _-.:'\"#/")
    values += ["".join(rng.choice(alphabet, int(rng.integers(1, 8)))) for _ in range(20)]
    texts = [parameter_text(v) for v in values]
    rcl = _rcl_reads(texts)
    for v, t, r in zip(values, texts, rcl, strict=True):
        assert type(r) is type(v) and r == v, (v, t, r)
        assert type(parameter_value(t)) is type(v) and parameter_value(t) == v, (v, t)
    # hand-written texts: our reading is rcl's
    hand = ["y", "'y'", "Yes", "off", "3", "-3", "3.0", "1e-07", ".5", "lvdt", "'30'", "0.0003", "0x10", "010",
            "08", "-x", "1.", "'it''s'"]
    for t, r in zip(hand, _rcl_reads(hand), strict=True):
        mine = parameter_value(t)
        assert type(mine) is type(r) and mine == r, (t, mine, r)


# -- the runner's external nodes ---------------------------------------------------------------------------

class _FakeProbe:
    def __init__(self, nodes, enclave="/"):
        self.nodes, self.enclave = list(nodes), enclave

    def get_node_names_and_namespaces(self):
        return [(n, "/") for n in self.nodes]

    def get_node_names_and_namespaces_with_enclaves(self):
        return [(n, "/", self.enclave) for n in self.nodes]

    def get_publishers_info_by_topic(self, topic):
        return []

    def get_subscriptions_info_by_topic(self, topic):
        return []


@requires_ros
def test_runner_does_not_start_external_nodes_but_waits_for_them(monkeypatch, tmp_path):
    from micropos_bringup.graph import graph
    from micropos_bringup.runner import ExternalNodeLost, GraphNotReady, GraphRunner, NodeFailed

    specs = graph(("plant", "deadbeat_x", "deadbeat_y"))
    r, launched = _runner_commands(monkeypatch, specs, tmp_path, external=("plant",))
    started = {Path(p.cmd[0]).name + ":" + p.cmd[p.cmd.index("-r") + 1] for p in launched}
    assert started == {"deadbeat_node:__node:=deadbeat_x", "deadbeat_node:__node:=deadbeat_y"}
    assert set(r.procs) == {"deadbeat_x", "deadbeat_y"}
    r.procs.clear()  # the fake processes have "exited"; nothing to watch
    with pytest.raises(GraphNotReady, match=r"node plant \(external"):
        r.wait_ready(_FakeProbe(["deadbeat_x", "deadbeat_y"], r.enclave), timeout_s=0.2)
    # with every node present the remaining gaps are the expected matches, which include the external node's
    with pytest.raises(GraphNotReady, match="/table/x/feedback: plant -> deadbeat_x"):
        r.wait_ready(_FakeProbe(["plant", "deadbeat_x", "deadbeat_y"], r.enclave), timeout_s=0.2)
    r.check_external(_FakeProbe(["plant"]), every_s=0.0)
    with pytest.raises(ExternalNodeLost, match="node 'plant' runs elsewhere and has left the graph") as lost:
        r.check_external(_FakeProbe(["deadbeat_x"]), every_s=0.0)
    assert isinstance(lost.value, NodeFailed) and lost.value.name == "plant"  # the jobs' callers catch NodeFailed
    with pytest.raises(ValueError, match="'pickup' are not in this graph"):
        GraphRunner(specs, tmp_path, external=("pickup",))


@requires_ros
def test_run_centring_refuses_unknown_external_nodes(capsys, tmp_path):
    from micropos_bringup.cli.main import main

    assert main(["run", "centring", "--external-nodes", "plant,spindle", "--out", str(tmp_path)]) == 2
    assert "'spindle' not in the centring graph" in capsys.readouterr().err
    assert main(["run", "centring", "--external-nodes", "plant,plant", "--out", str(tmp_path)]) == 2
    assert "twice" in capsys.readouterr().err


# -- two hosts ---------------------------------------------------------------------------------------------

def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    out = subprocess.run(["ip", *args], check=False, capture_output=True, text=True, timeout=20)
    if check and out.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {out.stderr.strip()}")
    return out


class Hosts:
    """Two network namespaces joined by a veth pair; processes started in them are ended by their PIDs."""

    def __init__(self):
        tag = str(os.getpid())[-6:]
        self.ns = {"a": f"micropos-{tag}-a", "b": f"micropos-{tag}-b"}
        self.dev = {"a": f"mpv{tag}a", "b": f"mpv{tag}b"}
        self.addr = {"a": ADDR_A, "b": ADDR_B}
        self.procs: list[subprocess.Popen] = []

    def create(self) -> None:
        _ip("netns", "add", self.ns["a"])
        _ip("netns", "add", self.ns["b"])
        _ip("link", "add", self.dev["a"], "type", "veth", "peer", "name", self.dev["b"])
        for h in ("a", "b"):
            _ip("link", "set", self.dev[h], "netns", self.ns[h])
            _ip("-n", self.ns[h], "addr", "add", f"{self.addr[h]}/24", "dev", self.dev[h])
            _ip("-n", self.ns[h], "link", "set", "lo", "up")
            _ip("-n", self.ns[h], "link", "set", self.dev[h], "up")

    def run(self, host: str, cmd: list[str], env: dict, **kw) -> subprocess.Popen:
        proc = subprocess.Popen(["ip", "netns", "exec", self.ns[host], *cmd], env=env, stdin=subprocess.DEVNULL,
                                **kw)
        self.procs.append(proc)
        return proc

    def packets(self, host: str) -> tuple[int, int]:
        """(received, sent) packets on the host's veth end, as the kernel counts them."""
        info = json.loads(_ip("-j", "-s", "-n", self.ns[host], "link", "show", "dev", self.dev[host]).stdout)[0]
        return int(info["stats64"]["rx"]["packets"]), int(info["stats64"]["tx"]["packets"])

    def stop(self, proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
        for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGKILL, 5.0)):
            if proc.poll() is not None:
                return
            proc.send_signal(sig)
            try:
                proc.wait(timeout=wait)
            except subprocess.TimeoutExpired:
                pass

    def destroy(self) -> None:
        for proc in self.procs:
            self.stop(proc, 5.0)
        # whatever is still in our namespaces (a node whose job was killed) was started by this test
        for ns in self.ns.values():
            pids = _ip("netns", "pids", ns, check=False).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            _ip("netns", "del", ns, check=False)


@pytest.fixture(scope="module")
def hosts():
    if not built():
        pytest.skip("run inside the built environment (make test)")
    if shutil.which("ip") is None:
        pytest.skip("two-host test: the 'ip' command (iproute2) is not installed")
    h = Hosts()
    probe = _ip("netns", "add", h.ns["a"], check=False)
    if probe.returncode != 0:
        pytest.skip(f"two-host test: this machine does not allow network namespaces (ip netns add: "
                    f"{probe.stderr.strip()}); it needs root or CAP_SYS_ADMIN")
    _ip("netns", "del", h.ns["a"], check=False)
    try:
        h.create()
    except RuntimeError as exc:
        h.destroy()
        pytest.skip(f"two-host test: network namespaces work but the test link does not: {exc}")
    try:
        yield h
    finally:
        h.destroy()


def _env(**extra: str) -> dict:
    env = {**os.environ, "PYTHONUNBUFFERED": "1", **extra}
    assert env["ROS_DOMAIN_ID"] == os.environ["ROS_DOMAIN_ID"]  # the test session's own domain, on both hosts
    return env


class _Lines(threading.Thread):
    """Reads a pipe line by line into a list (and a log file); ``wait_for(text)`` waits for a line."""

    def __init__(self, pipe, log: Path):
        super().__init__(daemon=True)
        self.pipe, self.log, self.lines, self.cond = pipe, log, [], threading.Condition()

    def run(self) -> None:
        with open(self.log, "w") as fh:
            for line in self.pipe:
                fh.write(line)
                fh.flush()
                with self.cond:
                    self.lines.append(line.rstrip("\n"))
                    self.cond.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> str | None:
        end = time.monotonic() + timeout_s
        with self.cond:
            while True:
                hit = next((ln for ln in self.lines if text in ln), None)
                left = end - time.monotonic()
                if hit is not None or left <= 0 or not self.is_alive():
                    return hit
                self.cond.wait(min(left, 0.5))


def _tail(path: Path, n: int = 25) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no output)"


def test_centring_across_two_hosts(hosts, tmp_path):
    """Plant on host A; `micropos run centring --external-nodes plant` on host B; SUBNET discovery on both."""
    t0 = time.monotonic()
    env = _env(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    rx_a0, tx_a0 = hosts.packets("a")
    job_out = tmp_path / "job.stdout"
    with open(job_out, "w") as out:
        job = hosts.run("b", [str(MICROPOS), "run", "centring", "--external-nodes", "plant", "--rpm", "60",
                              "--eccentricity-um", "300,-200", "--seed", "2", "--json", "--out",
                              str(tmp_path / "run")], env, stdout=out, stderr=subprocess.PIPE, text=True)
    progress = _Lines(job.stderr, tmp_path / "job.stderr")
    progress.start()
    # the job says how to start the plant on the other host; host A does exactly that
    hint = progress.wait_for("start it there with: ", 60.0)
    assert hint, f"the job printed no command for the external plant:\n{_tail(tmp_path / 'job.stderr')}"
    cmd = shlex.split(hint.split("start it there with: ", 1)[1])
    assert cmd[:3] == ["micropos", "node", "plant"] and "spindle_rpm:=60.0" in cmd, cmd
    plant_log = tmp_path / "plant.log"
    with open(plant_log, "wb") as log:
        plant = hosts.run("a", [str(MICROPOS), *cmd[1:]], env, stdout=log, stderr=subprocess.STDOUT)
    try:
        rc = job.wait(timeout=max(30.0, 150.0 - (time.monotonic() - t0)))
    except subprocess.TimeoutExpired:
        hosts.stop(job)
        rc = None
    progress.join(5.0)
    plant_rc_before_stop = plant.poll()
    hosts.stop(plant)
    why = (f"job exit {rc}; job stderr:\n{_tail(tmp_path / 'job.stderr')}\nplant (exit {plant_rc_before_stop}):\n"
           f"{_tail(plant_log)}")
    assert rc == 0, why
    assert plant_rc_before_stop is None, why  # the plant ran until we stopped it
    summary = json.loads(job_out.read_text().strip().splitlines()[-1])
    assert summary["centred"], summary["message"]
    assert summary["true_final_eccentricity_m"] <= 1e-7
    assert abs(summary["measured_final_eccentricity_m"] - summary["true_final_eccentricity_m"]) <= 2e-8
    assert math.isclose(summary["initial_eccentricity_m"], math.hypot(300e-6, 200e-6), rel_tol=1e-9)

    # The run crossed the link: in lock-step both controllers' commands for every step reach the plant, each in
    # a datagram of its own (two processes; command k+1 waits for feedback k+1), and the feedback comes back.
    steps = round(summary["sim_time_s"] / 1e-3)
    rx_a, tx_a = hosts.packets("a")
    assert steps > 2000, summary
    assert rx_a - rx_a0 >= 2 * steps, (rx_a - rx_a0, steps)
    assert tx_a - tx_a0 >= steps, (tx_a - tx_a0, steps)
    print(f"two hosts: centred in {summary['cycles']} cycles, {steps} steps, {summary['wall_time_s']:.1f} s of "
          f"job wall time; veth A rx {rx_a - rx_a0} / tx {tx_a - tx_a0} packets", file=sys.stderr)


PROBE = """
import json, sys, tempfile
from micropos_bringup.cli.session import GraphSession
from micropos_bringup.graph import graph
from micropos_bringup.runner import GraphNotReady, GraphRunner

runner = GraphRunner(graph(("plant",)), tempfile.mkdtemp(prefix="micropos-probe-"), external=("plant",))
with GraphSession("micropos_probe") as s:
    try:
        print(json.dumps({"ready": True, "seconds": runner.wait_ready(s.node, float(sys.argv[1]), spin=s.spin)}))
    except GraphNotReady as exc:
        print(json.dumps({"ready": False, "message": str(exc)}))
"""


def _probe(hosts, env: dict, timeout_s: float) -> dict:
    proc = hosts.run("b", [str(WITH_ENV), "python", "-c", PROBE, str(timeout_s)], env, stdout=subprocess.PIPE,
                     stderr=subprocess.PIPE, text=True)
    out, err = proc.communicate(timeout=timeout_s + 60.0)
    assert proc.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


def test_runner_default_stays_on_this_host_and_a_static_peer_crosses(hosts, tmp_path):
    """The plant on host A with the runner's default discovery (LOCALHOST); host B looks for it."""
    default = _env()
    default.pop("ROS_STATIC_PEERS", None)
    default.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)  # unset: setup.bash and the runner give their default
    plant_log = tmp_path / "plant.log"
    with open(plant_log, "wb") as log:
        plant = hosts.run("a", [str(MICROPOS), "node", "plant"], default, stdout=log, stderr=subprocess.STDOUT)
    try:
        # B names A as a static peer: per ROS 2's discovery table that is enough, even with both on LOCALHOST
        # (this also shows the plant is up before the negative check below)
        seen = _probe(hosts, _env(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=ADDR_A), 40.0)
        assert seen["ready"], f"{seen}\nplant:\n{_tail(plant_log)}"
        # the default on both hosts: B does not see the plant, however long it waits
        unseen = _probe(hosts, default, 6.0)
        assert not unseen["ready"], unseen
        assert "node plant (external" in unseen["message"]
        assert plant.poll() is None, _tail(plant_log)
    finally:
        hosts.stop(plant)

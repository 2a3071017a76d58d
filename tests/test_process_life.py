"""A node process's life: clean stops at any instant of start-up, death with the job that started it, no adoption.

Every node executable gets 18 SIGINTs or SIGTERMs at random instants of its start-up (from the moment its process
is spawned, as the runner spawns it, to well after it is running) and must exit 0 without a traceback each time.
A job process killed with SIGKILL, at any moment, takes its nodes with it (the lifeline). A runner refuses to
match a graph where a node name it expects is already taken by another job's node.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest
from conftest import node_executable, requires_ros

pytestmark = requires_ros

HERE = Path(__file__).resolve().parent

NODES = [
    ("micropos_plant", "plant_node"),
    ("micropos_control", "deadbeat_node"),
    ("micropos_pickup", "pickup_estimator_node"),
    ("micropos_pickup", "centring_node"),
    ("micropos_bag", "recorder_node"),
]
SIGNALS_PER_NODE = 18
#: signals are sent at instants uniform in [0, START_WINDOW_S] after spawn (a node here takes 1-3 s to be up)
START_WINDOW_S = 3.0
#: processes started at once (the start-up is CPU-bound imports: more would only queue on the 2 cores)
AT_ONCE = 6


def _alive(pid: int) -> bool:
    try:
        return psutil.Process(pid).status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _signal_at(proc: subprocess.Popen, sig: int, delay_s: float) -> threading.Timer:
    def send() -> None:
        if proc.poll() is None:
            proc.send_signal(sig)

    timer = threading.Timer(delay_s, send)
    timer.start()
    return timer


@pytest.mark.parametrize(("package", "executable"), NODES, ids=[n[1] for n in NODES])
def test_a_signal_at_any_instant_of_start_up_exits_zero_without_a_traceback(tmp_path, package, executable):
    from micropos_common.lifeline import spawn

    rng = random.Random(f"{executable}-start-up-signals")
    trials = [(rng.choice((signal.SIGINT, signal.SIGTERM)), rng.uniform(0.0, START_WINDOW_S))
              for _ in range(SIGNALS_PER_NODE)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    extra: list[str] = []
    failures = []
    for first in range(0, len(trials), AT_ONCE):
        batch = []
        for i, (sig, delay) in enumerate(trials[first:first + AT_ONCE], start=first):
            log = tmp_path / f"{i}.log"
            if executable == "recorder_node":
                extra = ["--ros-args", "-p", f"bag_dir:={tmp_path}/bag{i}"]
            with open(log, "wb") as fh:
                proc = spawn([str(node_executable(package, executable)), *extra], env=env, stdout=fh,
                             stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
            batch.append((i, sig, delay, proc, log, _signal_at(proc, sig, delay)))
        for i, sig, delay, proc, log, timer in batch:
            try:
                status = proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                status = proc.wait()
            timer.cancel()
            out = log.read_text(errors="replace")
            if status != 0 or any(u in out for u in UNCLEAN):
                name = signal.Signals(sig).name
                failures.append(f"trial {i}: {name} at {delay:.3f} s -> exit {status}\n{out[-800:]}")
    assert not failures, "\n\n".join(failures)


#: what a node's log shows when a stop went wrong: a Python traceback, or the EventsExecutor's report of a
#: callback that raised (e.g. a publish on a context a signal had shut down under it)
UNCLEAN = ("Traceback", "Exception in", "context is invalid", "[FATAL]")


def _assert_clean_logs(log_dir: Path) -> None:
    logs = {f.name: f.read_text(errors="replace") for f in log_dir.glob("*.log")}
    unclean = {name: text[-2000:] for name, text in logs.items() if any(u in text for u in UNCLEAN)}
    assert not unclean, unclean


JOB = """
import sys, threading
from micropos_bringup.cli.session import GraphSession
from micropos_bringup.graph import graph
from micropos_bringup.runner import GraphRunner
r = GraphRunner(graph(("plant", "deadbeat_x", "deadbeat_y", "pickup_estimator", "centring")), sys.argv[1])
r.start()
print(" ".join(str(p) for p in r.pids().values()), flush=True)
if sys.argv[2] == "running":
    with GraphSession("job_probe") as s:
        r.wait_ready(s.node, timeout_s=120.0, spin=s.spin)
    print("ready", flush=True)
threading.Event().wait(600)
"""


@pytest.mark.parametrize("moment", ["0.0", "0.7", "running"])
def test_a_job_killed_with_sigkill_takes_its_nodes_with_it(tmp_path, moment):
    """SIGKILL gives the job no chance to stop anything: the lifeline's end stops the nodes.

    The job is killed ``moment`` seconds after its nodes were spawned (0: still importing, 0.7: mid start-up; the
    instant is the test's input), or once its graph is up and matched.
    """
    job = subprocess.Popen([sys.executable, "-c", JOB, str(tmp_path), moment], stdout=subprocess.PIPE, text=True,
                           stdin=subprocess.DEVNULL)
    pids = [int(p) for p in job.stdout.readline().split()]
    assert len(pids) == 5
    try:
        if moment == "running":
            assert job.stdout.readline().strip() == "ready"
        elif float(moment) > 0:
            threading.Event().wait(float(moment))
        job.kill()
        job.wait(timeout=10)
        killed = time.monotonic()
        deadline = killed + 10.0
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.02)
        left = [p for p in pids if _alive(p)]
        assert not left, f"{len(left)} node(s) outlived the job by 10 s"
    finally:
        for p in pids:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
    _assert_clean_logs(tmp_path / "logs")


def test_a_runner_adopts_no_node_it_did_not_start(ros, launch_node, tmp_path):
    """Another job's plant on this domain: the runner refuses to match rather than take it as its own."""
    from micropos_bringup.graph import graph
    from micropos_bringup.runner import GraphNotReady, GraphRunner

    other = launch_node("micropos_plant", "plant_node")
    probe = ros.node("probe")
    assert ros.spin_until(lambda: "plant" in {n for n, _ in probe.get_node_names_and_namespaces()}, 30.0), \
        other.output()
    runner = GraphRunner(graph(("plant", "deadbeat_x")), tmp_path)
    runner.start()
    try:
        with pytest.raises(GraphNotReady, match="node plant on ROS domain .* belongs to another job"):
            runner.wait_ready(probe, timeout_s=60.0, spin=ros.spin_for)
    finally:
        statuses = runner.stop()
    assert all(s == 0 for s in statuses.values()), statuses
    assert other.proc.poll() is None  # the other job's node is left alone


def test_jobs_without_a_domain_take_one_each_and_free_it_when_done(monkeypatch, tmp_path):
    from micropos_bringup.jobs.graph_job import GraphJob
    from micropos_common.ros_domain import take_domain

    session_domain = int(os.environ["ROS_DOMAIN_ID"])
    monkeypatch.delenv("ROS_DOMAIN_ID")
    lines: list[str] = []
    with GraphJob(("plant",), {}, tmp_path, progress=lines.append) as job:
        assert job.domain_id != session_domain
        assert f"ROS domain {job.domain_id} of its own" in lines[-1]
        # the domain is taken: a second taker gets another one
        other, lock = take_domain()
        lock.close()
        assert other not in (job.domain_id, session_domain)
        plant_pid = job.runner.pids()["plant"]
        assert "plant" in {n for n, _ in job.node.get_node_names_and_namespaces()}
    assert not _alive(plant_pid)
    again, lock = take_domain()   # the lowest free domain: the job's own once it is done
    lock.close()
    assert again <= job.domain_id


@pytest.mark.parametrize(("sig", "when"), [("INT", "0.5"), ("INT", "3.0"), ("INT", "line:graph up"),
                                           ("KILL", "line:graph up")])
def test_a_job_interrupted_at_any_moment_leaves_no_process_behind(tmp_path, sig, when):
    """Ctrl-C (or SIGKILL) to ``micropos run step`` while it imports, starts its nodes, or runs: nothing is left.

    The job runs under a child subreaper, so a node it orphaned would be re-parented there and seen.
    """
    import json

    micropos = HERE.parent / "micropos"
    cmd = [sys.executable, str(HERE / "helpers" / "subreaper.py"), sig, when, "--",
           str(micropos), "run", "step", "--duration-s", "3", "--json", "--out", str(tmp_path / "run")]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=180, stdin=subprocess.DEVNULL)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert not report["left"], report
    if when.startswith("line:"):
        assert report["saw_line"], report
    if sig == "INT":
        assert "Traceback" not in report["stderr"] and "KeyboardInterrupt" not in report["stderr"], \
            f"exit {report['status']}:\n{report['stderr']}"
    if (tmp_path / "run" / "logs").exists():
        _assert_clean_logs(tmp_path / "run" / "logs")



def test_ctrl_c_at_any_instant_of_the_cli_start_gives_no_traceback(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) to ``./micropos`` from its first instant on:
    while bash sources the environment (colcon's setup runs an interpreter of its own), while the interpreter
    starts (site packages importing) and while the CLI imports its commands (``--help``: it imports them all).

    Every instant of a grid over the first half second (the interpreter's own start lies in it on this machine,
    loaded or not), each trial a child subreaper: the command exits by the signal (-2), says "interrupted" (130), or
    finishes (0, a Ctrl-C lost during the interpreter's start), never with a traceback; nothing is left behind.
    """
    import json

    micropos = HERE.parent / "micropos"
    bad = []
    for i in range(11):
        when = f"{0.05 * i:.2f}"
        cmd = [sys.executable, str(HERE / "helpers" / "subreaper.py"), "group:INT", when, "--", str(micropos),
               "--help"]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
        report = json.loads(out.stdout.strip().splitlines()[-1])
        if (report["left"] or report["status"] not in (0, 130, -2)
                or "Traceback" in report["stderr"] or "KeyboardInterrupt" in report["stderr"]):
            bad.append(f"SIGINT at {when} s: exit {report['status']}, left {report['left']}\n"
                       f"{report['stderr'][-600:]}")
    assert not bad, "\n\n".join(bad)


def test_an_error_raised_by_a_ctrl_c_counts_as_the_ctrl_c(monkeypatch, capsys):
    """A Ctrl-C inside a compiled module's import comes out as pybind11's "ImportError: initialization failed", raised
    while the KeyboardInterrupt was handled (seen once in ~30 runs of the INT-0.5 trial above): the CLI says
    "interrupted" and exits 130. An error without an interrupt behind it is not taken for one."""
    from micropos_bringup.cli import main as cli

    def interrupted_import():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ImportError("initialization failed")  # noqa: B904 - as the extension's init raises it

    monkeypatch.setattr(cli, "build_parser", interrupted_import)
    assert cli.main(["--help"]) == 130
    assert capsys.readouterr().err == "micropos: interrupted\n"

    def broken_import():
        raise ImportError("no module named nothing")

    monkeypatch.setattr(cli, "build_parser", broken_import)
    with pytest.raises(ImportError, match="no module named nothing"):
        cli.main(["--help"])


def test_a_ctrl_c_that_lands_in_a_callback_counts_as_the_ctrl_c_and_prints_no_traceback(monkeypatch, capsys):
    """A Ctrl-C whose KeyboardInterrupt is raised inside a weakref callback (seen once in CI: importlib's module-lock
    callback, while the CLI imported its commands) cannot leave the callback: Python prints "Exception ignored in
    ... Traceback ... KeyboardInterrupt" and goes on. The CLI takes it for the Ctrl-C (130, "interrupted") and prints
    no traceback; a callback's other errors still reach Python's own hook."""
    import weakref

    from micropos_bringup.cli import main as cli

    real_build_parser = cli.build_parser

    class Lock:
        pass

    def build_parser_interrupted_in_a_callback():
        lock = Lock()
        ref = weakref.ref(lock, lambda _ref: (_ for _ in ()).throw(KeyboardInterrupt))
        del lock                      # the callback runs here and raises: unraisable
        assert ref() is None
        return real_build_parser()

    monkeypatch.setattr(cli, "build_parser", build_parser_interrupted_in_a_callback)
    hook_before = sys.unraisablehook
    assert cli.main(["--help"]) == 130
    err = capsys.readouterr().err
    assert err == "micropos: interrupted\n", err
    assert sys.unraisablehook is hook_before          # the CLI's hook is gone with its main()

    seen = []
    monkeypatch.setattr(sys, "__unraisablehook__", seen.append)
    cli.sys.unraisablehook = cli._note_interrupt_in_a_callback
    try:
        lock = Lock()
        ref = weakref.ref(lock, lambda _ref: 1 / 0)
        del lock
    finally:
        cli.sys.unraisablehook = hook_before
    assert ref() is None and [u.exc_type for u in seen] == [ZeroDivisionError]


_STUCK_IN_SHUTDOWN = """
import signal, time
from micropos_common.lifeline import release_stop_signals, watch
stopping = []
signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
release_stop_signals()          # spawn() started it with the stop signals held, as a node until its handlers are in
watch()
print("watching", flush=True)
while not stopping:
    time.sleep(0.01)
# the clean stop hangs in a C call that holds the GIL (as a shutdown stuck in rcl could): the builtin sum runs its
# loop in C without ever letting another thread in, for longer than any test waits
sum(range(10 ** 13))
"""


def test_a_node_whose_stop_hangs_with_the_gil_held_still_dies_with_its_job():
    from micropos_common.lifeline import Lifeline, spawn

    lifeline = Lifeline()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = spawn([sys.executable, "-c", _STUCK_IN_SHUTDOWN], lifeline=lifeline, env=env, stdout=subprocess.PIPE,
                 stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "watching", proc.stderr.read()
        t0 = time.monotonic()
        lifeline.cut()                          # the job is gone
        code = proc.wait(timeout=20.0)
        elapsed = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # the Python fallback (os._exit after 1.5 s) cannot run; the interval timer's SIGALRM ends it at about 3 s
    assert code == -signal.SIGALRM, (code, proc.stderr.read())
    assert elapsed < 6.0, elapsed

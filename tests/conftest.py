"""Test session set-up: an isolated ROS domain, discovery on localhost, and node fixtures.

Each pytest session takes a ``ROS_DOMAIN_ID`` of its own (an exclusive lock file per id under the
temp dir), so two test runs on one machine do not hear each other; discovery stays on this host.
Pure-core tests need none of this; node tests use the fixtures below: ``ros`` (an rclpy Context and
executor of the test's own, spinning nodes in-process) and ``launch_node`` (node executables as
real processes, stopped after the test).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TOP = Path(__file__).resolve().parent.parent
_SRC_PACKAGES = ("micropos_common", "micropos_plant", "micropos_control", "micropos_pickup", "micropos_bag",
                 "micropos_live", "micropos_bringup")


# Pure-core modules import from the source tree when the tests run outside the built environment.
for _pkg in _SRC_PACKAGES:
    _path = str(TOP / "src" / _pkg)
    if _path not in sys.path:
        sys.path.append(_path)

from micropos_common.lifeline import Lifeline, spawn  # noqa: E402 - after the source paths
from micropos_common.ros_domain import take_domain  # noqa: E402

_DOMAIN, _DOMAIN_LOCK = take_domain()
# node processes the tests start die with this session, however it ends, and keep its domain taken while they live
_LIFELINE = Lifeline()
os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("MPLBACKEND", "Agg")


# Property tests draw the same examples on every run (a suite that is green once is green every time); set
# HYPOTHESIS_PROFILE=explore to draw new ones, as a hunt for bugs rather than a check.
try:
    from hypothesis import settings as _hypothesis_settings

    _hypothesis_settings.register_profile("repeatable", derandomize=True)
    _hypothesis_settings.register_profile("explore", derandomize=False)
    _hypothesis_settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))
except ImportError:  # hypothesis is in requirements.txt; a bare interpreter may lack it
    pass


def pytest_report_header(config):
    return f"micropos: ROS_DOMAIN_ID={_DOMAIN}, discovery LOCALHOST"


def built() -> bool:
    return (TOP / "ros2_ws" / "install" / "local_setup.bash").exists() and "AMENT_PREFIX_PATH" in os.environ


requires_ros = pytest.mark.skipif(not built(), reason="run inside the built environment (make test)")


def node_executable(package: str, executable: str) -> Path:
    return TOP / "ros2_ws" / "install" / package / "lib" / package / executable


class RosHarness:
    """An rclpy Context + executor of one test's own, for nodes spun in-process."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def node(self, name: str):
        node = self.rclpy.create_node(name, context=self.context)
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout_s: float = 10.0) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros():
    if not built():
        pytest.skip("run inside the built environment (make test)")
    harness = RosHarness()
    yield harness
    harness.close()


class NodeProcess:
    def __init__(self, proc: subprocess.Popen, log: Path):
        self.proc, self.log = proc, log

    @property
    def pid(self) -> int:
        return self.proc.pid

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def gave_up_a_response(self) -> bool:
        """rmw_fastrtps dropped a service response of this node: it served the request, but the reply writer had
        not matched the client's reader yet ("failed to send response (timeout)"), a Fast DDS discovery race."""
        return "failed to send response (timeout)" in self.output()

    def stop(self, sig=signal.SIGINT, timeout_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise


@pytest.fixture
def launch_node(tmp_path):
    """``launch_node(package, executable, *ros_args)`` starts a node process; all stop after the test."""
    if not built():
        pytest.skip("run inside the built environment (make test)")
    started: list[NodeProcess] = []

    def _launch(package: str, executable: str, *ros_args: str) -> NodeProcess:
        log = tmp_path / f"{executable}-{len(started)}.log"
        with open(log, "wb") as fh:
            cmd = [str(node_executable(package, executable))]
            if ros_args:
                cmd += ["--ros-args", *ros_args]
            # as the runner starts nodes: stop signals held until the node can handle them
            proc = spawn(cmd, lifeline=_LIFELINE, pass_fds=(_DOMAIN_LOCK.fileno(),), stdout=fh,
                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
        node = NodeProcess(proc, log)
        started.append(node)
        return node

    yield _launch
    for node in started:
        if node.proc.poll() is None:
            node.proc.kill()
            node.proc.wait()


#: a CPU hog as a process of its own (a fork would hold this session's domain lock and lifeline); ends with its parent
HOG = """
import os
parent = os.getppid()
while os.getppid() == parent:
    sum(i * i for i in range(10000))
"""


@contextlib.contextmanager
def cpu_hogs(count: int = 2):
    """``count`` processes that keep a core busy each while the block runs (a loaded machine)."""
    hogs = [subprocess.Popen([sys.executable, "-c", HOG], stdin=subprocess.DEVNULL) for _ in range(count)]
    try:
        yield hogs
    finally:
        for h in hogs:
            h.kill()
            h.wait()

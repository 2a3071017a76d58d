"""The rclpy ping-pong between processes: counts agree on both sides, timing is consistent, nothing is left running.

Each measurement runs about one second through real pong processes. The pongs count what they received
and sent in their own process; the ping counts what it sent, received and completed; the checks compare
the two independent tallies, not figures the code under test derives from one another.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import TOP, requires_ros

sys.path.insert(0, str(TOP / "bench"))  # the harness lives beside the benchmarks that use it: bench/pingpong.py
from pingpong import _quantile, measure_pingpong  # noqa: E402

pytestmark = requires_ros


def _children() -> set[int]:
    """PIDs of the live processes whose parent is this test process (from /proc)."""
    me, out = os.getpid(), set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", "rb") as fh:
                fields = fh.read().rsplit(b")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == me and fields[0] != b"Z":
            out.add(int(entry))
    return out


def _assert_exchange_consistent(r: dict, fan_out: int) -> None:
    # Nothing lost or out of step on a reliable, one-in-flight exchange.
    assert r["lost"] == 0 and r["warmup_lost"] == 0 and r["stale_replies"] == 0, r
    assert r["round_trips"] > 50, r
    # The ping's exchange count and what it sent agree: every exchange sent one ping per pong.
    assert r["pings_sent"] == fan_out * (r["warmup_round_trips"] + r["round_trips"]), r
    # Each pong, counting in its own process, received every ping and answered each one ...
    assert len(r["pongs"]) == fan_out
    for pong in r["pongs"]:
        assert pong["exit_status"] == 0, pong
        assert not pong.get("forced_exit") and not pong.get("killed"), pong
        assert pong["pings_received"] == r["pings_sent"] // fan_out, (pong, r["pings_sent"])
        assert pong["replies_sent"] == pong["pings_received"], pong
    # ... and the ping received every answer.
    assert r["replies_received"] == sum(p["replies_sent"] for p in r["pongs"]), r
    # Rate and window agree, and exchanges never overlap: the round trips fit into the window, end to end.
    assert r["round_trips_per_s"] * r["seconds_measured"] == pytest.approx(r["round_trips"], rel=1e-9)
    busy_s = r["latency_mean_s"] * r["round_trips"]
    assert busy_s <= r["seconds_measured"]
    assert busy_s >= 0.5 * r["seconds_measured"], "most of the window should be spent waiting for replies"
    assert 0 < r["latency_p50_s"] <= r["latency_p99_s"] <= r["latency_max_s"]
    assert set(r["cpu_percent"]) == {"ping", *(f"pong_{i}" for i in range(fan_out))}
    for side, pct in r["cpu_percent"].items():
        assert 0.0 < pct < 100.0 * os.cpu_count(), (side, pct)


def _assert_nothing_left(r: dict, before: set[int]) -> None:
    for pong in r["pongs"]:
        assert not os.path.exists(f"/proc/{pong['pid']}"), f"pong pid {pong['pid']} still exists"
    assert _children() <= before


@pytest.mark.parametrize(("executor", "payload"), [("single", "AxisFeedback"), ("events", "AxisFeedback"),
                                                   ("events", "AxisFeedbackCDR")])
def test_lockstep_shaped_pingpong_counts_agree_and_leaves_no_process(executor, payload):
    """The plant's shape: AxisFeedback out to two pongs, an AxisCommand back from each, as message objects and as
    the nodes send them (CDR bytes), with the nodes' executor."""
    before = _children()
    r = measure_pingpong(1.0, executor=executor, reliability="reliable", payload=payload, fan_out=2,
                         warmup_s=0.2)
    _assert_exchange_consistent(r, fan_out=2)
    assert r["seconds_measured"] >= 1.0
    _assert_nothing_left(r, before)


def test_events_executor_spinning_inside_the_executor_answers_and_stops():
    """EventsExecutor in the ``spin`` style: with a deadline on every spin it must neither hang nor linger."""
    pytest.importorskip("rclpy.experimental")

    before = _children()
    t0 = time.monotonic()
    r = measure_pingpong(0.8, executor="events", spin="spin", warmup_s=0.2, startup_timeout_s=20.0)
    _assert_exchange_consistent(r, fan_out=1)
    assert time.monotonic() - t0 < 25.0
    _assert_nothing_left(r, before)


def test_pong_exits_when_its_parent_goes_away():
    """A pong whose stdin closes (its ping died) stops by itself, reporting what it counted, whenever that
    happens (a sleep before closing it hid a start-up window where the interrupt was not caught)."""
    cmd = [sys.executable, str(TOP / "bench" / "pingpong.py"), "--role", "pong", "--index", "0",
           "--prefix", f"/micropos_pingpong/orphan_{os.getpid()}", "--executor", "events", "--spin", "spin"]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env=os.environ.copy())
    try:
        proc.stdin.close()   # at once: the pong may be anywhere in its start-up when its stdin ends
        proc.wait(timeout=20)   # its output is a line or two: it cannot block on a full pipe
        out, err = proc.stdout.read(), proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode in (0, 3), err.decode(errors="replace")
    report = json.loads(out.decode().strip().splitlines()[-1])
    assert report["pings_received"] == 0 and report["pid"] == proc.pid


@pytest.mark.parametrize(("kwargs", "name"), [
    ({"executor": "fast"}, "executor"),
    ({"reliability": "sometimes"}, "reliability"),
    ({"payload": "Bytes"}, "payload"),
    ({"depth": 0}, "depth"),
    ({"fan_out": 3}, "fan_out"),
    ({"seconds": math.nan}, "seconds"),
    ({"seconds": -1.0}, "seconds"),
    ({"callback_group": "any"}, "callback_group"),
    ({"spin": "forever"}, "spin"),
    ({"loss_timeout_s": math.inf}, "loss_timeout_s"),
])
def test_bad_arguments_are_refused_before_any_process_starts(kwargs, name):
    before = _children()
    with pytest.raises(ValueError, match=name):
        measure_pingpong(**kwargs)
    assert _children() == before


def test_latency_quantiles_match_numpy():
    rng = np.random.default_rng(7)
    for n in (1, 2, 7, 1000):
        values = sorted(rng.exponential(4e-4, n).tolist())
        for q in (0.0, 0.5, 0.99, 1.0):
            assert _quantile(values, q) == pytest.approx(float(np.quantile(values, q)), rel=1e-12, abs=0.0)
    assert math.isnan(_quantile([], 0.5))


def test_the_cli_loads_the_harness_from_the_repository_and_refuses_without_one(monkeypatch, tmp_path, capsys):
    """``./micropos bench graph`` takes bench/pingpong.py from the repository at MICROPOS_TOP; where there is none
    it refuses with exit 2 before it starts a graph or makes a run folder."""
    from pathlib import Path

    from micropos_bringup.cli.main import main
    from micropos_bringup.jobs import bench

    monkeypatch.delitem(sys.modules, bench.PINGPONG_MODULE, raising=False)
    monkeypatch.setenv("MICROPOS_TOP", str(tmp_path))
    assert main(["bench", "graph", "--seconds", "1", "--out", str(tmp_path / "run")]) == 2
    assert "bench/pingpong.py" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    monkeypatch.delenv("MICROPOS_TOP")
    with pytest.raises(bench.BenchUnavailable, match="MICROPOS_TOP is not set"):
        bench.pingpong_module()
    monkeypatch.setenv("MICROPOS_TOP", str(TOP))
    module = bench.pingpong_module()
    assert Path(module.__file__) == TOP / "bench" / "pingpong.py"
    assert bench.pingpong_module() is module and callable(module.measure_pingpong)

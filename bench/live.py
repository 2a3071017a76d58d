"""The live view's cost to the lock-step graph: ``bench graph`` without the live node, with it and no client, and
with a Foxglove client watching every channel.

Each condition is the measurement of ``./micropos bench graph`` (micropos_bringup.jobs.bench.graph_speed: the full
graph holding, recorder on, steps/s over a window, then the fan-out-2 ping-pong in the same run); the figure of a
condition is its ``ratio_to_pingpong``, and the conditions alternate ``--rounds`` times so that a drift of the
machine's speed falls on all of them. Printed: each run, then per condition the median ratio and its ratio to
the median without the live node (the issue's goals: 1.00 without a client, >= 0.90 with one).

The client (micropos_live.protocol_client) subscribes to every advertised channel and reads in a thread of this
process; ``live_messages_per_s`` is what it received.

Run: scripts/with-env.sh python bench/live.py [--seconds 8] [--rounds 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import threading
import time
from pathlib import Path

CONDITIONS = ("no live node", "live, no client", "live, client on every channel")


def _client_on_every_channel(state: dict):
    from micropos_live.protocol_client import FoxgloveClient

    def on_job(job) -> None:
        from micropos_common import topics

        client = FoxgloveClient(job.live_url)
        wanted = (topics.CLOCK, topics.PLANT_TRUTH, topics.PICKUP_RAW, topics.PICKUP_ESTIMATE,
                  *(topics.feedback_topic(a) for a in topics.AXES), *(topics.command_topic(a) for a in topics.AXES))
        if not client.wait_for(lambda: all(client.channel(t) for t in wanted), 20.0):
            raise RuntimeError("the live view did not advertise the graph's streams")
        client.subscribe(list(client.channels.values()))
        state["client"], state["count"], state["stop"] = client, [0], threading.Event()
        state["t0"] = time.monotonic()

        def count(_message) -> None:
            state["count"][0] += 1

        def read() -> None:
            client.wait_for(state["stop"].is_set, 3600.0, count)

        state["thread"] = threading.Thread(target=read, daemon=True)
        state["thread"].start()
        # the live node subscribes on demand: wait until the graph shows its readers of the 1 kHz streams
        job.spin_until(lambda: job.node.count_subscribers(topics.PICKUP_RAW) >= 3, 20.0)

    return on_job


def run_condition(name: str, seconds: float) -> dict:
    from micropos_bringup.jobs.bench import graph_speed
    from micropos_bringup.jobs.graph_job import LiveView

    state: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        live = None if name == CONDITIONS[0] else LiveView(port=0)
        on_job = _client_on_every_channel(state) if name == CONDITIONS[2] else None
        out = graph_speed(seconds, Path(tmp), record=True, live=live, on_job=on_job)
        if state:
            state["stop"].set()
            state["thread"].join(timeout=5.0)
            out["live_messages_per_s"] = state["count"][0] / (time.monotonic() - state["t0"])
            state["client"].close()
    out["condition"] = name
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    runs = []
    for r in range(args.rounds):
        for name in CONDITIONS:
            out = run_condition(name, args.seconds)
            runs.append(out)
            if not args.json:
                extra = f", client got {out['live_messages_per_s']:.0f} msg/s" if "live_messages_per_s" in out else ""
                if "live" in out["cpu_percent_by_node"]:
                    extra += f", live node {out['cpu_percent_by_node']['live']:.1f} % CPU"
                print(f"round {r + 1} {name:<30} {out['steps_per_s']:7.0f} steps/s  ping-pong "
                      f"{out['pingpong_round_trips_per_s']:7.0f}/s  ratio {out['ratio_to_pingpong']:.3f}{extra}",
                      flush=True)
    medians = {n: statistics.median(o["ratio_to_pingpong"] for o in runs if o["condition"] == n) for n in CONDITIONS}
    steps = {n: statistics.median(o["steps_per_s"] for o in runs if o["condition"] == n) for n in CONDITIONS}
    live_cpu = {n: statistics.median(o["cpu_percent_by_node"].get("live", 0.0) for o in runs if o["condition"] == n)
                for n in CONDITIONS}
    base = medians[CONDITIONS[0]]
    summary = {"runs": runs, "median_ratio_to_pingpong": medians, "median_steps_per_s": steps,
               "median_live_node_cpu_percent": live_cpu,
               "relative_to_no_live_node": {n: m / base for n, m in medians.items()}}
    if args.json:
        print(json.dumps(summary))
    else:
        for n in CONDITIONS:
            print(f"{n:<30} median ratio to ping-pong {medians[n]:.3f}  relative to no live node "
                  f"{medians[n] / base:.3f}  median {steps[n]:.0f} steps/s  live node {live_cpu[n]:.1f} % CPU")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The transport study for the lock-step loop: rclpy executors x QoS x payload x fan-out x callback groups.

Every row is one ping-pong between processes (bench/pingpong.py, measure_pingpong): the ping
publishes exchange n to each of ``fan_out`` pong processes and waits for all their answers before
publishing n + 1, like the plant waiting for the x and y commands of step k. Each round measures the
baseline (SingleThreadedExecutor, reliable, depth 1000, Float64, fan-out 1, default callback group,
spin_once loop) first, after every row and last; a row's ratio is its round trips/s over the mean of the
two baselines measured right before and right after it. Rounds are repeated and medians reported, so a
ratio never mixes figures from different moments of a machine shared with other work.

Run from the repository root (the built environment: rclpy, micropos_msgs):

    export ROS_DOMAIN_ID=61
    scripts/with-env.sh python bench/transport.py [--seconds 2] [--rounds 3] [--only NAME ...] [--json]

Columns: round trips/s; ratio to the baseline; real-time factor ceiling of a 1 ms lock-step loop with
one such exchange per step (round trips/s / 1000); round-trip latency p50 and p99 (us); CPU of the ping
and of each pong (percent of one core); CPU of all processes per round trip (us, the figure least
disturbed by other load on the machine); exchanges given up in the window (replies not all in within the
loss timeout, 20 ms best effort / 1 s reliable; whether the replies came later shows in the JSON's
``raw`` rows as ``stale_replies``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from pingpong import PingPongError, measure_pingpong  # bench/pingpong.py, beside this file

SAMPLE_PERIOD_S = 1e-3     # the lock-step loop's simulated period: 1000 exchanges/s = real-time factor 1

BASELINE = ("baseline", {})
# name, the settings that differ from the baseline. Grouped by the question each answers.
ROWS = [
    # executor and where the loop runs
    ("single spin()", {"spin": "spin"}),
    ("events spin_once", {"executor": "events"}),
    ("events spin", {"executor": "events", "spin": "spin"}),
    ("multi spin_once", {"executor": "multi"}),
    # QoS
    ("best effort", {"reliability": "best_effort"}),
    ("depth 1", {"depth": 1}),
    ("depth 10", {"depth": 10}),
    ("events spin best effort", {"executor": "events", "spin": "spin", "reliability": "best_effort"}),
    # message size
    ("AxisFeedback", {"payload": "AxisFeedback"}),
    ("PlantTruth", {"payload": "PlantTruth"}),
    # fan-out: a plant that waits for two commands
    ("fan-out 2", {"fan_out": 2}),
    ("fan-out 2 AxisFeedback", {"fan_out": 2, "payload": "AxisFeedback"}),
    ("fan-out 2 AxisFeedback events spin_once", {"fan_out": 2, "payload": "AxisFeedback", "executor": "events"}),
    ("fan-out 2 AxisFeedback events spin", {"fan_out": 2, "payload": "AxisFeedback", "executor": "events",
                                            "spin": "spin"}),
    # callback groups
    ("fan-out 2 separate groups", {"fan_out": 2, "callback_group": "separate"}),
    ("fan-out 2 multi separate groups", {"fan_out": 2, "executor": "multi", "callback_group": "separate"}),
    ("fan-out 2 multi reentrant", {"fan_out": 2, "executor": "multi", "callback_group": "reentrant"}),
]


def measure(name: str, settings: dict, seconds: float) -> dict:
    try:
        r = measure_pingpong(seconds, **settings)
    except PingPongError as exc:
        return {"name": name, "error": str(exc)}
    r["name"] = name
    return r


def run_round(rows, seconds: float, log) -> list[dict]:
    """One round: baseline, row 1, baseline, row 2, ..., baseline.

    Each row's ratio is its round trips/s over the mean of the two baselines measured just before and just
    after it (seconds apart), so slow drifts of the machine's load cancel. Each baseline gets the ratio to
    the one before it, a measure of the noise between neighbouring measurements.
    """
    def rate(r):
        return r.get("round_trips_per_s", float("nan"))

    prev = measure(*BASELINE, seconds)
    log(f"  {'baseline':42s} {rate(prev):8.0f} /s")
    out = [prev]
    for name, settings in rows:
        r = measure(name, settings, seconds)
        nxt = measure(*BASELINE, seconds)
        bases = [rate(b) for b in (prev, nxt) if "error" not in b]
        if "error" not in r and bases:
            r["ratio"] = rate(r) / statistics.fmean(bases)
        if "error" not in nxt and "error" not in prev:
            nxt["ratio"] = rate(nxt) / rate(prev)
        log(f"  {name:42s} {rate(r):8.0f} /s  ratio {r.get('ratio', float('nan')):5.2f}"
            + (f"  ERROR {r['error'].splitlines()[0]}" if "error" in r else ""))
        log(f"  {'baseline':42s} {rate(nxt):8.0f} /s")
        out += [r, nxt]
        prev = nxt
    return out


def summarise(rounds: list[list[dict]]) -> list[dict]:
    """Median over rounds of every figure of each row (the two baselines pooled as one row)."""
    by_name: dict[str, list[dict]] = {}
    for rnd in rounds:
        for r in rnd:
            by_name.setdefault(r["name"], []).append(r)
    out = []
    for name in [BASELINE[0]] + [n for n, _ in ROWS]:
        runs = [r for r in by_name.get(name, []) if "error" not in r]
        errors = [r["error"] for r in by_name.get(name, []) if "error" in r]
        if not runs:
            if name in by_name:
                out.append({"name": name, "errors": errors})
            continue

        def med(key, runs=runs):
            return statistics.median(r[key] for r in runs)

        ref = runs[0]
        ratios = [r["ratio"] for r in runs if "ratio" in r]
        row = {
            "name": name,
            "settings": {k: ref[k] for k in ("executor", "reliability", "depth", "payload", "fan_out",
                                              "callback_group", "spin")},
            "runs": len(runs),
            "round_trips_per_s": med("round_trips_per_s"),
            "ratio": statistics.median(ratios) if name != BASELINE[0] else 1.0,
            "ratios": ratios,
            "real_time_factor_ceiling": med("round_trips_per_s") * SAMPLE_PERIOD_S,
            "latency_p50_s": med("latency_p50_s"),
            "latency_p99_s": med("latency_p99_s"),
            "cpu_percent": {k: statistics.median(r["cpu_percent"][k] for r in runs) for k in ref["cpu_percent"]},
            "cpu_us_per_round_trip": statistics.median(
                sum(r["cpu_percent"].values()) / 100.0 / r["round_trips_per_s"] * 1e6 for r in runs),
            "lost": med("lost"),
            "errors": errors,
        }
        out.append(row)
    return out


def print_table(rows: list[dict], rounds: int, seconds: float) -> None:
    print(f"\nrclpy ping-pong between processes, medians of {rounds} round(s) of {seconds:g} s per row")
    base = next((r for r in rows if r["name"] == BASELINE[0] and r.get("ratios")), None)
    if base:
        noise = statistics.median(abs(x - 1.0) for x in base["ratios"])
        print(f"(noise: consecutive baselines differ by a median {100 * noise:.0f} %)")
    print(f"{'row':44s}{'rt/s':>8s}{'ratio':>7s}{'RTF':>6s}{'p50 us':>8s}{'p99 us':>8s}{'cpu ping':>9s}"
          f"{'cpu pong':>10s}{'cpu us/rt':>10s}{'lost':>6s}")
    for r in rows:
        if "round_trips_per_s" not in r:
            print(f"{r['name']:44s}  failed: {r['errors'][0].splitlines()[0] if r['errors'] else '?'}")
            continue
        pongs = "/".join(f"{v:.0f}" for k, v in r["cpu_percent"].items() if k != "ping")
        print(f"{r['name']:44s}{r['round_trips_per_s']:8.0f}{r['ratio']:7.2f}{r['real_time_factor_ceiling']:6.2f}"
              f"{r['latency_p50_s'] * 1e6:8.0f}{r['latency_p99_s'] * 1e6:8.0f}{r['cpu_percent']['ping']:9.0f}"
              f"{pongs:>10s}{r['cpu_us_per_round_trip']:10.0f}{r['lost']:6.0f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="measured window per row (s), default 2")
    ap.add_argument("--rounds", type=int, default=3, help="repetitions of the whole table, default 3")
    ap.add_argument("--only", nargs="*", default=None, help="row names to run (default: all)")
    ap.add_argument("--json", action="store_true", help="print one JSON object and nothing else on stdout")
    args = ap.parse_args(argv)
    rows = ROWS if not args.only else [r for r in ROWS if r[0] in set(args.only)]
    if args.only and len(rows) != len(set(args.only)):
        known = ", ".join(n for n, _ in ROWS)
        print(f"transport: unknown row in {args.only}; rows are: {known}", file=sys.stderr)
        return 2

    def log(text: str) -> None:
        print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

    t0 = time.monotonic()
    rounds = []
    for k in range(args.rounds):
        log(f"round {k + 1}/{args.rounds}")
        rounds.append(run_round(rows, args.seconds, log))
    table = summarise(rounds)
    base_ratios = next((r.get("ratios", []) for r in table if r["name"] == BASELINE[0]), [])
    result = {"seconds": args.seconds, "rounds": args.rounds, "wall_s": time.monotonic() - t0,
              "sample_period_s": SAMPLE_PERIOD_S,
              "baseline_noise": statistics.median(abs(x - 1.0) for x in base_ratios) if base_ratios else None,
              "rows": table,
              "raw": [[{k: v for k, v in r.items() if k != "pongs"} for r in rnd] for rnd in rounds]}
    if args.json:
        print(json.dumps(result))
    else:
        print_table(table, args.rounds, args.seconds)
        print(f"\n(wall time {result['wall_s']:.0f} s; ratio = row / mean of the baselines right before and after "
              f"it, median over rounds; RTF = round trips/s x {SAMPLE_PERIOD_S:g} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

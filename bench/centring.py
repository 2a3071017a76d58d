"""Automatic centring through the graph from random starts: the issue's goals, measured.

Each run places the part at a random offset within +-2 mm (uniform in x and y) with a random form error (3 to 5
harmonics of order 2-15, 10-300 nm each), runs the whole graph as separate processes (plant, two deadbeat
controllers, pick-up estimator, centring, and the recorder writing a bag, as ``run centring`` does; ``--no-record``
leaves it out) until the centring node reports CENTRED or FAILED, and prints one row:
the seed, the start, the cycles, the true and measured final eccentricity and their difference, the run's speed
(simulated steps per wall second from the plant's start to the final status) beside the fan-out-2 ping-pong of
the same executor and QoS measured just before the run (the lock-step ceiling of this machine at that moment,
bench/pingpong.py) and their ratio, the largest estimator lag the centring saw and its pauses.

    scripts/with-env.sh python bench/centring.py [--runs 8] [--seed 100] [--rpm 30] [--sensor lvdt|potentiometer]
                                                 [--no-record] [--batch-steps N] [--json]

Goals: true final eccentricity <= 0.1 um in <= 3 cycles from any start; measured and true agree to 20 nm
(issue 6); no pause and an estimator lag <= 100 steps in every run (issue 12).
Note: the pick-up range is +-0.4 mm, so most starts begin with the coarse (over-range) step.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml


def machine_file(folder: Path, rng: np.random.Generator) -> tuple[Path, list]:
    """A copy of the default plant with a random part form error; returns its path and the harmonics."""
    from micropos_plant.params import default_params_path

    tree = yaml.safe_load(default_params_path().read_text())
    orders = rng.choice(np.arange(2, 16), size=int(rng.integers(3, 6)), replace=False)
    form = [[int(n), float(rng.uniform(1e-8, 3e-7)), float(rng.uniform(0, 2 * math.pi))] for n in sorted(orders)]
    tree["part"]["form_harmonics"] = form
    path = folder / "machine.yaml"
    path.write_text(yaml.safe_dump(tree))
    return path, form


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=100, help="first seed; run i uses seed + i")
    ap.add_argument("--rpm", type=float, default=30.0)
    ap.add_argument("--sensor", choices=("lvdt", "potentiometer"), default="lvdt")
    ap.add_argument("--max-cycles", type=int, default=5)
    ap.add_argument("--no-record", action="store_true", help="run the graph without the recorder")
    ap.add_argument("--live-streams", action="store_true",
                    help="the job collects the 1 kHz streams live (as without a recorder) instead of from the bag")
    ap.add_argument("--batch-steps", type=int, default=None, metavar="N",
                    help="the plant's batch_steps (default: the plant's, 10; 1: a message a step, as before batching)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from pingpong import measure_pingpong  # bench/pingpong.py, beside this file

    from micropos_bringup.jobs.centring import CentringRequest, run_centring
    from micropos_bringup.jobs.machine_files import MachineChoice
    from micropos_common import qos

    def pingpong() -> float:
        executor = os.environ.get("MICROPOS_EXECUTOR", "events")  # the nodes' executor, as bench graph does
        return measure_pingpong(3.0, executor=executor, reliability="reliable", depth=qos.STREAM_DEPTH,
                                payload="AxisFeedback", fan_out=2)["round_trips_per_s"]

    rows = []
    print(f"centring from random starts within +-2 mm, {args.sensor}, {args.rpm:g} rpm, "
          f"{'no recorder' if args.no_record else 'recorded'}", file=sys.stderr)
    print(f"{'seed':>5} {'start x,y (um)':>20} {'cycles':>6} {'true final (nm)':>16} {'measured (nm)':>14} "
          f"{'|diff| (nm)':>11} {'wall (s)':>8} {'steps/s':>8} {'pingpong':>8} {'ratio':>6} {'lag':>5} "
          f"{'pauses':>6}  result", file=sys.stderr)
    for i in range(args.runs):
        seed = args.seed + i
        rng = np.random.default_rng(seed)
        start = (float(rng.uniform(-2e-3, 2e-3)), float(rng.uniform(-2e-3, 2e-3)))
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            path, form = machine_file(folder, rng)
            extra = {} if args.batch_steps is None else {"plant": {"batch_steps": args.batch_steps}}
            req = CentringRequest(eccentricity_m=start, seed=seed, rpm=args.rpm, sensor=args.sensor,
                                  max_cycles=args.max_cycles, machine=MachineChoice(plant_file=str(path)), extra=extra)
            ceiling = pingpong()
            t0 = time.monotonic()
            try:
                s = run_centring(req, folder / "run", None if args.no_record else folder / "bag",
                                 streams_from_bag=not args.live_streams)
            except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table, not the end of it
                s = {"centred": False, "message": f"run failed: {exc}", "cycles": -1,
                     "true_final_eccentricity_m": math.nan, "measured_final_eccentricity_m": math.nan,
                     "real_time_factor": math.nan, "max_estimator_lag_steps": -1, "pauses": -1}
            wall = time.monotonic() - t0
        diff = abs(s["measured_final_eccentricity_m"] - s["true_final_eccentricity_m"])
        row = {"seed": seed, "start_m": start, "form_harmonics": form, "cycles": s["cycles"],
               "centred": s["centred"], "true_final_eccentricity_m": s["true_final_eccentricity_m"],
               "measured_final_eccentricity_m": s["measured_final_eccentricity_m"], "difference_m": diff,
               "wall_time_s": wall, "steps_per_s": s["real_time_factor"] * 1e3, "pingpong_round_trips_per_s": ceiling,
               "ratio_to_pingpong": s["real_time_factor"] * 1e3 / ceiling if ceiling else math.nan,
               "max_estimator_lag_steps": s["max_estimator_lag_steps"], "pauses": s["pauses"], "message": s["message"]}
        rows.append(row)
        ok = (s["centred"] and s["cycles"] <= 3 and s["true_final_eccentricity_m"] <= 1e-7 and diff <= 2e-8
              and s["pauses"] == 0 and 0 <= s["max_estimator_lag_steps"] <= 100)
        print(f"{seed:>5} {start[0] * 1e6:>9.1f},{start[1] * 1e6:>9.1f} {s['cycles']:>6} "
              f"{s['true_final_eccentricity_m'] * 1e9:>16.2f} {s['measured_final_eccentricity_m'] * 1e9:>14.2f} "
              f"{diff * 1e9:>11.3f} {wall:>8.1f} {row['steps_per_s']:>8.0f} {ceiling:>8.0f} "
              f"{row['ratio_to_pingpong']:>6.2f} {row['max_estimator_lag_steps']:>5} {row['pauses']:>6}  "
              f"{'ok' if ok else 'MISSED: ' + s['message']}", file=sys.stderr)
    true = np.array([r["true_final_eccentricity_m"] for r in rows])
    cycles = np.array([r["cycles"] for r in rows])
    diffs = np.array([r["difference_m"] for r in rows])
    summary = {"runs": len(rows), "sensor": args.sensor, "rpm": args.rpm, "recorded": not args.no_record,
               "batch_steps": args.batch_steps,
               "streams": "live" if args.live_streams or args.no_record else "bag",
               "centred": int(sum(r["centred"] for r in rows)),
               "worst_true_final_eccentricity_m": float(np.nanmax(true)) if rows else math.nan,
               "max_cycles": int(cycles.max()) if rows else 0,
               "worst_measured_vs_true_m": float(np.nanmax(diffs)) if rows else math.nan,
               "worst_estimator_lag_steps": max((r["max_estimator_lag_steps"] for r in rows), default=0),
               "pauses": sum(max(0, r["pauses"]) for r in rows),
               "median_ratio_to_pingpong": float(np.nanmedian([r["ratio_to_pingpong"] for r in rows])) if rows
               else math.nan,
               "goal_true_final_m": 1e-7, "goal_cycles": 3, "goal_agreement_m": 2e-8, "goal_lag_steps": 100,
               "rows": rows}
    print(f"worst true final {summary['worst_true_final_eccentricity_m'] * 1e9:.2f} nm (goal 100 nm), "
          f"most cycles {summary['max_cycles']} (goal 3), worst measured-vs-true "
          f"{summary['worst_measured_vs_true_m'] * 1e9:.3f} nm (goal 20 nm), centred {summary['centred']}/"
          f"{summary['runs']}; worst estimator lag {summary['worst_estimator_lag_steps']} steps (goal 100), "
          f"{summary['pauses']} pause(s) (goal 0), median speed {summary['median_ratio_to_pingpong']:.2f} of the "
          f"ping-pong", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())

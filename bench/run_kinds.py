"""Every run kind through the graph (real processes over Fast DDS): figures, wall time and real-time factor.

Kinds (``--kinds``, comma-separated, default all):

* ``baseline``        ``micropos run centring`` with its defaults (rotating stylus, LVDT, 10 rpm, part at
  (300, -200) um): the row the others' real-time factor is compared with;
* ``rotating-table``  ``micropos run centring --machine rotating-table --eccentricity-um 1234.5,-876.5``;
* ``pot``             ``micropos run centring --sensor pot``;
* ``separation``      ``micropos run separation --orientations 12 --rpm 6`` (the machine's speed,
  micropos_plant/config/machine.yaml): 12 re-orientations, each re-centred and measured for one 10 s revolution.

For the centrings the independent value is the true final eccentricity from /plant/truth (goal: at most the
run's tolerance, 0.1 um, with the potentiometer 0.3 um: bench/hold_accuracy.py). For the separation, the
separated part form and spindle error (``separation_profiles.csv``) are compared here with the truth computed
directly from the run's harmonics (``sum a cos(n theta - p)`` over the separable orders: not 0, 1, a multiple of
N or the Nyquist order), not with the job's own truth.

    scripts/with-env.sh python bench/run_kinds.py [--kinds baseline,rotating-table,pot,separation]
                                                  [--orientations 12] [--rpm 6] [--json]

The real-time factor is simulated time over the job's wall time (graph start-up included).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

KINDS = ("baseline", "rotating-table", "pot", "separation")


def say(kind: str):
    t0 = time.monotonic()
    return lambda text: print(f"{kind} [{time.monotonic() - t0:6.1f} s]: {text}", file=sys.stderr, flush=True)


def centring(kind: str, folder: Path) -> dict:
    from micropos_bringup.jobs.centring import CentringRequest, run_centring

    args = {"baseline": {},
            "rotating-table": {"machine_kind": "rotating-table", "eccentricity_m": (1234.5e-6, -876.5e-6)},
            "pot": {"sensor": "potentiometer"}}[kind]
    req = CentringRequest(rpm=10.0, **args)  # the CLI's default speed, as the commands above run
    t0 = time.monotonic()
    s = run_centring(req, folder, progress=say(kind))
    wall = time.monotonic() - t0
    ok = bool(s["centred"] and s["true_final_eccentricity_m"] <= req.tolerance_m)
    return {"kind": kind, "wall_time_s": wall, "sim_time_s": s["sim_time_s"], "cycles": s["cycles"],
            "true_final_eccentricity_m": s["true_final_eccentricity_m"],
            "measured_final_eccentricity_m": s["measured_final_eccentricity_m"],
            "tolerance_m": req.tolerance_m, "ok": ok, "message": s["message"]}


def analytic(terms, theta: np.ndarray, sign: float = 1.0) -> np.ndarray:
    return sum((a * np.cos(n * sign * theta - p) for n, a, p in terms), np.zeros_like(theta))


def separable(points: int, orientations: int) -> np.ndarray:
    k = np.arange(points // 2 + 1)
    return (k >= 2) & (k % orientations != 0) & (k != points // 2)


def only(profile: np.ndarray, mask: np.ndarray) -> np.ndarray:
    return np.fft.irfft(np.fft.rfft(profile) * mask, n=profile.size)


def separation(folder: Path, orientations: int, rpm: float) -> dict:
    from micropos_bringup.jobs.separation import load_request, run_separation

    req = load_request(orientations=orientations, rpm=rpm)
    t0 = time.monotonic()
    s = run_separation(req, folder, progress=say("separation"))
    wall = time.monotonic() - t0
    # the truth, from the run's own machine YAML (the harmonics the plant simulated), evaluated here
    tree = yaml.safe_load((folder / "machine.yaml").read_text())
    form = [tuple(h) for h in tree["part"]["form_harmonics"]]
    spindle = [tuple(h) for h in tree["spindle"]["radial_error_harmonics"]]
    cols = np.loadtxt(folder / "separation_profiles.csv", delimiter=",", skiprows=1)
    theta, part_sep, spin_sep = cols[:, 0], cols[:, 1], cols[:, 2]
    sign = -1.0 if req.machine_kind == "rotating-table" else 1.0
    mask = separable(theta.size, orientations)
    true_part, true_spin = only(analytic(form, theta, sign), mask), only(analytic(spindle, theta), mask)

    def rms(x):
        return float(np.sqrt(np.mean(np.square(x))))

    part_res, spin_res = rms(part_sep - true_part), rms(spin_sep - true_spin)
    part_goal, spin_goal = max(1e-9, 0.05 * rms(true_part)), max(1e-9, 0.05 * rms(true_spin))
    per = s["per_orientation"]
    return {"kind": "separation", "wall_time_s": wall, "sim_time_s": s["sim_time_s"],
            "orientations": orientations, "rpm": rpm, "points": int(theta.size),
            "part_residual_m": part_res, "part_true_rms_m": rms(true_part), "part_goal_m": part_goal,
            "spindle_residual_m": spin_res, "spindle_true_rms_m": rms(true_spin), "spindle_goal_m": spin_goal,
            "job_part_residual_m": s["part_form_residual_m"], "job_spindle_residual_m": s["spindle_error_residual_m"],
            "lost_harmonics": s["lost_harmonics"],
            "cycles_per_orientation": [r["cycles"] for r in per],
            "max_true_eccentricity_m": max(r["true_eccentricity_m"] for r in per),
            "measure_attempts": [r["attempts"] for r in per],
            "ok": bool(part_res <= part_goal and spin_res <= spin_goal), "run_dir": str(folder)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--orientations", type=int, default=12)
    ap.add_argument("--rpm", type=float, default=None, help="separation spindle speed (default: the machine's)")
    ap.add_argument("--keep", default=None, help="keep the run folders under this directory")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad:
        ap.error(f"unknown kind(s) {', '.join(bad)}; known: {', '.join(KINDS)}")
    from micropos_plant.params import load_params

    rpm = args.rpm if args.rpm is not None else load_params().spindle.speed_rpm
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        top = Path(args.keep) if args.keep else Path(tmp)
        for kind in kinds:
            folder = top / kind
            folder.mkdir(parents=True, exist_ok=True)
            t0 = time.monotonic()
            try:
                row = separation(folder, args.orientations, rpm) if kind == "separation" else centring(kind, folder)
            except Exception as exc:  # noqa: BLE001 - a failed run is a row of the table
                row = {"kind": kind, "ok": False, "wall_time_s": time.monotonic() - t0, "sim_time_s": math.nan,
                       "message": f"run failed: {type(exc).__name__}: {exc}"}
            row["real_time_factor"] = row["sim_time_s"] / row["wall_time_s"]
            rows.append(row)
            print(f"{kind}: done in {row['wall_time_s']:.1f} s wall", file=sys.stderr, flush=True)
    base = next((r for r in rows if r["kind"] == "baseline" and math.isfinite(r["real_time_factor"])), None)
    for r in rows:
        r["rtf_ratio_to_baseline"] = r["real_time_factor"] / base["real_time_factor"] if base else math.nan
    if args.json:
        print(json.dumps(rows))
        return 0 if all(r["ok"] for r in rows) else 1
    print(f"{'kind':<15} {'sim (s)':>8} {'wall (s)':>8} {'RTF':>6} {'RTF/base':>8}  result")
    for r in rows:
        if r["kind"] == "separation" and "part_residual_m" in r:
            what = (f"N={r['orientations']} at {r['rpm']:g} rpm, M={r['points']}: part residual "
                    f"{r['part_residual_m'] * 1e9:.3f} nm (goal {r['part_goal_m'] * 1e9:.3f}, true RMS "
                    f"{r['part_true_rms_m'] * 1e9:.2f}), spindle residual {r['spindle_residual_m'] * 1e9:.3f} nm "
                    f"(goal {r['spindle_goal_m'] * 1e9:.3f}, true RMS {r['spindle_true_rms_m'] * 1e9:.2f}); job's own "
                    f"{r['job_part_residual_m'] * 1e9:.3f} / {r['job_spindle_residual_m'] * 1e9:.3f} nm; cycles "
                    f"{r['cycles_per_orientation']}, worst true eccentricity {r['max_true_eccentricity_m'] * 1e9:.1f} "
                    f"nm, lost orders {r['lost_harmonics']}")
        elif "true_final_eccentricity_m" in r:
            what = (f"{r['cycles']} cycles, true final {r['true_final_eccentricity_m'] * 1e9:.1f} nm, measured "
                    f"{r['measured_final_eccentricity_m'] * 1e9:.1f} nm (tolerance {r['tolerance_m'] * 1e9:.0f} nm)"
                    + ("" if r["ok"] else f": {r['message']}"))
        else:
            what = r["message"]
        print(f"{r['kind']:<15} {r['sim_time_s']:>8.2f} {r['wall_time_s']:>8.1f} {r['real_time_factor']:>6.3f} "
              f"{r['rtf_ratio_to_baseline']:>8.3f}  {'OK  ' if r['ok'] else 'FAIL'} {what}")
    return 0 if all(r["ok"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

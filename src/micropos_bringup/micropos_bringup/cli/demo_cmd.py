"""``micropos demo``: the main job that ``make demo`` runs.

An automatic centring of a standard placed off-centre, with the defaults of
``micropos_bringup/config/demo.yaml``, recorded to a bag; a report folder with ``summary.json``,
the PNG plots, the bag and the node logs.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import yaml

from micropos_bringup.cli.live_cmd import add_live_options, live_view
from micropos_bringup.cli.run_cmd import centring_and_report
from micropos_bringup.runner import config_dir


def add_parser(sub) -> None:
    p = sub.add_parser("demo", help="the main job: an automatic centring with the defaults, recorded")
    p.add_argument("--out", default=None, help="report folder (default: demo.yaml's report_dir)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    add_live_options(p)
    p.set_defaults(func=run)


def load_defaults() -> dict:
    with open(config_dir() / "demo.yaml", encoding="utf-8") as f:
        return yaml.safe_load(f)


def run(args) -> int:
    from micropos_bringup.jobs.centring import CentringRequest, check_request

    d = load_defaults()
    req = CentringRequest(eccentricity_m=tuple(v * 1e-6 for v in d["eccentricity_um"]), seed=int(d["seed"]),
                          machine_kind=d["machine_kind"], sensor=d["sensor"], rpm=float(d["rpm"]),
                          tolerance_m=float(d["tolerance_um"]) * 1e-6, max_cycles=int(d["max_cycles"]))
    try:
        live = live_view(args)
    except ValueError as exc:
        print(f"micropos demo: {exc}", file=sys.stderr)
        return 2
    try:
        check_request(req)
    except ValueError as exc:
        print(f"micropos demo: demo.yaml: {exc}", file=sys.stderr)
        return 2
    report = Path(args.out or d["report_dir"])
    if report.exists():
        shutil.rmtree(report)
    report.mkdir(parents=True)
    print(f"micropos demo: centring a part placed at ({d['eccentricity_um'][0]:g}, {d['eccentricity_um'][1]:g}) um "
          f"off-centre; report in {report}/", file=sys.stderr if args.json else sys.stdout, flush=True)
    return centring_and_report(req, report, report / "bag", args.json, "demo", live=live)

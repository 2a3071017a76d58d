"""``micropos roundness PROFILE.csv [--upr 50] [--json] [--plot FILE | --no-plot]``: ISO 12181 evaluation.

Reads a measured profile (columns ``angle_rad,radius_m`` with a header row), optionally applies the
Gaussian filter for closed profiles at ``--upr`` undulations per revolution, and reports the four
reference circles (LSCI, MZCI, MCCI, MICI) with RONt, RONp, RONv and RONq about each. A magnified polar
roundness plot (PNG) goes next to the CSV as ``<name>_roundness.png`` unless ``--plot FILE`` or
``--no-plot`` says otherwise.

Exit status: 0 evaluated; 2 bad input (the message names the file and line, or what makes the profile
unfit, e.g. collinear points) -- nothing is written then. With ``--json`` stdout carries exactly one JSON
object. A circle without a finite optimum on an open (partial) profile is reported, not an error: its
JSON entry has ``defined: false`` and a ``reason``; every circle has ``certified: true|false``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from micropos_pickup.profile_io import ProfileFormatError, read_profile_csv
from micropos_pickup.roundness import REFERENCE_KINDS, ProfileError, RoundnessEvaluation, evaluate

EXIT_OK = 0
EXIT_BAD_INPUT = 2

_LABELS = {"lsci": "LSCI", "mzci": "MZCI", "mcci": "MCCI", "mici": "MICI"}
_COLOURS = {"lsci": "tab:blue", "mzci": "tab:red", "mcci": "tab:green", "mici": "tab:purple"}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register the ``roundness`` sub-command on an argparse ``subparsers`` object; returns its parser."""
    parser = subparsers.add_parser(
        "roundness",
        help="ISO 12181 roundness evaluation of a measured profile (CSV angle_rad,radius_m)",
        description="Evaluate a roundness profile (closed, or an arc): least-squares, minimum-zone, "
                    "minimum-circumscribed and maximum-inscribed reference circles, RONt/RONp/RONv/RONq about "
                    "each, and whether each circle's optimality is certified.")
    parser.add_argument("profile", metavar="PROFILE.csv|BAG",
                        help="CSV file with a header row and the columns angle_rad,radius_m (SI units)")
    parser.add_argument("--upr", type=float, default=None, metavar="UPR",
                        help="Gaussian filter cut-off in undulations per revolution (ISO 12181-2: 15, 50, 150, 500); "
                             "default: evaluate the profile unfiltered")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else there")
    plot = parser.add_mutually_exclusive_group()
    plot.add_argument("--plot", metavar="FILE", default=None,
                      help="write the polar roundness plot (PNG) here (default: <name>_roundness.png next to the CSV)")
    plot.add_argument("--no-plot", action="store_true", help="write no plot")
    parser.set_defaults(func=run)
    return parser


def _plot_path(args) -> Path | None:
    if getattr(args, "no_plot", False):
        return None
    if getattr(args, "plot", None):
        return Path(args.plot)
    source = Path(args.profile)
    return source.with_name(source.stem + "_roundness.png")


def _circle_deviation(phi: np.ndarray, centre_ls: np.ndarray, radius_ls: float, centre: np.ndarray,
                      radius: float) -> np.ndarray:
    """Where the circle (centre, radius) crosses the ray from the LSCI centre at angle phi, minus R_lsci (m)."""
    w = centre - centre_ls
    wu = w[0] * np.cos(phi) + w[1] * np.sin(phi)
    return wu + np.sqrt(np.maximum(radius ** 2 - (w @ w) + wu ** 2, 0.0)) - radius_ls


def write_plot(evaluation: RoundnessEvaluation, path: Path, title: str) -> None:
    """Polar roundness plot: deviations from the LSCI (nm) about its centre, magnified; the reference circles."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ls = evaluation.circles["lsci"]
    c_ls = ls.centre
    x = evaluation.radii_m * np.cos(evaluation.angles_rad) - c_ls[0]
    y = evaluation.radii_m * np.sin(evaluation.angles_rad) - c_ls[1]
    phi = np.arctan2(y, x)
    dev_nm = (np.hypot(x, y) - ls.radius_m) * 1e9
    order = np.argsort(phi)
    phi, dev_nm = np.append(phi[order], phi[order][0]), np.append(dev_nm[order], dev_nm[order][0])

    grid = np.linspace(-math.pi, math.pi, 721)
    curves = []
    for kind in ("mzci", "mcci", "mici"):
        c = evaluation.circles[kind]
        if not c.defined:              # no finite optimum on this (open) profile: nothing to draw
            continue
        radii = [c.radius_m] if kind != "mzci" else [c.radius_m - c.ront_m / 2, c.radius_m + c.ront_m / 2]
        for k, radius in enumerate(radii):
            dev = _circle_deviation(grid, c_ls, ls.radius_m, c.centre, radius) * 1e9
            label = f"{_LABELS[kind]}  RONt {c.ront_m * 1e9:.1f} nm" if k == 0 else None
            curves.append((dev, _COLOURS[kind], label))
    low = min([float(dev_nm.min())] + [float(c[0].min()) for c in curves])
    high = max([float(dev_nm.max())] + [float(c[0].max()) for c in curves])
    band = max(high - low, 1e-3)
    pad = 0.05 * band

    fig = Figure(figsize=(7.0, 7.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(projection="polar")
    ax.plot(grid, np.zeros_like(grid), color=_COLOURS["lsci"], lw=1.0, ls="--",
            label=f"LSCI  RONt {ls.ront_m * 1e9:.1f} nm")
    for dev, colour, label in curves:
        ax.plot(grid, dev, color=colour, lw=1.0, label=label)
    ax.plot(phi, dev_nm, color="black", lw=0.8, label="profile")
    ax.set_rlim(low - pad, high + pad)
    ax.set_rorigin(low - pad - 0.6 * (band + 2 * pad))   # the magnified band over a base circle
    ax.set_rlabel_position(112.5)
    ax.tick_params(axis="y", labelsize=7)
    ax.set_title(title, fontsize=10)
    ax.text(0.0, -0.08, f"radial scale: deviation from the LSCI (nm); LSCI radius {ls.radius_m * 1e3:.6f} mm",
            transform=ax.transAxes, fontsize=8)
    ax.legend(loc="upper right", bbox_to_anchor=(1.12, 1.12), fontsize=8)
    fig.savefig(path, dpi=110)


def _nm(value_m: float) -> str:
    """A length in nm in a 10-character column (exponent form when it would not fit, e.g. an arc's MCCI)."""
    value = value_m * 1e9
    return f"{value:10.2f}" if abs(value) < 1e6 else f" {value:9.3e}"


def _table(evaluation: RoundnessEvaluation, source: str) -> str:
    upr = "unfiltered" if evaluation.upr is None else f"Gaussian filter {evaluation.upr:g} UPR"
    lines = [f"profile {source}: {evaluation.angles_rad.size} points, {upr}",
             f"{'reference':<10}{'centre x um':>13}{'centre y um':>13}{'radius mm':>15}"
             f"{'RONt nm':>10}{'RONp nm':>10}{'RONv nm':>10}{'RONq nm':>10}  certified"]
    for kind in REFERENCE_KINDS:
        c = evaluation.circles[kind]
        if not c.defined:
            lines.append(f"{_LABELS[kind]:<10}undefined: {c.reason}")
            continue
        nm = "".join(_nm(v) for v in (c.ront_m, c.ronp_m, c.ronv_m, c.ronq_m))
        lines.append(f"{_LABELS[kind]:<10}{c.centre_x_m * 1e6:13.4f}{c.centre_y_m * 1e6:13.4f}"
                     f"{c.radius_m * 1e3:15.9f}{nm}  {'yes' if c.certified else 'no'}")
    if evaluation.open_profile:
        lines.append(f"open (partial) profile: largest gap {math.degrees(evaluation.largest_gap_rad):.2f} deg "
                     "about the LSCI centre")
    return "\n".join(lines)


def _fail(message: str) -> int:
    print(f"micropos roundness: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def run(args) -> int:
    """Evaluate ``args.profile``; print a table or (``args.json``) one JSON object; write the plot. Exit status."""
    plot_path = _plot_path(args)
    if plot_path is not None and not plot_path.parent.is_dir():
        return _fail(f"cannot write the plot {plot_path}: the directory {plot_path.parent} does not exist")
    try:
        source = Path(args.profile)
        if source.is_dir() or source.suffix == ".mcap":
            from micropos_bag.reader import BagError
            from micropos_bag.revolution import bag_revolution
            from micropos_plant.params import load_params

            try:
                angles, radii, _topic = bag_revolution(source, load_params().part.radius_m)
            except BagError as exc:
                return _fail(str(exc))
        else:
            profile = read_profile_csv(args.profile)
            angles, radii = profile.angles_rad, profile.radii_m
        evaluation = evaluate(angles, radii, upr=args.upr)
    except ProfileFormatError as exc:
        return _fail(str(exc))
    except ProfileError as exc:          # after reading: e.g. the filtered profile
        return _fail(f"{args.profile}: {exc}")
    except ValueError as exc:            # e.g. an --upr the profile cannot carry
        return _fail(f"{args.profile}: {exc}")
    if plot_path is not None:
        title = (f"{Path(args.profile).name}: roundness, "
                 + ("unfiltered" if evaluation.upr is None else f"Gaussian {evaluation.upr:g} UPR"))
        try:
            write_plot(evaluation, plot_path, title)
        except OSError as exc:
            return _fail(f"cannot write the plot {plot_path}: {exc.strerror or exc}")
    report = evaluation.to_dict()
    report["profile"] = str(args.profile)
    report["plot"] = None if plot_path is None else str(plot_path)
    if args.json:
        print(json.dumps(report))
    else:
        print(_table(evaluation, str(args.profile)))
        if plot_path is not None:
            print(f"plot: {plot_path}")
        for warning in evaluation.warnings:
            print(f"micropos roundness: warning: {warning}", file=sys.stderr)
    return EXIT_OK


def main(argv=None) -> int:
    """Stand-alone entry (the micropos dispatcher calls :func:`add_parser` and :func:`run` instead)."""
    parser = argparse.ArgumentParser(prog="micropos")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

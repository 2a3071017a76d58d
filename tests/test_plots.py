"""Plots show their data: every figure of a run is built from synthetic or streamed data and read back.

For each figure the jobs (centring, separation) and ``micropos bag plot`` write, every Line2D's data is read
from the figure and checked against the axes' limits after a draw (log axes included: every point positive and
inside), and the points a figure is about are looked for on it: each centring cycle's eccentricity (the demo's
eccentricity plot used to show cycle 2 only, 0.03 um, with cycle 1's 360 um outside the axis), each run of a
bag with several centrings, a first "revolution" that spans one revolution when samples were lost.

The statuses below are what the centring node publishes (watched on /centring/status in `micropos run
centring`): the status that reports cycle k's result, and the move after it, already carry ``cycle`` k + 1.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from micropos_bag import plot as bag_plot  # noqa: E402
from micropos_bringup.jobs import centring as jc  # noqa: E402
from micropos_bringup.jobs import separation as js  # noqa: E402

MEASURING, MOVING, CENTRED, FAILED, PAUSED, COARSE = 1, 2, 3, 4, 5, 6
NAN = math.nan


# ------------------------------------------------------------------------------------------ reading figures back
def _inside(values, limits, what: str) -> None:
    lo, hi = sorted(limits)
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    slack = 1e-9 * max(abs(lo), abs(hi), 1e-300)
    outside = v[(v < lo - slack) | (v > hi + slack)]
    assert outside.size == 0, f"{what}: {outside.size} of {v.size} points outside [{lo:.6g}, {hi:.6g}], " \
                              f"e.g. {outside[:3]}"


def assert_every_point_visible(fig) -> int:
    """Every finite point of every line of ``fig`` lies within its axes' limits (log axes: and is positive).
    Returns the number of points checked."""
    fig.canvas.draw()                                       # final limits (aspect, tight_layout)
    checked = 0
    for i, ax in enumerate(fig.axes):
        polar = ax.name == "polar"
        for line in ax.get_lines():
            x = np.asarray(line.get_xdata(), dtype=float)
            y = np.asarray(line.get_ydata(), dtype=float)
            what = f"axes {i} ({ax.get_title()!r}) line {line.get_label()!r}"
            tr = line.get_transform()
            # axhline: x in axes coordinates, y in data; axvline the other way round
            check_x = (tr == ax.transData or tr == ax.get_xaxis_transform(which="grid")) and not polar
            check_y = tr == ax.transData or tr == ax.get_yaxis_transform(which="grid")
            assert check_x or check_y or polar, f"{what}: unexpected transform {tr}"
            if check_x:
                _inside(x, ax.get_xlim(), f"{what} x")
                if ax.get_xscale() == "log":
                    assert np.all(x[np.isfinite(x)] > 0), f"{what}: x <= 0 on a log axis"
            if check_y:
                _inside(y, ax.get_ylim(), f"{what} y")
                if ax.get_yscale() == "log":
                    assert np.all(y[np.isfinite(y)] > 0), f"{what}: y <= 0 on a log axis"
            checked += int(np.isfinite(y).sum())
    return checked


def data_lines(ax):
    """The lines of ``ax`` in data coordinates (not axhline / axvline)."""
    return [ln for ln in ax.get_lines() if ln.get_transform() == ax.transData]


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ------------------------------------------------------------------------------------------ centring statuses
def status(cycle, state, ex=NAN, ey=NAN, tol=1e-7, message=""):
    return SimpleNamespace(cycle=cycle, state=state, eccentricity_x=ex, eccentricity_y=ey,
                           eccentricity=math.hypot(ex, ey), tolerance=tol, message=message)


def demo_statuses():
    """`make demo`'s run: cycle 1 finds 360.55 um and moves the table, cycle 2 finds 0.0294 um: centred."""
    e1, e2 = (299.9965e-6, -199.9981e-6), (-0.0010e-6, 0.0294e-6)
    return [status(1, MEASURING, message="centring started: waiting for the table to be still"),
            status(1, MEASURING, message="cycle 1: measuring one revolution"),
            status(2, MOVING, *e1, message="cycle 1: eccentricity 360.5512 um ...; moving"),
            status(2, MEASURING, *e1, message="cycle 2: measuring one revolution"),
            status(2, CENTRED, *e2, message="cycle 2: eccentricity 0.0294 um ...: centred")]


def points_of(fig):
    """[(x, y)] of the data lines of the eccentricity figure (cycle, um)."""
    (ax,) = fig.axes
    return [list(zip(ln.get_xdata(), ln.get_ydata(), strict=True)) for ln in data_lines(ax)]


def test_the_demo_eccentricity_plot_shows_both_cycles_on_a_log_axis_spanning_them():
    s = jc._Streams()
    s.status = demo_statuses()
    figures = dict(jc.centring_figures(s, per_revolution=6000))
    fig = figures["centring_eccentricity.png"]
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    assert assert_every_point_visible(fig) >= 2
    ((c1, e1), (c2, e2)), = points_of(fig)
    assert (c1, c2) == (1, 2)
    assert e1 == pytest.approx(360.5512, rel=1e-6) and e2 == pytest.approx(0.0294, rel=1e-2)
    lo, hi = ax.get_ylim()
    assert lo < 0.0294 and hi > 360.5512 and lo < 0.1 < hi        # both cycles and the tolerance
    assert list(ax.get_xticks()) == [1, 2]


@pytest.mark.parametrize("values_um", [
    [1514.1051, 0.0723],                                           # rotating table: a coarse step, then centred
    [2400.0, 3.1, 0.02, 1e-7],                                     # six decades, and a point of 0.1 pm
    [0.5, 0.4, 0.3, 0.2, 0.15],                                    # a FAILED run at the cycle limit
    [0.0, 0.05],                                                   # an exact zero (drawn at the floor)
])
def test_every_cycle_is_on_the_eccentricity_plot(values_um):
    rows = [status(1, MEASURING)]
    for k, e in enumerate(values_um, start=1):
        last = k == len(values_um)
        state = (CENTRED if values_um[-1] < 0.1 else FAILED) if last else (COARSE if k == 1 else MOVING)
        rows.append(status(k if last else k + 1, state, e * 0.6e-6, e * 0.8e-6))
        if not last:
            rows.append(status(k + 1, PAUSED, e * 0.6e-6, e * 0.8e-6))    # the same result again: no new cycle
            rows.append(status(k + 1, MEASURING, e * 0.6e-6, e * 0.8e-6))
    s = jc._Streams()
    s.status = rows
    fig = dict(jc.centring_figures(s, 6000))["centring_eccentricity.png"]
    assert_every_point_visible(fig)
    (line,) = points_of(fig)
    assert [c for c, _ in line] == list(range(1, len(values_um) + 1))
    floor_um = bag_plot.ECCENTRICITY_FLOOR_M * 1e6
    assert [e for _, e in line] == pytest.approx([max(v, floor_um) for v in values_um], rel=1e-9)


def test_eccentricity_per_cycle_splits_runs_at_their_end():
    """The separation job centres once per orientation: each run starts with the last run's result still in
    the status (the node keeps it) and counts its cycles from 1."""
    first = demo_statuses()
    e_last = (first[-1].eccentricity_x, first[-1].eccentricity_y)
    second = [status(1, MEASURING, *e_last, message="centring started"),
              status(2, MOVING, 3e-6, 4e-6), status(2, CENTRED, 3e-8, 4e-8)]
    rows = first + second
    runs = bag_plot.eccentricity_per_cycle([r.state for r in rows], [r.eccentricity_x for r in rows],
                                           [r.eccentricity_y for r in rows])
    assert runs == [pytest.approx([360.5512e-6, 0.0294e-6], rel=1e-2), pytest.approx([5e-6, 5e-8])]
    fig = bag_plot.eccentricity_figure(runs, 1e-7)
    assert_every_point_visible(fig)
    assert [[c for c, _ in line] for line in points_of(fig)] == [[1, 2], [1, 2]]
    assert bag_plot.eccentricity_figure([], 1e-7) is None


# ------------------------------------------------------------------------------------------ pick-up signal, path
def streams_with_gaps(per_rev=1000, revolutions=3, lost=((300, 500), (2500, 2600))):
    """Pick-up samples of a part whose eccentricity drops from 300 um to 20 nm after the first revolution; the
    estimator lost the samples of ``lost`` (step ranges) and marked its first 50 estimates invalid."""
    s = jc._Streams()
    for k in range(per_rev * revolutions):
        angle = 2 * math.pi * k / per_rev
        ecc = 300e-6 if k < per_rev else 20e-9
        defl = ecc * math.cos(angle - 0.4) + 5e-9 * math.cos(5 * angle)
        s.raw[k] = (angle, defl + 2e-9 * math.sin(13.0 * k), False)
        if not any(a <= k < b for a, b in lost):
            s.est[k] = (defl if k >= 50 else 0.0, k >= 50)
        s.truth_xy.append((2.5e-3 - 0.3e-3 * min(k, 500) / 500, 2.5e-3 + 0.2e-3 * min(k, 500) / 500))
    return s


def test_the_pickup_plot_shows_one_revolution_each_and_every_point():
    s = streams_with_gaps()
    figures = dict(jc.centring_figures(s, per_revolution=1000))
    fig = figures["centring_pickup_signal.png"]
    assert assert_every_point_visible(fig) > 1000
    first, last = fig.axes
    for ax, lo, hi in ((first, 0, 1000), (last, 2000, 3000)):
        raw, est = data_lines(ax)
        angle = np.asarray(raw.get_xdata())
        assert np.array_equal(angle, 360.0 * np.arange(hi - lo) / 1000)     # one revolution, by step, not more
        assert np.isfinite(raw.get_ydata()).all()                            # every raw sample is there
        lost = [k - lo for k in range(lo, hi) if k not in s.est or not s.est[k][1]]
        assert np.flatnonzero(np.isnan(est.get_ydata())).tolist() == lost    # and every valid estimate
    # the first revolution in um; invalid estimates are not drawn (no line to 0 um)
    est_first = np.asarray(data_lines(first)[1].get_ydata())
    assert np.isnan(est_first[:50]).all() and np.nanmax(np.abs(est_first)) == pytest.approx(300.0, rel=1e-3)
    assert np.nanmax(np.abs(data_lines(last)[0].get_ydata())) < 40.0          # nm about its mean
    path = figures["centring_table_path.png"]
    assert_every_point_visible(path)
    (ax,) = path.axes
    xs = np.asarray(data_lines(ax)[0].get_xdata())
    assert xs.min() == pytest.approx(2.2) and xs.max() == pytest.approx(2.5)


def test_revolution_steps_go_by_step_number():
    first, last = jc.revolution_steps([0, 1, 5, 9, 10, 11, 20, 25, 29], 10)
    assert first == [0, 1, 5, 9] and last == [20, 25, 29]
    assert jc.revolution_steps([], 10) == ([], [])


def test_plot_centring_writes_the_three_pngs(tmp_path):
    s = streams_with_gaps()
    s.status = demo_statuses()
    paths = jc.plot_centring(s, tmp_path, 1000)
    assert [p.name for p in paths] == ["centring_eccentricity.png", "centring_pickup_signal.png",
                                       "centring_table_path.png"]
    assert all(p.stat().st_size > 5000 for p in paths)


# ------------------------------------------------------------------------------------------ separation
def test_the_separation_plot_shows_the_separated_and_true_profiles():
    from dataclasses import replace

    from micropos_pickup.orientations import table_orientations
    from micropos_pickup.revolution_sampling import spindle_angles
    from micropos_pickup.separation_truth import evaluate
    from micropos_plant.geometry import harmonic_sum
    from micropos_plant.params import load_params

    part = ((2, 4e-8, 0.3), (3, 2.5e-8, 1.0), (5, 1e-8, 2.0), (12, 4e-9, 0.1))
    spindle = js.load_request().spindle_error_harmonics
    base = load_params()
    params = replace(base, part=replace(base.part, form_harmonics=part),
                     spindle=replace(base.spindle, radial_error_harmonics=spindle))
    psi = table_orientations(12)
    theta = spindle_angles(360)
    rng = np.random.default_rng(4)
    # rotating stylus: m_n(theta) = f(theta - psi_n) + s(theta), plus noise and an eccentricity
    profiles = np.array([[harmonic_sum(part, t - p) + harmonic_sum(spindle, t) for t in theta] for p in psi])
    profiles += 2e-9 * rng.standard_normal(profiles.shape) + 3e-7 * np.cos(theta - 1.0)
    report, result, truth = evaluate(profiles, psi, params, "rotating-stylus")
    fig = js.separation_figure(result, truth, report)
    assert assert_every_point_visible(fig) == 5 * 360
    part_ax, spin_ax, lost_ax = fig.axes
    for ax, sep in ((part_ax, result.part_form), (spin_ax, result.spindle_error)):
        true_line, sep_line = data_lines(ax)
        assert np.allclose(sep_line.get_ydata(), sep * 1e9)
    assert np.allclose(data_lines(lost_ax)[0].get_ydata(), result.unseparated * 1e9)


# ------------------------------------------------------------------------------------------ bag plot
def bag_series(n=3000):
    """What :func:`read_series` gives for a centring run: a 5 mm step of x settling to its set-point, y held,
    two centring runs of statuses, the pick-up signal over 3 revolutions."""
    t = np.arange(n) * 1e-3
    x = 1e-3 + 4e-3 * np.exp(-t / 0.05) * np.cos(30 * t)            # settles on 1 mm, overshooting
    y = np.full(n, 2.5e-3) + 1e-8 * np.sin(t)
    common = {"t_stamp": t, "t_log": t + 1e-4}
    data = {
        "/table/x/feedback": {**common, "position": x + 2e-8 * np.sin(7.0 * np.arange(n))},
        "/table/y/feedback": {**common, "position": y},
        "/table/x/reference": {"t_stamp": np.zeros(1), "t_log": np.zeros(1), "position": np.array([1e-3])},
        "/plant/truth": {**common, "x_position": x, "y_position": y},
        "/table/x/command": {**common, "voltage": np.clip(-400 * (x - 1e-3), -2.5, 2.5)},
        "/table/x/controller_state": {**common, "voltage_applied": np.clip(-400 * (x - 1e-3), -2.5, 2.5),
                                      "voltage_unsaturated": -400 * (x - 1e-3), "saturation": np.full(n, 2.5)},
    }
    angle = np.mod(2 * math.pi * t, 2 * math.pi)
    defl = np.where(t < 1.0, 300e-6, 30e-9) * np.cos(angle)
    data["/pickup/raw"] = {**common, "spindle_angle": angle, "revolution": np.floor(t), "deflection": defl}
    data["/pickup/estimate"] = {**common, "spindle_angle": angle, "revolution": np.floor(t), "deflection": defl}
    rows = demo_statuses() + [status(1, MEASURING, -0.0010e-6, 0.0294e-6), status(2, COARSE, 1.2e-3, -0.9e-3),
                              status(3, MOVING, 3e-7, 1e-7), status(3, FAILED, 2e-7, 1e-7)]
    k = len(rows)
    data["/centring/status"] = {"t_stamp": np.linspace(0, 2.9, k), "t_log": np.linspace(0, 2.9, k),
                                "cycle": np.array([r.cycle for r in rows], float),
                                "state": np.array([r.state for r in rows], float),
                                "eccentricity_x": np.array([r.eccentricity_x for r in rows]),
                                "eccentricity_y": np.array([r.eccentricity_y for r in rows]),
                                "eccentricity": np.array([r.eccentricity for r in rows]),
                                "tolerance": np.full(k, 1e-7)}
    return data


def test_every_bag_figure_shows_every_point_it_plots():
    figures = dict(bag_plot.bag_figures(bag_series()))
    assert set(figures) == {"table_position.png", "control_voltage.png", "pickup_signal.png",
                            "centring_eccentricity.png", "profile_polar.png"}
    for name, fig in figures.items():
        assert assert_every_point_visible(fig) > 0, name
    # the settling zoom starts where the error comes within its height, and ends with the run
    zoom = figures["table_position.png"].axes[1]
    measured = data_lines(zoom)[0]
    assert max(measured.get_xdata()) == pytest.approx(2.999)
    assert np.max(np.abs(measured.get_ydata())) < 0.5 * 4e3          # a zoom (um), not the whole 4 mm approach
    # both centring runs, every cycle of each
    (ax,) = figures["centring_eccentricity.png"].axes
    lines = [[(c, e) for c, e in zip(ln.get_xdata(), ln.get_ydata(), strict=True)] for ln in data_lines(ax)]
    assert [[c for c, _ in ln] for ln in lines] == [[1, 2], [1, 2, 3]]
    assert [e for _, e in lines[1]] == pytest.approx([1500.0, math.hypot(3e-1, 1e-1), math.hypot(2e-1, 1e-1)])


def test_plot_bag_reads_a_real_bag_and_writes_its_figures(tmp_path):
    """Through the bag writer and reader: the statuses of a recorded centring give both cycles."""
    rosbags = pytest.importorskip("rosbags")
    del rosbags
    from pathlib import Path

    from rosbags.interfaces import Nodetype
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from micropos_bag.schema import message_definition
    from micropos_bag.writer import BagWriter

    msgs = {"micropos_msgs": Path(__file__).resolve().parents[1] / "src" / "micropos_msgs"}
    type_name = "micropos_msgs/msg/CentringStatus"
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name, msgs), type_name))

    def build(name, **values):
        fields = {}
        for field, (kind, detail) in store.fielddefs[name][1]:
            if field in values:
                fields[field] = values[field]
            elif kind == Nodetype.BASE:
                fields[field] = {"string": ""}.get(detail[0], 0)
            else:
                fields[field] = build(detail)
        return store.types[name](**fields)

    bag_dir = tmp_path / "bag"
    with BagWriter(bag_dir, share_dirs=msgs, fsync=False) as writer:
        writer.add_topic("/centring/status", type_name, [], "")
        for i, r in enumerate(demo_statuses()):
            ns = (i + 1) * 10**9
            header = build("std_msgs/msg/Header", stamp=build("builtin_interfaces/msg/Time", sec=i + 1, nanosec=0))
            msg = build(type_name, header=header, cycle=r.cycle, state=r.state, eccentricity_x=r.eccentricity_x,
                        eccentricity_y=r.eccentricity_y, eccentricity=r.eccentricity, tolerance=r.tolerance,
                        message=r.message)
            writer.write("/centring/status", bytes(store.serialize_cdr(msg, type_name)), ns, ns, ns)
    data, _ = bag_plot.read_bag(bag_dir)
    figures = dict(bag_plot.bag_figures(data))
    fig = figures["centring_eccentricity.png"]
    assert_every_point_visible(fig)
    ((c1, e1), (c2, e2)), = points_of(fig)
    assert (c1, c2) == (1, 2) and e1 == pytest.approx(360.5512) and e2 == pytest.approx(0.0294, rel=1e-2)
    paths = bag_plot.plot_bag(bag_dir, tmp_path / "plots")
    assert [p.name for p in paths] == ["centring_eccentricity.png"] and paths[0].stat().st_size > 5000


@pytest.mark.parametrize("settles", [True, False])
def test_the_step_settling_zoom_shows_every_point_it_plots(settles):
    """A 5 mm approach that settles on the target (or, not settling, wanders 20 um about it): the zoom's window
    starts where the error stays within its height, and every plotted point is inside the axes."""
    from micropos_bringup.jobs.step import settling_zoom_figure

    t = np.arange(0, 1.0, 1e-3)
    approach = 5e-3 * np.clip(1 - t / 0.2, 0, None) ** 2          # reaches the target at 0.2 s
    wobble = 2e-5 * np.sin(2 * np.pi * 3 * t) * (not settles)
    pos = approach + wobble + 3e-8 * np.cos(40 * t)
    fig = settling_zoom_figure(t, pos, 0.0, 0.2 if settles else None)
    assert assert_every_point_visible(fig) > 100
    (line,) = data_lines(fig.axes[0])
    if settles:   # the end of the approach is in the window, the first 4.9 mm are not
        assert 4.0 <= float(np.max(np.abs(line.get_ydata()))) <= 5.0

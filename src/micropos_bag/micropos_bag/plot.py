"""``bag plot``: PNG figures like the paper's, from whatever of the graph's topics a bag holds.

=========================  =========================================================  ==========================
file                       shows                                                      from topics
=========================  =========================================================  ==========================
table_position.png         X and Y table position (mm) over time, set-point dashed,   /table/{x,y}/feedback,
                           truth dotted; right column: zoom of the settling zone (um)  /table/{x,y}/reference,
                                                                                      /plant/truth
control_voltage.png        X and Y control voltage (V) with the +-saturation lines    /table/{x,y}/command,
                                                                                      /table/{x,y}/controller_state
pickup_signal.png          raw and Kalman-estimated pick-up deflection (um)           /pickup/raw, /pickup/estimate
centring_eccentricity.png  measured eccentricity (um) per centring cycle, tolerance   /centring/status
profile_polar.png          pick-up deflection against spindle angle, polar, first     /pickup/estimate or
                           and last complete revolution                               /pickup/raw
=========================  =========================================================  ==========================

Time axis: ``header.stamp`` (the simulated time in lock-step mode, see writer.py), in seconds from the
earliest stamp among the plotted topics; a topic whose stamps are all zero falls back to its log time.
Pure Python (matplotlib with the Agg backend); no rclpy.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .reader import BagError, BagReader, MessageDecoder, flatten

AXES = ("x", "y")
PLOTTABLE_TOPICS = tuple(
    [f"/table/{a}/{kind}" for a in AXES for kind in ("feedback", "reference", "command", "controller_state")]
    + ["/plant/truth", "/pickup/raw", "/pickup/estimate", "/centring/status"])


def read_series(reader: BagReader, decoder: MessageDecoder, topics: set[str]) -> dict[str, dict[str, np.ndarray]]:
    """``{topic: {column: array}}`` for the given topics, with ``t_stamp`` (header stamp, s, or NaN) and
    ``t_log`` (log time, s) columns; numeric columns only, in arrival order; a batched topic gives a row per step."""
    rows: dict[str, list[dict]] = {t: [] for t in topics}
    for msg in reader.messages(topics):
        for item in decoder.decode_items(msg):   # a batch (micropos_common.batches): a row per step
            flat = flatten(item)
            if "header.stamp.sec" in flat:
                flat["t_stamp"] = flat["header.stamp.sec"] + 1e-9 * flat["header.stamp.nanosec"]
            flat["t_log"] = msg.log_time_ns * 1e-9
            rows[msg.topic].append(flat)
    out: dict[str, dict[str, np.ndarray]] = {}
    for topic, items in rows.items():
        if not items:
            continue
        columns = {}
        for key, first in items[0].items():
            if isinstance(first, (bool, int, float, np.number)):
                columns[key] = np.array([float(item.get(key, np.nan)) for item in items])
        out[topic] = columns
    return out


def _choose_time_base(data: dict[str, dict[str, np.ndarray]]) -> None:
    """Add a ``t`` column to every topic: header stamps when any plotted topic has a nonzero stamp (one time
    base for all: a set-point stamped 0 s is at 0 s), log times otherwise."""
    use_stamp = any("t_stamp" in cols and np.any(cols["t_stamp"] != 0) for cols in data.values())
    for cols in data.values():
        cols["t"] = cols["t_stamp"] if use_stamp and "t_stamp" in cols else cols["t_log"]


def _time_of(columns: dict[str, np.ndarray]) -> np.ndarray:
    return columns["t"]


def _settling_window(t: np.ndarray, y: np.ndarray, target: float) -> tuple[float, float, float]:
    """(t_from, t_to, half_height) of the zoom on the settling zone. The position enters, for good, a band of
    1 % of its largest distance to ``target`` (at least 0.1 um); the zoom is 4 bands high, or 1.15 times the
    largest error after entering if that is more, and starts where the error comes within that height for good
    (so it shows the end of the approach), so every point it plots lies inside it."""
    err = np.abs(y - target)
    band = max(0.01 * float(np.max(err)), 0.1e-6)
    outside = np.nonzero(err > band)[0]
    enter = min(outside[-1] + 1 if outside.size else 0, len(t) - 1)
    half = max(4.0 * band, 1.15 * float(np.max(err[enter:])))
    above = np.nonzero(err > half)[0]
    start = min(above[-1] + 1 if above.size else 0, len(t) - 1)
    t_from = float(t[start])
    t_to = float(t[-1]) if t[-1] > t_from else t_from + 1e-3
    return t_from, t_to, half


def _zoom_limit(half: float, *errors: np.ndarray) -> float:
    """``half`` widened, when need be, to 5 % beyond the largest finite error in ``errors`` (m)."""
    finite = [np.abs(e[np.isfinite(e)]) for e in errors]
    top = max((float(np.max(e)) for e in finite if e.size), default=0.0)
    return max(half, 1.05 * top)


#: Status states that end a centring run (micropos_msgs/CentringStatus STATE_CENTRED, STATE_FAILED).
TERMINAL_STATES = (3, 4)
#: A measured eccentricity of 0 is drawn at this value (m) on the log axis (1 pm, far below any noise).
ECCENTRICITY_FLOOR_M = 1e-12


def eccentricity_per_cycle(states, eccentricity_x, eccentricity_y) -> list[list[float]]:
    """The measured eccentricity (m) of each cycle of each centring run, from /centring/status in arrival order.

    A cycle's result is the first status carrying a new measured (x, y) offset; the k-th result of a run is its
    cycle k (micropos_pickup.centring: ``cycle`` counts measurements, coarse ones included). The status's own
    ``cycle`` field is not used: the status that reports cycle k's result and the move after it already carries
    k + 1. A run ends with CENTRED or FAILED; the status after that begins the next run (the separation job
    centres once per orientation). Runs without a result are left out.
    """
    runs: list[list[float]] = [[]]
    last = None
    ended = False
    for state, x, y in zip(states, eccentricity_x, eccentricity_y, strict=True):
        if ended:
            runs.append([])
            ended = False
        ex, ey = float(x), float(y)
        if np.isfinite(ex) and np.isfinite(ey) and (ex, ey) != last:
            runs[-1].append(float(np.hypot(ex, ey)))
            last = (ex, ey)
        ended = int(state) in TERMINAL_STATES
    return [r for r in runs if r]


def eccentricity_figure(runs: list[list[float]], tolerance_m: float | None = None):
    """Measured eccentricity (um, log axis) per cycle, one line per run, the tolerance dashed; the axis spans
    every cycle's point and the tolerance. Returns the matplotlib Figure (None without any result)."""
    import matplotlib.pyplot as plt

    runs = [[max(float(e), ECCENTRICITY_FLOOR_M) for e in r] for r in runs if r]
    if not runs:
        return None
    fig, ax = plt.subplots(figsize=(7, 3.8))
    for i, run in enumerate(runs):
        label = "measured eccentricity" if len(runs) == 1 else f"run {i + 1}"
        ax.semilogy(np.arange(1, len(run) + 1), np.array(run) * 1e6, "o-", ms=4, label=label)
    values = [e for r in runs for e in r]
    if tolerance_m is not None and np.isfinite(tolerance_m) and tolerance_m > 0:
        ax.axhline(tolerance_m * 1e6, color="g", ls="--", lw=0.8, label=f"tolerance {tolerance_m * 1e6:g} um")
        values.append(tolerance_m)
    ax.set_ylim(min(values) * 1e6 / 2.0, max(values) * 1e6 * 2.0)       # a factor 2 of room either way
    cycles = max(len(r) for r in runs)
    ax.set_xlim(0.5, cycles + 0.5)
    if cycles <= 12:
        ax.set_xticks(np.arange(1, cycles + 1))
    else:
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set(title="centring: measured eccentricity per cycle", xlabel="cycle", ylabel="eccentricity (um)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="best", fontsize=7, ncol=1 if len(runs) <= 4 else 3)
    fig.tight_layout()
    return fig


def plot_bag(bag: str | os.PathLike, out_dir: str | os.PathLike | None = None,
             saturation_v: float | None = None) -> list[Path]:
    """Write the figures the bag has data for into ``out_dir`` (default ``<bag dir>/plots``); their paths.

    ``saturation_v``: DA saturation (V) for the voltage figure when the bag has no controller_state topic.
    BagError when the bag holds none of :data:`PLOTTABLE_TOPICS`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if saturation_v is not None and (not np.isfinite(saturation_v) or saturation_v <= 0):
        raise BagError(f"saturation_v must be a positive finite voltage, got {saturation_v!r}")
    data, bag_dir = read_bag(bag)
    out = Path(out_dir) if out_dir is not None else bag_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    for name, fig in bag_figures(data, saturation_v):
        path = out / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def read_bag(bag: str | os.PathLike) -> tuple[dict[str, dict[str, np.ndarray]], Path]:
    """(:func:`read_series` of every plotted topic the bag holds, the bag's directory); BagError without any."""
    with BagReader(bag) as reader:
        present = {t.name for t in reader.topics if t.count > 0} & set(PLOTTABLE_TOPICS)
        if not present:
            raise BagError(f"bag {str(reader.bag_dir)!r} holds none of the plotted topics "
                           f"({', '.join(PLOTTABLE_TOPICS)})")
        decoder = MessageDecoder([t for t in reader.topics if t.name in present])
        return read_series(reader, decoder, present), reader.bag_dir


def bag_figures(data: dict[str, dict[str, np.ndarray]], saturation_v: float | None = None) -> list[tuple[str, object]]:
    """``[(file name, matplotlib Figure)]`` for the series of :func:`read_series` (module docstring's table)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _choose_time_base(data)
    t0 = min(float(_time_of(cols)[0]) for cols in data.values())
    written: list[tuple[str, object]] = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        written.append((name, fig))

    truth = data.get("/plant/truth")
    # 1. table position ------------------------------------------------------------------------------
    axes_with_pos = [a for a in AXES if f"/table/{a}/feedback" in data or truth is not None]
    if axes_with_pos:
        fig, grid = plt.subplots(len(axes_with_pos), 2, figsize=(11, 3.4 * len(axes_with_pos)), squeeze=False)
        for row, axis in zip(grid, axes_with_pos, strict=True):
            full, zoom = row
            fb = data.get(f"/table/{axis}/feedback")
            ref = data.get(f"/table/{axis}/reference")
            main_t = main_y = None
            if fb is not None:
                main_t, main_y = _time_of(fb) - t0, fb["position"]
                full.plot(main_t, main_y * 1e3, label="measured")
            if truth is not None and f"{axis}_position" in truth:
                tt, ty = _time_of(truth) - t0, truth[f"{axis}_position"]
                full.plot(tt, ty * 1e3, ":", label="true")
                if main_t is None:
                    main_t, main_y = tt, ty
            target = float(main_y[-1])
            if ref is not None:
                rt = np.append(_time_of(ref) - t0, main_t[-1])
                ry = np.append(ref["position"], ref["position"][-1])
                full.step(rt, ry * 1e3, "--", where="post", label="set-point")
                target = float(ref["position"][-1])
            full.set(title=f"table {axis.upper()}", xlabel="time (s)", ylabel="position (mm)")
            full.grid(True, alpha=0.3)
            full.legend(loc="best", fontsize=8)
            t_from, t_to, half = _settling_window(main_t, main_y, target)
            sel = (main_t >= t_from) & (main_t <= t_to)
            zoom_err = [main_y[sel] - target]
            zoom.plot(main_t[sel], zoom_err[0] * 1e6, label="measured - set-point")
            if truth is not None and f"{axis}_position" in truth:
                tt = _time_of(truth) - t0
                tsel = (tt >= t_from) & (tt <= t_to)
                zoom_err.append(truth[f"{axis}_position"][tsel] - target)
                zoom.plot(tt[tsel], zoom_err[-1] * 1e6, ":", label="true - set-point")
            half = _zoom_limit(half, *zoom_err)
            zoom.axhline(0.0, color="k", lw=0.8)
            zoom.set(title=f"table {axis.upper()}: settling zone", xlabel="time (s)", ylabel="error (um)",
                     xlim=(t_from, t_to), ylim=(-half * 1e6, half * 1e6))
            zoom.grid(True, alpha=0.3)
            zoom.legend(loc="best", fontsize=8)
        save(fig, "table_position.png")

    # 2. control voltage -----------------------------------------------------------------------------
    axes_with_u = [a for a in AXES if f"/table/{a}/command" in data or f"/table/{a}/controller_state" in data]
    if axes_with_u:
        fig, grid = plt.subplots(len(axes_with_u), 1, figsize=(11, 3.0 * len(axes_with_u)), squeeze=False)
        for (ax,), axis in zip(grid, axes_with_u, strict=True):
            cmd = data.get(f"/table/{axis}/command")
            state = data.get(f"/table/{axis}/controller_state")
            sat = saturation_v
            if cmd is not None:
                ax.step(_time_of(cmd) - t0, cmd["voltage"], where="post", label="command")
            if state is not None:
                ts = _time_of(state) - t0
                if cmd is None:
                    ax.step(ts, state["voltage_applied"], where="post", label="applied")
                ax.step(ts, state["voltage_unsaturated"], ":", where="post", label="unsaturated (law)")
                sat = float(np.nanmax(state["saturation"])) if sat is None else sat
            if sat is not None:
                for sign in (1, -1):
                    ax.axhline(sign * sat, color="r", ls="--", lw=1, label="saturation" if sign > 0 else None)
            ax.set(title=f"control voltage {axis.upper()}", xlabel="time (s)", ylabel="voltage (V)")
            ax.grid(True, alpha=0.3)
            ax.legend(loc="best", fontsize=8)
        save(fig, "control_voltage.png")

    # 3. pick-up signal ------------------------------------------------------------------------------
    raw, est = data.get("/pickup/raw"), data.get("/pickup/estimate")
    if raw is not None or est is not None:
        fig, ax = plt.subplots(figsize=(11, 3.6))
        if raw is not None:
            ax.plot(_time_of(raw) - t0, raw["deflection"] * 1e6, ".", ms=2, alpha=0.5, label="raw")
        if est is not None:
            ax.plot(_time_of(est) - t0, est["deflection"] * 1e6, lw=1.2, label="Kalman estimate")
        ax.set(title="pick-up deflection", xlabel="time (s)", ylabel="deflection (um)")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        save(fig, "pickup_signal.png")

    # 4. centring eccentricity per cycle -------------------------------------------------------------
    status = data.get("/centring/status")
    if status is not None and {"state", "eccentricity_x", "eccentricity_y"} <= set(status):
        tolerance = float(np.nanmax(status["tolerance"])) if "tolerance" in status else None
        fig = eccentricity_figure(eccentricity_per_cycle(status["state"], status["eccentricity_x"],
                                                         status["eccentricity_y"]), tolerance)
        if fig is not None:
            save(fig, "centring_eccentricity.png")

    # 5. profile in polar form -----------------------------------------------------------------------
    source = est if est is not None else raw
    if source is not None and "spindle_angle" in source and "revolution" in source:
        revs = source["revolution"]
        complete = np.unique(revs)
        if complete.size > 1:
            complete = complete[:-1]  # the last one may be partial
        chosen = [complete[0]] if complete.size == 1 else [complete[0], complete[-1]]
        fig = plt.figure(figsize=(6, 6))
        ax = fig.add_subplot(projection="polar")
        d_all = source["deflection"]
        base = float(np.nanmin(d_all))
        spread = max(float(np.nanmax(d_all)) - base, 1e-9)
        for rev in chosen:
            sel = revs == rev
            theta = source["spindle_angle"][sel]
            radius = (source["deflection"][sel] - base + 0.5 * spread) * 1e6
            order = np.argsort(theta)
            ax.plot(np.append(theta[order], theta[order][0]), np.append(radius[order], radius[order][0]),
                    label=f"revolution {int(rev)}")
        ax.set_title("profile (deflection, um, offset for display)")
        ax.legend(loc="lower left", fontsize=8, bbox_to_anchor=(-0.1, -0.12))
        save(fig, "profile_polar.png")
    return written

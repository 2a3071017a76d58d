"""Automatic centring as a pure state machine: revolutions of the estimated deflection -> table set-points.

Pure core (numpy, no rclpy). SI units: m, rad, s. The node feeds it every estimate sample
(:meth:`CentringController.feed`) and every controller state (:meth:`CentringController.axis_state`); each
call returns a short list of actions, :class:`SetPoint`, :class:`Status` and :class:`Done`, to publish.

Cycle (``cycle`` counts measurements, coarse ones included)::

    start -> SETTLING (table still?) -> DWELL -> MEASURING one revolution -> fit
        |e| <= tolerance                  -> CENTRED (Done success)
        cycle == max_cycles               -> FAILED (cycle limit)
        residual RMS > not_round_rms_m    -> FAILED (not round enough to centre on; the table is not moved)
        set-point outside the travel      -> FAILED (refused; not sent)
        else                              -> SetPoint, MOVING -> SETTLING -> ...
    pick-up over range                    -> COARSE: the in-range part of the revolution locates the centre

Revolution: consecutive estimate samples from any start until the spindle angle has advanced by 2 pi
(accumulated, so no wait for the angle's wrap); all of them are fitted (10,000 at 6 rpm and 1 kHz; the fit
takes about a millisecond, so nothing is decimated). A revolution with a gap (a missing step), a jump of the
spindle angle, or an invalid sample that is not over range is discarded at once and measured again (counted
and said in the status); ``max_discarded`` in a row -> FAILED.

Fit and lag. The deflection at step k lags the surface: through the arm (the plant's :class:`PickupArm`,
``H (zI - F)^-1 G``, about its ramp lag ``Ba/ka`` plus half a sample) and through the estimator
(``estimator_lag_s``, :func:`micropos_pickup.estimator.lag_s`). At the spindle's angular speed ``w``
(measured from the revolution itself) a lag ``tau`` turns the fitted centre by ``w tau``, so the angles are
fitted as ``theta_k - w tau`` (:mod:`micropos_pickup.eccentricity`: limacon, or the exact LS circle when the
offset is large, with the gauge's zero at ``R0 = part.radius_m``), and the centre is divided by the gain
``|H_arm| estimator_gain`` at ``w`` (1 - 4e-7 and 1 + 6e-6 at 6 rpm: nm at mm offsets).

Frames (:mod:`micropos_plant.geometry`). The part centre sits at ``e_t = offset + (x - x_c) ex + (y - y_c) ey``
in the table frame, ``ex = (1, 0)``, ``ey = (sin eps, cos eps)`` (eps the slides' orthogonality error). The
first harmonic of the deflection over the spindle angle ``theta``, ``a cos theta + b sin theta``, gives:

* rotating-stylus (probing direction ``theta`` in the table frame): ``e_t = (a, b)``;
* rotating-table (probing direction ``-theta`` in the table frame): ``e_t = (a, -b)``, which is also the
  offset in the spindle frame at the angle origin (``e_s = Rot(theta) e_t``).

The status reports ``e_t``. Set-point: ``p_new = p - D`` with ``M D = e_t`` and ``p`` the mean of the controllers'
estimated positions over the measured revolution; refused when outside ``axes.<a>.working_range_m``. ``M`` is the
map from table moves to measured eccentricity (:mod:`micropos_pickup.move_map`): the model's ``[ex ey]`` at first
(``D_y = e_ty / cos eps``, ``D_x = e_tx - sin eps D_y``), then learned from each move of at least 10 um and the
change of ``e_t`` it made. A pick-up gain or a squareness unlike the model's is then corrected by the next move,
not one cycle after another.

Over range (the stylus off its range, eccentricity beyond it): the in-range samples, less
``recovery_samples`` after each over-range stretch (the estimator restarting), are fitted with the exact
circle; if that circle predicts the over-range samples (|d| >= range - margin for 90 % of them) the table
is moved by ``coarse_gain`` times that whole eccentricity (default 1: the exact circle on two arcs is
accurate to about the form amplitude, so the next cycle is in range and fine); otherwise the over-range
samples are spurious and the revolution is measured again. Fewer than ``coarse_min_points`` in-range
samples, or in-range samples that do not surround the centre -> FAILED (centre the part by hand).

Settled: an axis is settled once its controller states have, over ``settle_samples`` consecutive steps (from the
first such state to the latest; the controllers send their state only every few steps while they hold), carried our
set-point as their reference and an estimated position within ``settle_band_m`` (0.05 um) of it, or within
``hold_band_m`` (0.5 um, room for a potentiometer's noisy estimate) while in MODE_HOLD (the deadbeat law also
reports HOLD while it waits for a sliding table to stop, hence the band), or, before any set-point, in MODE_IDLE;
both axes settled, then ``dwell_s`` more (from the step of the state that ended the settling), then the measurement
starts at the first estimate of that step or later. Settling counts only states of steps after the newest input
taken when it began: so the revolution measured depends on the input streams and on how many steps had been taken
at the start, not on the order in which the two axes' states and the estimates arrived (a replay relies on it).
After ``settle_timeout_s`` it measures where the table stands (the set-points use the measured position anyway) and
says so. A gap of more than
``max(settle_samples, MAX_STATE_GAP_STEPS)`` steps between two states of an axis (a restarted controller, lost
states) restarts its count. A controller fault -> FAILED; a move during a measurement (MODE_APPROACH, or a new
reference) -> the revolution is discarded and the table waited for again; breakaway pulses (MODE_BREAKAWAY: sub-
micrometre corrections) are tolerated, counted and reported, the mean position over the revolution is used for
the next move; but a revolution within the tolerance during which the table moved is measured again before the
verdict (below the cycle limit), since its figure is a mean over the move, not where the table now stands. No
estimate for ``pause_after_s`` while controller states keep coming -> PAUSED until estimates come back.

Reproducible. Every decision depends on the steps of the inputs, not on the order in which the estimates and the
two axes' controller states arrive: a revolution takes in the states of its own steps (those that came ahead of
its samples once its samples reach their step, late ones at once); once its last sample is in, it waits, holding
the estimates that follow, until both axes' states through that step have come (at most ``MAX_STATE_GAP_STEPS``);
settling counts states from a step the inputs define; and a set-point names the step it holds from
(:attr:`SetPoint.apply_at_step`, the revolution's last step + 1 + ``set_point_lead_s``). So the same input streams
give the same set-points for the same steps, on an idle or a loaded machine, and in a replay of a recorded run.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from micropos_pickup.eccentricity import (
    FIT_METHODS,
    CircleFit,
    FitError,
    circle_fit,
    fit_revolution,
    largest_angular_gap,
)
from micropos_pickup.move_map import MoveMap
from micropos_plant.params import MACHINE_KINDS, MachineParams
from micropos_plant.pickup import PickupArm

# CentringStatus.STATE_* (micropos_msgs/msg/CentringStatus.msg)
MAX_STATE_GAP_STEPS = 100
"""Steps between two controller states of an axis beyond which (or beyond settle_samples) settling starts over;
also how long a measured revolution waits for both axes' states through its last step before it is decided."""
RECENT_STATES = 2048
"""Controller states kept per axis that no revolution has taken in yet (those of steps beyond its newest sample)."""
STATE_IDLE = 0
STATE_MEASURING = 1
STATE_MOVING = 2
STATE_CENTRED = 3
STATE_FAILED = 4
STATE_PAUSED = 5
STATE_COARSE = 6
STATE_NAMES = {STATE_IDLE: "IDLE", STATE_MEASURING: "MEASURING", STATE_MOVING: "MOVING", STATE_CENTRED: "CENTRED",
               STATE_FAILED: "FAILED", STATE_PAUSED: "PAUSED", STATE_COARSE: "COARSE"}
# ControllerState.MODE_* (micropos_msgs/msg/ControllerState.msg)
MODE_IDLE = 0
MODE_APPROACH = 1
MODE_CAPTURE = 2
MODE_HOLD = 3
MODE_BREAKAWAY = 4
MODE_FAULT = 5
MODE_NAMES = {MODE_IDLE: "IDLE", MODE_APPROACH: "APPROACH", MODE_CAPTURE: "CAPTURE", MODE_HOLD: "HOLD",
              MODE_BREAKAWAY: "BREAKAWAY", MODE_FAULT: "FAULT"}
AXES = ("x", "y")
TWO_PI = 2.0 * math.pi
_MAX_ANGLE_STEP = math.pi / 8.0  # a larger advance of the spindle angle between two steps is a jump

# internal phases
_IDLE, _SETTLING, _DWELL, _MEASURING, _DONE = "idle", "settling", "dwell", "measuring", "done"


@dataclass(frozen=True)
class SetPoint:
    """New table set-points (m), in each axis sensor's frame, inside the working range, to take effect from the
    plant step ``apply_at_step`` on (the measured revolution's last step + 1 + ``set_point_lead_s``): a lock-step
    run then moves the table at the same step whatever the machine's load."""

    x_m: float
    y_m: float
    apply_at_step: int = 0


@dataclass(frozen=True)
class Status:
    """The fields of micropos_msgs/CentringStatus (m, except ``cycle``, ``state``, ``message``)."""

    step: int
    steps_taken: int           # plant steps whose inputs had been taken in: newest input step + 1, 0 before any
    cycle: int
    state: int
    eccentricity_x: float      # measured part-centre offset e_t, x (m): see the module docstring for frames
    eccentricity_y: float
    eccentricity: float
    tolerance: float
    fit_residual_rms: float
    mean_radius: float         # fitted mean deflection over the revolution (m)
    set_point_x: float         # last set-point sent (or the reference in force; NaN if none known)
    set_point_y: float
    message: str
    max_estimator_lag_steps: int = 0   # largest (controller-state step - newest estimate step) seen this run


@dataclass(frozen=True)
class Done:
    """End of a centring run."""

    success: bool
    cycle: int
    eccentricity: float        # last measured |e_t| (m); NaN if nothing was measured
    message: str


@dataclass(frozen=True)
class CycleRecord:
    """What one measurement found and did."""

    cycle: int
    kind: str                              # "fine" or "coarse"
    fit: CircleFit
    eccentricity_table: tuple[float, float]  # e_t (m)
    position: tuple[float, float]          # table position the revolution was measured at (m)
    set_point: tuple[float, float] | None  # sent, or None (centred / failed)


@dataclass
class _Revolution:
    steps: list[int] = field(default_factory=list)
    angles: list[float] = field(default_factory=list)     # unwrapped (rad)
    deflections: list[float] = field(default_factory=list)
    over_range: list[bool] = field(default_factory=list)
    last_raw_angle: float = 0.0
    accumulated: float = 0.0


@dataclass
class _AxisTrack:
    step: int | None = None
    reference: float = math.nan
    position: float = math.nan
    mode: int = MODE_IDLE
    fault: bool = False
    settled_since: int | None = None   # step of the first of the consecutive settled states, None if not settled
    # settling, judged in step order: (step, settled_since) of the states not judged yet, and the latest judged one
    unjudged: deque = field(default_factory=deque)
    judged: tuple[int, int | None] | None = None
    # every state as it came, (step, reference, position, mode, gap): a settling that begins at a step some states
    # of which came already judges them too
    history: deque = field(default_factory=lambda: deque(maxlen=RECENT_STATES))
    gap: int = 0                       # steps between this axis' last two states
    sum_position: float = 0.0          # over this axis' states of the revolution being measured
    n_position: int = 0
    # states not taken in yet, of steps beyond the newest sample of any revolution: (step, position, moved, pulse)
    ahead: deque = field(default_factory=lambda: deque(maxlen=RECENT_STATES))


def arm_response(arm: PickupArm, frequency_hz: float) -> complex:
    """Response of the deflection to the surface at ``frequency_hz``: ``H (zI - F)^-1 G``, ``z = exp(j 2 pi f T)``
    (the arm's exact discrete model, its one-sample input delay included)."""
    if not (isinstance(frequency_hz, (int, float)) and math.isfinite(frequency_hz) and frequency_hz > 0.0):
        raise ValueError(f"frequency_hz must be a finite number > 0, got {frequency_hz!r}")
    z = np.exp(2j * math.pi * frequency_hz * arm.sample_period_s)
    F, G, H = np.asarray(arm.F), np.asarray(arm.G), np.asarray(arm.H)
    return complex((H @ np.linalg.solve(z * np.eye(2) - F, G.astype(complex)))[0, 0])


def arm_lag_s(arm: PickupArm, frequency_hz: float) -> float:
    """Lag (s) of the deflection behind the surface at ``frequency_hz``: ``-arg(arm_response) / (2 pi f)``."""
    return -float(np.angle(arm_response(arm, frequency_hz))) / (2.0 * math.pi * frequency_hz)


def table_eccentricity(a: float, b: float, machine_kind: str) -> tuple[float, float]:
    """Part-centre offset in the table frame ``e_t`` (m) from the first harmonic ``(a, b)`` over the spindle angle."""
    if machine_kind not in MACHINE_KINDS:
        raise ValueError(f"machine_kind must be one of {MACHINE_KINDS}, got {machine_kind!r}")
    return (a, -b) if machine_kind == "rotating-table" else (a, b)


def table_correction(e_table: tuple[float, float], orthogonality_error_rad: float) -> tuple[float, float]:
    """Axis moves ``(D_x, D_y)`` (m) with ``ex D_x + ey D_y = e_t``: moving the table by ``-D`` centres the part
    (the model's :class:`~micropos_pickup.move_map.MoveMap`, before it has learned anything)."""
    return MoveMap(orthogonality_error_rad).correction(e_table)


def _finite(value, what: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return value


def _step(value, what: str = "step") -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"{what} must be an integer >= 0, got {value!r}")
    return int(value)


def _flag(value, what: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{what} must be a bool, got {value!r}")
    return bool(value)


def _um(x: float) -> str:
    return f"{x * 1e6:.4f} um"


class CentringController:
    """The centring logic (module docstring). Parameters in SI units; times in s, converted to steps of T."""

    def __init__(self, params: MachineParams, machine_kind: str | None = None, tolerance_m: float = 1e-7,
                 max_cycles: int = 5, *, not_round_rms_m: float = 20e-6, settle_band_m: float = 5e-8,
                 hold_band_m: float = 5e-7,
                 settle_samples: int = 20, dwell_s: float = 0.2, settle_timeout_s: float = 10.0,
                 max_discarded: int = 5, pause_after_s: float = 0.5, fit_method: str = "auto",
                 coarse_gain: float = 1.0, estimator_lag_s: float = 0.0, estimator_gain: float = 1.0,
                 recovery_samples: int = 50,
                 coarse_min_points: int = 20, set_point_lead_s: float = 0.1) -> None:
        if not isinstance(params, MachineParams):
            raise TypeError(f"params must be MachineParams, got {type(params).__name__}")
        kind = params.machine_kind if machine_kind is None else machine_kind
        if kind not in MACHINE_KINDS:
            raise ValueError(f"machine_kind must be one of {MACHINE_KINDS}, got {kind!r}")
        if fit_method not in FIT_METHODS:
            raise ValueError(f"fit_method must be one of {FIT_METHODS}, got {fit_method!r}")

        def positive(name: str, value, lo: float = 0.0, hi: float = math.inf, open_lo: bool = True) -> float:
            v = _finite(value, name)
            if v < lo or v > hi or (open_lo and v == lo):
                raise ValueError(f"{name} = {v} is outside {'(' if open_lo else '['}{lo}, {hi}]")
            return v

        def count(name: str, value, lo: int = 1) -> int:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
                raise ValueError(f"{name} must be an integer >= {lo}, got {value!r}")
            return int(value)

        self.params = params
        self.machine_kind = kind
        self.tolerance_m = positive("tolerance_m", tolerance_m, 0.0, 1e-3)
        self.max_cycles = count("max_cycles", max_cycles)
        self.not_round_rms_m = positive("not_round_rms_m", not_round_rms_m, 0.0, 1e-2)
        self.settle_band_m = positive("settle_band_m", settle_band_m, 0.0, 1e-3)
        self.hold_band_m = positive("hold_band_m", hold_band_m, 0.0, 1e-3)
        self.settle_samples = count("settle_samples", settle_samples)
        self.max_discarded = count("max_discarded", max_discarded)
        self.fit_method = fit_method
        self.coarse_gain = positive("coarse_gain", coarse_gain, 0.0, 1.0)
        self.estimator_lag_s = positive("estimator_lag_s", estimator_lag_s, -1.0, 1.0)
        self.estimator_gain = positive("estimator_gain", estimator_gain, 0.5, 2.0)
        self.recovery_samples = count("recovery_samples", recovery_samples, 0)
        self.coarse_min_points = count("coarse_min_points", coarse_min_points, 3)
        T = params.sample_period_s
        self.sample_period_s = T
        self.dwell_steps = int(round(positive("dwell_s", dwell_s, 0.0, 600.0, open_lo=False) / T))
        self.settle_timeout_steps = int(round(positive("settle_timeout_s", settle_timeout_s, 0.0, 3600.0) / T))
        self.pause_steps = max(1, int(round(positive("pause_after_s", pause_after_s, 0.0, 600.0) / T)))
        self.set_point_lead_steps = int(round(positive("set_point_lead_s", set_point_lead_s, 0.0, 10.0,
                                                       open_lo=False) / T))
        self.arm = PickupArm(params.pickup, T)
        self.radius_at_zero = params.part.radius_m
        self.range_m = params.pickup.range_m
        self.orthogonality_error_rad = params.coupling.orthogonality_error_rad
        # the model's map from moves to eccentricity, learned from every long move (kept across runs: same table)
        self.move_map = MoveMap(self.orthogonality_error_rad)
        self.working_range = {a: params.axes[a].working_range_m for a in AXES}
        self._axes = {a: _AxisTrack() for a in AXES}
        self._phase = _IDLE
        self._state = STATE_IDLE
        self._now = 0
        self._steps_taken = 0      # plant steps whose inputs have been taken in: newest input step + 1 (0: none)
        self._newest_estimate_step: int | None = None   # across runs: the lag is the estimator's, not the run's
        self._reset_run()

    # ------------------------------------------------------------------ public state
    @property
    def state(self) -> int:
        """The CentringStatus.STATE_* code of the run."""
        return self._state

    @property
    def running(self) -> bool:
        return self._phase not in (_IDLE, _DONE)

    @property
    def cycle(self) -> int:
        return self._cycle

    def _reset_run(self) -> None:
        self._cycle = 0
        self._discarded = 0
        self.discarded_total = 0
        self.history: list[CycleRecord] = []
        self._sent: tuple[float, float] | None = None
        self._rev: _Revolution | None = None
        self._rev_first: int | None = None     # step of the first sample of the revolution being measured
        self._rev_last: int | None = None      # its last sample's, once it is complete
        self._closed: _Revolution | None = None  # complete, waiting for both axes' states through its last step
        self._held: list[tuple] = []           # estimates taken while it waits: taken on once it is decided
        self._last_feed_step: int | None = None
        self.max_estimator_lag_steps = 0
        self._paused = False
        self._phase_start: int | None = self._now
        self._dwell_until = 0
        self._note = ""
        self._last_e = (math.nan, math.nan)
        self._last_fit: CircleFit | None = None
        self._pulses = 0
        self.last_revolution: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ actions
    def _set_point_report(self) -> tuple[float, float]:
        if self._sent is not None:
            return self._sent
        return (self._axes["x"].reference, self._axes["y"].reference)

    def _status(self, state: int, message: str) -> Status:
        self._state = state
        ex, ey = self._last_e
        fit = self._last_fit
        sx, sy = self._set_point_report()
        return Status(step=self._now, steps_taken=self._steps_taken, cycle=self._cycle, state=state,
                      eccentricity_x=ex, eccentricity_y=ey,
                      eccentricity=math.hypot(ex, ey), tolerance=self.tolerance_m,
                      fit_residual_rms=fit.residual_rms if fit else math.nan,
                      mean_radius=fit.mean_deflection if fit else math.nan,
                      set_point_x=sx, set_point_y=sy, message=message,
                      max_estimator_lag_steps=self.max_estimator_lag_steps)

    def _finish(self, success: bool, message: str) -> list:
        self._phase = _DONE
        state = STATE_CENTRED if success else STATE_FAILED
        e = math.hypot(*self._last_e)
        return [self._status(state, message), Done(success=success, cycle=self._cycle, eccentricity=e,
                                                   message=message)]

    def _best(self) -> str:
        if not self.history:
            return "nothing measured"
        best = min(self.history, key=lambda r: math.hypot(*r.eccentricity_table))
        return f"best {_um(math.hypot(*best.eccentricity_table))} at cycle {best.cycle}"

    # ------------------------------------------------------------------ commands
    def start(self) -> list:
        """Begin a centring run (cycle 1). While one is running, nothing changes and a status says so."""
        if self.running:
            return [self._status(self._state, f"already centring (cycle {self._cycle}); start ignored")]
        self._reset_run()
        self._cycle = 1
        # from the first step none of whose inputs has been taken (before any input: the next input's step)
        self._enter_settling(self._steps_taken if self._steps_taken else None)
        return [self._status(STATE_MEASURING, "centring started: waiting for the table to be still")]

    def stop(self, message: str = "stopped by request") -> list:
        """Abort a running centring run: FAILED, no further set-point."""
        if not self.running:
            return []
        return self._finish(False, f"{message} at cycle {self._cycle}")

    def _enter_settling(self, from_step: int | None) -> None:
        """Wait for a still table, counting only controller states of ``from_step`` on (None: from the next
        input's). ``from_step`` is a step the inputs define (the start's steps taken, a set-point's
        ``apply_at_step``, the step of the state that showed a move), never the moment a message happened to
        arrive: the two axes' states and the estimates interleave in any order, and the step the settling ends at
        must not depend on it (a loaded machine, or a replay, would measure another revolution)."""
        self._phase = _SETTLING
        self._phase_start: int | None = from_step
        self._rev = None
        self._rev_first = self._rev_last = None
        for axis, track in self._axes.items():
            track.settled_since = None
            track.unjudged.clear()
            track.judged = None
            if from_step is not None:
                # the states of the phase's steps that came before it began (the states run ahead of the
                # estimates, and a move is found when the revolution's samples reach its step)
                for state in track.history:
                    if state[0] >= from_step:
                        self._note_settled(axis, track, *state)
        if from_step is not None:
            self._judge_settling()

    def _enter_dwell(self, from_step: int) -> None:
        """Dwell until ``from_step + dwell_steps``: ``from_step`` is the step of the state that ended the settling
        (not the newest input's, which depends on how the streams interleaved)."""
        self._phase = _DWELL
        self._dwell_until = from_step + self.dwell_steps

    def _begin_revolution(self) -> None:
        self._phase = _MEASURING
        self._rev = None
        self._rev_first = self._rev_last = None

    def _open_revolution(self, step: int, angle: float, deflection: float, over_range: bool) -> list:
        """A revolution from the estimate of ``step``."""
        self._rev = _Revolution(steps=[step], angles=[angle], deflections=[deflection], over_range=[over_range],
                                last_raw_angle=angle, accumulated=angle)
        self._rev_first, self._rev_last = step, None
        self._pulses = 0
        for track in self._axes.values():
            track.sum_position, track.n_position = 0.0, 0
            while track.ahead and track.ahead[0][0] < step:
                track.ahead.popleft()
        return self._take_states_through(step)

    def _take_states_through(self, step: int) -> list:
        """Take into the revolution the states that came ahead of its samples, up to ``step`` (its newest)."""
        for track in self._axes.values():
            ahead = track.ahead
            while ahead and ahead[0][0] <= step:
                out = self._take_state(track, *ahead.popleft())
                if out:
                    return out
        return []

    def _take_state(self, track: _AxisTrack, step: int, position: float, moved: str, pulse: int) -> list:
        """One controller state of the revolution's steps: its position into the mean, its breakaway pulse counted;
        a move discards the revolution."""
        if moved:
            return self._discard(f"{moved} during the measurement", settle_from=step)
        self._pulses += pulse
        track.sum_position += position
        track.n_position += 1
        return []

    def _states_through(self, step: int) -> bool:
        """Both axes' controller states have come up to ``step``."""
        return all(t.step is not None and t.step >= step for t in self._axes.values())

    # ------------------------------------------------------------------ controller states
    def axis_state(self, axis: str, step: int, reference: float, estimated_position: float, mode: int,
                   fault: bool = False) -> list:
        """One ControllerState of ``axis`` ("x" or "y"): set-point in force and estimated position (m), mode
        (MODE_*), fault flag. Raises ValueError (no state change) for malformed values."""
        if axis not in AXES:
            raise ValueError(f"axis must be one of {AXES}, got {axis!r}")
        step = _step(step)
        reference = _finite(reference, f"axis {axis} reference (m)")
        position = _finite(estimated_position, f"axis {axis} estimated_position (m)")
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)) or int(mode) not in MODE_NAMES:
            raise ValueError(f"axis {axis} mode must be one of {sorted(MODE_NAMES)}, got {mode!r}")
        fault = _flag(fault, f"axis {axis} fault")
        mode = int(mode)
        track = self._axes[axis]
        previous_reference, previous_mode = track.reference, track.mode
        if mode == MODE_APPROACH:
            moved = f"axis {axis} moving (mode {MODE_NAMES[mode]})"
        elif not math.isnan(previous_reference) and reference != previous_reference:
            moved = f"axis {axis} set-point changed to {reference * 1e3:.6f} mm"
        else:
            moved = ""
        pulse = int(mode == MODE_BREAKAWAY and previous_mode != MODE_BREAKAWAY)
        track.gap = step - track.step if track.step is not None else 0
        track.step, track.reference, track.position, track.mode, track.fault = step, reference, position, mode, fault
        track.history.append((step, reference, position, mode, track.gap))
        self._now = max(self._now, step)
        self._steps_taken = self._now + 1
        if self.running and self._newest_estimate_step is not None:
            self.max_estimator_lag_steps = max(self.max_estimator_lag_steps, step - self._newest_estimate_step)
        if self._phase_start is None:
            self._phase_start = self._now
        if not self.running:
            return []
        if fault or mode == MODE_FAULT:
            return self._finish(False, f"axis {axis} controller fault (mode {MODE_NAMES[mode]}) at cycle "
                                       f"{self._cycle}: the table cannot be positioned; {self._best()}")
        if self._phase == _SETTLING:
            return self._settling(axis, track)
        # A revolution takes in the states of its own steps, whatever the order they come in beside the estimates:
        # at once those of steps it has samples of (late ones included, while a complete revolution waits for
        # them), the others once its samples reach their step (ahead, kept till then).
        newest = (self._rev_last if self._rev_last is not None
                  else self._rev.steps[-1] if self._phase == _MEASURING and self._rev is not None else None)
        if newest is not None and self._rev_first <= step <= newest:
            out = self._take_state(track, step, position, moved, pulse)
            if out:
                return out
        elif newest is None or step > newest:
            track.ahead.append((step, position, moved, pulse))
        if self._closed is not None and self._states_through(self._closed.steps[-1]):
            return self._decide_closed()
        if self._phase in (_MEASURING, _DWELL) and not self._paused:
            since = self._last_feed_step if self._last_feed_step is not None else self._phase_start
            if step - max(since, self._phase_start) > self.pause_steps:
                self._paused = True
                self._rev = None
                silent = self.pause_steps * self.sample_period_s
                return [self._status(STATE_PAUSED, f"no pick-up estimate for {silent:g} s: waiting for the "
                                                   f"estimator (cycle {self._cycle})")]
        return []

    def _settled(self, axis: str, reference: float, position: float, mode: int) -> bool:
        sent = None if self._sent is None else self._sent[AXES.index(axis)]
        if sent is not None and abs(reference - sent) > 1e-12:
            return False
        error = abs(reference - position)
        if error < self.settle_band_m:
            return True
        if mode == MODE_HOLD and error < self.hold_band_m:
            return True
        return sent is None and mode == MODE_IDLE

    def _note_settled(self, axis: str, track: _AxisTrack, step: int, reference: float, position: float, mode: int,
                      gap: int) -> None:
        """One state of the settling's steps, in its axis' order: is the axis settled, and since which step."""
        if not self._settled(axis, reference, position, mode) or gap > max(self.settle_samples, MAX_STATE_GAP_STEPS):
            track.settled_since = None   # not settled, or unobserved for too long (a restarted controller, lost states)
        elif track.settled_since is None:
            track.settled_since = step
        track.unjudged.append((step, track.settled_since))

    def _settling(self, axis: str, track: _AxisTrack) -> list:
        if track.step < self._phase_start:
            return self._settle_timeout()    # a state of a step taken before the phase began
        self._note_settled(axis, track, track.step, track.reference, track.position, track.mode, track.gap)
        if self._judge_settling():
            return []
        return self._settle_timeout()

    def _judge_settling(self) -> bool:
        """Both axes settled is judged step by step, at each step either axis sent a state, once both axes' states
        are in through it (as each axis stood at that step: its latest state up to it), so that the step the
        settling ends at does not depend on which axis' state came first (one axis may be settled at a step and
        not at a later one). True when it ended (then DWELL)."""
        tracks = list(self._axes.values())
        if any(t.step is None for t in tracks):
            return False
        known = min(t.step for t in tracks)
        while True:
            heads = [t.unjudged[0][0] for t in tracks if t.unjudged and t.unjudged[0][0] <= known]
            if not heads:
                return False
            at = min(heads)
            for t in tracks:
                while t.unjudged and t.unjudged[0][0] <= at:
                    t.judged = t.unjudged.popleft()
            if all(t.judged is not None and t.judged[1] is not None
                   and t.judged[0] - t.judged[1] + 1 >= self.settle_samples for t in tracks):
                self._note = ""
                self._enter_dwell(at)
                return True

    def _settle_timeout(self) -> list:
        if self._now - self._phase_start > self.settle_timeout_steps:
            silent = [a for a, t in self._axes.items() if t.step is None]
            if silent:
                return self._finish(False, f"no controller state from axis {', '.join(silent)} within "
                                           f"{self.settle_timeout_steps * self.sample_period_s:g} s: the table "
                                           f"position is unknown")
            details = ", ".join(f"{a}: mode {MODE_NAMES[t.mode]}, error {_um(t.reference - t.position)}"
                                for a, t in self._axes.items() if t.step is not None)
            self._note = (f"table not settled within {self.settle_timeout_steps * self.sample_period_s:g} s "
                          f"({details or 'no controller state'}); measuring where it stands")
            self._enter_dwell(self._now)
            return [self._status(self._state, self._note)]
        return []

    # ------------------------------------------------------------------ estimate samples
    def feed(self, step: int, spindle_angle: float, revolution: int, deflection: float, valid: bool,
             over_range: bool) -> list:
        """One PickupEstimate: step, spindle angle (rad), revolution count, estimated deflection (m), valid and
        over-range flags. Raises ValueError (no state change) for malformed values: a step not after the last
        one, a non-finite angle, a non-finite deflection on a valid sample."""
        step = _step(step)
        angle = _finite(spindle_angle, "spindle_angle (rad)")
        _step(revolution, "revolution")
        valid = _flag(valid, "valid")
        over_range = _flag(over_range, "over_range")
        if isinstance(deflection, (bool, np.bool_)) or not isinstance(deflection, (int, float, np.floating)):
            raise ValueError(f"deflection must be a number (m), got {deflection!r}")
        deflection = float(deflection)
        if valid and not math.isfinite(deflection):
            raise ValueError(f"deflection of a valid sample must be finite, got {deflection!r}")
        if self._last_feed_step is not None and step <= self._last_feed_step:
            raise ValueError(f"estimate step {step} is not after the last one ({self._last_feed_step})")
        self._last_feed_step = step
        self._newest_estimate_step = step
        self._now = max(self._now, step)
        self._steps_taken = self._now + 1
        if self._phase_start is None:
            self._phase_start = self._now
        sample = (step, angle, deflection, valid, over_range)
        if self._closed is not None:
            self._held.append(sample)
            if step - self._closed.steps[-1] > MAX_STATE_GAP_STEPS:
                return self._decide_closed()   # an axis' states stopped coming: decide on what came
            return []
        return self._take(sample)

    def _take(self, sample: tuple) -> list:
        """One estimate sample (validated) into the phase in force."""
        if self._closed is not None:
            self._held.append(sample)
            return []
        step, angle, deflection, valid, over_range = sample
        out: list = []
        if self._phase == _SETTLING:
            return self._settle_timeout()
        if self._phase == _DWELL and step >= self._dwell_until:
            self._begin_revolution()
            out.append(self._status(STATE_MEASURING, (self._note + "; " if self._note else "")
                                    + f"cycle {self._cycle}: measuring one revolution"))
            self._note = ""
        if self._phase != _MEASURING:
            return out
        if self._paused:
            self._paused = False
            self._rev = None
            out.append(self._status(STATE_MEASURING, f"estimates back at step {step}: measuring a new revolution"))
        if not valid and not over_range:
            return out + self._discard(f"estimate at step {step} invalid (the estimator skipped its sample)")
        rev = self._rev
        if rev is None:
            return out + self._open_revolution(step, angle, deflection, over_range)
        if step != rev.steps[-1] + 1:
            out += self._discard(f"gap: steps {rev.steps[-1] + 1}..{step - 1} missing")
            return out + self._start_revolution_at(step, angle, deflection, over_range)
        advance = (angle - rev.last_raw_angle) % TWO_PI
        if advance > _MAX_ANGLE_STEP:
            out += self._discard(f"spindle angle jumped by {math.degrees(advance):.1f} deg at step {step}")
            return out + self._start_revolution_at(step, angle, deflection, over_range)
        unwrapped = rev.accumulated + advance
        if unwrapped + 0.5 * advance >= rev.angles[0] + TWO_PI:
            # complete: decided once both axes' states through its last step are in (they may come after this
            # estimate), this estimate and the next held till then
            self._rev, self._rev_last = None, rev.steps[-1]
            self._closed, self._held = rev, [sample]
            if self._states_through(rev.steps[-1]):
                out += self._decide_closed()
            return out
        rev.steps.append(step)
        rev.angles.append(unwrapped)
        rev.deflections.append(deflection)
        rev.over_range.append(over_range)
        rev.last_raw_angle, rev.accumulated = angle, unwrapped
        return out + self._take_states_through(step)

    def _start_revolution_at(self, step: int, angle: float, deflection: float, over_range: bool) -> list:
        if self._phase == _MEASURING and self._rev is None:
            return self._open_revolution(step, angle, deflection, over_range)
        return []

    def _decide_closed(self) -> list:
        """Evaluate the complete revolution, then take on the estimates held while it waited."""
        rev, held = self._closed, self._held
        self._closed, self._held = None, []
        out = self._evaluate(rev)
        return out + self._release(held)

    def _release(self, held: list[tuple]) -> list:
        out: list = []
        for sample in held:
            out += self._take(sample)
        return out

    def _discard(self, reason: str, settle_from: int | None = None) -> list:
        """Drop the revolution being measured (or the complete one waiting for its states): FAILED after
        ``max_discarded`` in a row; else measure again at once, or, given ``settle_from`` (the step of the state
        that showed a move), once the table is still again from that step on."""
        self._rev = None
        self._rev_first = self._rev_last = None
        held = []
        if self._closed is not None:
            held, self._closed, self._held = self._held, None, []
        self._discarded += 1
        self.discarded_total += 1
        if self._discarded >= self.max_discarded:
            return self._finish(False, f"{self._discarded} revolutions in a row discarded at cycle {self._cycle}, "
                                       f"the last because: {reason}; {self._best()}")
        if settle_from is not None:
            self._enter_settling(settle_from)
        else:
            self._begin_revolution()
        return [self._status(STATE_MEASURING, f"revolution discarded ({self._discarded} in a row): {reason}; "
                                              f"measuring again")] + self._release(held)

    # ------------------------------------------------------------------ evaluation
    def _positions(self) -> tuple[float, float] | str:
        pos = []
        for a in AXES:
            t = self._axes[a]
            if t.n_position:
                pos.append(t.sum_position / t.n_position)
            elif t.step is not None:
                pos.append(t.position)
            else:
                return f"no controller state from axis {a}: the table position is unknown"
        return pos[0], pos[1]

    def _evaluate(self, rev: _Revolution) -> list:
        steps = np.asarray(rev.steps)
        angles = np.asarray(rev.angles)
        defl = np.asarray(rev.deflections)
        over = np.asarray(rev.over_range, dtype=bool)
        self.last_revolution = {"steps": steps, "angles": angles, "deflections": defl, "over_range": over}
        self._rev = None
        duration = (steps[-1] - steps[0]) * self.sample_period_s
        w = (angles[-1] - angles[0]) / duration if duration > 0 else 0.0
        if w <= 0.0:
            return self._discard("the spindle angle did not advance over the revolution")
        arm = arm_response(self.arm, w / TWO_PI)
        lag = self.estimator_lag_s - float(np.angle(arm)) / w
        gain = self.estimator_gain * abs(arm)
        fit_angles = angles - w * lag
        if over.any():
            return self._evaluate_over_range(fit_angles, defl, over, gain)
        try:
            fit = fit_revolution(fit_angles, defl, self.radius_at_zero, self.fit_method)
        except FitError as exc:
            return self._discard(f"fit failed: {exc}")
        return self._conclude(fit, gain, "fine", f"{fit.method} fit of {fit.n_points} samples")

    def _evaluate_over_range(self, angles: np.ndarray, defl: np.ndarray, over: np.ndarray, gain: float) -> list:
        n_over = int(over.sum())
        share = n_over / over.size
        usable = ~over
        if self.recovery_samples:
            # the estimator restarts after an over-range stretch: drop the samples that follow the end of one
            # (cyclically: the revolution's first samples follow its last ones)
            n = over.size
            ends = np.flatnonzero(over & ~np.roll(over, -1))
            for i in ends:
                usable[(i + 1 + np.arange(self.recovery_samples)) % n] = False
        n_in = int(usable.sum())
        head = f"pick-up over range on {100 * share:.1f} % of the revolution"
        if n_in < self.coarse_min_points:
            return self._finish(False, f"{head}; only {n_in} usable in-range samples, too few to locate the centre "
                                       f"(eccentricity well beyond the range): centre the part by hand")
        gap = largest_angular_gap(angles[usable])
        if gap >= math.pi:
            return self._finish(False, f"{head}; the in-range samples leave a {math.degrees(gap):.0f} deg gap and "
                                       f"do not surround the centre: centre the part by hand")
        try:
            fit = circle_fit(angles[usable], defl[usable], self.radius_at_zero)
        except FitError as exc:
            return self._finish(False, f"{head}; the in-range part cannot be fitted ({exc}): centre by hand")
        predicted = fit.deflection_at(angles[over])
        margin = max(10.0 * fit.residual_rms, 1e-6)
        explained = float(np.mean(np.abs(predicted) >= self.range_m - margin))
        if explained < 0.9:
            return self._discard(f"{n_over} over-range samples that the in-range fit does not explain (it predicts "
                                 f"over range for {100 * explained:.0f} % of them)")
        return self._conclude(fit, gain, "coarse", f"{head}: exact circle on {n_in} in-range samples")

    def _conclude(self, fit: CircleFit, response_gain: float, kind: str, how: str) -> list:
        self._discarded = 0
        e_t = table_eccentricity(fit.centre_x / response_gain, fit.centre_y / response_gain, self.machine_kind)
        self._last_e = e_t
        self._last_fit = fit
        e = math.hypot(*e_t)
        pulses = f", {self._pulses} breakaway pulse(s) during it" if self._pulses else ""
        found = (f"cycle {self._cycle}: eccentricity {_um(e)} (x {_um(e_t[0])}, y {_um(e_t[1])}), "
                 f"residual {_um(fit.residual_rms)} ({how}{pulses})")
        pos = self._positions()
        position = pos if isinstance(pos, tuple) else (math.nan, math.nan)
        record = CycleRecord(cycle=self._cycle, kind=kind, fit=fit, eccentricity_table=e_t, position=position,
                             set_point=None)
        if self.history:
            prev = self.history[-1]
            learned = self.move_map.learn((position[0] - prev.position[0], position[1] - prev.position[1]),
                                          (e_t[0] - prev.eccentricity_table[0], e_t[1] - prev.eccentricity_table[1]))
            if learned:
                found += f"; {learned}"
        self.history.append(record)
        if fit.residual_rms > self.not_round_rms_m:
            return self._finish(False, f"{found}: residual above {_um(self.not_round_rms_m)}, the part is not round "
                                       f"enough to centre on; the table is not moved")
        if kind == "fine" and e <= self.tolerance_m:
            if self._pulses and self._cycle < self.max_cycles:
                # the table moved during this revolution: its figure is a mean over the move, not where the table
                # stands now; the verdict is measured again on a still table (no set-point: nothing to correct)
                self._cycle += 1
                self._enter_settling(int(self.last_revolution["steps"][-1]) + 1)
                return [self._status(STATE_MOVING, f"{found}: within the tolerance {_um(self.tolerance_m)}, but "
                                                   "the table moved during the revolution: measuring again")]
            moved = " (the table moved during the revolution)" if self._pulses else ""
            return self._finish(True, f"{found}: centred (tolerance {_um(self.tolerance_m)}){moved}")
        if self._cycle >= self.max_cycles:
            return self._finish(False, f"{found}: cycle limit {self.max_cycles} reached outside the tolerance "
                                       f"{_um(self.tolerance_m)}; {self._best()}")
        if isinstance(pos, str):
            return self._finish(False, f"{found}: {pos}")
        gain = self.coarse_gain if kind == "coarse" else 1.0
        dx, dy = self.move_map.correction(e_t)
        target = (pos[0] - gain * dx, pos[1] - gain * dy)
        for a, value in zip(AXES, target, strict=True):
            lo, hi = self.working_range[a]
            if not lo <= value <= hi:
                return self._finish(False, f"{found}: set-point {a} = {value * 1e3:.6f} mm is outside the working "
                                           f"range [{lo * 1e3:g}, {hi * 1e3:g}] mm; refused, the table is not moved")
        self.history[-1] = CycleRecord(cycle=record.cycle, kind=kind, fit=fit, eccentricity_table=e_t,
                                       position=position, set_point=target)
        self._sent = target
        self._cycle += 1
        # the controllers take the set-points from this step on: the same step on an idle and a loaded machine
        apply_at = int(self.last_revolution["steps"][-1]) + 1 + self.set_point_lead_steps
        self._enter_settling(apply_at)
        state = STATE_COARSE if kind == "coarse" else STATE_MOVING
        move = (f"coarse step of {gain:g} x the in-range fit's eccentricity" if kind == "coarse" else "moving")
        message = (f"{found}; {move}: table to x {target[0] * 1e3:.6f} mm, y {target[1] * 1e3:.6f} mm")
        return [SetPoint(x_m=target[0], y_m=target[1], apply_at_step=apply_at), self._status(state, message)]

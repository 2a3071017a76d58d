"""Run kinds through the graph (real processes over Fast DDS), each against a value the job does not compute.

* rotating-table centring from (1234.5, -876.5) um, as ``./micropos run centring --machine rotating-table
  --eccentricity-um 1234.5,-876.5`` (at 60 rpm; the CLI's default is 10): the true final eccentricity from /plant/truth
  is within the 0.1 um tolerance, the measured one agrees with it to 20 nm (plus what the table moved while
  the final revolution was measured, see below), and the table has moved by minus
  the placement offset (the rotating table carries the slides, so the correction is the offset itself);
* potentiometer centring, as ``./micropos run centring --sensor pot``: the same goals (the agreement to 20 nm
  plus what the table moved during the measured revolution: breakaway pulses driven by the potentiometer's
  1.27 um steps moved it by 0.31 um during one, seed 0), and every /table/x/feedback
  sample came from the potentiometer (its sensor code, and positions on the 12-bit ADC's grid, which the LVDT's
  10 nm grid is not).

Both also check their plots against the streams of the run (tests/test_plots.py's reading-back): each cycle's
eccentricity is on the eccentricity plot, the first at the true initial offset from /plant/truth.
Each takes about 20 s of wall time here (35-45 s at 30 rpm, 60-70 s at 10 rpm). The paper's 12-orientation
separation at the machine's 6 rpm takes minutes: ``bench/run_kinds.py`` runs it (with these two) and prints its
residuals against the truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

TOLERANCE_M = 1e-7
AGREEMENT_M = 2e-8
# the spindle at 60 rpm (the machine's is 6): a revolution is 1 s of simulated time, a centring about 4 s; at 10 rpm
# these two runs took a fifth of the suite's time, at 30 rpm 70 s (bench/run_kinds.py runs them at any speed)
RPM = 60.0
PER_REVOLUTION = round(60.0 / RPM / 1e-3)


def final_revolution_motion(s, per_revolution: int) -> float:
    """Largest excursion (m, over x and y) of the true table position during the revolution the final status
    reports on (the ``per_revolution`` steps up to the status's stamp). The centring tolerates the controllers'
    breakaway pulses during a measurement (micropos_pickup.centring): with a potentiometer they can move the
    table by tenths of a micrometre while it is measured, and the measured eccentricity and the true final one
    then differ by up to that much."""
    final = next(m for m in s.status if m.state in (3, 4))
    end = round((final.header.stamp.sec + 1e-9 * final.header.stamp.nanosec) / 1e-3)
    steps = np.array(s.truth_step)
    xy = np.array(s.truth_xy)[(steps > end - per_revolution) & (steps <= end)]
    return float(np.max(np.ptp(xy, axis=0))) if len(xy) else 0.0


def check_agreement(s, summary, per_revolution: int) -> None:
    """The measured final eccentricity agrees with the true one (/plant/truth) to 20 nm plus whatever the table
    moved during the measured revolution."""
    moved = final_revolution_motion(s, per_revolution)
    diff = abs(summary["measured_final_eccentricity_m"] - summary["true_final_eccentricity_m"])
    assert diff <= AGREEMENT_M + moved, (diff, moved, summary["message"])


def run_kind(tmp_path, monkeypatch, request, watch_feedback=False):
    """``run_centring(request)`` keeping the job's streams (and /table/x/feedback with ``watch_feedback``)."""
    from micropos_bringup.jobs import centring as jc
    from micropos_common import qos, topics
    from micropos_msgs.msg import AxisFeedback

    kept = {"feedback": []}
    original = jc.summarise

    def keep(req, s, run_dir, bag_dir, *args):
        kept["streams"] = s
        return original(req, s, run_dir, bag_dir, *args)

    class Watching(jc.GraphJob):
        def __enter__(self):
            job = super().__enter__()
            job.node.create_subscription(AxisFeedback, topics.feedback_topic("x"), kept["feedback"].append,
                                         qos.STREAM_QOS)
            return job

    monkeypatch.setattr(jc, "summarise", keep)
    if watch_feedback:
        monkeypatch.setattr(jc, "GraphJob", Watching)
    summary = jc.run_centring(request, tmp_path)
    return summary, kept["streams"], kept["feedback"]


def check_plots(s, summary, per_revolution):
    """The run's figures show every point, and the eccentricity plot every cycle, the first at the truth."""
    from test_plots import assert_every_point_visible, data_lines

    from micropos_bringup.jobs import centring as jc
    from micropos_plant.params import load_params

    figures = dict(jc.centring_figures(s, per_revolution))
    assert set(figures) == {"centring_eccentricity.png", "centring_pickup_signal.png", "centring_table_path.png"}
    for name, fig in figures.items():
        assert assert_every_point_visible(fig) > 0, name
    (ax,) = figures["centring_eccentricity.png"].axes
    (line,) = data_lines(ax)
    cycles, ecc_um = list(line.get_xdata()), np.asarray(line.get_ydata())
    assert cycles == list(range(1, summary["cycles"] + 1))
    # the first at the truth (/plant/truth) as the plant's pick-up reads it: its gain is the model's 1 % off
    gain = load_params(summary["plant"]["file"]).pickup.gain
    assert ecc_um[0] == pytest.approx(gain * summary["initial_eccentricity_m"] * 1e6, rel=1e-3)
    assert ecc_um[-1] == pytest.approx(summary["measured_final_eccentricity_m"] * 1e6, rel=1e-9)
    first_rev = np.asarray(data_lines(figures["centring_pickup_signal.png"].axes[0])[0].get_xdata())
    assert first_rev.max() < 360.0


def test_rotating_table_centring_from_far_off_centre(tmp_path, monkeypatch):
    from micropos_bringup.jobs.centring import CentringRequest

    offset = (1234.5e-6, -876.5e-6)
    req = CentringRequest(eccentricity_m=offset, machine_kind="rotating-table", rpm=RPM)
    summary, s, _ = run_kind(tmp_path, monkeypatch, req)
    assert summary["centred"], summary["message"]
    assert summary["cycles"] <= 3
    assert summary["true_final_eccentricity_m"] <= TOLERANCE_M
    check_agreement(s, summary, PER_REVOLUTION)
    assert summary["initial_eccentricity_m"] == pytest.approx(math.hypot(*offset), rel=1e-9)
    # the slides turn with the table: centring moves them by minus the part's offset (to the axes' squareness,
    # 1e-4 rad x 1.5 mm, and the tolerance)
    (x0, y0), (x1, y1) = s.truth_xy[0], s.truth_xy[-1]
    assert math.hypot(x1 - x0 + offset[0], y1 - y0 + offset[1]) <= 0.5e-6
    check_plots(s, summary, PER_REVOLUTION)


def test_potentiometer_centring(tmp_path, monkeypatch):
    from micropos_bringup.jobs.centring import CentringRequest
    from micropos_msgs.msg import AxisFeedback
    from micropos_plant.params import load_params

    req = CentringRequest(sensor="potentiometer", rpm=RPM)
    summary, s, feedback = run_kind(tmp_path, monkeypatch, req, watch_feedback=True)
    # to the potentiometer's tolerance, 0.3 um: its controllers hold each axis only to about 0.2 um (a 0.1 um
    # tolerance failed one run in three at the cycle limit, the correction inside the law's hold band)
    assert req.tolerance_m == pytest.approx(3e-7)
    assert summary["centred"], summary["message"]
    # within the job's cycle limit (5), not the LVDT's 3: the potentiometer's 1.27 um ADC steps and the breakaway
    # pulses it lets through during a measured revolution cost a cycle now and then (README, known limits)
    assert summary["cycles"] <= 5
    assert summary["true_final_eccentricity_m"] <= req.tolerance_m
    check_agreement(s, summary, PER_REVOLUTION)
    # the axes were read by the potentiometer: its sensor code and the ADC's grid lo + q * code
    pot = load_params().sensors.potentiometer
    assert len(feedback) > 3 * PER_REVOLUTION       # the whole run's feedback, not a few samples
    assert {m.sensor for m in feedback} == {AxisFeedback.SENSOR_POTENTIOMETER}
    codes = (np.array([m.position for m in feedback]) - pot.span_m[0]) / pot.step_m
    assert np.max(np.abs(codes - np.round(codes))) < 1e-6
    check_plots(s, summary, PER_REVOLUTION)

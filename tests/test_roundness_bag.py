"""./micropos roundness on a recorded bag: the last full revolution of /pickup/estimate is evaluated."""

from __future__ import annotations

import json
import math

import pytest
from conftest import requires_ros

pytestmark = requires_ros


def _write_bag(path, profile, steps_per_rev=720, revolutions=2.5, topic="/pickup/estimate", batch_steps=0):
    """Per-step messages (``batch_steps`` 0, as recorded before batching) or batches of ``batch_steps``, as the
    graph records them now (micropos_common.batches)."""
    from rclpy.serialization import serialize_message

    from micropos_bag.writer import BagWriter
    from micropos_msgs.msg import PickupEstimate, PickupEstimateBatch, PickupSample, PickupSampleBatch

    cls = PickupEstimate if topic == "/pickup/estimate" else PickupSample
    batch_cls, field = ((PickupEstimateBatch, "estimates") if topic == "/pickup/estimate"
                        else (PickupSampleBatch, "samples"))
    pending = []
    with BagWriter(path) as w:
        w.add_topic(topic, f"micropos_msgs/msg/{(batch_cls if batch_steps else cls).__name__}")
        for k in range(int(steps_per_rev * revolutions)):
            theta = (2 * math.pi * k / steps_per_rev) % (2 * math.pi)
            # the first revolution carries junk: only the last full turn may be evaluated
            d = profile(theta) + (5e-6 if k < steps_per_rev else 0.0)
            msg = cls(step=k, spindle_angle=theta, revolution=k // steps_per_rev, deflection=d)
            if topic == "/pickup/estimate":
                msg.valid = True
            if batch_steps:
                pending.append(msg)
                if (k + 1) % batch_steps:
                    continue
                msg = batch_cls(step=k, **{field: pending})
                pending = []
            w.write(topic, serialize_message(msg), 1_000_000 * (k + 1), 1_000_000 * (k + 1))


@pytest.mark.parametrize("batch_steps", [0, 10, 7], ids=["per-step", "batches-of-10", "batches-of-7"])
def test_roundness_of_a_bag_uses_the_last_full_revolution(tmp_path, capsys, batch_steps):
    from micropos_bringup.cli.main import main

    amp, lobes = 4e-8, 3
    _write_bag(tmp_path / "bag", lambda t: amp * math.cos(lobes * t), batch_steps=batch_steps)
    assert main(["roundness", str(tmp_path / "bag"), "--json", "--no-plot"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["points"] == 720
    # a centred 3-lobe profile: the minimum-zone centre is the axis and RONt = 2 A (analytic)
    assert abs(report["mzci"]["ront_m"] - 2 * amp) < 1e-12
    assert math.hypot(report["mzci"]["centre_x_m"], report["mzci"]["centre_y_m"]) < 1e-12


def test_a_bag_without_a_pickup_topic_is_refused(tmp_path, capsys):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    from micropos_bag.writer import BagWriter
    from micropos_bringup.cli.main import main

    with BagWriter(tmp_path / "bag") as w:
        w.add_topic("/x", "std_msgs/msg/Float64")
        w.write("/x", serialize_message(Float64(data=1.0)), 1, 1)
    assert main(["roundness", str(tmp_path / "bag"), "--no-plot"]) == 2
    assert "neither" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png"))

"""pickup_estimator_node through a real process: one estimate per sample, equal to the core run directly."""

from __future__ import annotations

import itertools
import math

import numpy as np
from conftest import requires_ros

pytestmark = requires_ros


def _samples(n: int = 400):
    """Synthetic raw samples: a 2-lobe surface under noise, one over-range, one NaN, one repeated step."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(n):
        theta = (2 * math.pi * k / 2000) % (2 * math.pi)
        d = 3e-6 * math.cos(theta) + 5e-8 * math.cos(2 * theta) + rng.normal(0, 2e-9)
        over = k == 100
        if k == 200:
            d = math.nan
        out.append((k, theta, d, over))
        if k == 300:
            out.append((k, theta, d, over))  # a duplicate: ignored
    return out


def test_estimates_equal_the_core_and_bad_samples_are_skipped(ros, launch_node):
    from diagnostic_msgs.msg import DiagnosticArray

    from micropos_common import qos, topics
    from micropos_msgs.msg import PickupEstimateBatch, PickupSample, PickupSampleBatch
    from micropos_pickup.estimator import PickupEstimator
    from micropos_plant.params import load_model
    from micropos_plant.pickup import PickupArm

    proc = launch_node("micropos_pickup", "pickup_estimator_node")
    node = ros.node("feeder")
    pub = node.create_publisher(PickupSampleBatch, topics.PICKUP_RAW, qos.STREAM_QOS)
    batches: list = []
    diags: list = []
    node.create_subscription(PickupEstimateBatch, topics.PICKUP_ESTIMATE, batches.append, qos.STREAM_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, diags.append, qos.DIAGNOSTICS_QOS)
    assert ros.spin_until(lambda: pub.get_subscription_count() > 0 and node.count_publishers(topics.PICKUP_ESTIMATE),
                          20.0), proc.output()
    ros.spin_for(0.3)
    samples = _samples()
    sizes, sent = itertools.cycle((1, 3, 10, 7, 25)), 0   # batches of every size, cut anywhere
    while sent < len(samples):
        chunk = samples[sent:sent + next(sizes)]
        sent += len(chunk)
        msgs = [PickupSample(step=k, spindle_angle=theta, deflection=d, over_range=over) for k, theta, d, over in chunk]
        pub.publish(PickupSampleBatch(step=msgs[-1].step, samples=msgs))
        ros.executor.spin_once(timeout_sec=0)
    n_unique = len({s[0] for s in samples})

    def got():
        return [m for b in batches for m in b.estimates]

    assert ros.spin_until(lambda: len(got()) >= n_unique, 20.0), (len(got()), proc.output())
    ros.spin_for(0.2)
    got = got()
    assert len(got) == n_unique  # the duplicate produced nothing
    assert [m.step for m in got] == list(range(n_unique))   # none lost, none reordered
    assert all(b.estimates and b.step == b.estimates[-1].step for b in batches)

    params = load_model()   # what the node designs from
    core = PickupEstimator(PickupArm(params.pickup, params.sample_period_s), "realistic", params)
    seen = set()
    for (k, _theta, d, over), msg in zip([s for s in samples if not (s[0] in seen or seen.add(s[0]))], got,
                                         strict=True):
        ref = core.update(k, d, over)
        assert msg.valid == ref.valid
        assert msg.deflection == ref.deflection and msg.rate == ref.rate
        assert list(msg.covariance) == list(ref.covariance)
    assert not got[100].valid and got[100].over_range
    assert not got[200].valid and math.isfinite(got[200].deflection)  # predicted through, not NaN
    assert ros.spin_until(lambda: any("sample skipped" in st.name for a in diags for st in a.status), 5.0)
    assert proc.stop() == 0

"""micropos_common.batches: where a batch is cut, which sizes a pace window allows, and the per-step items of a
batch as rclpy and rosbags (an independent CDR decoder) give them."""

from __future__ import annotations

import pytest
from conftest import requires_ros

from micropos_common.batches import BATCH_ITEMS, batch_is_due, check_batch_steps, items_of, per_item


def test_a_batch_is_cut_after_every_multiple_of_its_size_so_every_step_is_in_exactly_one():
    for size in (1, 3, 7, 10, 25):
        cuts = [k for k in range(200) if batch_is_due(k, size)]
        bounds = [-1, *cuts]
        spans = [list(range(a + 1, b + 1)) for a, b in zip(bounds, bounds[1:], strict=False)]
        assert all(len(span) == size for span in spans)      # whole batches of `size` consecutive steps
        assert [k for span in spans for k in span] == list(range(cuts[-1] + 1))


def test_batch_sizes_beyond_range_or_over_half_the_pace_window_are_refused():
    check_batch_steps(10, 50)
    check_batch_steps(25, 0)       # unpaced: any size in range
    check_batch_steps(10, 20)
    for size, window in ((0, 0), (26, 0), (11, 20), (25, 49)):
        with pytest.raises(ValueError, match="batch_steps"):
            check_batch_steps(size, window)


@requires_ros
def test_items_of_a_batch_are_its_per_step_messages_from_rclpy_and_from_rosbags_decoding_its_cdr():
    from rclpy.serialization import serialize_message
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from micropos_bag.schema import message_definition
    from micropos_msgs.msg import PickupSample, PickupSampleBatch, PlantTruth, PlantTruthBatch

    samples = [PickupSample(step=k, deflection=1e-6 * k, spindle_angle=0.01 * k) for k in (40, 41, 42)]
    batch = PickupSampleBatch(step=42, samples=samples)
    assert items_of("micropos_msgs/msg/PickupSampleBatch", batch) == samples
    assert items_of("micropos_msgs/PickupSampleBatch", batch) == samples
    lone = PlantTruth(step=3)
    assert items_of("micropos_msgs/msg/PlantTruth", lone) == [lone]       # not a batch: itself

    got = []
    per_item(got.append)(PlantTruthBatch(step=2, states=[PlantTruth(step=1), PlantTruth(step=2)]))
    assert [t.step for t in got] == [1, 2]

    type_name = "micropos_msgs/msg/PickupSampleBatch"
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name), type_name))
    decoded = store.deserialize_cdr(serialize_message(batch), type_name)
    assert [(int(m.step), float(m.deflection)) for m in items_of(type_name, decoded)] == [
        (s.step, s.deflection) for s in samples]
    got = []
    per_item(got.append)(decoded)      # rosbags' class name, as for rclpy's
    assert [int(m.step) for m in got] == [40, 41, 42]
    assert set(BATCH_ITEMS) == {"micropos_msgs/msg/PickupSampleBatch", "micropos_msgs/msg/PickupEstimateBatch",
                                "micropos_msgs/msg/PlantTruthBatch"}

"""Every micropos_msgs type round-trips between two processes over Fast DDS, as objects and as CDR.

Note: rclpy's serialize_message leaves CDR padding bytes uninitialised, so the raw check compares
the bytes that crossed DDS in each direction, not a local re-serialisation.
"""

from __future__ import annotations

import importlib
import random
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_ros

pytestmark = requires_ros

HERE = Path(__file__).resolve().parent


def _fill(msg, rng: random.Random):
    """Give every field of ``msg`` a random value of its type (recursively)."""
    for field, ftype in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        base = ftype.split("[")[0]
        if "[" in ftype:  # fixed-size numeric array
            n = int(ftype.split("[")[1].rstrip("]"))
            setattr(msg, field, np.array([rng.uniform(-1e3, 1e3) for _ in range(n)]))
        elif base in ("double", "float"):
            setattr(msg, field, rng.uniform(-1e-3, 1e-3) if base == "double" else float(np.float32(rng.random())))
        elif base == "boolean":
            setattr(msg, field, rng.random() < 0.5)
        elif base == "string":
            setattr(msg, field, "".join(rng.choice("abcxyz µm ±") for _ in range(rng.randint(0, 20))))
        elif base.startswith(("uint", "int")):
            bits = int(base.lstrip("uint").lstrip("int") or 32)
            lo, hi = (0, 2 ** bits - 1) if base.startswith("uint") else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1)
            setattr(msg, field, rng.randint(lo, hi))
        elif base == "octet":
            setattr(msg, field, bytes([rng.randint(0, 255)]))
        elif hasattr(value, "get_fields_and_field_types"):
            _fill(value, rng)
        elif base.startswith("sequence<") and "/" in base:   # a batch: a few random items of the item type
            package, name = base[len("sequence<"):].rstrip(">").split("/")
            cls = getattr(importlib.import_module(f"{package}.msg"), name)
            setattr(msg, field, [_fill(cls(), rng) for _ in range(rng.randint(0, 3))])
        else:
            raise AssertionError(f"test does not know how to fill {field}: {ftype}")
    return msg


def _equal(a, b) -> bool:
    for field in a.get_fields_and_field_types():
        va, vb = getattr(a, field), getattr(b, field)
        if hasattr(va, "get_fields_and_field_types"):
            if not _equal(va, vb):
                return False
        elif isinstance(va, np.ndarray):
            if not np.array_equal(va, vb):
                return False
        elif va != vb:
            return False
    return True


@pytest.fixture
def echo_process(tmp_path):
    log = open(tmp_path / "echo.log", "wb")  # noqa: SIM115
    proc = subprocess.Popen([sys.executable, str(HERE / "helpers" / "echo_node.py")], stdout=log,
                            stderr=subprocess.STDOUT)
    yield proc
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:  # never leave it behind: it would be heard by the next test
        proc.kill()
        proc.wait()
    log.close()


def test_every_type_round_trips_as_objects_and_as_cdr(ros, echo_process):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message

    import micropos_msgs.msg as mm

    types = [n for n in dir(mm) if not n.startswith("_") and isinstance(getattr(mm, n), type)]
    # Every topic of DESIGN.md's table that has a micropos type has it here.
    assert {"AxisCommand", "AxisFeedback", "AxisReference", "ControllerState", "PickupSample",
            "PickupEstimate", "CentringStatus", "PlantTruth", "PickupSampleBatch", "PickupEstimateBatch",
            "PlantTruthBatch"} <= set(types)
    rng = random.Random(7)
    node = ros.node("round_trip")
    qos = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
    got_obj: dict[str, list] = {t: [] for t in types}
    got_raw: dict[str, list] = {t: [] for t in types}
    sent_raw: dict[str, list] = {t: [] for t in types}
    pubs = {}
    for t in types:
        cls = getattr(mm, t)
        pubs[t] = node.create_publisher(cls, f"/echo/in/{t}", qos)
        node.create_subscription(cls, f"/echo/out/{t}", got_obj[t].append, qos)
        node.create_subscription(cls, f"/echo/out/{t}", got_raw[t].append, qos, raw=True)
        node.create_subscription(cls, f"/echo/in/{t}", sent_raw[t].append, qos, raw=True)
    assert ros.spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0), \
        "echo process did not subscribe"
    assert ros.spin_until(lambda: all(node.count_publishers(f"/echo/out/{t}") > 0 for t in types), 20.0)
    ros.spin_for(0.5)  # let the reverse direction match as well
    sent = {t: [_fill(getattr(mm, t)(), rng) for _ in range(3)] for t in types}
    for t in types:
        for msg in sent[t]:
            pubs[t].publish(msg)
    def all_back() -> bool:
        return all(len(got_obj[t]) == len(got_raw[t]) == len(sent_raw[t]) == 3 for t in types)

    assert ros.spin_until(all_back, 20.0), {t: (len(got_obj[t]), len(got_raw[t])) for t in types}
    for t in types:
        for want, obj, raw in zip(sent[t], got_obj[t], got_raw[t], strict=True):
            assert _equal(want, obj), t
            # The echo republished the bytes it received: what came back is, byte for byte, what
            # went out on /echo/in (CDR padding bytes included) plus the alignment padding Fast DDS
            # adds to a serialized payload to a multiple of 4 bytes, and it decodes to what was sent.
            went = sent_raw[t][sent[t].index(want)]
            assert raw == went + b"\0" * (-len(went) % 4), t
            assert _equal(want, deserialize_message(raw, getattr(mm, t))), t

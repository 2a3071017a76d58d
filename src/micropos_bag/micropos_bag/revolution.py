"""A measured revolution out of a recorded bag, for ``./micropos roundness BAG``.

The last full turn of the spindle recorded on ``/pickup/estimate`` (or ``/pickup/raw`` when the bag has no
estimates): walking back from the last sample until the spindle angle has advanced by just under 2 pi
(for a centring run: the final, centred measurement), as (spindle angle (rad), radius = nominal part radius
+ deflection (m)), in angle order. Invalid and over-range samples, or a gap in the steps, end the walk.
"""

from __future__ import annotations

import numpy as np

from .reader import BagError, BagReader, MessageDecoder

PROFILE_TOPICS = ("/pickup/estimate", "/pickup/raw")


def bag_revolution(path, nominal_radius_m: float) -> tuple[np.ndarray, np.ndarray, str]:
    """``(angles_rad (M,), radii_m (M,), topic)`` of the bag's last complete revolution; BagError if none."""
    reader = BagReader(path)
    names = {t.name for t in reader.topics}
    topic = next((t for t in PROFILE_TOPICS if t in names), None)
    if topic is None:
        raise BagError(f"{path}: the bag holds neither of {', '.join(PROFILE_TOPICS)}: no revolution to evaluate")
    decoder = MessageDecoder(reader.topics)
    rows = []
    for m in reader.messages([topic]):
        for msg in decoder.decode_items(m):
            if topic == "/pickup/estimate" and not msg.valid:
                continue
            if getattr(msg, "over_range", False):
                continue
            rows.append((int(msg.step), float(msg.spindle_angle), float(msg.deflection)))
    if not rows:
        raise BagError(f"{path}: {topic} holds no valid sample")
    rows.sort()
    rev = [rows[-1]]
    turned = 0.0
    for prev in reversed(rows[:-1]):
        if prev[0] != rev[-1][0] - 1:
            break
        advance = (rev[-1][1] - prev[1]) % (2 * np.pi)
        if turned + advance >= 2 * np.pi - 1e-9:
            turned = 2 * np.pi
            break
        turned += advance
        rev.append(prev)
    if turned < 2 * np.pi or len(rev) < 8:
        raise BagError(f"{path}: {topic} ends without one full, gap-free revolution of valid samples")
    angles = np.array([r[1] for r in rev])
    radii = nominal_radius_m + np.array([r[2] for r in rev])
    order = np.argsort(angles, kind="stable")
    return angles[order], radii[order], topic

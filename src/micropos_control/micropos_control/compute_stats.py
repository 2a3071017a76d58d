"""A fixed-size distribution of per-step compute times: p50, p99 and max over a whole run, no allocation per step.

The controller node times every step (from the start of its feedback callback to the command handed to
``publish``, ``time.perf_counter_ns``) and adds it here. The histogram has ``bins`` counters of ``resolution_ns``
each (default 1 us over [0, 20 ms)) and one overflow counter; the maximum is kept exactly. A quantile is the upper
edge of the bin where the cumulative count reaches it (so it is exact to one bin, never below the true value;
above the last bin it is the maximum). :meth:`add` is an index and an increment (a Python list of ints: no array
is grown), :meth:`summary` walks the counters once (for the low-rate report, never in the loop).
"""

from __future__ import annotations

import math

#: the name (after ``<node>: ``) of the controller's /diagnostics status carrying these figures
COMPUTE_STATUS = "law compute"


class ComputeHistogram:
    """Counts of compute times (ns) in ``bins`` bins of ``resolution_ns``, an overflow bin and the exact maximum."""

    def __init__(self, resolution_ns: int = 1000, bins: int = 20000):
        if isinstance(resolution_ns, bool) or not isinstance(resolution_ns, int) or resolution_ns < 1:
            raise ValueError(f"resolution_ns must be a positive integer, got {resolution_ns!r}")
        if isinstance(bins, bool) or not isinstance(bins, int) or bins < 1:
            raise ValueError(f"bins must be a positive integer, got {bins!r}")
        self.resolution_ns = resolution_ns
        self.bins = bins
        self._counts = [0] * (bins + 1)
        self.count = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        """One step's compute time (ns, >= 0; a negative reading of a non-monotonic clock counts as 0)."""
        ns = ns if ns > 0 else 0
        i = ns // self.resolution_ns
        self._counts[i if i < self.bins else self.bins] += 1
        self.count += 1
        self.max_ns = max(self.max_ns, ns)

    def reset(self) -> None:
        self._counts = [0] * (self.bins + 1)
        self.count = 0
        self.max_ns = 0

    def quantile_ns(self, q: float) -> int:
        """The ``q`` quantile (0 < q <= 1) in ns, to one bin above; 0 when empty."""
        if not 0.0 < q <= 1.0:
            raise ValueError(f"quantile must be in (0, 1], got {q}")
        if self.count == 0:
            return 0
        need = math.ceil(q * self.count)
        total = 0
        for i, c in enumerate(self._counts):
            total += c
            if total >= need:
                return self.max_ns if i >= self.bins else min((i + 1) * self.resolution_ns, self.max_ns)
        return self.max_ns

    def summary(self) -> dict[str, float]:
        """``{'p50_s', 'p99_s', 'max_s', 'steps'}`` (s, s, s, count)."""
        return {"p50_s": self.quantile_ns(0.5) * 1e-9, "p99_s": self.quantile_ns(0.99) * 1e-9,
                "max_s": self.max_ns * 1e-9, "steps": self.count}

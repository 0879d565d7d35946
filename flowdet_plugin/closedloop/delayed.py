"""Results that become available only after queueing and processing (docs/design.md §4.3's timely model).

Each processed frame's result is available at its decision's ``available_t`` (the scheduler's compute
model, ``selection/schedulers.py``). ``DelayedResults.ready(now)`` hands out, in order, every
result available by ``now`` [s]; a controller acting at ``now`` knows only those.
"""

from __future__ import annotations

import heapq
from itertools import count
from typing import Any

from flowdet_plugin.common.frame_time import TIME_TOLERANCE_S


class DelayedResults:
    """A time-ordered buffer of (available_t, result)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Any]] = []
        self._order = count()

    def push(self, available_t: float, result: Any) -> None:
        """Adds ``result``, available from ``available_t`` [s]."""
        heapq.heappush(self._heap, (available_t, next(self._order), result))

    def ready(self, now: float) -> list[Any]:
        """Every result with available_t <= ``now`` [s], earliest first; they leave the buffer."""
        out = []
        while self._heap and self._heap[0][0] <= now + TIME_TOLERANCE_S:
            out.append(heapq.heappop(self._heap)[2])
        return out

    def __len__(self) -> int:
        return len(self._heap)

"""How fast the scene moves in the image, from the results alone (no ground truth, no flow).

Each new result's boxes are paired with the previous result's: each new box with the previous box
whose centre lies nearest in units of its size (within ``MAX_CENTRE_SHIFT`` sizes, sides within a
factor 2). A pair's relative displacement x is the largest of |dcx| / w, |dcy| / h, |dw| / w and
|dh| / h: a box moved by a fraction x of its size along one axis keeps IoU (1 - x) / (1 + x) with
where it was, so it still matches at IoU 0.5 while x <= 1/3. The rates x / dt [1/s] of the last
``window`` pairs are kept.

``kept_fraction(h)`` turns a horizon h [s] into the share of results still matched at IoU 0.5 when
used h seconds after capture: the share of recent pairs with rate x h <= 1/3, each box's shift
taken as growing linearly with time, after ``JITTER`` of it is taken off each pair as the
detector's own noise between results (without that, jitter counted as motion makes a moving ego's
results look shorter-lived than they are). It is 1 for a zero horizon or before any pair.

Cost: pairing is O(n_new x n_prev) per result (``pairing_flops``), never per decision; a query is
one bisection of the sorted window (O(log window)).
"""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np

MAX_CENTRE_SHIFT = 1.5  # [box sizes] farther than this, two boxes are not the same vehicle
IOU_KEEP_SHIFT = 1.0 / 3.0  # relative shift at which a box's IoU with where it was falls to 0.5
# The relative shift between two results that is the detector's noise, not motion (``pair_rates``): chosen
# with V on training clips (stop_and_go 10003, cruise 10002, 15 fps, the `full` set under `latest` with flow
# forecasting; `python benchmarks/calibrate_timely_utility.py`, benchmarks/results/timely_utility.md), never
# on the held-out clips it is reported on.
JITTER = 0.09


def pair_rates(prev: np.ndarray, new: np.ndarray, dt: float, *, jitter: float = 0.0) -> np.ndarray:
    """Relative displacement rates [1/s] of the new boxes paired with previous ones (xyxy [px]); ``jitter``
    (a relative shift) is taken off each pair's shift first, as the detector's noise."""
    if dt <= 0 or not len(prev) or not len(new):
        return np.zeros(0)
    wp, hp = prev[:, 2] - prev[:, 0], prev[:, 3] - prev[:, 1]
    wn, hn = new[:, 2] - new[:, 0], new[:, 3] - new[:, 1]
    keep_p, keep_n = (wp > 0) & (hp > 0), (wn > 0) & (hn > 0)
    prev, new, wp, hp, wn, hn = prev[keep_p], new[keep_n], wp[keep_p], hp[keep_p], wn[keep_n], hn[keep_n]
    if not len(prev) or not len(new):
        return np.zeros(0)
    dcx = (new[:, None, 0] + new[:, None, 2] - prev[None, :, 0] - prev[None, :, 2]) / 2
    dcy = (new[:, None, 1] + new[:, None, 3] - prev[None, :, 1] - prev[None, :, 3]) / 2
    size = np.sqrt(wp * hp)[None, :]
    distance = np.hypot(dcx, dcy) / size
    ratio_w, ratio_h = wn[:, None] / wp[None, :], hn[:, None] / hp[None, :]
    plausible = (distance <= MAX_CENTRE_SHIFT) & (ratio_w > 0.5) & (ratio_w < 2) & (ratio_h > 0.5) & (ratio_h < 2)
    distance = np.where(plausible, distance, np.inf)
    nearest = distance.argmin(1)
    rows = np.flatnonzero(np.isfinite(distance[np.arange(len(new)), nearest]))
    j = nearest[rows]
    shift = np.maximum.reduce(
        [
            np.abs(dcx[rows, j]) / wp[j],
            np.abs(dcy[rows, j]) / hp[j],
            np.abs(wn[rows] - wp[j]) / wp[j],
            np.abs(hn[rows] - hp[j]) / hp[j],
        ]
    )
    return np.maximum(shift - jitter, 0.0) / dt


class SceneMotion:
    """The recent results' pair rates [1/s], kept sorted so that a horizon's kept share is one bisection."""

    def __init__(self, window: int = 100, jitter: float = JITTER) -> None:
        if window < 1:
            raise ValueError(f"scene motion window: expected >= 1 pairs, got {window}")
        self.window, self.jitter = window, jitter
        self.reset()

    def reset(self) -> None:
        """Forgets the pair rates and the previous result."""
        self._rates: deque[float] = deque()
        self._sorted: list[float] = []
        self._last: tuple[float, np.ndarray] | None = None
        self.pairing_flops = 0  # of the last result

    def observe(self, t: float, boxes: np.ndarray) -> None:
        """A result of the frame captured at ``t`` [s] with ``boxes`` (n, 4) xyxy [px]."""
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        if self._last is not None:
            t0, prev = self._last
            for rate in pair_rates(prev, boxes, t - t0, jitter=self.jitter).tolist():
                if len(self._rates) == self.window:
                    old = self._rates.popleft()
                    del self._sorted[bisect.bisect_left(self._sorted, old)]
                self._rates.append(rate)
                bisect.insort(self._sorted, rate)
            self.pairing_flops = 20 * len(prev) * len(boxes)
        self._last = (t, boxes)

    @property
    def rate(self) -> float:
        """Median pair rate [1/s]; 0 before two results."""
        return float(np.median(self._sorted)) if self._sorted else 0.0

    def kept_fraction(self, horizon_s: float) -> float:
        """Share of results still matched at IoU 0.5 when used ``horizon_s`` [s] after capture: the share of
        recent pairs whose shift over the horizon stays within 1/3 of the box (1 with none seen yet)."""
        if not self._sorted or horizon_s <= 0:
            return 1.0
        return bisect.bisect_right(self._sorted, IOU_KEEP_SHIFT / horizon_s) / len(self._sorted)
